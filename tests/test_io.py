"""Atomic writes: the user's umask, recognizable temporaries, stale ones cleaned, errors naming the target."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sysid._io import STALE_AFTER, TMP_MARK, atomic_path, atomic_write_bytes, clean_stale_temporaries, is_temporary

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def umask():
    """Set the process umask for one test, restoring it after."""
    old = os.umask(0o022)
    os.umask(old)
    yield lambda mask: os.umask(mask)
    os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o027, 0o640), (0o002, 0o664)])
def test_files_get_the_users_umask(tmp_path, umask, mask, expected):
    umask(mask)
    atomic_write_bytes(tmp_path / "a.csv", b"x")  # mkstemp alone would give 0600
    assert _mode(tmp_path / "a.csv") == expected


def test_a_dataset_and_weights_get_0644(tmp_path, umask, cartpole):
    from test_dataset import make

    umask(0o022)
    path = make(cartpole).save(tmp_path / "d.parquet")
    assert _mode(path) == 0o644


def test_the_temporary_is_hidden_and_named_as_sysids(tmp_path):
    with atomic_path(tmp_path / "F.parquet") as tmp:
        assert tmp.parent == tmp_path
        assert tmp.name.startswith(f".F.parquet{TMP_MARK}{os.getpid()}-") and is_temporary(tmp)
        tmp.write_bytes(b"data")
        assert not (tmp_path / "F.parquet").exists()
    assert (tmp_path / "F.parquet").read_bytes() == b"data" and os.listdir(tmp_path) == ["F.parquet"]
    assert not is_temporary(tmp_path / "F.parquet") and not is_temporary(tmp_path / ".F.parquet.tmp")


def test_a_failed_write_keeps_the_previous_file(tmp_path):
    atomic_write_bytes(tmp_path / "a", b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(tmp_path / "a") as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("writer failed")
    assert (tmp_path / "a").read_bytes() == b"old" and os.listdir(tmp_path) == ["a"]


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_temporaries_are_cleaned(tmp_path):
    dead = tmp_path / f".F.parquet{TMP_MARK}{_dead_pid()}-abc"
    live = tmp_path / f".F.parquet{TMP_MARK}{os.getpid()}-def"
    old = tmp_path / f".G.csv{TMP_MARK}{os.getpid()}-ghi"
    other = tmp_path / ".notes.txt"
    for p in (dead, live, old, other):
        p.write_bytes(b"x")
    os.utime(old, (time.time() - STALE_AFTER - 60,) * 2)
    atomic_write_bytes(tmp_path / "F.parquet", b"new")  # cleans the temporaries of F.parquet only
    assert not dead.exists() and live.exists() and old.exists()
    assert clean_stale_temporaries(tmp_path) == [old]
    assert live.exists() and other.exists()
    assert clean_stale_temporaries(tmp_path, max_age=0.0) == [live]


def test_a_sigkilled_writer_leaves_nothing_read_as_data(tmp_path):
    target = tmp_path / "F.parquet"
    code = ("import sys, time; from sysid._io import atomic_path\n"
            "with atomic_path(sys.argv[1]) as tmp:\n"
            "    tmp.write_bytes(b'half a file'); print('writing', flush=True); time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(target)], stdout=subprocess.PIPE, cwd=ROOT, text=True)
    assert proc.stdout.readline().strip() == "writing"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    left = os.listdir(tmp_path)
    assert not target.exists() and len(left) == 1 and is_temporary(left[0])
    assert not any(Path(n).suffix == ".parquet" for n in left)  # a *.parquet glob does not pick it up
    atomic_write_bytes(target, b"complete")
    assert os.listdir(tmp_path) == ["F.parquet"]


def test_os_errors_name_the_target_not_the_temporary(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(NotADirectoryError) as info:
        atomic_write_bytes(tmp_path / "file" / "a.csv", b"x")
    assert info.value.filename == str(tmp_path / "file")
    long = tmp_path / ("n" * 250)  # a legal name; its temporary's name must stay legal too
    atomic_write_bytes(long, b"x")
    assert long.read_bytes() == b"x"
    with pytest.raises(OSError) as info:
        atomic_write_bytes(tmp_path / ("n" * 300), b"x")
    assert TMP_MARK not in str(info.value)


# ---------------------------------------------------------------- the CLI boundary: one line per OS error, Ctrl-C
def _sysid(cwd: Path, *args: str, code: str | None = None) -> subprocess.CompletedProcess:
    """Run ``python -m sysid.cli *args`` (or ``code`` then ``main()``) in ``cwd``."""
    cmd = [sys.executable, "-m", "sysid.cli", *args] if code is None else [sys.executable, "-c", code, *args]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env, timeout=120)


def _one_error_line(proc: subprocess.CompletedProcess) -> str:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 1 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


@pytest.mark.parametrize("out, expected", [
    ("/proc/sysid-nowhere/d.parquet", "error: --out /proc/sysid-nowhere/d.parquet: cannot write in /proc"),
    ("afile/d.parquet", "afile is not a directory"),  # a folder that is a file
    ("n" * 300 + ".parquet", "a name in the path is too long"),
    ("/sys/d.parquet", "error: --out /sys/d.parquet: cannot write in /sys"),  # read-only sysfs, even as root
])
def test_os_errors_are_one_line(tmp_path, out, expected):
    (tmp_path / "afile").write_text("x")
    line = _one_error_line(_sysid(tmp_path, "generate", "double_pendulum", "--count", "1", "--out", out))
    assert expected in line
    assert sorted(os.listdir(tmp_path)) == ["afile"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders; /sys above covers this")
def test_a_read_only_folder_is_one_line(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        line = _one_error_line(_sysid(tmp_path, "generate", "double_pendulum", "--count", "1", "--out", "ro/d.parquet"))
    finally:
        folder.chmod(0o755)
    assert line == "error: cannot access ro/d.parquet: Permission denied"


_SLOW_GENERATE = """
import sys, time
import sysid.experiments.defaults as defaults
from sysid import cli
def slow(*args, **kwargs):
    print("generating", flush=True)
    {body}
defaults.default_dataset = slow
sys.argv = ["sysid", "generate", "double_pendulum", "--count", "1", "--out", "d.parquet"]
cli.main()
"""


def test_ctrl_c_prints_interrupted_and_exits_130(tmp_path):
    code = _SLOW_GENERATE.format(body="time.sleep(60)")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    # SIGINT at its default in the child: a shell that starts the suite in the background ignores it, and a
    # Python started with SIGINT ignored keeps ignoring it (as a user's nohup run should)
    proc = subprocess.Popen([sys.executable, "-c", code], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert proc.stdout.readline().strip() == "generating"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and err == "interrupted; nothing written to d.parquet\n"
    assert os.listdir(tmp_path) == []


def test_an_interrupt_with_a_message_prints_it(tmp_path):
    code = _SLOW_GENERATE.format(body="raise KeyboardInterrupt('interrupted; nothing written to d.parquet')")
    proc = _sysid(tmp_path, code=code)
    assert proc.returncode == 130 and proc.stderr == "interrupted; nothing written to d.parquet\n"


def test_error_messages_are_printed_as_is(tmp_path):
    """Rich would read ``[bold]`` in a path as markup and drop it."""
    line = _one_error_line(_sysid(tmp_path, "inspect", "[bold]arm.urdf"))
    assert line == "error: URDF file not found: [bold]arm.urdf"


def test_task_bar_counts_and_draws_on_a_terminal_only(monkeypatch):
    from rich.console import Console

    from sysid._progress import task_bar

    with task_bar("work", 3) as bar:                       # under pytest stdout is no terminal: disabled
        bar.advance()
        bar.describe("work 2/3")
        task = bar._bar.tasks[0]
        assert bar._bar.disable and task.completed == 1 and task.description == "work 2/3" and task.total == 3
    monkeypatch.setattr(Console, "is_terminal", property(lambda self: True))
    with task_bar("work", 2) as bar:
        assert not bar._bar.disable
        bar.advance()
        bar.advance()
        assert bar._bar.tasks[0].finished
