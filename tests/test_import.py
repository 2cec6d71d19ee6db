"""Importing measured logs: formats, the column convention, drives, reduced robots, splits and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import sysid
from sysid.data import Dataset, Drive, SignalOptions, import_logs, parse_split
from sysid.data.logs import DriveError
from sysid.errors import DatasetError, RobotError

RATE = 200.0
OPTS = SignalOptions(cutoff=10.0, tau_cutoff="same")


def motion(robot, seconds: float = 6.0, rate: float = RATE, phase: float = 0.0):
    """A smooth motion (0.3-0.8 Hz sines) with its exact derivatives and inverse-dynamics torques."""
    t = np.arange(int(seconds * rate)) / rate
    w = 2 * np.pi * np.linspace(0.3, 0.8, robot.nv)
    a = np.linspace(0.5, 0.3, robot.nv)
    q = a * np.sin(w * t[:, None] + phase)
    qd = a * w * np.cos(w * t[:, None] + phase)
    qdd = -a * w**2 * np.sin(w * t[:, None] + phase)
    return t, q, qd, qdd, robot.inverse_dynamics(q, qd, qdd)


def log_frame(robot, by: str = "name", **kw) -> pd.DataFrame:
    t, q, _, _, tau = motion(robot, **kw)
    keys = robot.joint_names if by == "name" else [str(j) for j in range(robot.nv)]
    cols = {"t": t, **{f"q_{k}": q[:, j] for j, k in enumerate(keys)},
            **{f"tau_{k}": tau[:, j] for j, k in enumerate(keys)}}
    return pd.DataFrame(cols)


def interior(x: np.ndarray, n: int = 40) -> np.ndarray:
    return x[n:-n]


def test_csv_by_joint_name_gives_the_motion_and_torques(reacher, tmp_path):
    path = tmp_path / "run1.csv"
    log_frame(reacher).to_csv(path, index=False)
    ds = import_logs(reacher, [path], options=OPTS)
    t, q, qd, qdd, tau = motion(reacher)
    assert ds.meta["source"] == "measured" and ds.measured and ds.kinds == ["run1"]
    assert ds.meta["rate"] == pytest.approx(RATE)
    np.testing.assert_allclose(ds.t, t, atol=1e-12)
    np.testing.assert_allclose(interior(ds.q), interior(q), atol=1e-5)
    np.testing.assert_allclose(interior(ds.qd), interior(qd), atol=1e-3)
    np.testing.assert_allclose(interior(ds.qdd), interior(qdd), atol=2e-2)
    np.testing.assert_allclose(interior(ds.tau), interior(tau), atol=1e-4)
    np.testing.assert_array_equal(ds.u, ds.tau)  # fully actuated: u = tau, no u column needed
    sig = ds.meta["info"]["0"]["signals"]
    assert sig["cutoff_hz"] == 10.0 and sig["derivatives"]["estimated"] == ["qd", "qdd"]
    back = Dataset.load(ds.save(tmp_path / "out.parquet"), reacher)
    assert back.meta["source"] == "measured"


@pytest.mark.parametrize("fmt", ["parquet", "npz", "tsv"])
def test_parquet_npz_tsv_read_like_csv(reacher, tmp_path, fmt):
    frame = log_frame(reacher, by="index")
    ref = tmp_path / "ref.csv"
    frame.to_csv(ref, index=False)
    path = tmp_path / f"log.{fmt}"
    if fmt == "parquet":
        frame.to_parquet(path)
    elif fmt == "tsv":
        frame.to_csv(path, index=False, sep="\t")
    else:
        t, q, _, _, tau = motion(reacher)
        np.savez(path, t=t, q=q, tau=tau)   # 2-D arrays become q_0, q_1, tau_0, tau_1
    a, b = import_logs(reacher, [ref], options=OPTS), import_logs(reacher, [path], options=OPTS)
    np.testing.assert_allclose(b.q, a.q, atol=1e-12)
    np.testing.assert_allclose(b.tau, a.tau, atol=1e-12)


def test_several_files_are_several_trajectories_with_labels(reacher, tmp_path):
    paths = []
    for k in range(3):
        paths.append(tmp_path / f"r{k}.csv")
        log_frame(reacher, phase=k).to_csv(paths[-1], index=False)
    ds = import_logs(reacher, paths, labels=["a", "b", "a"], options=OPTS)
    assert ds.n_trajectories == 3 and ds.kinds == ["a", "b"]
    assert ds.meta["files"] == [str(p) for p in paths]
    train, test = ds.split_spec("auto")           # several trajectories: by trajectory
    assert train.n_trajectories == 2 and test.n_trajectories == 1


def test_column_mapping_string_and_toml(reacher, tmp_path):
    frame = log_frame(reacher).rename(columns={"t": "stamp", "q_joint1": "pos1", "tau_joint2": "eff2"})
    path = tmp_path / "log.csv"
    frame.to_csv(path, index=False)
    with pytest.raises(DatasetError, match="lacks column"):
        import_logs(reacher, [path], options=OPTS)
    a = import_logs(reacher, [path], columns="t=stamp,q_joint1=pos1,tau_joint2=eff2", options=OPTS)
    toml = tmp_path / "cols.toml"
    toml.write_text('[columns]\nt = "stamp"\nq_joint1 = "pos1"\ntau_joint2 = "eff2"\n')
    b = import_logs(reacher, [path], columns=toml, options=OPTS)
    np.testing.assert_allclose(a.q, b.q)
    np.testing.assert_allclose(interior(a.q), interior(motion(reacher)[1]), atol=1e-5)
    with pytest.raises(DatasetError, match="lacks"):
        import_logs(reacher, [path], columns="q_joint1=nosuch", options=OPTS)


def test_rate_instead_of_time_and_recorded_velocities(reacher, tmp_path):
    t, q, qd, qdd, tau = motion(reacher)
    frame = pd.DataFrame({"q_0": q[:, 0], "q_1": q[:, 1], "qd_0": qd[:, 0], "qd_1": qd[:, 1],
                          "tau_0": tau[:, 0], "tau_1": tau[:, 1]})
    path = tmp_path / "notime.csv"
    frame.to_csv(path, index=False)
    with pytest.raises(DatasetError, match="no time column 't'; give the sample rate"):
        import_logs(reacher, [path], options=OPTS)
    ds = import_logs(reacher, [path], options=SignalOptions(rate=RATE, cutoff=10.0))
    np.testing.assert_allclose(ds.t, t, atol=1e-12)
    np.testing.assert_allclose(interior(ds.qd), interior(qd), atol=1e-4)  # the recorded ones, filtered
    assert ds.meta["info"]["0"]["signals"]["derivatives"]["estimated"] == ["qdd"]


def test_jittery_stamps_are_resampled(reacher, tmp_path):
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.7e-3, 8.8e-3, 3000))
    t -= t[0]
    w = 2 * np.pi * np.linspace(0.3, 0.8, 2)
    a = np.linspace(0.5, 0.3, 2)
    q = a * np.sin(w * t[:, None])
    frame = pd.DataFrame({"t": t, "q_0": q[:, 0], "q_1": q[:, 1], "tau_0": 0 * t, "tau_1": 0 * t})
    (tmp_path / "j.csv").write_text(frame.to_csv(index=False))
    ds = import_logs(reacher, [tmp_path / "j.csv"], options=SignalOptions(rate=200.0, cutoff=5.0))
    assert np.allclose(np.diff(ds.t), 1 / 200.0)
    np.testing.assert_allclose(interior(ds.qd), interior(a * w * np.cos(w * ds.t[:, None])), atol=2e-3)


def test_passive_joint_needs_no_torque_column(cartpole, tmp_path):
    t, q, _, _, tau = motion(cartpole)
    frame = pd.DataFrame({"t": t, "q_slider": q[:, 0], "q_pole_hinge": q[:, 1], "tau_slider": tau[:, 0]})
    (tmp_path / "c.csv").write_text(frame.to_csv(index=False))
    ds = import_logs(cartpole, [tmp_path / "c.csv"], options=OPTS)
    assert ds.u.shape == (len(t), 1) and np.all(ds.tau[:, 1] == 0)
    np.testing.assert_allclose(ds.u[:, 0], ds.tau[:, 0])


# ---------------------------------------------------------------------------------------------- drive
def tx40_like_drive(joints) -> Drive:
    r = [32.0, 32.0, 45.0, -48.0, 45.0, 32.0][: len(joints)]
    R = np.diag(r)
    R[-1, -2] = r[-1]
    return Drive.from_dict({"side": "motor", "joints": list(joints), "position_matrix": R.tolist(),
                            "offsets": [0.1] * len(joints), "torque_constants": [2.0] * len(joints),
                            "signs": [1] + [-1] * (len(joints) - 1)}, list(joints))


def test_drive_maps_motor_side_to_joint_side(reacher):
    d = tx40_like_drive(reacher.joint_names)
    R, S = d.position_matrix, np.diag(d.signs)
    np.testing.assert_array_equal(d.torque_matrix, R.T)  # default R_tau = R^T
    rng = np.random.default_rng(1)
    theta, i = rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    np.testing.assert_allclose(d.joint_positions(theta), (S @ np.linalg.solve(R, theta.T)).T - 0.1)
    np.testing.assert_allclose(d.joint_torques(d.motor_torques(i)), (S @ R.T @ (2.0 * i).T).T)
    # power is conserved: tau . qd == tau_m . theta_dot (signs flip both)
    thd = rng.normal(size=2)
    assert d.joint_torques(i[0]) @ d.joint_velocities(thd) == pytest.approx(i[0] @ thd)
    assert Drive.from_dict(d.to_meta(), reacher.joint_names).to_meta() == d.to_meta()


def test_torque_constants_a_torque_log_does_not_use_are_noted(reacher, tmp_path):
    """A drive's torque constants with a log of tau_* columns (currents mapped as torques?) are said unused."""
    log_frame(reacher).to_csv(tmp_path / "log.csv", index=False)
    drive = tmp_path / "drive.toml"
    drive.write_text('side = "joint"\ntorque_constants = [0.12, 0.07]\n')
    ds = import_logs(reacher, [tmp_path / "log.csv"], drive=drive, options=OPTS)
    assert any("torque_constants are not used" in n for n in ds.meta["info"]["0"]["notes"])
    drive.write_text('side = "joint"\nsigns = [1, -1]\n')
    assert import_logs(reacher, [tmp_path / "log.csv"], drive=drive, options=OPTS).meta["info"]["0"]["notes"] == []


def test_a_log_mostly_at_rest_is_noted(reacher, tmp_path):
    """A joint-side log read through a motor-side drive moves its joints by 1/ratio: noted with that hint."""
    log_frame(reacher).to_csv(tmp_path / "log.csv", index=False)
    assert import_logs(reacher, [tmp_path / "log.csv"], options=OPTS).meta["info"]["0"]["notes"] == []
    drive = tmp_path / "drive.toml"
    drive.write_text('side = "motor"\nratios = [1000.0, 1000.0]\n')
    notes = import_logs(reacher, [tmp_path / "log.csv"], drive=drive, options=OPTS).meta["info"]["0"]["notes"]
    assert len(notes) == 1 and "of it is at rest" in notes[0] and "joint-side log read through a motor-side" in notes[0]


def test_motor_side_currents_import_through_the_drive(reacher, tmp_path):
    d = tx40_like_drive(reacher.joint_names)
    t, q, qd, _, tau = motion(reacher)
    S, R = np.diag(d.signs), d.position_matrix
    theta = (R @ S @ (q + 0.1).T).T                       # q = S R^-1 theta - offsets
    current = np.linalg.solve(S @ R.T * 2.0, tau.T).T     # tau = S R_tau k i
    pd.DataFrame({"t": t, "q_0": theta[:, 0], "q_1": theta[:, 1]}).to_csv(tmp_path / "pos.csv", index=False)
    pd.DataFrame({"m1": current[:, 0], "m2": current[:, 1]}).to_csv(tmp_path / "cur.csv", index=False)
    with pytest.raises(DatasetError, match="give a drive file"):
        import_logs(reacher, [tmp_path / "pos.csv"], currents=[tmp_path / "cur.csv"], options=OPTS)
    ds = import_logs(reacher, [tmp_path / "pos.csv"], currents=[tmp_path / "cur.csv"], drive=d, options=OPTS)
    np.testing.assert_allclose(interior(ds.q), interior(q), atol=1e-5)
    np.testing.assert_allclose(interior(ds.qd), interior(qd), atol=1e-3)
    np.testing.assert_allclose(interior(ds.tau), interior(tau), atol=1e-4)
    assert ds.meta["drive"]["position_matrix"] == R.tolist()
    # a NaN before the drive is named as the motor's signal: through a coupling it is not one joint's
    pos = pd.read_csv(tmp_path / "pos.csv")
    pos.loc[40, "q_1"] = np.nan
    pos.to_csv(tmp_path / "pos_nan.csv", index=False)
    with pytest.raises(DatasetError, match=r"pos_nan.csv column 'q_1' \(motor-side q of motor 2, before the drive\): "
                                           r"NaN or infinite value at data row 41 "):
        import_logs(reacher, [tmp_path / "pos_nan.csv"], currents=[tmp_path / "cur.csv"], drive=d, options=OPTS)


def drive_file_error(reacher, path: Path, text: str, message: str) -> DriveError:
    """Write ``text`` as the drive file ``path`` and read it: the one-line error matching ``message``."""
    path.write_text(text)
    with pytest.raises(DriveError, match=message) as err:
        Drive.from_toml(path, reacher.joint_names)
    assert "\n" not in str(err.value).strip()
    return err.value


@pytest.mark.parametrize("text,message", [
    ('joints = ["joint1", "joint2"]\nposition_matrix = [[1.0, 2.0], [2.0, 4.0]]\n', "singular"),
    ('joints = ["joint1", "joint2"]\nposition_matrix = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]\n', "is 2x3, expected 2x2"),
    ('torque_matrix = [[1.0, 0.0], [1.0, 0.0]]\n', "torque_matrix is singular"),
    ('joints = ["joint1", "elbow"]\n', r"\['elbow'\] not in the robot's joints"),
    ("ratio = [1, 2]\n", "unknown key"),
    ("signs = [1, 2]\n", "signs must be"),
    ("offsets = [0.0]\n", r"offsets has 1 entries, expected 2 \(one per joint\)"),
    ("torque_constants = [0.1]\n", r"torque_constants has 1 entries, expected 2 \(one per motor\)"),
    ('side = "rotor"\n', "side must be"),
    ('joints = ["joint1"]\n', r"a motor-side drive covers every joint of the log; it lacks \['joint2'\]"),
    ("side = [\n", "not valid TOML"),
])
def test_drive_file_errors_are_one_line(reacher, tmp_path, text, message):
    err = drive_file_error(reacher, tmp_path / "d.toml", text, message)
    assert isinstance(err, sysid.SysidError)


def test_a_bundled_drive_is_found_by_name(tmp_path, monkeypatch):
    """``--drive tx40`` reads the shipped robots/drives/tx40.toml; another name is one line listing the bundled ones.

    A file of that name in the working folder comes first.
    """
    from sysid.data.logs.drive import bundled_drives, resolve_drive_file

    assert "tx40" in bundled_drives()
    tx40 = Path(__file__).resolve().parent.parent / "robots" / "drives" / "tx40.toml"
    assert resolve_drive_file("tx40").resolve() == tx40.resolve()
    joints = [f"joint_{k}" for k in range(1, 7)]
    np.testing.assert_array_equal(Drive.from_toml("tx40", joints).position_matrix,
                                  Drive.from_toml(tx40, joints).position_matrix)
    with pytest.raises(DriveError, match=r"drive file not found: tx41 \(a path to a TOML file, or a bundled drive: "
                                         r".*tx40"):
        Drive.from_toml("tx41", joints)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tx40").write_text('side = "joint"\n')
    assert resolve_drive_file("tx40") == Path("tx40")


# ---------------------------------------------------------------------------------------------- bad input
def test_bad_logs_are_one_line_errors(reacher, tmp_path):
    frame = log_frame(reacher)
    bad = frame.rename(columns={"q_joint2": "q_elbow"})
    bad.to_csv(tmp_path / "names.csv", index=False)
    with pytest.raises(DatasetError, match=r"\['q_elbow'\] name no joint.*joint1"):
        import_logs(reacher, [tmp_path / "names.csv"], options=OPTS)
    frame.drop(columns=["tau_joint2"]).to_csv(tmp_path / "missing.csv", index=False)
    with pytest.raises(DatasetError, match=r"lacks column\(s\) for tau of joint\(s\) \['joint2'\]"):
        import_logs(reacher, [tmp_path / "missing.csv"], options=OPTS)
    nan = frame.copy()
    nan.loc[17, "q_joint2"] = np.nan
    nan.loc[30, "tau_joint1"] = np.inf
    nan.to_csv(tmp_path / "nan.csv", index=False)
    with pytest.raises(DatasetError, match=r"nan.csv column 'q_joint2' \(q of joint 'joint2'\): NaN or infinite "
                                           r"value at data row 18 \(counted from 1, the header not counted; 2 row"):
        import_logs(reacher, [tmp_path / "nan.csv"], options=OPTS)
    ds = import_logs(reacher, [tmp_path / "nan.csv"], options=SignalOptions(cutoff=10.0, drop_nonfinite=True))
    assert len(ds) == len(frame) and np.allclose(np.diff(ds.t), 1 / RATE)  # resampled over the gaps
    np.testing.assert_allclose(ds.q[17], motion(reacher)[1][17], atol=1e-5)
    (tmp_path / "log.xlsx").write_text("x")
    with pytest.raises(DatasetError, match="unknown log format '.xlsx'"):
        import_logs(reacher, [tmp_path / "log.xlsx"], options=OPTS)
    with pytest.raises(DatasetError, match="not found"):
        import_logs(reacher, [tmp_path / "nosuch.csv"], options=OPTS)
    back = frame.copy()
    back.loc[50, "t"] = back.loc[49, "t"]
    back.to_csv(tmp_path / "dup.csv", index=False)
    with pytest.raises(DatasetError, match="dup.csv.*time stamps must increase"):
        import_logs(reacher, [tmp_path / "dup.csv"], options=OPTS)
    frame.to_csv(tmp_path / "ok.csv", index=False)
    with pytest.raises(DatasetError, match="1 label"):
        import_logs(reacher, [tmp_path / "ok.csv", tmp_path / "ok.csv"], labels=["a"], options=OPTS)


# ---------------------------------------------------------------------------------------------- lock
def test_locked_panda_takes_a_seven_joint_log(tmp_path):
    lock = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    panda7 = sysid.load_robot("panda", lock=lock)
    full = sysid.load_robot(sysid.robot.loading.resolve_urdf("panda")[1], lock={"panda_finger_joint2": 0.0})
    assert (panda7.nq, panda7.nv, panda7.nu) == (7, 7, 7) and "panda_finger_joint1" not in panda7.joint_names
    rng = np.random.default_rng(0)
    q, qd, qdd = rng.normal(size=(3, 4, 7))
    pad = np.zeros((4, 1))  # the first finger; the second (its mimic) is locked
    np.testing.assert_allclose(panda7.inverse_dynamics(q, qd, qdd),
                               full.inverse_dynamics(np.c_[q, pad], np.c_[qd, pad], np.c_[qdd, pad])[:, :7],
                               atol=1e-10)
    frame = log_frame(panda7, seconds=2.0)
    frame["q_panda_finger_joint1"] = 0.0  # a locked joint's column is ignored
    frame.to_csv(tmp_path / "p.csv", index=False)
    ds = import_logs(panda7, [tmp_path / "p.csv"], options=OPTS)
    ds.check_robot(panda7)
    with pytest.raises(DatasetError):
        ds.check_robot(full)
    other = sysid.load_robot("panda", lock={**lock, "panda_finger_joint2": 0.01})
    with pytest.raises(DatasetError, match="another URDF"):
        ds.check_robot(other)  # same sizes, another lock: another hash
    saved = tmp_path / "panda7.urdf"
    saved.write_text(panda7.urdf_text)                     # what a saved model stores
    assert sysid.load_robot(saved).nv == 7
    with pytest.raises(RobotError, match=r"cannot lock joint\(s\) \['finger'\]"):
        sysid.load_robot("panda", lock={"finger": 0.0})
    assert panda7.locked_joints() == {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
    drive = tmp_path / "drive.toml"   # a drive written for the 8-joint robot: the locked finger is named as locked
    drive.write_text(f'joints = {list(panda7.joint_names) + ["panda_finger_joint1"]}\nratios = {[2.0] * 8}\n'
                     'side = "motor"\n')
    with pytest.raises(DriveError, match=r"\['panda_finger_joint1'\] are locked \(--lock\), so no drive moves"):
        import_logs(panda7, [tmp_path / "p.csv"], drive=drive, options=OPTS)


# ---------------------------------------------------------------------------------------------- split
def test_split_tail_and_spec(reacher, tmp_path):
    log_frame(reacher).to_csv(tmp_path / "one.csv", index=False)
    ds = import_logs(reacher, [tmp_path / "one.csv"], options=OPTS)
    train, test = ds.split_spec("tail:0.3")
    assert len(test) == int(np.ceil(0.3 * len(ds))) and len(train) + len(test) == len(ds)
    assert train.t.max() < test.t.min()
    a, b = ds.split_spec()                                  # one trajectory: auto = tail:0.3
    np.testing.assert_array_equal(b.t, test.t)
    assert parse_split("traj") == ("traj", 0.3) and parse_split("tail:0.25") == ("tail", 0.25)
    for bad in ("tail:1.5", "random", "tail:x", "auto:0.2"):
        with pytest.raises(DatasetError):
            parse_split(bad)
    with pytest.raises(DatasetError, match="at least two trajectories"):
        ds.split_spec("traj")


# ---------------------------------------------------------------------------------------------- CLI
def run_cli(*args: str):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "sysid.cli", *args], capture_output=True, text=True, timeout=300)


def assert_one_line(result, *words: str) -> None:
    assert result.returncode == 1, result.stdout + result.stderr
    lines = [l for l in result.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in result.stderr, result.stderr
    for w in words:
        assert w in lines[0], lines[0]


def test_cli_import_errors_write_nothing(reacher, tmp_path):
    frame = log_frame(reacher)
    frame.rename(columns={"q_joint2": "q_elbow"}).to_csv(tmp_path / "names.csv", index=False)
    out = tmp_path / "d.parquet"
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "names.csv"), "--out", str(out)), "q_elbow", "joint2")
    frame.to_csv(tmp_path / "ok.csv", index=False)
    (tmp_path / "bad.toml").write_text('position_matrix = [[1.0, 1.0], [1.0, 1.0]]\n')
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--drive", str(tmp_path / "bad.toml"),
                            "--out", str(out)), "singular")
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--lock", "elbow=0", "--out", str(out)),
                    "cannot lock")
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--cutoff", "150", "--out", str(out)),
                    "Nyquist")
    assert not out.exists()
    r = run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--cutoff", "10", "--rest", "trim", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "cutoff 10 Hz (given)" in r.stdout and Dataset.load(out, reacher).measured
    r = run_cli("inspect", "panda", "--lock", "panda_finger_joint1=0", "--lock", "panda_finger_joint2=0")
    assert r.returncode == 0 and "nq = 7, nv = 7, nu = 7" in r.stdout
    assert_one_line(run_cli("inspect", "panda", "--lock", "panda_finger_joint1"), "JOINT=POSITION")


def test_dropped_rows_keep_the_time_of_the_rows_around_them(reacher):
    """A log without a time column and with NaN rows: dropping them leaves a gap in time, not a shifted log."""
    from sysid.data.logs.importer import build_trajectory

    rate, n = 100.0, 400
    t = np.arange(n) / rate
    q = np.column_stack([np.sin(np.pi * t), np.cos(np.pi * t)])
    frame = pd.DataFrame({f"q_{j}": q[:, k] for k, j in enumerate(reacher.joint_names)})
    for j in reacher.joint_names:
        frame[f"tau_{j}"] = 0.0
    frame.loc[100:149, f"tau_{reacher.joint_names[0]}"] = np.nan   # 0.5 s of bad samples
    with pytest.raises(DatasetError, match=r"a gap of 0.51 s .*--max-gap"):   # 51 median steps: allowed only
        build_trajectory(frame, reacher, options=SignalOptions(rate=rate, cutoff=10.0, drop_nonfinite=True))
    tr = build_trajectory(frame, reacher, options=SignalOptions(rate=rate, cutoff=10.0, drop_nonfinite=True,
                                                                max_gap=0.6))
    assert tr.info["signals"]["resample"]["gaps"] == 1
    assert tr.t[-1] == pytest.approx(t[-1])                          # the last sample keeps its stamp
    away = (tr.t < 0.9) | (tr.t > 1.6)                               # the gap itself is interpolated
    np.testing.assert_allclose(tr.q[away, 0], np.sin(np.pi * tr.t[away]), atol=1e-3)


# ---------------------------------------------------------------------------------------------- messages
def test_nan_names_the_files_own_column_and_data_row(reacher, tmp_path):
    """A NaN is reported by the column name of the file it is in and its 1-based data row, not ``q_1`` / row 0-based."""
    t, q, _, _, tau = motion(reacher)
    pos = pd.DataFrame({"Joint_1": q[:, 0], "Joint_2": q[:, 1]})
    pos.loc[97, "Joint_2"] = np.nan
    pos.to_csv(tmp_path / "pos_nan.csv", index=False)
    pd.DataFrame({"C1": tau[:, 0], "C2": tau[:, 1]}).to_csv(tmp_path / "cur.csv", index=False)
    opts = SignalOptions(rate=RATE, cutoff=10.0)
    with pytest.raises(DatasetError) as err:
        import_logs(reacher, positions=[tmp_path / "pos_nan.csv"], torques=[tmp_path / "cur.csv"], options=opts)
    msg = str(err.value)
    assert "pos_nan.csv column 'Joint_2' (q of joint 'joint2')" in msg and "data row 98 (counted from 1" in msg, msg
    assert "cur.csv" not in msg and "q_1" not in msg
    frame = log_frame(reacher).rename(columns={"tau_joint2": "effort2"})
    frame.loc[49, "effort2"] = np.inf
    frame.to_csv(tmp_path / "mapped.csv", index=False)
    with pytest.raises(DatasetError, match=r"mapped.csv column 'effort2' \(tau of joint 'joint2'\): NaN or infinite "
                                           r"value at data row 50 "):
        import_logs(reacher, [tmp_path / "mapped.csv"], columns="tau_joint2=effort2", options=OPTS)


def test_mapping_error_lists_every_column_or_says_how_many_more(reacher, tmp_path):
    from sysid.data.logs.columns import LISTED, name_list

    assert name_list(["a", "b"]) == "['a', 'b']"
    many = [f"c{k}" for k in range(LISTED + 3)]
    assert name_list(many).endswith(f"'c{LISTED - 1}', ... and 3 more]") and f"c{LISTED}'" not in name_list(many)
    frame = log_frame(reacher)
    for k in range(1, 7):
        frame[f"i_joint_{k}"] = 0.0  # 18 columns: all listed, the last one too
    frame.to_csv(tmp_path / "wide.csv", index=False)
    with pytest.raises(DatasetError, match=r"the log lacks \(its columns: \[.*'i_joint_6'\]\)"):
        import_logs(reacher, [tmp_path / "wide.csv"], columns="q_joint1=nosuch", options=OPTS)
    for k in range(7, 7 + LISTED):
        frame[f"extra_{k}"] = 0.0
    frame.to_csv(tmp_path / "wider.csv", index=False)
    with pytest.raises(DatasetError, match=rf"\.\.\. and {len(frame.columns) - LISTED} more\]\)$"):
        import_logs(reacher, [tmp_path / "wider.csv"], columns="q_joint1=nosuch", options=OPTS)


def test_another_devices_columns_are_left_out_when_the_robots_joints_are_all_there(reacher, tmp_path):
    """``q_gripper`` / ``i_gripper`` beside all the reacher's own columns: noted and left out, the motion unchanged.

    The same column standing in for a missing joint (``q_elbow`` for ``joint2``) is refused as misnamed.
    """
    frame = log_frame(reacher)
    plain = tmp_path / "plain.csv"
    frame.to_csv(plain, index=False)
    extra = tmp_path / "gripper.csv"
    frame.assign(q_gripper=0.01, i_gripper=0.2).to_csv(extra, index=False)
    a, b = import_logs(reacher, [plain], options=OPTS), import_logs(reacher, [extra], options=OPTS)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert b.meta["info"]["0"]["ignored_joints"] == ["gripper"] and not a.meta["info"]["0"]["ignored_joints"]
    r = run_cli("import", "reacher", str(extra), "--out", str(tmp_path / "g.parquet"))
    assert r.returncode == 0 and "left out: gripper" in r.stdout, r.stdout + r.stderr
    frame.rename(columns={"q_joint2": "q_elbow"}).assign(q_gripper=0.0).to_csv(tmp_path / "bad.csv", index=False)
    with pytest.raises(DatasetError, match=r"\['q_elbow', 'q_gripper'\] name no joint"):
        import_logs(reacher, [tmp_path / "bad.csv"], options=OPTS)
    frame.assign(q_2=0.0).to_csv(tmp_path / "index.csv", index=False)   # an index beyond the robot: another robot
    with pytest.raises(DatasetError, match=r"\['q_2'\] name no joint"):
        import_logs(reacher, [tmp_path / "index.csv"], options=OPTS)


def test_cli_recorded_velocities_checked_used_or_ignored(reacher, tmp_path):
    """``sysid import``: recorded ``qd_*`` that agree are used, and said so; zeros are one line naming the joint.

    ``--recorded ignore`` imports them estimated; a bad ``--recorded`` is one line, nothing written.
    """
    t, q, qd, _, tau = motion(reacher)
    frame = log_frame(reacher)
    for j, name in enumerate(reacher.joint_names):
        frame[f"qd_{name}"] = qd[:, j]
    frame.to_csv(tmp_path / "good.csv", index=False)
    frame.assign(qd_joint2=0.0).to_csv(tmp_path / "zeros.csv", index=False)
    r = run_cli("import", "reacher", str(tmp_path / "good.csv"), "--out", str(tmp_path / "good.parquet"))
    assert r.returncode == 0 and "recorded qd used: within" in r.stdout, r.stdout + r.stderr
    out = tmp_path / "zeros.parquet"
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "zeros.csv"), "--out", str(out)),
                    "zeros.csv", "velocities of joint 'joint2' disagree", "--recorded ignore")
    assert not out.exists()
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "zeros.csv"), "--recorded", "trust", "--out",
                            str(out)), "recorded must be 'check' or 'ignore'")
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "zeros.csv"), "--drive", "", "--out", str(out)),
                    "--drive . is a folder; give a drive TOML file or a bundled drive's name (tx40)")
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "zeros.csv"), "--label", " ", "--out", str(out)),
                    "a trajectory label is empty")
    r = run_cli("import", "reacher", str(tmp_path / "zeros.csv"), "--recorded", "ignore", "--out", str(out))
    assert r.returncode == 0 and "recorded qd ignored" in r.stdout, r.stdout + r.stderr
    ds = Dataset.load(out, reacher)
    np.testing.assert_allclose(interior(ds.qd), interior(qd), atol=1e-2)   # estimated: not the zeros
    assert ds.meta["signal_options"]["recorded"] == "ignore"
    # ignored means not read: a partial or NaN-holed set of recorded velocities does not stop the import
    frame.drop(columns=["qd_joint2"]).assign(qd_joint1=np.nan).to_csv(tmp_path / "partial.csv", index=False)
    with pytest.raises(DatasetError, match="lacks column"):
        import_logs(reacher, [tmp_path / "partial.csv"], options=OPTS)
    ds = import_logs(reacher, [tmp_path / "partial.csv"], options=SignalOptions(rest="keep", recorded="ignore"))
    assert ds.meta["info"]["0"]["signals"]["derivatives"]["ignored"] == ["qd"]
    np.testing.assert_allclose(interior(ds.qd), interior(qd), atol=1e-2)


def test_a_mapping_to_no_joint_is_refused_before_the_log_is_read(reacher, tmp_path, monkeypatch):
    """``q_elbow=pos2`` on a robot without ``elbow`` fails at once, naming the entry (a long log is not read first)."""
    import sysid.data.logs.importer as importer

    def read(*args, **kwargs):
        raise AssertionError("the log was read before the mapping was checked")

    monkeypatch.setattr(importer, "read_log", read)
    path = tmp_path / "log.csv"
    log_frame(reacher).to_csv(path, index=False)
    with pytest.raises(DatasetError, match=r"column mapping: \['q_elbow=pos2'\] name no joint.*'joint1'"):
        import_logs(reacher, [path], columns="q_elbow=pos2", options=OPTS)
    with pytest.raises(DatasetError, match=r"\['q_\u00b2=pos'\] name no joint"):   # a superscript is no index
        import_logs(reacher, [path], columns="q_\u00b2=pos", options=OPTS)
    with pytest.raises(DatasetError, match=r"\['tau_2=eff'\].*indices 0\.\.1"):
        import_logs(reacher, [path], columns={"t": "stamp", "q_1": "pos", "tau_2": "eff"}, options=OPTS)
    monkeypatch.undo()   # joints by name and by index pass the check and reach the reader
    with pytest.raises(DatasetError, match="lacks"):
        import_logs(reacher, [path], columns="q_joint1=nosuch,q_1=nosuch2", options=OPTS)


def test_a_sysid_dataset_given_as_a_log_is_recognised(reacher, tmp_path):
    log_frame(reacher).to_csv(tmp_path / "ok.csv", index=False)
    import_logs(reacher, [tmp_path / "ok.csv"], options=OPTS).save(tmp_path / "data.parquet")
    with pytest.raises(DatasetError, match=r"data.parquet is a sysid dataset already \(of robot 'reacher'\), not a "
                                           r"log: .*sysid identify ROBOT --data .*data.parquet") as err:
        import_logs(reacher, [tmp_path / "data.parquet"], options=OPTS)
    assert "not numeric" not in str(err.value)
    log_frame(reacher).to_parquet(tmp_path / "log.parquet")  # a plain Parquet log still imports
    assert len(import_logs(reacher, [tmp_path / "log.parquet"], options=OPTS)) == len(log_frame(reacher))


@pytest.mark.parametrize("text,message", [
    ("[nominal]\nfvv = [1.0, 2.0]\n", r"unknown key\(s\) \['fvv'\] in \[nominal\]; keys: \['Ia', 'fs', 'fv'"),
    ("[nominal]\nIam0 = 1.0\n", r"unknown key\(s\) \['Iam0'\] in \[nominal\]"),
    ("[nominal]\nfv = [1.0]\n", r"\[nominal\] fv has 1 entries, expected 2"),
    ('[nominal]\nfsm2 = "x"\n', r"\[nominal\] fsm2 must be one finite number"),
    ("nominal = 3\n", r"\[nominal\] must be a table"),
])
def test_nominal_table_keys_are_checked(reacher, tmp_path, text, message):
    f = tmp_path / "d.toml"
    drive_file_error(reacher, f, text, message)
    f.write_text('side = "joint"\n'   # a drive file gives at least one transmission entry
                 "[nominal]\nfv = [1.0, 2.0]\nfs = [0.5, 0.5]\nIa = [0.1, 0.2]\nIam2 = 0.01\nfvm2 = 0.6\n")
    assert Drive.from_toml(f, reacher.joint_names).nominal["Iam2"] == 0.01


# ---------------------------------------------------------------------------------------------- --out
def test_out_is_never_an_input(reacher, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    # the CLI: the input survives, rc 1, one line, before any work
    log_frame(reacher).to_csv(tmp_path / "ok.csv", index=False)
    before = (tmp_path / "ok.csv").read_bytes()
    r = run_cli("import", "reacher", "ok.csv", "--cutoff", "10", "--out", "./sub/../ok.csv", "--overwrite")
    assert_one_line(r, "is the input log file ok.csv")
    assert r.stdout == "" and (tmp_path / "ok.csv").read_bytes() == before
    # the library: every input, by another spelling or through a symlink
    from sysid.data.logs import check_output, import_inputs

    for name in ("pos.csv", "cur.csv", "drive.toml", "cols.toml", "arm.urdf"):
        (tmp_path / name).write_text("x")
    (tmp_path / "link.csv").symlink_to(tmp_path / "pos.csv")
    inputs = import_inputs("arm.urdf", [], positions=["pos.csv"], currents=["cur.csv"], drive="drive.toml",
                           columns="cols.toml")
    for out, named in [("pos.csv", "--positions file pos.csv"), ("sub/../cur.csv", "--currents file cur.csv"),
                       (str(tmp_path / "pos.csv"), "--positions file pos.csv"), ("link.csv", "pos.csv"),
                       ("drive.toml", "--drive file"), ("cols.toml", "--columns file"), ("arm.urdf", "URDF")]:
        with pytest.raises(DatasetError, match=r"is the input .*choose another --out") as err:
            check_output(out, inputs, overwrite=True)
        assert named in str(err.value) and f"--out {out} " in str(err.value)
    assert check_output("new.parquet", inputs, overwrite=True) == []
    (tmp_path / "bag").mkdir()  # a ROS 2 bag is a folder: --out inside it is refused too
    with pytest.raises(DatasetError, match=r"--out bag/o.parquet is inside the input log file bag"):
        check_output("bag/o.parquet", import_inputs("reacher", ["bag"]))
    assert import_inputs("reacher") == []  # a robot name is no file


def test_out_is_checked_before_any_work_and_creates_only_on_success(reacher, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    log_frame(reacher).to_csv(tmp_path / "ok.csv", index=False)
    for out, words in [("ok.csv/o.parquet", ("ok.csv is not a directory",)),
                       ("/proc/o.parquet", ("cannot write in /proc",)),
                       (".", ("is a directory",))]:
        r = run_cli("import", "reacher", "ok.csv", "--cutoff", "10", "--out", out)
        assert_one_line(r, *words)
        assert "trajectory" not in r.stdout and r.stdout == ""
    # missing parent folders: checked (nothing created), made on success and reported
    from sysid.data.logs import check_output, write_dataset

    assert check_output("runs/x/log.parquet") == [Path("runs"), Path("runs/x")]
    assert not (tmp_path / "runs").exists()
    r = run_cli("import", "reacher", "missing.csv", "--out", "runs/x/log.parquet")
    assert_one_line(r, "not found")
    assert not (tmp_path / "runs").exists()
    r = run_cli("import", "reacher", "ok.csv", "--cutoff", "10", "--out", "runs/x/log.parquet")
    assert r.returncode == 0, r.stderr
    assert "wrote runs/x/log.parquet (created the directories runs, runs/x):" in r.stdout
    assert Dataset.load(tmp_path / "runs/x/log.parquet", reacher).measured
    # a failed write removes the folders it made
    ds = Dataset.load(tmp_path / "runs/x/log.parquet")

    def broken(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Dataset, "save", broken)
    with pytest.raises(OSError):
        write_dataset(ds, "new/deeper/d.parquet")
    assert not (tmp_path / "new").exists()


def test_positions_far_outside_the_limits_are_refused_and_near_ones_noted(reacher, tmp_path):
    """Degrees for radians (or motor-side angles without the drive) are refused; a small excursion is recorded."""
    from sysid.data.logs.importer import build_trajectory

    frame = log_frame(reacher)
    degrees = frame.copy()
    for j in reacher.joint_names:
        degrees[f"q_{j}"] = np.degrees(degrees[f"q_{j}"]) * 6          # up to 172 deg
    with pytest.raises(DatasetError, match=r"joint 'joint1''s positions span \[.*\], far outside its URDF limits "
                                           r"\[-3.142, 3.142\] .*degrees instead of radians"):
        build_trajectory(degrees, reacher, options=OPTS)
    near = frame.copy()
    near["q_joint2"] = near["q_joint2"] + 2.75                         # up to 3.05 > 2.9
    tr = build_trajectory(near, reacher, options=OPTS)
    assert set(tr.info["beyond_limits"]) == {"joint2"} and 0.1 < tr.info["beyond_limits"]["joint2"] < 0.2
    assert build_trajectory(frame, reacher, options=OPTS).info["beyond_limits"] == {}


def test_a_time_column_by_another_name_is_pointed_at(reacher, tmp_path):
    frame = log_frame(reacher).rename(columns={"t": "timestamp"})
    frame.to_csv(tmp_path / "ts.csv", index=False)
    with pytest.raises(DatasetError, match=r"has no time column 't'; give the sample rate \(--rate HZ; from Python "
                                           r"SignalOptions\(rate=HZ\)\), or map your time column: --columns "
                                           r"t=timestamp \(in seconds\)"):
        import_logs(reacher, [tmp_path / "ts.csv"], options=SignalOptions(cutoff=10.0))
    ds = import_logs(reacher, [tmp_path / "ts.csv"], columns="t=timestamp", options=SignalOptions(cutoff=10.0))
    assert len(ds) == len(frame)


def test_continuous_joints_come_out_as_cos_sin():
    from sysid.data.logs.importer import _to_configuration

    robot = sysid.load_robot("double_pendulum_continuous")
    z = np.random.default_rng(0).uniform(-7.0, 7.0, (5, robot.nv))           # unwrapped angles
    q = _to_configuration(robot, z)
    np.testing.assert_allclose(q, np.column_stack([np.cos(z[:, 0]), np.sin(z[:, 0]), np.cos(z[:, 1]),
                                                   np.sin(z[:, 1])]), atol=1e-15)


def test_a_resampling_rate_above_the_logs_own_is_refused_up_front(reacher, tmp_path):
    """``--rate`` far above a timed log's own rate (a 9 s TX40 log at 1e7 Hz took 24 GB): one line, nothing written.

    The library says it naming the log; the CLI's help says what the limit is.
    """
    log_frame(reacher).to_csv(tmp_path / "ok.csv", index=False)         # 200 Hz, with a t column
    with pytest.raises(DatasetError, match=r"ok.csv: rate 10000 Hz is above the log's own rate, 200 Hz"):
        import_logs(reacher, [tmp_path / "ok.csv"], options=SignalOptions(rate=1e4, cutoff=10.0))
    out = tmp_path / "d.parquet"
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--rate", "1e7", "--cutoff", "10",
                            "--out", str(out)), "above the log's own rate, 200 Hz", "give at most 210 Hz")
    assert not out.exists()
    assert len(import_logs(reacher, [tmp_path / "ok.csv"], options=SignalOptions(rate=100.0, cutoff=10.0))) == 600
    r = run_cli("import", "--help")
    assert "at most 1.05 x the log's" in " ".join(r.stdout.replace("│", " ").split()), r.stdout


@pytest.mark.parametrize("text,message", [
    ("torque_constants = [0.0, 1.0]\n", r"torque_constants entry 1 \(motor 1\) is 0: that motor's current would give "
                                        "no torque"),
    ("torque_constants = [1.0, -0.0]\n", r"torque_constants entry 2 \(motor 2\) is 0"),
    ("torque_constants = [1.0, nan]\n", r"torque_constants has NaN or infinite entries: entry 2 \(motor 2\) is nan"),
    ("ratios = [0.0, 2.0]\n", r"ratios entry 1 \(joint 'joint1'\) is 0: a reduction ratio is non-zero"),
    ("ratios = [2.0, inf]\n", r"ratios has NaN or infinite entries: entry 2 \(joint 'joint2'\) is inf"),
    ("offsets = [0.0, -inf]\n", r"offsets has NaN or infinite entries: entry 2 \(joint 'joint2'\) is -inf"),
    ("position_matrix = [[1.0, 0.0], [nan, 1.0]]\n", r"position_matrix has NaN or infinite entries: row 2, column 1"),
])
def test_zero_or_nonfinite_torque_constants_and_ratios_name_the_entry(reacher, tmp_path, text, message):
    """A zero torque constant made a joint's torque all zeros, silently; a zero ratio was only "singular"."""
    f = tmp_path / "d.toml"
    err = drive_file_error(reacher, f, text, message)
    assert str(err).startswith(f"{f}: ") and "\n" not in str(err)
    f.write_text("torque_constants = [-0.5, 2.0]\nratios = [-3.0, 1.0]\n")     # negative: a direction, allowed
    assert Drive.from_toml(f, reacher.joint_names).torque_constants.tolist() == [-0.5, 2.0]


def test_out_must_be_a_parquet_file_name(reacher, tmp_path):
    """``--out out.csv`` wrote Parquet bytes into a .csv: refused before any work, as ``sysid generate`` does.

    A user's existing CSV of that name stays as it was, even with ``--overwrite``.
    """
    log_frame(reacher).to_csv(tmp_path / "ok.csv", index=False)
    for name in ("out.csv", "noext"):
        r = run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--cutoff", "10", "--out", str(tmp_path / name))
        assert_one_line(r, f"--out {tmp_path / name}: a dataset is a Parquet file; give a name ending in .parquet")
        assert r.stdout == "" and not (tmp_path / name).exists()
    (tmp_path / "mine.csv").write_text("a,b\n1,2\n")
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--cutoff", "10", "--out",
                            str(tmp_path / "mine.csv"), "--overwrite"), "give a name ending in .parquet")
    assert (tmp_path / "mine.csv").read_text() == "a,b\n1,2\n"
    from sysid.data.logs import check_output

    assert check_output(tmp_path / "D.Parquet", suffix=".parquet") == []
    assert check_output(tmp_path / "any.csv") == []                # the library's default: any name


def test_a_dangling_symlink_at_out_counts_as_existing(reacher, tmp_path):
    """A (dangling) symlink at ``--out`` was replaced without ``--overwrite``: now it exists, for every writer.

    ``check_output`` (import and generate), ``Dataset.save``; with ``--overwrite`` the link itself is replaced.
    """
    from sysid.data.logs import check_output

    log_frame(reacher).to_csv(tmp_path / "ok.csv", index=False)
    link = tmp_path / "d.parquet"
    link.symlink_to(tmp_path / "gone" / "target.parquet")
    with pytest.raises(DatasetError, match=r"d.parquet exists \(a symlink to nothing\); pass --overwrite"):
        check_output(link)
    r = run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--cutoff", "10", "--out", str(link))
    assert_one_line(r, "exists (a symlink to nothing); pass --overwrite to replace it")
    assert link.is_symlink() and not link.exists() and r.stdout == ""
    ds = import_logs(reacher, [tmp_path / "ok.csv"], options=OPTS)
    with pytest.raises(DatasetError, match="exists; refusing to overwrite it"):
        ds.save(link)
    assert link.is_symlink() and not (tmp_path / "gone").exists()
    r = run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--cutoff", "10", "--out", str(link), "--overwrite")
    assert r.returncode == 0, r.stderr
    assert not link.is_symlink() and Dataset.load(link, reacher).measured


def test_an_unknown_mapping_target_is_named_with_the_valid_ones(reacher, tmp_path):
    """``--columns zz=t`` (or a TOML ``zz = "t"``) renamed t away and then blamed 'no time column 't''."""
    from sysid.data.logs import parse_columns

    log_frame(reacher).to_csv(tmp_path / "ok.csv", index=False)
    toml = tmp_path / "cols.toml"
    toml.write_text('[columns]\nzz = "t"\n')
    valid = r"targets: t, q_<joint>, qd_<joint>, qdd_<joint>, tau_<joint>, i_<joint> \(<joint>: a URDF joint name"
    for columns, where in [("zz=t", "--columns"), (toml, f"column mapping {toml}"), ({"zz": "t"}, "column mapping")]:
        with pytest.raises(DatasetError, match=rf"^{where}: unknown target 'zz' \(in zz=t\); {valid}") as err:
            import_logs(reacher, [tmp_path / "ok.csv"], columns=columns, options=OPTS)
        assert "no time column" not in str(err.value)
    for bad in ("q_=t", "tua_0=t", "Q_0=t"):
        with pytest.raises(DatasetError, match=f"unknown target '{bad[:-2]}'"):
            parse_columns(bad)
    with pytest.raises(DatasetError, match="names target 't' twice"):
        parse_columns("t=a,t=b")
    assert parse_columns("t=s,q_joint1=a,qd_0=b,qdd_1=c,tau_x=d,i_3=e")["i_3"] == "e"
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--columns", "zz=t", "--out",
                            str(tmp_path / "d.parquet")), "unknown target 'zz'", "q_<joint>")


@pytest.mark.parametrize("text,message", [
    ("[nominal]\nIam3 = 0.01\n", r"unknown key\(s\) \['Iam3'\] in \[nominal\]; .* for motor k \(from 1 to 2\)"),
    ("[nominal]\nfsm12 = 0.01\n", r"unknown key\(s\) \['fsm12'\]"),
    ("[nominal]\nIa = [-0.362, 0.1]\n", r"\[nominal\] Ia entry 1 \(joint 'joint1'\) is -0.362: a rotor inertia is "
                                        "not negative"),
    ("[nominal]\nfv = [1.0, -2.0]\n", r"\[nominal\] fv entry 2 \(joint 'joint2'\) is -2: a viscous friction"),
    ("[nominal]\nfs = [1.0, nan]\n", r"\[nominal\] fs has NaN or infinite entries: entry 2"),
    ("[nominal]\nfvm2 = -0.6\n", r"\[nominal\] fvm2 is -0.6: a viscous friction is not negative"),
    ("[nominal]\nreduction_ratio = [32.0, 0.0]\n", r"\[nominal\] reduction_ratio entry 2 \(joint 'joint2'\) is 0"),
])
def test_nominal_motor_keys_beyond_the_motors_and_negative_terms_are_refused(reacher, tmp_path, text, message):
    """``Iam7`` on a 6-motor drive and a negative ``Ia`` were kept as the data sheet's values; offsets may be < 0."""
    f = tmp_path / "d.toml"
    f.write_text('side = "joint"\n' + text)
    with pytest.raises(DriveError, match=message) as err:
        Drive.from_toml(f, reacher.joint_names)
    assert str(err.value).startswith(f"{f}: ") and "\n" not in str(err.value)
    f.write_text('side = "joint"\n[nominal]\noffset = [-0.1, 0.2]\nreduction_ratio = [-48.0, 1.0]\nIam2 = 0.0\n')
    assert Drive.from_toml(f, reacher.joint_names).nominal["offset"] == [-0.1, 0.2]


def test_a_joint_listed_twice_in_a_drive_is_named(reacher, tmp_path):
    """``joints = ["joint_2", "joint_2", ...]`` was reported as lacking joint_1, not as joint_2 twice."""
    f = tmp_path / "d.toml"
    f.write_text('joints = ["joint2", "joint2"]\nratios = [10.0, 20.0]\n')
    with pytest.raises(DriveError, match=r"'joints' lists 'joint2' more than once; each row of the drive is one "
                                         r"joint: \['joint2', 'joint2'\]") as err:
        Drive.from_toml(f, reacher.joint_names)
    assert "lacks" not in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(DriveError, match="more than once"):
        Drive.from_dict({"side": "joint", "joints": ["joint1", "joint1"]})   # without the robot's joints too
    log_frame(reacher).to_csv(tmp_path / "ok.csv", index=False)
    assert_one_line(run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--drive", str(f), "--out",
                            str(tmp_path / "o.parquet")), "'joints' lists 'joint2' more than once")


@pytest.mark.parametrize("text,message", [
    ("", r"drive file .*d.toml is empty \(or only comments\); a drive gives at least one of offsets, "
         r"position_matrix, ratios, side, signs, torque_constants, torque_matrix"),
    ("# a comment\n\n", "is empty"),
    ('name = "arm"\njoints = ["joint1", "joint2"]\n', r"gives none of the drive's entries .* \(only \['joints', "
                                                     r"'name'\]\), so it would change nothing"),
    ("[nominal]\nfv = [1.0, 2.0]\n", r"\(only \['nominal'\]\)"),
])
def test_an_empty_drive_file_is_refused_naming_it(reacher, tmp_path, text, message):
    """An empty drive was the identity, and the import then blamed the log's (motor-side) positions."""
    f = tmp_path / "d.toml"
    f.write_text(text)
    with pytest.raises(DriveError, match=message) as err:
        Drive.from_toml(f, reacher.joint_names)
    assert str(f) in str(err.value) and "\n" not in str(err.value)
    log_frame(reacher).to_csv(tmp_path / "ok.csv", index=False)
    r = run_cli("import", "reacher", str(tmp_path / "ok.csv"), "--drive", str(f), "--out", str(tmp_path / "o.parquet"))
    assert_one_line(r, f"drive file {f}")
    assert "positions" not in r.stderr
    f.write_text('side = "joint"\n')                      # one entry is enough: an explicit joint-side drive
    assert Drive.from_toml(f, reacher.joint_names).side == "joint"


def test_one_log_column_mapped_to_two_targets_is_refused(reacher, tmp_path):
    """``q_0=a,q_1=a`` would rename ``a`` once and leave one target silently missing."""
    frame = log_frame(reacher, by="index").rename(columns={"q_0": "a"}).drop(columns=["q_1"])
    frame.to_csv(tmp_path / "a.csv", index=False)
    with pytest.raises(DatasetError, match=r"maps log column 'a' to 'q_0' and 'q_1'; each log column can take one"):
        import_logs(reacher, [tmp_path / "a.csv"], columns="q_0=a,q_1=a", options=OPTS)
