"""Shared fixtures. Numerical warnings from sysid are errors (pyproject's filterwarnings)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import sysid

ROOT = Path(__file__).resolve().parent.parent


def load_benchmark(name: str):
    """The script ``benchmarks/<name>.py`` as a module (benchmarks are scripts, not a package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def under_ci() -> bool:
    """Whether the suite runs under CI (``CI=true``): then missing prerequisites fail instead of skipping."""
    return os.environ.get("CI", "").lower() == "true"


def skip_or_fail(msg: str) -> None:
    """Skip the calling test with ``msg`` outside CI; fail it under ``CI=true``."""
    if under_ci():
        pytest.fail(msg + " — required under CI=true")
    pytest.skip(msg)


def reference_dir() -> Path | None:
    """The reference data folder: ``$SYSID_REFERENCE_DATA`` or ``../shared/data`` beside the checkout."""
    env = os.environ.get("SYSID_REFERENCE_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(ROOT.parent / "shared" / "data")
    for c in candidates:
        if (c / "delan_characters.npz").is_file():
            return c
    return None


@pytest.fixture(scope="session")
def reference_data() -> Path:
    """Path of the reference data; skips with a reason outside CI, fails under ``CI=true`` if absent."""
    path = reference_dir()
    if path is None:
        skip_or_fail("reference data not found (set SYSID_REFERENCE_DATA or put it in ../shared/data)")
    return path


@pytest.fixture(scope="session")
def tx40_dir(reference_data) -> Path:
    """The Stäubli TX40's measured log (``real/staubli_tx40/`` of the reference data); skip or fail as above."""
    path = reference_data / "real" / "staubli_tx40"
    if not (path / "pos_read_data.csv").is_file():
        skip_or_fail(f"TX40 log not found in {path}")
    return path


def random_states(robot: sysid.Robot, n: int, rng: np.random.Generator, bound: float = np.pi,
                  accelerations: bool = True) -> tuple[np.ndarray, ...]:
    """``n`` random states of ``robot``, drawn from ``rng``: ``(q, qd, qdd)`` or ``(q, qd)``.

    In this order: ``q (n, nq)`` uniform within the position limits clipped to ``[-bound, bound]``, ``qd (n, nv)`` and
    (if ``accelerations``) ``qdd (n, nv)`` standard normal. (Robots without continuous joints only.)
    """
    assert robot.nq == robot.nv, "random_states draws q as angles or lengths"
    lo, hi = np.maximum(robot.position_limits[0], -bound), np.minimum(robot.position_limits[1], bound)
    q = rng.uniform(lo, hi, size=(n, robot.nq))
    qd = rng.normal(size=(n, robot.nv))
    return (q, qd, rng.normal(size=(n, robot.nv))) if accelerations else (q, qd)


@pytest.fixture(scope="session")
def reacher() -> sysid.Robot:
    return sysid.load_robot("reacher")


@pytest.fixture(scope="session")
def cartpole() -> sysid.Robot:
    return sysid.load_robot("cartpole")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
