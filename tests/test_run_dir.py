"""The run directory as one transaction.

Killed at any point, a rerun into a finished run leaves it intact (or, past the commit point, the new run complete), and
nothing partial is ever reported as a finished run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sysid
from sysid.experiments.run_dir import MANIFEST_NAME, RunDir, RunError

ENV = {"PATH": "/usr/bin:/bin", "HOME": str(Path.home()), "OMP_NUM_THREADS": "1"}

# `sysid identify` in a subprocess that SIGKILLs itself at the n-th file move of the commit (n > 0), just past
# the commit point (n = 0: when it starts removing the previous run's files), or at a given time after the
# start (n < 0: -n tenths of a second)
_KILLER = """
import os, signal, sys, threading
import sysid.experiments.run_dir as rd
n = int(sys.argv[1])
if n > 0:
    real, count = rd._move, [0]
    def move(src, dst):
        count[0] += 1
        if count[0] == n:
            os.kill(os.getpid(), signal.SIGKILL)
        real(src, dst)
    rd._move = move
elif n == 0:
    real_rmtree = rd.shutil.rmtree
    def rmtree(path, *a, **k):
        if ".sysid-old-" in str(path):
            os.kill(os.getpid(), signal.SIGKILL)
        real_rmtree(path, *a, **k)
    rd.shutil.rmtree = rmtree
else:
    threading.Timer(-n / 10, lambda: os.kill(os.getpid(), signal.SIGKILL)).start()
from sysid.cli import main
sys.argv = ["sysid", *sys.argv[2:]]
main()
"""


def _identify(*args: str, kill_at: int | None = None, cwd: Path) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-c", _KILLER, str(kill_at), *args] if kill_at is not None else \
        [sys.executable, "-m", "sysid.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=ENV, timeout=600)


def _snapshot(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


@pytest.fixture(scope="module")
def finished(tmp_path_factory, cartpole):
    """A cartpole data file and a finished `lr` run beside it, with a user's file inside the run."""
    from sysid.data.cartpole import generate_cartpole

    base = tmp_path_factory.mktemp("runs")
    data = base / "cp.parquet"
    generate_cartpole(cartpole, count=1, seed=1, duration=3.0).save(data)
    r = _identify("identify", "cartpole", "--data", str(data), "--models", "lr", "--out", "run",
                  "--test-kind", "revolution", cwd=base)
    assert r.returncode == 0, r.stderr
    (base / "run" / "models" / "mine.txt").write_text("the user's")
    return base, data, _snapshot(base / "run")


def _check_after_kill(work: Path, before: dict[str, bytes]) -> str:
    """After a killed overwrite, opening the run recovers it.

    Opening is what `sysid report` does first; the run is the previous one or the complete new one.
    """
    RunDir.open(work / "run")
    after = _snapshot(work / "run")
    assert after["models/mine.txt"] == b"the user's"
    assert not [p for p in work.iterdir() if p.name.startswith(".run.sysid-")]  # leftovers cleaned
    config = json.loads(after["config.json"])
    manifest = json.loads(after[MANIFEST_NAME])
    assert set(manifest["files"]) <= set(after)
    if config["models"] == ["lr"]:  # the previous run, restored: its data and model byte for byte
        for rel in before:
            if rel.startswith(("data/", "models/", "config.json")):
                assert after[rel] == before[rel], rel
        assert not (work / "run" / "models" / "lr-consistent").exists()
        return "previous"
    assert config["models"] == ["lr-consistent"] and not (work / "run" / "models" / "lr").exists()
    return "new"


def test_killed_overwrite_never_leaves_a_partial_run(finished, tmp_path):
    base, data, before = finished
    rng = np.random.default_rng(0)
    # file moves of the commit (the first, moving the manifest aside; the previous run's files; the new
    # run's), just past the commit point, and a random moment (startup, loading, fitting, diagnostics, report)
    points = [1, 4, 18, 30, 0, -int(rng.integers(5, 100))]
    seen = set()
    for k, point in enumerate(points):
        work = tmp_path / f"w{k}"
        work.mkdir()
        os.system(f"cp -a {base / 'run'} {work / 'run'}")
        r = _identify("identify", "cartpole", "--data", str(data), "--models", "lr-consistent", "--out", "run",
                      "--test-kind", "revolution", "--overwrite", kill_at=point, cwd=work)
        killed = r.returncode == -9
        if not killed:  # the run finished before the kill point
            assert r.returncode == 0, r.stderr
        # until recovered, a cut-short commit is refused as incomplete, never read as a finished run
        if killed and not (work / "run" / MANIFEST_NAME).is_file():
            assert RunDir(work / "run").manifest() is None
        seen.add(_check_after_kill(work, before))
    assert seen == {"previous", "new"}  # both sides of the commit point were hit
    r = subprocess.run([sys.executable, "-m", "sysid.cli", "report", "run"], capture_output=True, text=True,
                       cwd=work, env=ENV, timeout=600)
    assert r.returncode == 0, r.stderr


def test_an_incomplete_run_is_not_reported(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text(json.dumps({"robot": "cartpole", "models": ["lr"]}))
    with pytest.raises(RunError, match="not a complete sysid run"):
        RunDir.open(run)
    with pytest.raises(sysid.SysidError, match="run directory not found: .*nowhere$"):
        RunDir.open(tmp_path / "nowhere")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(sysid.SysidError, match="afile is a file, not a run directory"):
        RunDir.open(tmp_path / "afile")
    (tmp_path / "empty").mkdir()
    with pytest.raises(sysid.SysidError, match="config.json missing"):
        RunDir.open(tmp_path / "empty")


def test_leftover_temporary_folders_are_hidden_and_cleaned(tmp_path):
    run = RunDir(tmp_path / "run")
    stale = tmp_path / ".run.sysid-tmp-0123"
    (stale / "models").mkdir(parents=True)
    with run.lock():
        assert not stale.exists()
    assert not run.lock_path.exists() and sorted(os.listdir(tmp_path)) == []


def test_a_commit_cut_short_is_recovered_by_the_next_overwrite(tmp_path):
    """A writer killed inside its commit is recovered by the next ``--overwrite``.

    The previous run's manifest moved out and a new file moved in: the half-moved file is not taken for the user's.
    """
    root = tmp_path / "RUN"
    with RunDir(root).writer() as w:
        w.save_config({"a": 1})
    old = tmp_path / ".RUN.sysid-old-deadbeef0000"
    old.mkdir()
    os.replace(root / MANIFEST_NAME, old / MANIFEST_NAME)
    os.replace(root / "config.json", old / "config.json")
    (root / "config.json").write_text('{"a": 2}')
    with RunDir(root).writer(overwrite=True) as w:
        w.save_config({"a": 3})
    assert json.loads((root / "config.json").read_text()) == {"a": 3}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["RUN"]


def test_a_users_file_where_a_sysid_folder_goes_is_refused_before_anything_moves(tmp_path):
    root = tmp_path / "RUN"
    with RunDir(root).writer() as w:
        w.save_config({"a": 1})
    (root / "tables").write_text("user's notes\n")
    before = _snapshot(root)
    with pytest.raises(RunError, match="tables"):
        with RunDir(root).writer(overwrite=True) as w:
            w.save_config({"a": 2})
            (w.root / "tables").mkdir()
            (w.root / "tables" / "summary.csv").write_text("x\n")
    assert _snapshot(root) == before and RunDir(root).manifest() is not None


def test_the_report_never_replaces_or_adopts_a_users_table(tmp_path, monkeypatch):
    """``sysid report`` writing a table the run did not have, where a file of the user's lies, is refused."""
    import pandas as pd

    import sysid.experiments.identify as ide

    root = tmp_path / "RUN"
    (root / "tables").mkdir(parents=True)
    (root / "config.json").write_text(json.dumps({"models": ["lr"]}))
    (root / "tables" / "summary.csv").write_text("a\n1\n")
    RunDir(root).write_manifest(["config.json", "tables/summary.csv"])
    (root / "tables" / "extra.csv").write_text("MY OWN NOTES\n")

    class _Model:
        robot = None

    monkeypatch.setattr(RunDir, "open", classmethod(lambda cls, r: cls(r)))
    monkeypatch.setattr(RunDir, "load_models", lambda self, order=None: [_Model()])
    monkeypatch.setattr(RunDir, "load_data", lambda self, robot: (None, None))
    monkeypatch.setattr(ide, "run_diagnostics", lambda *a, **k: {"summary": pd.DataFrame({"a": [2]}),
                                                                  "extra": pd.DataFrame({"b": [3]})})
    with pytest.raises(sysid.SysidError, match="extra.csv was not written by sysid"):
        ide.report_from_run_dir(root)
    assert (root / "tables" / "extra.csv").read_text() == "MY OWN NOTES\n"
    assert "tables/extra.csv" not in RunDir(root).manifest()["files"]
