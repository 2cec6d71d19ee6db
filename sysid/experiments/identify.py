"""``sysid identify``: data → every identifier → diagnostics against the exact model → report.

The run directory it writes (and ``sysid report`` reads)::

    RUN_DIR/config.json            the run's configuration and data provenance
    RUN_DIR/data/train.parquet     the training and test datasets
    RUN_DIR/data/test.parquet
    RUN_DIR/models/<name>/         each fitted model (load with sysid.identifiers.load_model)
    RUN_DIR/tables/*.csv           the diagnostics tables
    RUN_DIR/report.html            the self-contained report
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from sysid.errors import DatasetError, SysidError

__all__ = ["run_identify", "IdentifyResult", "default_split"]


@dataclass
class IdentifyResult:
    """What :func:`run_identify` produced: the run directory, the summary table, the report path."""

    run_dir: Path
    summary: pd.DataFrame
    report: Path


def default_split(dataset: Any, test_kinds: list[str] | None = None, seed: int = 0) -> tuple[Any, Any]:
    """``(train, test)``: the given kinds held out; else the reacher's e, q, v; else one trajectory per kind.

    Raises:
        DatasetError: a held-out kind is absent, or nothing would be left to train on.
    """
    kinds = dataset.kinds
    if test_kinds:
        missing = [k for k in test_kinds if k not in kinds]
        if missing:
            raise DatasetError(f"held-out kinds {missing} not in the data (kinds: {kinds})")
        return dataset.exclude(test_kinds), dataset.select(kinds=test_kinds)
    if dataset.meta["robot"] == "reacher" and {"e", "q", "v"} <= set(kinds) and len(kinds) > 3:
        return dataset.exclude(["e", "q", "v"]), dataset.select(kinds=["e", "q", "v"])
    return dataset.split(test_fraction=0.2, seed=seed)


def _check_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise SysidError(f"--out {out} exists and is not a directory")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise SysidError(f"run directory {out} is not empty; pass --overwrite to write into it")


def _clear_run(out: Path) -> None:
    """Remove what an earlier run wrote into ``out`` (only sysid's own files), so no stale model is reported."""
    import shutil

    for name in ("models", "tables", "data"):
        if (out / name).is_dir():
            shutil.rmtree(out / name)
    for name in ("config.json", "report.html"):
        if (out / name).is_file():
            (out / name).unlink()


def run_identify(robot: Any, data: Path | None = None, models: list[str] | None = None,
                 epochs: int | None = None, seed: int = 0, out: Path = Path("runs/run"),
                 test_kinds: list[str] | None = None, characters: Path | None = None, overwrite: bool = False,
                 progress: bool = False, console: Any = None, device: str = "cpu") -> IdentifyResult:
    """Identify ``robot`` with every model in ``models`` and write the run directory and report.

    Args:
        robot: the :class:`sysid.Robot` (the exact reference of every diagnostic).
        data: a dataset file; without it, the robot's default data are generated.
        models: identifier names (see :data:`sysid.identifiers.registry.IDENTIFIERS`).
        epochs: training epochs of the networks (their default if None).
        seed: random seed of the data, the split and the training.
        out: the run directory; must be empty or absent unless ``overwrite``.
        test_kinds: kinds held out for testing (see :func:`default_split`).
        characters: character data file for the reacher's default data.
        overwrite: allow writing into a non-empty ``out``.
        progress: show progress bars.
        console: a rich Console for messages (or None).
        device: torch device of the networks.

    Returns:
        The :class:`IdentifyResult`.
    """
    from sysid.data import Dataset
    from sysid.experiments.defaults import default_dataset
    from sysid.identifiers.registry import make_identifier
    from sysid.report import build_report

    models = models or ["delan", "ffnn", "lr"]
    identifiers = [make_identifier(name, robot, epochs=epochs, seed=seed, device=device) for name in models]
    out = Path(out)
    _check_out(out, overwrite)
    say = console.print if console is not None else (lambda *a, **k: None)
    if data is not None:
        dataset = Dataset.load(data, robot)
    else:
        say(f"generating the default data of {robot.name} ...")
        dataset = default_dataset(robot, seed=seed, characters=characters, progress=progress)
    train, test = default_split(dataset, test_kinds, seed)
    say(f"train: {train}\ntest:  {test}")
    _check_out(out, overwrite)  # again: generating the data took a while
    _clear_run(out)
    (out / "data").mkdir(parents=True, exist_ok=True)
    train.save(out / "data" / "train.parquet", overwrite=True)
    test.save(out / "data" / "test.parquet", overwrite=True)
    fitted, timing = [], {}
    for name, ident in zip(models, identifiers):
        say(f"fitting {name} ...")
        t0 = time.perf_counter()
        model = ident.fit(train, progress=progress)
        timing[name] = time.perf_counter() - t0
        model.save(out / "models" / name)
        fitted.append(model)
    config = {"robot": robot.name, "urdf": str(robot.urdf_path), "models": models, "epochs": epochs, "seed": seed,
              "test_kinds": test.kinds, "train_kinds": train.kinds, "data_file": str(data) if data else None,
              "dataset_meta": {k: v for k, v in dataset.meta.items() if k != "info"}, "fit_seconds": timing}
    (out / "config.json").write_text(json.dumps(config, indent=2, default=str))
    say("running the diagnostics and writing the report ...")
    report, tables = build_report(out, fitted, test, robot, config, train=train)
    return IdentifyResult(out, tables["summary"], report)
