"""The dataset format: round trip, validation, selection helpers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import sysid
from sysid.data import Dataset, Trajectory
from sysid.errors import DatasetError


def make(robot, kinds=("a", "b", "c"), per_kind=3, T=7, seed=0) -> Dataset:
    rng = np.random.default_rng(seed)
    trajs = []
    for kind in kinds:
        for i in range(per_kind):
            q, qd, qdd = (rng.normal(size=(T, robot.nv)) for _ in range(3))
            u = rng.normal(size=(T, robot.nu))
            trajs.append(Trajectory(kind, np.arange(T) * 0.05, q, qd, qdd, u @ robot.actuation.T, u,
                                    {"target": float(i), "weights": [1.0, 2.0]}))
    return Dataset.from_trajectories(trajs, robot, rate=20.0, generator="test", seed=seed, noise=None)


def test_round_trip_keeps_every_value(cartpole, tmp_path):
    ds = make(cartpole)
    path = ds.save(tmp_path / "d.parquet")
    back = Dataset.load(path, cartpole)
    pd.testing.assert_frame_equal(back.frame, ds.frame)
    assert back.meta == ds.meta
    for name in ("t", "q", "qd", "qdd", "tau", "u"):
        np.testing.assert_array_equal(back.array(name), ds.array(name))
    trajs = list(back.trajectories())
    assert len(trajs) == 9 and trajs[4].info == {"target": 1.0, "weights": [1.0, 2.0]}
    np.testing.assert_array_equal(trajs[4].u, ds.u[ds.traj == 4])


def test_arrays_are_row_major(reacher):
    ds = make(reacher)          # a frame's column block comes out of pandas column-major
    for name in ("t", "q", "qd", "qdd", "tau", "u"):
        assert ds.array(name).flags.c_contiguous, name


def test_save_refuses_to_overwrite(cartpole, tmp_path):
    ds = make(cartpole)
    path = ds.save(tmp_path / "d.parquet")
    before = path.read_bytes()
    with pytest.raises(DatasetError, match="refusing to overwrite"):
        make(cartpole, seed=1).save(path)
    assert path.read_bytes() == before
    make(cartpole, seed=1).save(path, overwrite=True)
    assert path.read_bytes() != before


def test_corrupted_and_mismatched_files_are_refused(cartpole, reacher, tmp_path):
    ds = make(cartpole)
    path = ds.save(tmp_path / "d.parquet")
    with pytest.raises(DatasetError, match="not for 'reacher'"):
        Dataset.load(path, reacher)
    other = sysid.load_robot("cartpole", passive=["slider"])  # same URDF, no actuator at all: nu = 0
    assert other.nu == 0
    with pytest.raises(DatasetError):
        Dataset.load(path, other)
    junk = tmp_path / "junk.parquet"
    junk.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    with pytest.raises(DatasetError, match=r"not a readable Parquet file: [^;]*$"):   # no pointer to import
        Dataset.load(junk)
    log = tmp_path / "log.csv"
    ds.frame.to_csv(log)
    with pytest.raises(DatasetError, match=r"log.csv is not a readable Parquet file: .*`sysid import ROBOT LOG"):
        Dataset.load(log)
    with pytest.raises(DatasetError, match="not found"):
        Dataset.load(tmp_path / "missing.parquet")
    plain = tmp_path / "plain.parquet"
    ds.frame.to_parquet(plain)
    with pytest.raises(DatasetError, match="not a sysid dataset"):
        Dataset.load(plain)
    ds.frame.loc[2, "qd_1"] = np.inf
    ds.save(tmp_path / "inf.parquet")
    with pytest.raises(DatasetError, match="NaN or infinite values in columns \\['qd_1'\\]"):
        Dataset.load(tmp_path / "inf.parquet")
    with pytest.raises(DatasetError, match="lacks columns"):
        Dataset(ds.frame.drop(columns=["u_0"]), ds.meta)


def test_modified_urdf_is_detected(cartpole, tmp_path):
    ds = make(cartpole)
    path = ds.save(tmp_path / "d.parquet")
    text = cartpole.urdf_path.read_text().replace('<mass value="0.2"/>', '<mass value="0.3"/>')
    changed = tmp_path / "cartpole.urdf"
    changed.write_text(text)
    with pytest.raises(DatasetError, match="another URDF"):
        Dataset.load(path, sysid.load_robot(changed, name="cartpole"))


def test_wrong_shapes_are_refused(cartpole):
    bad = Trajectory("a", np.arange(3.0), np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2)),
                     np.zeros((3, 2)))
    with pytest.raises(DatasetError, match="u has shape \\(3, 2\\), expected \\(3, 1\\)"):
        Dataset.from_trajectories([bad], cartpole)


def test_selection_helpers(cartpole):
    ds = make(cartpole)
    assert ds.kinds == ["a", "b", "c"] and ds.n_trajectories == 9
    assert ds.select(kinds=["b"]).kinds == ["b"]
    train, test = ds.leave_one_kind_out("c")
    assert train.kinds == ["a", "b"] and test.kinds == ["c"]
    s1, s2, s3 = ds.sample_per_kind(2, seed=3), ds.sample_per_kind(2, seed=3), ds.sample_per_kind(2, seed=4)
    assert s1.trajectory_ids == s2.trajectory_ids and s1.n_trajectories == 6
    assert s3.frame.groupby("kind")["traj"].nunique().tolist() == [2, 2, 2]
    a, b = ds.split(0.3, seed=0)
    assert set(a.trajectory_ids).isdisjoint(b.trajectory_ids) and a.n_trajectories + b.n_trajectories == 9
    joined = Dataset.concat([ds.select(kinds=["a"]), ds.select(kinds=["c"])])
    assert joined.n_trajectories == 6 and joined.trajectory_ids == list(range(6))
    with pytest.raises(DatasetError, match="empty selection"):
        ds.select(kinds=["z"])
    with pytest.raises(DatasetError, match="fewer than the 4"):
        ds.sample_per_kind(4)


def test_data_of_another_actuation_is_refused(tmp_path):
    acrobot = sysid.load_robot("double_pendulum", passive=["joint1"])
    pendubot = sysid.load_robot("double_pendulum", passive=["joint2"])
    path = make(acrobot).save(tmp_path / "acrobot.parquet")
    with pytest.raises(DatasetError, match="drive joints"):
        Dataset.load(path, pendubot)
    assert Dataset.load(path, acrobot).meta["actuated_joints"] == ["joint2"]


def test_times_must_increase_within_each_trajectory(cartpole):
    ds = make(cartpole)
    frame = ds.frame.copy()
    rows = np.flatnonzero(frame["traj"].to_numpy() == 4)
    frame.loc[rows[3], "t"], frame.loc[rows[4], "t"] = frame.loc[rows[4], "t"], frame.loc[rows[3], "t"]
    with pytest.raises(DatasetError, match="trajectory 4: time t is not strictly increasing at sample 4 "
                                           "\\(t = 0.2 then 0.15 s\\)") as info:
        Dataset(frame, ds.meta)
    assert "\n" not in str(info.value)
    frame = ds.frame.copy()
    frame.loc[rows[2], "t"] = frame.loc[rows[1], "t"]  # a repeated time stamp
    with pytest.raises(DatasetError, match="trajectory 4: .* at sample 2"):
        Dataset(frame, ds.meta)
    shuffled = ds.frame.sample(frac=1.0, random_state=0)  # rows in any order, times shuffled within trajectories
    with pytest.raises(DatasetError, match="not strictly increasing"):
        Dataset(shuffled, ds.meta)
    # trajectories interleaved row by row, each in time order, are fine
    interleaved = ds.frame.sort_values(["t", "traj"], kind="stable")
    assert Dataset(interleaved, ds.meta).n_trajectories == 9


def test_trajectories_need_two_samples(cartpole, tmp_path):
    ds = make(cartpole, T=2)
    assert ds.n_trajectories == 9
    first = ds.frame.drop_duplicates("traj")
    with pytest.raises(DatasetError, match="trajectory 0 has 1 sample\\(s\\); each needs at least 2 .*; "
                                           "9 trajectories are that short"):
        Dataset(first, ds.meta)
    with pytest.raises(DatasetError, match="trajectory 5 has 1 sample\\(s\\); each needs at least 2 \\(a time step"):
        Dataset(ds.frame.drop(index=ds.frame.index[ds.frame["traj"] == 5][:1]), ds.meta)
    with pytest.raises(DatasetError, match="trajectory 0 has 1 sample"):
        make(cartpole, T=1)


def test_split_holdout_takes_whole_trajectories_or_the_tail_of_one(reacher):
    data = make(reacher, kinds=("a",), per_kind=5, T=10)
    fit, held = data.split_holdout(0.2, seed=0)
    assert set(fit.trajectory_ids).isdisjoint(held.trajectory_ids) and held.n_trajectories == 1
    assert len(fit) + len(held) == len(data)
    one = data.select(trajectories=[data.trajectory_ids[0]])
    fit, held = one.split_holdout(0.3)
    assert len(held) == 3 and len(fit) == 7 and held.t.min() > fit.t.max()
    for bad in (1.5, 0.0, 1.0, -0.1, float("nan"), "0.2", True):
        for d in (one, data):
            with pytest.raises(DatasetError, match="fraction"):
                d.split_holdout(bad)


def with_meta(path, out, **changes):
    """A copy of the dataset file ``path`` at ``out`` with its sysid metadata changed (``None`` drops a key)."""
    import json

    import pyarrow.parquet as pq

    table = pq.read_table(path)
    meta = json.loads(table.schema.metadata[b"sysid"])
    meta.update(changes)
    meta = {k: v for k, v in meta.items() if v is not None}
    pq.write_table(table.replace_schema_metadata({**table.schema.metadata, b"sysid": json.dumps(meta).encode()}), out)
    return out


def test_an_unknown_format_and_inconsistent_joint_lists_are_refused(cartpole, tmp_path):
    """``format: 99`` and joint_names that do not match the columns were read silently (read_meta and load)."""
    path = make(cartpole).save(tmp_path / "d.parquet")
    bad = {
        "format99": ({"format": 99}, r"dataset format 99 is not one this sysid reads \(format 1\)"),
        "format_str": ({"format": "1"}, r"dataset format '1' is not one"),
        "one_name": ({"joint_names": ["slider"]}, r"'joint_names' \['slider'\] do not match its columns: 2 distinct "
                                                  r"names expected, one per joint \(nv = 2: qd_0 .. qd_1\)"),
        "twice": ({"joint_names": ["slider", "slider"]}, "2 distinct names expected"),
        "not_names": ({"joint_names": "slider"}, "'joint_names' must be a list of joint names"),
        "stray": ({"actuated_joints": ["elbow"]}, r"'actuated_joints' \['elbow'\] do not match its columns u_0 .. "
                                                 r"u_0: \['elbow'\] are not among its joint_names"),
        "two_inputs": ({"actuated_joints": ["slider", "pole_hinge"]}, r"1 expected \(nu\)"),
    }
    for name, (changes, message) in bad.items():
        f = with_meta(path, tmp_path / f"{name}.parquet", **changes)
        for read in (Dataset.read_meta, Dataset.load):
            with pytest.raises(DatasetError, match=rf"^{f}: .*{message}") as err:
                read(f)
            assert "\n" not in str(err.value)
    unversioned = with_meta(path, tmp_path / "unversioned.parquet", format=None)   # a hand-made file: read as 1
    assert Dataset.load(unversioned, cartpole).n_trajectories == 9


def test_another_robots_joints_are_refused_and_another_name_only_noted(cartpole, tmp_path):
    """A dataset naming another robot: refused when its joints are not the robot's; with the same joints a note."""
    path = make(cartpole).save(tmp_path / "d.parquet")
    ds = Dataset.load(path, cartpole)
    assert ds.robot_note(cartpole) is None
    renamed = Dataset.load(with_meta(path, tmp_path / "renamed.parquet", robot="my_cartpole"), cartpole)
    assert renamed.robot_note(cartpole) == ("the dataset names its robot 'my_cartpole', not 'cartpole'; its joints, "
                                            "sizes and URDF (by hash) are those of 'cartpole', so it is used as its "
                                            "data")
    other = with_meta(path, tmp_path / "other.parquet", robot="linear_axis", urdf_hash=None,
                      joint_names=["rail", "pole_hinge"], actuated_joints=["rail"])
    with pytest.raises(DatasetError, match=r"dataset is for robot 'linear_axis' with joints \['rail', 'pole_hinge'\], "
                                           r"not for 'cartpole', whose joints are \['slider', 'pole_hinge'\]"):
        Dataset.load(other, cartpole)
    assert Dataset.load(other).meta["robot"] == "linear_axis"     # without a robot: no joints to compare
