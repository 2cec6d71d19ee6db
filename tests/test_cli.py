"""The ``sysid`` command as a user meets it: output, exit codes, one-line errors, nothing overwritten.

Every command runs in a fresh temporary working directory (never the checkout's), so a ``runs/`` folder the
README's first command left in the checkout cannot change what a test sees.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

import sysid
from sysid.data import Dataset

#: the command's environment; PYTHONPATH makes it import the same sysid as the tests (a checkout that is not the
#: one installed in the interpreter, e.g. a second worktree)
ENV = {"PATH": "/usr/bin:/bin", "HOME": str(Path.home()), "OMP_NUM_THREADS": "1",
       "PYTHONPATH": str(Path(sysid.__file__).resolve().parents[1])}


def sysid_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """Run ``python -m sysid.cli ARGS`` in ``cwd`` (default: a new empty temporary folder)."""
    cwd = Path(tempfile.mkdtemp(prefix="sysid-cli-")) if cwd is None else cwd
    return subprocess.run([sys.executable, "-m", "sysid.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600, env=ENV)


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


def test_inspect_prints_names_as_they_are(tmp_path):
    """A joint name that looks like rich markup is printed verbatim, not styled or swallowed."""
    from sysid.robot.loading import resolve_urdf

    text = resolve_urdf("cartpole")[1].read_text().replace('"pole_hinge"', '"[bold]pole_hinge[/bold]"')
    urdf = tmp_path / "cartpole.urdf"
    urdf.write_text(text)
    r = sysid_cli("inspect", str(urdf), "--passive", "[bold]pole_hinge[/bold]")
    assert r.returncode == 0, r.stderr
    assert "passive: [bold]pole_hinge[/bold]" in r.stdout
    assert r.stdout.count("[bold]pole_hinge[/bold]") >= 2     # the passive line and the joints table


def test_inspect_shows_the_urdfs_inertials_with_units(tmp_path):
    """The inertial table names each body by its links and shows it as the URDF does: CoM, inertia about it.

    The cartpole's pole: CoM 0.5 m up its link, ixx 0.01667 about the CoM (about the joint it would be 0.06667);
    ``ixy="1e-20"`` (noise below 1e-12 of the inertias) prints as 0; every header has its unit.
    """
    import pinocchio as pin

    from sysid.robot.loading import resolve_urdf
    from sysid.robot.urdf_export import body_inertial

    text = resolve_urdf("cartpole")[1].read_text()
    old = 'ixx="0.016666666666666666" ixy="0" ixz="0" iyy="0.016666666666666666" iyz="0" izz="1e-06"'
    assert old in text
    urdf = tmp_path / "cartpole.urdf"
    urdf.write_text(text.replace(old, old.replace('ixy="0"', 'ixy="1e-20"')))
    r = sysid_cli("inspect", str(urdf))
    assert r.returncode == 0, r.stderr
    for header in ("lower [rad or m]", "upper [rad or m]", "velocity [rad/s or m/s]", "effort [N m or N]",
                   "m [kg]", "CoM c [m]", "[kg m^2, about the CoM]", "H [kg m^2, kg m or kg]", "g [N m or N]"):
        assert header in r.stdout, header
    rows = {cells[0]: cells for cells in ([c.strip() for c in line.split("│")[1:-1]]
                                          for line in r.stdout.splitlines() if line.startswith("│"))}
    pole = rows["pole_hinge"]
    assert pole[1] == "pole (+ 1 attached)" and rows["slider"][1] == "cart"
    assert pole[2:] == ["0.2", "[0.  0.  0.5]", "0.01667", "0", "0.01667", "0", "0", "1e-06"], pole
    robot = sysid.load_robot(urdf)                                   # Pinocchio's inertia is about the CoM too
    Y = robot.model.inertias[robot.model.getJointId("pole_hinge")]
    m, c, I = body_inertial(robot.parameters[10:20])
    assert isinstance(Y, pin.Inertia) and m == Y.mass
    np.testing.assert_allclose(c, Y.lever, atol=1e-15)
    np.testing.assert_allclose(I, Y.inertia, atol=1e-15)


def test_inspect_says_when_the_urdf_leaves_a_joint_without_inertia(tmp_path):
    """A link with no inertia about its joint's axis: inspect says H is singular and along which joint.

    The last link's centre of mass on its axis and no inertia about it (the TX40 URDF's joint 6); the unmodified
    reacher gets no such note. (The reacher's joints turn about their links' y axes.)
    """
    from sysid.robot.loading import resolve_urdf

    text = resolve_urdf("reacher")[1].read_text()
    text = text.replace('<origin xyz="2.0 0 0" rpy="0 0 0"/>', '<origin xyz="0 0 0" rpy="0 0 0"/>')
    old = 'ixx="1e-05" ixy="0" ixz="0" iyy="0.21180418577981652" iyz="0" izz="0.21180418577981652"'
    assert old in text
    text = text.replace(old, 'ixx="1e-05" ixy="0" ixz="0" iyy="0" iyz="0" izz="1e-05"')   # none about y
    urdf = tmp_path / "flat.urdf"
    urdf.write_text(text)
    r = sysid_cli("inspect", str(urdf))
    assert r.returncode == 0, r.stderr
    assert "note: H is singular here" in r.stdout and "along joint2" in r.stdout, r.stdout
    assert "singular" not in sysid_cli("inspect", "reacher").stdout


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
    assert (out / "manifest.json").is_file() and not list(tmp_path.glob(".run.sysid-*"))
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
    for empty in ("", " , "):                                         # not the default list, silently
        assert_clean_error(sysid_cli("identify", "cartpole", "--data", str(cartpole_file), "--models", empty,
                                     "--out", str(tmp_path / "b")), "no identifier named")
    assert not (tmp_path / "b").exists()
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
    assert_clean_error(sysid_cli("report", str(tmp_path / "nowhere")), "run directory not found")


def test_missing_data_is_reported_before_the_output_folder(tmp_path):
    """Issue 14, case 0: a default ``runs/cartpole`` left in the working directory does not hide the real error."""
    (tmp_path / "runs" / "cartpole").mkdir(parents=True)
    (tmp_path / "runs" / "cartpole" / "report.html").write_text("an earlier run")
    assert_clean_error(sysid_cli("identify", "cartpole", "--data", "none.parquet", cwd=tmp_path), "not found")


def test_bad_epochs_are_refused_before_the_default_data_are_generated(tmp_path, monkeypatch):
    """Issue 14, case 6: ``--epochs 0`` fails at once, not after the cartpole's MPC data (minutes) are made."""
    import sysid.experiments.defaults as defaults
    from sysid.experiments.identify import run_identify

    def generate(*args, **kwargs):
        raise AssertionError("default data were generated before the options were checked")

    monkeypatch.setattr(defaults, "default_dataset", generate)
    for bad in (-1, 0):
        with pytest.raises(sysid.SysidError, match="--epochs"):
            run_identify(sysid.load_robot("cartpole"), epochs=bad, out=tmp_path / "r")
    assert not (tmp_path / "r").exists()


def test_options_are_checked_before_any_work(cartpole_file, tmp_path):
    """Issue 14, case 6: --epochs -1 / 0 and an unusable --out are refused before data are generated or written."""
    for bad in ("-1", "0"):
        assert_clean_error(sysid_cli("identify", "cartpole", "--epochs", bad, "--out", str(tmp_path / "r")),
                           "--epochs")
    for bad in ("0", "-5", "nan"):
        assert_clean_error(sysid_cli("identify", "cartpole", "--time-budget", bad, "--out", str(tmp_path / "r")),
                           "--time-budget")
    assert not (tmp_path / "r").exists()
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    assert_clean_error(sysid_cli("identify", "cartpole", "--out", str(blocker)), "not a directory")
    assert_clean_error(sysid_cli("generate", "cartpole", "--out", str(tmp_path / "g.parquet"), "--count", "0"),
                       "--count")
    assert blocker.read_text() == "not a folder" and not (tmp_path / "g.parquet").exists()
    assert_clean_error(sysid_cli("identify", "cartpole", "--out", "/proc/sysid-run"),
                       "--out /proc/sysid-run: cannot write in /proc")     # not the lock file's name
    assert_clean_error(sysid_cli("generate", "cartpole", "--out", str(tmp_path / "g.csv")),
                       "a dataset is a Parquet file; give a name ending in .parquet")
    assert not (tmp_path / "g.csv").exists()


def test_models_are_named_once_and_exact_is_not_a_model_of_measured_data(cartpole_file, tmp_path):
    from sysid.data import Dataset
    from sysid.experiments.identify import run_identify

    robot = sysid.load_robot("cartpole")
    with pytest.raises(sysid.SysidError, match="--models names lr more than once"):
        run_identify(robot, data=cartpole_file, models=["lr", "ffnn", "lr"], out=tmp_path / "a")
    ds = Dataset.load(cartpole_file)
    measured = tmp_path / "measured.parquet"
    Dataset(ds.frame, {**ds.meta, "source": "measured"}).save(measured)
    with pytest.raises(sysid.SysidError, match="measured data have none .*leave 'exact' out of --models"):
        run_identify(robot, data=measured, models=["lr", "exact"], out=tmp_path / "b")
    one = tmp_path / "one.parquet"
    ds.select(trajectories=[ds.trajectory_ids[0]]).save(one)
    with pytest.raises(sysid.SysidError, match=r"one trajectory.*--split tail:0\.3"):
        run_identify(robot, data=one, models=["lr"], out=tmp_path / "c")
    assert not any((tmp_path / x).exists() for x in "abc")


def test_overwrite_keeps_the_users_files(cartpole_file, tmp_path):
    """Issue 14, case 1: --overwrite replaces only what sysid wrote, never the --data input or other files."""
    proj = tmp_path / "proj"
    (proj / "data").mkdir(parents=True)
    (proj / "models").mkdir()
    data = proj / "data" / "cp.parquet"
    data.write_bytes(cartpole_file.read_bytes())
    (proj / "data" / "notes.txt").write_text("x")
    (proj / "models" / "mine.txt").write_text("y")
    mine = {p: p.read_bytes() for p in proj.rglob("*") if p.is_file()}
    for model in ("lr", "lr-consistent"):
        r = sysid_cli("identify", "cartpole", "--data", str(data), "--models", model, "--out", str(proj),
                      "--test-kind", "revolution", "--overwrite")
        assert r.returncode == 0, r.stderr
        assert all(p.read_bytes() == b for p, b in mine.items())
        assert sorted(p.name for p in (proj / "models").iterdir()) == sorted(["mine.txt", model])
    # the input would be replaced by the run's own data file: refused before any work
    train = proj / "data" / "train.parquet"
    before = train.read_bytes()
    assert_clean_error(sysid_cli("identify", "cartpole", "--data", str(train), "--models", "lr", "--out", str(proj),
                                 "--overwrite"), "would replace")
    assert train.read_bytes() == before


def test_a_failed_first_run_leaves_no_folders_behind(cartpole_file, tmp_path):
    """The folders made above a run that was never written are removed again; one that holds something stays."""
    r = sysid_cli("identify", "ur5", "--data", str(cartpole_file), "--models", "lr", "--out", "deep/a/b/run",
                  cwd=tmp_path)
    assert_clean_error(r, "not for 'ur5'")
    assert not (tmp_path / "deep").exists()
    (tmp_path / "kept").mkdir()
    (tmp_path / "kept" / "mine.txt").write_text("x")
    assert_clean_error(sysid_cli("identify", "ur5", "--data", str(cartpole_file), "--models", "lr", "--out",
                                 "kept/new/run", cwd=tmp_path), "not for 'ur5'")
    assert sorted(p.name for p in (tmp_path / "kept").iterdir()) == ["mine.txt"]


def test_a_second_concurrent_writer_is_refused(cartpole_file, tmp_path):
    """Issue 14, case 2: while one process writes --out, another is refused with one line."""
    from sysid.experiments.run_dir import RunDir

    out = tmp_path / "run"
    with RunDir(out).lock():
        assert_clean_error(sysid_cli("identify", "cartpole", "--data", str(cartpole_file), "--models", "lr",
                                     "--out", str(out)), "another sysid process is writing")
    assert not out.exists()


def _interrupt(args: list[str], cwd: Path, wait_for: str) -> subprocess.CompletedProcess:
    """Start ``sysid ARGS``, send Ctrl-C (SIGINT) once ``wait_for`` appears on its stdout, return the result."""
    proc = subprocess.Popen([sys.executable, "-u", "-m", "sysid.cli", *args], cwd=cwd, env=ENV, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = []
    for line in proc.stdout:
        seen.append(line)
        if wait_for in line:
            time.sleep(1.0)  # inside the MPC solves
            proc.send_signal(signal.SIGINT)
            break
    out, err = proc.communicate(timeout=300)
    return subprocess.CompletedProcess(proc.args, proc.returncode, "".join(seen) + out, err)


def test_ctrl_c_during_cartpole_generation_stops_the_run(tmp_path):
    """Issue 14, case 4: Ctrl-C in CasADi's solves is not swallowed: one line, exit 130, nothing written."""
    r = _interrupt(["identify", "cartpole", "--models", "lr", "--out", "run"], tmp_path, "generating")
    assert r.returncode == 130, r.stdout + r.stderr
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert lines == ["interrupted; nothing written to run"], r.stderr
    assert "fitting" not in r.stdout
    assert sorted(os.listdir(tmp_path)) == []


def test_time_budget_reaches_the_networks(cartpole_file, tmp_path):
    """--time-budget is every network's training budget (stored with the run and the model); lr ignores it."""
    import json

    out = tmp_path / "run"
    r = sysid_cli("identify", "cartpole", "--data", str(cartpole_file), "--models", "ffnn,lr",
                  "--time-budget", "1", "--out", str(out), "--test-kind", "revolution")   # no --epochs: the budget
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "config.json").read_text())["time_budget"] == 1.0
    ffnn = json.loads((out / "models/ffnn/config.json").read_text())["config"]
    assert ffnn["time_budget"] == 1.0 and ffnn["epochs"] > 200


def test_identify_with_the_urdf_prior(cartpole_file, tmp_path):
    """``--prior urdf``: DeLaN corrects the robot's own rigid-body model; a prior nobody takes, or cannot, fails."""
    from sysid.identifiers import load_model

    data = tmp_path / "dp.parquet"
    assert sysid_cli("generate", "double_pendulum", "--out", str(data), "--count", "2", "--seed", "1").returncode == 0
    r = sysid_cli("identify", "double_pendulum", "--data", str(data), "--models", "delan", "--prior", "urdf",
                  "--epochs", "1", "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    model = load_model(tmp_path / "run" / "models" / "delan")
    assert model.config["prior"] == "urdf" and model.prior is not None
    import json

    assert json.loads((tmp_path / "run" / "config.json").read_text())["prior"] == "urdf"
    assert "the URDF is the model the data came from" in r.stdout
    assert_clean_error(sysid_cli("identify", "double_pendulum", "--data", str(data), "--models", "ffnn", "--prior",
                                 "urdf", "--out", str(tmp_path / "b")), "none of the models")
    assert_clean_error(sysid_cli("identify", "double_pendulum", "--data", str(data), "--models", "delan", "--prior",
                                 "cad", "--out", str(tmp_path / "c")), "unknown prior 'cad'")
    assert_clean_error(sysid_cli("identify", "cartpole", "--data", str(cartpole_file), "--models", "delan",
                                 "--prior", "urdf", "--out", str(tmp_path / "d")), "fully actuated")
    assert not (tmp_path / "b").exists() and not (tmp_path / "c").exists() and not (tmp_path / "d").exists()


def test_the_summary_title_gives_the_units_of_the_robots_joints():
    from sysid.cli import _units

    assert _units(sysid.load_robot("reacher")) == "MSE in (N m)^2, min eig H in kg m^2"
    assert "N^2 for a prismatic joint's force" in _units(sysid.load_robot("cartpole"))


def test_a_ctrl_c_chained_inside_another_error_still_exits_130(monkeypatch, capsys):
    """CasADi's SWIG code turns a Ctrl-C into ``SystemError(...)`` from the KeyboardInterrupt: still an interrupt."""
    import sysid.cli as cli

    def app():
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise SystemError("<function DM.__array__> returned a result with an exception set") from ki

    monkeypatch.setattr(cli, "app", app)
    with pytest.raises(SystemExit) as exit_:
        cli.main()
    assert exit_.value.code == 130 and capsys.readouterr().err == "interrupted\n"
    monkeypatch.setattr(cli, "app", lambda: (_ for _ in ()).throw(SystemError("a real bug")))
    with pytest.raises(SystemError, match="a real bug"):                # anything else is not hidden
        cli.main()


def test_identify_refuses_a_dataset_of_an_unknown_format_or_of_other_joints(cartpole_file, tmp_path):
    """``format: 99``, joint_names against the columns or another robot's joints: one line, no run directory.

    A dataset naming another robot whose joints (and URDF) are this one's is identified, with a note.
    """
    import json

    import pyarrow.parquet as pq

    def copy_with(name, **changes):
        table = pq.read_table(cartpole_file)
        meta = {**json.loads(table.schema.metadata[b"sysid"]), **changes}
        out = tmp_path / f"{name}.parquet"
        pq.write_table(table.replace_schema_metadata({b"sysid": json.dumps(meta).encode()}), out)
        return out

    for name, changes, words in [
        ("f99", {"format": 99}, ("dataset format 99 is not one this sysid reads",)),
        ("names", {"joint_names": ["slider"]}, ("'joint_names' ['slider'] do not match its columns",)),
        ("other", {"robot": "rail", "joint_names": ["rail", "hinge"], "actuated_joints": ["rail"]},
         ("dataset is for robot 'rail' with joints ['rail', 'hinge'], not for 'cartpole'",)),
    ]:
        r = sysid_cli("identify", "cartpole", "--data", str(copy_with(name, **changes)), "--models", "lr",
                      "--out", str(tmp_path / f"run_{name}"))
        assert_clean_error(r, *words)
        assert not (tmp_path / f"run_{name}").exists()
    r = sysid_cli("identify", "cartpole", "--data", str(copy_with("renamed", robot="cart")), "--models", "lr",
                  "--out", str(tmp_path / "run_renamed"), "--test-kind", "revolution")
    assert r.returncode == 0, r.stderr
    assert "note: the dataset names its robot 'cart', not 'cartpole'" in r.stdout
