"""The ``sysid`` command as a user meets it: output, exit codes, one-line errors, nothing overwritten."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sysid.data import Dataset


def sysid_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sysid.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600, env={"PATH": "/usr/bin:/bin", "HOME": str(Path.home())})


def assert_clean_error(result: subprocess.CompletedProcess, *words: str) -> None:
    assert result.returncode == 1, result.stdout + result.stderr
    assert "Traceback" not in result.stderr and "Traceback" not in result.stdout
    lines = [l for l in result.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), result.stderr
    for w in words:
        assert w in lines[0]


@pytest.fixture(scope="module")
def cartpole_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("data") / "cartpole.parquet"
    r = sysid_cli("generate", "cartpole", "--out", str(path), "--count", "2", "--seed", "1")
    assert r.returncode == 0, r.stderr
    return path


def test_robots_and_inspect():
    r = sysid_cli("robots")
    assert r.returncode == 0
    for name in ("reacher", "cartpole", "double_pendulum", "ur5", "panda"):
        assert name in r.stdout
    r = sysid_cli("inspect", "cartpole")
    assert r.returncode == 0 and "pole_hinge" in r.stdout and "passive: pole_hinge" in r.stdout


def test_help_of_every_command():
    for cmd in ("robots", "inspect", "generate", "identify", "report"):
        r = sysid_cli(cmd, "--help")
        assert r.returncode == 0 and "Usage" in r.stdout


def test_bad_robot_inputs_get_one_line(tmp_path):
    assert_clean_error(sysid_cli("inspect", "nosuchbot"), "unknown robot")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    assert_clean_error(sysid_cli("inspect", str(bad)), "malformed URDF XML")
    assert_clean_error(sysid_cli("inspect", str(tmp_path / "missing.urdf")), "not found")


def test_generate_refuses_to_overwrite(cartpole_file):
    before = cartpole_file.read_bytes()
    r = sysid_cli("generate", "cartpole", "--out", str(cartpole_file), "--count", "1")
    assert_clean_error(r, "exists")
    assert cartpole_file.read_bytes() == before
    ds = Dataset.load(cartpole_file)
    assert ds.n_trajectories == 8 and ds.meta["robot"] == "cartpole"


def test_identify_writes_a_run_and_guards_it(cartpole_file, tmp_path):
    out = tmp_path / "run"
    r = sysid_cli("identify", "cartpole", "--data", str(cartpole_file), "--models", "delan,ffnn,lr",
                  "--epochs", "5", "--out", str(out), "--test-kind", "revolution")
    assert r.returncode == 0, r.stderr
    # piped: the table keeps its numbers and DeLaN's progress line its five losses
    assert "models ranked" in r.stdout and "…" not in r.stdout and "passive=" in r.stdout
    for f in ("config.json", "report.html", "data/train.parquet", "data/test.parquet", "models/delan/config.json",
              "models/ffnn/config.json", "models/lr/config.json", "tables/summary.csv"):
        assert (out / f).is_file(), f
    report = (out / "report.html").read_bytes()
    assert_clean_error(sysid_cli("identify", "cartpole", "--data", str(cartpole_file), "--models", "lr",
                                 "--out", str(out)), "not empty")
    assert (out / "report.html").read_bytes() == report
    r = sysid_cli("report", str(out))
    assert r.returncode == 0 and (out / "report.html").is_file()
    # --overwrite replaces the earlier run: no stale model is left to be reported
    r = sysid_cli("identify", "cartpole", "--data", str(cartpole_file), "--models", "lr", "--out", str(out),
                  "--test-kind", "revolution", "--overwrite")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in (out / "models").iterdir()) == ["lr"]


def test_identify_bad_inputs(cartpole_file, tmp_path):
    assert_clean_error(sysid_cli("identify", "reacher", "--data", str(cartpole_file), "--out", str(tmp_path / "a")),
                       "cartpole")
    assert_clean_error(sysid_cli("identify", "cartpole", "--data", str(cartpole_file), "--models", "bogus",
                                 "--out", str(tmp_path / "b")), "unknown identifier")
    assert_clean_error(sysid_cli("identify", "cartpole", "--data", str(cartpole_file), "--test-kind", "flip",
                                 "--models", "lr", "--out", str(tmp_path / "c")), "flip")
    assert_clean_error(sysid_cli("identify", "cartpole", "--data", str(tmp_path / "none.parquet")), "not found")
    ds = Dataset.load(cartpole_file)
    ds.frame.loc[3, "q_0"] = np.nan
    nan_file = tmp_path / "nan.parquet"
    ds.save(nan_file)  # the frame was changed after validation: a corrupted file
    assert_clean_error(sysid_cli("identify", "cartpole", "--data", str(nan_file), "--out", str(tmp_path / "d")),
                       "NaN")
    plain = tmp_path / "plain.parquet"
    ds.frame.to_parquet(plain)
    assert_clean_error(sysid_cli("identify", "cartpole", "--data", str(plain), "--out", str(tmp_path / "e")),
                       "not a sysid dataset")
    assert not (tmp_path / "d").exists() and not (tmp_path / "e").exists()
    assert_clean_error(sysid_cli("report", str(tmp_path / "nowhere")), "not a run directory")
