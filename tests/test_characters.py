"""Characters for the reacher: readers, placement, inverse kinematics, splines, torques."""

from __future__ import annotations

import collections
import hashlib

import numpy as np
import pytest
import scipy.io

from sysid.data import Dataset
from sysid.data.character_files import download_uci_characters, read_delan_characters, read_uci_mat, read_uci_npz
from sysid.data.characters import (
    DEFAULT_SLOWDOWN,
    TwoLinkArm,
    character_trajectory,
    characters_to_dataset,
    default_scale,
    pen_positions,
    reference_split,
    workspace_box,
)
from sysid.errors import DatasetError

CHARS = "abcdeghlmnopqrsuvwyz"


def circle_velocity(radius: float = 30.0, n: int = 120, lead: int = 5, turns: float = 1.0) -> np.ndarray:
    """(3, lead + n) UCI-like record: ``lead`` resting samples, then a circle drawn by pen velocities."""
    theta = np.linspace(0.0, 2 * np.pi * turns, n + 1)
    p = radius * np.stack([np.cos(theta) - 1.0, np.sin(theta)])
    v = np.diff(p, axis=1)
    force = np.ones((1, n))
    return np.hstack([np.zeros((3, lead)), np.vstack([v, force])])


def placed_path(velocity: np.ndarray, arm: TwoLinkArm) -> np.ndarray:
    """The scaled pen path (K, 2) [m], computed independently of the pipeline's internals."""
    v = velocity[:2]
    moving = np.nonzero(np.any(v != 0, axis=0))[0]
    p = np.cumsum(v[:, moving[0]:moving[-1] + 1], axis=1).T
    if moving[0] > 0:
        p = np.vstack([[0.0, 0.0], p])
    centre, _ = workspace_box(arm)
    return centre + default_scale(arm) * (p - 0.5 * (p.min(0) + p.max(0)))


@pytest.fixture(scope="module")
def arm(reacher):
    return TwoLinkArm.from_robot(reacher)


# ---------------------------------------------------------------- kinematics
def test_geometry_read_from_model(reacher, arm):
    assert arm.l1 == pytest.approx(3.27) and arm.l2 == pytest.approx(4.0)
    assert arm.origin == (0.0, 0.0)
    assert arm.reach == pytest.approx((0.73, 7.27))
    assert arm.upper[1] == pytest.approx(2.9)


def test_not_a_two_link_arm(cartpole):
    with pytest.raises(DatasetError, match="not a"):
        TwoLinkArm.from_robot(cartpole, frame=cartpole.model.frames[-1].name)


@pytest.mark.parametrize("elbow, sign", [("down", 1.0), ("up", -1.0)])
def test_ik_round_trip(reacher, arm, elbow, sign, rng):
    q = np.column_stack([rng.uniform(-1.5, 1.5, 200), sign * rng.uniform(0.2, 2.8, 200)])
    p = reacher.frame_position(q, "pen")[:, [0, 2]]
    q_ik = arm.inverse_kinematics(p, elbow=elbow)
    np.testing.assert_allclose(q_ik[:, 1], q[:, 1], atol=1e-9)
    np.testing.assert_allclose(np.mod(q_ik[:, 0] - q[:, 0] + np.pi, 2 * np.pi) - np.pi, 0.0, atol=1e-9)
    np.testing.assert_allclose(reacher.frame_position(q_ik, "pen")[:, [0, 2]], p, atol=1e-9)


def test_ik_unreachable(arm):
    with pytest.raises(DatasetError, match="unreachable"):
        arm.inverse_kinematics(np.array([[8.0, 0.0]]))
    with pytest.raises(DatasetError, match="unreachable"):
        arm.inverse_kinematics(np.array([0.1, 0.2]))  # inside the inner radius 0.73 m
    with pytest.raises(DatasetError, match="NaN"):
        arm.inverse_kinematics(np.array([[np.nan, 1.0]]))
    with pytest.raises(DatasetError, match="elbow"):
        arm.inverse_kinematics(np.array([4.0, 1.0]), elbow="left")


def test_workspace_box_inside_annulus_and_limits(arm):
    centre, size = workspace_box(arm)
    x = centre[0] + size[0] * np.linspace(-0.5, 0.5, 41)
    z = centre[1] + size[1] * np.linspace(-0.5, 0.5, 41)
    p = np.stack(np.meshgrid(x, z), axis=-1).reshape(-1, 2)
    r = np.linalg.norm(p, axis=1)
    lo, hi = arm.reach
    assert r.min() > lo + 0.5 and r.max() < hi - 0.2
    q = arm.inverse_kinematics(p)
    assert np.all(q >= np.array(arm.lower)) and np.all(q <= np.array(arm.upper))
    assert np.all(q[:, 1] >= 0.6 - 1e-9) and np.all(q[:, 1] <= 2.65 + 1e-9)
    assert default_scale(arm) * 150 <= size[0] + 1e-12 and default_scale(arm) * 100 <= size[1] + 1e-12


# ---------------------------------------------------------------- synthetic circle
def test_pen_positions_trims_rest():
    v = circle_velocity(lead=7)
    v = np.hstack([v, np.zeros((3, 4))])  # trailing padding
    p = pen_positions(v)
    assert p.shape == (121, 2)
    np.testing.assert_array_equal(p[0], [0.0, 0.0])
    np.testing.assert_allclose(p[-1], [0.0, 0.0], atol=1e-9)  # a closed circle
    with pytest.raises(DatasetError, match="shape"):
        pen_positions(np.zeros(5))
    with pytest.raises(DatasetError, match="NaN"):
        pen_positions(np.full((3, 4), np.nan))
    with pytest.raises(DatasetError, match="nonzero"):
        pen_positions(np.zeros((3, 10)))


def test_circle_fk_reproduces_pen_path(reacher, arm):
    v = circle_velocity()
    tr = character_trajectory(v, arm, default_scale(arm), workspace_box(arm)[0])
    path = placed_path(v, arm)
    np.testing.assert_allclose(tr["p_knots"], path, atol=1e-12)
    # at 25 Hz every sample is a knot: FK of the output q is the scaled pen path
    assert len(tr["t"]) == len(path)
    np.testing.assert_allclose(tr["t"], np.arange(len(path)) * DEFAULT_SLOWDOWN / 200.0, atol=1e-12)
    np.testing.assert_allclose(reacher.frame_position(tr["q"], "pen")[:, [0, 2]], path, atol=1e-9)
    # a circle of radius 30 units: radius 30 * scale about the box centre
    r = np.linalg.norm(path[1:] - path[1:].mean(0), axis=1)
    np.testing.assert_allclose(r, 30 * default_scale(arm), rtol=1e-3)


def test_circle_higher_rate_and_consistent_derivatives(reacher, arm):
    v = circle_velocity()
    path = placed_path(v, arm)
    tr = character_trajectory(v, arm, default_scale(arm), workspace_box(arm)[0], rate=50.0)
    assert len(tr["t"]) == 2 * len(path) - 1
    np.testing.assert_allclose(reacher.frame_position(tr["q"][::2], "pen")[:, [0, 2]], path, atol=1e-9)
    fine = character_trajectory(v, arm, default_scale(arm), workspace_box(arm)[0], rate=2000.0)
    dt = 1 / 2000.0
    np.testing.assert_allclose(np.gradient(fine["q"], dt, axis=0)[2:-2], fine["qd"][2:-2], atol=1e-4)
    np.testing.assert_allclose(np.gradient(fine["qd"], dt, axis=0)[2:-2], fine["qdd"][2:-2], atol=1e-3)


def test_synthetic_dataset(reacher):
    records = [("o", circle_velocity(radius=30.0)), ("o", circle_velocity(radius=20.0, n=90)),
               ("c", circle_velocity(radius=25.0, turns=0.75, lead=0))]
    ds = characters_to_dataset(records, reacher)
    assert isinstance(ds, Dataset)
    assert ds.n_trajectories == 3 and ds.kinds == ["o", "c"]
    assert ds.meta["rate"] == 25.0 and ds.meta["generator"] == "uci_characters"
    np.testing.assert_allclose(ds.tau, reacher.inverse_dynamics(ds.q, ds.qd, ds.qdd), atol=1e-12)
    np.testing.assert_array_equal(ds.u, ds.tau)
    one = ds.select(kinds=["o"]).sample_per_kind(1, seed=0)
    assert len(one) in (91, 121)
    # relative sizes kept: one scale for the data set
    sizes = [tr.info["size_m"][0] for tr in ds.trajectories()]
    assert sizes[0] / sizes[1] == pytest.approx(30 / 20, rel=1e-3)
    up = characters_to_dataset(records, reacher, elbow="up")
    assert np.all(up.q[:, 1] < 0) and np.all(ds.q[:, 1] > 0)
    np.testing.assert_allclose(reacher.frame_position(up.q, "pen"), reacher.frame_position(ds.q, "pen"), atol=1e-9)
    with pytest.raises(DatasetError, match="fewer than"):
        characters_to_dataset(records, reacher, per_character=2)
    with pytest.raises(DatasetError, match="no character"):
        characters_to_dataset([], reacher)


def test_too_large_character(reacher):
    big = [("o", circle_velocity(radius=400.0))]
    with pytest.raises(DatasetError, match=r"record 0 \('o'\).*(unreachable|limits)"):
        characters_to_dataset(big, reacher)
    ok = [("o", circle_velocity())] + big
    ds = characters_to_dataset(ok, reacher, skip_invalid=True)
    assert ds.n_trajectories == 1 and ds.meta["skipped"] == [1]


# ---------------------------------------------------------------- readers: malformed input
def test_bad_npz(tmp_path, reacher):
    with pytest.raises(DatasetError, match="not found"):
        read_uci_npz(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(DatasetError, match="not a readable"):
        read_uci_npz(junk)
    with pytest.raises(DatasetError, match="not a readable"):
        read_delan_characters(junk, reacher)
    nolabels = tmp_path / "nolabels.npz"
    np.savez(nolabels, x=np.zeros(3))
    with pytest.raises(DatasetError, match="lacks the array 'labels'"):
        read_uci_npz(nolabels)
    missing = tmp_path / "missing_record.npz"
    np.savez(missing, labels=np.array(["a", "b"]), **{"0000": np.ones((3, 10))})
    with pytest.raises(DatasetError, match="lacks the array '0001'"):
        read_uci_npz(missing)
    nan = tmp_path / "nan.npz"
    np.savez(nan, labels=np.array(["a"]), **{"0000": np.full((3, 10), np.nan)})
    with pytest.raises(DatasetError, match="NaN"):
        read_uci_npz(nan)
    shape = tmp_path / "shape.npz"
    np.savez(shape, labels=np.array(["a"]), **{"0000": np.ones((2, 10))})
    with pytest.raises(DatasetError, match="expected \\(3, T\\)"):
        read_uci_npz(shape)
    delan = tmp_path / "delan.npz"
    np.savez(delan, labels=np.array(["a"]), **{"a/t": np.arange(5.0), "a/qp": np.ones((5, 2)),
                                               "a/qv": np.ones((5, 2)), "a/qa": np.ones((4, 2)),
                                               "a/tau": np.ones((5, 2))})
    with pytest.raises(DatasetError, match="'a/qa' has shape"):
        read_delan_characters(delan, reacher)


def synthetic_mat(path, n_per: int = 2) -> list[tuple[str, np.ndarray]]:
    key = list(CHARS)
    labels, mixout = [], []
    for i, _ in enumerate(key[:3]):
        for j in range(n_per):
            labels.append(i + 1)
            mixout.append(circle_velocity(radius=10.0 + j, n=40 + j))
    cells = np.empty((1, len(mixout)), dtype=object)
    cells[0, :] = mixout
    keys = np.empty((1, len(key)), dtype=object)
    keys[0, :] = key
    scipy.io.savemat(path, {"mixout": cells, "consts": {"charlabels": np.array([labels], dtype=float),
                                                        "key": keys}})
    return [(key[lab - 1], v) for lab, v in zip(labels, mixout)]


def test_read_uci_mat_synthetic(tmp_path, reacher):
    path = tmp_path / "mixoutALL_shifted.mat"
    expected = synthetic_mat(path)
    records = read_uci_mat(path)
    assert [lab for lab, _ in records] == [lab for lab, _ in expected] == ["a", "a", "b", "b", "c", "c"]
    for (_, got), (_, want) in zip(records, expected):
        np.testing.assert_array_equal(got, want)
    ds = characters_to_dataset(records, reacher, per_character=1)
    assert collections.Counter(tr.kind for tr in ds.trajectories()) == {"a": 1, "b": 1, "c": 1}


def test_bad_mat(tmp_path):
    with pytest.raises(DatasetError, match="not found"):
        read_uci_mat(tmp_path / "nope.mat")
    junk = tmp_path / "junk.mat"
    junk.write_bytes(b"\x00garbage" * 20)
    with pytest.raises(DatasetError, match="not a readable MATLAB file"):
        read_uci_mat(junk)
    other = tmp_path / "other.mat"
    scipy.io.savemat(other, {"x": np.ones(3)})
    with pytest.raises(DatasetError, match="lacks the variables"):
        read_uci_mat(other)
    bad_labels = tmp_path / "bad_labels.mat"
    cells = np.empty((1, 1), dtype=object)
    cells[0, 0] = np.ones((3, 5))
    scipy.io.savemat(bad_labels, {"mixout": cells, "consts": {"charlabels": np.array([[7.0]]),
                                                              "key": np.array([["a"]], dtype=object)}})
    with pytest.raises(DatasetError, match="1-based indices"):
        read_uci_mat(bad_labels)


def test_download_from_file_url_with_cache(tmp_path):
    """No network: a file:// mirror exercises fetch, checksum, format check and cache."""
    src = tmp_path / "mirror.mat"
    synthetic_mat(src)
    digest = hashlib.sha256(src.read_bytes()).hexdigest()
    cache = tmp_path / "cache"
    got = download_uci_characters(cache_dir=cache, sha256=digest, url=src.as_uri())
    assert got == cache / "mixoutALL_shifted.mat" and got.read_bytes() == src.read_bytes()
    src.unlink()  # the cached copy is reused, the URL not fetched again
    assert download_uci_characters(cache_dir=cache, url=src.as_uri()) == got
    with pytest.raises(DatasetError, match="SHA-256"):
        download_uci_characters(cache_dir=cache, sha256="0" * 64)
    with pytest.raises(DatasetError, match="cannot download"):
        download_uci_characters(cache_dir=tmp_path / "c2", url=src.as_uri())
    assert not list((tmp_path / "c2").iterdir())  # no partial file left behind
    junk = tmp_path / "junk.mat"
    junk.write_text("<html>not found</html>")
    with pytest.raises(DatasetError, match="not a readable MATLAB file"):
        download_uci_characters(cache_dir=tmp_path / "c3", url=junk.as_uri())
    assert not (tmp_path / "c3" / "mixoutALL_shifted.mat").exists()


# ---------------------------------------------------------------- reference files
def test_delan_reader_unchanged(reference_data, reacher):
    path = reference_data / "delan_characters.npz"
    ds = read_delan_characters(path, reacher)
    with np.load(path, allow_pickle=False) as raw:
        labels = [str(c) for c in raw["labels"]]
        assert ds.kinds == labels and ds.n_trajectories == 20 and len(ds) == 2913
        for tr, c in zip(ds.trajectories(), labels):
            assert tr.kind == c
            np.testing.assert_array_equal(tr.t, raw[f"{c}/t"])
            np.testing.assert_array_equal(tr.q, raw[f"{c}/qp"])
            np.testing.assert_array_equal(tr.qd, raw[f"{c}/qv"])
            np.testing.assert_array_equal(tr.qdd, raw[f"{c}/qa"])
            np.testing.assert_array_equal(tr.tau, raw[f"{c}/tau"])
            np.testing.assert_array_equal(tr.u, raw[f"{c}/tau"])
    assert ds.meta["generator"] == "delan_reference" and ds.meta["rate"] == pytest.approx(25.0)
    np.testing.assert_allclose(reacher.inverse_dynamics(ds.q, ds.qd, ds.qdd), ds.tau, rtol=0, atol=1e-8)
    train, test = reference_split(ds)
    assert sorted(test.kinds) == ["e", "q", "v"] and len(train.kinds) == 17
    assert len(train) + len(test) == len(ds)


def test_uci_npz_reader(reference_data):
    records = read_uci_npz(reference_data / "uci_characters_labelled_half.npz")
    counts = collections.Counter(lab for lab, _ in records)
    assert len(records) == 1429 and sorted(counts) == list(CHARS)
    assert min(counts.values()) == 57 and max(counts.values()) == 96
    assert all(v.shape[0] == 3 and 64 <= v.shape[1] <= 204 for _, v in records)


def test_uci_dataset_full(reference_data, reacher, arm):
    records = read_uci_npz(reference_data / "uci_characters_labelled_half.npz")
    ds = characters_to_dataset(records, reacher)
    by_traj = ds.frame.groupby("traj", sort=False)
    counts = collections.Counter(lab for lab, _ in records)
    assert collections.Counter(by_traj["kind"].first().tolist()) == counts  # every record, all 20 characters
    # labels are the exact inverse dynamics of the stored states, u = tau
    np.testing.assert_allclose(ds.tau, reacher.inverse_dynamics(ds.q, ds.qd, ds.qdd), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(ds.u, ds.tau)
    lo, hi = reacher.position_limits
    assert np.all(ds.q >= lo) and np.all(ds.q <= hi)
    assert np.all(ds.q[:, 1] > 0)  # one elbow branch
    # resembles the reference: a few seconds per character, joint speeds of a few rad/s at most
    durations = by_traj["t"].max()
    assert 2.0 < durations.min() and durations.max() < 8.5
    assert np.abs(ds.qd).max() < 3.0 and np.abs(ds.qdd).max() < 15.0
    # IK reproduces the scaled pen path through forward kinematics at every (knot) sample
    for tid in ds.trajectory_ids[::50]:
        one = ds.select(trajectories=[tid])
        path = placed_path(records[ds.meta["info"][str(tid)]["record"]][1], arm)
        np.testing.assert_allclose(reacher.frame_position(one.q, "pen")[:, [0, 2]], path, rtol=0, atol=1e-9)


def test_uci_dataset_per_character(reference_data, reacher):
    records = read_uci_npz(reference_data / "uci_characters_labelled_half.npz")
    a = characters_to_dataset(records, reacher, per_character=4, seed=3)
    b = characters_to_dataset(records, reacher, per_character=4, seed=3)
    c = characters_to_dataset(records, reacher, per_character=4, seed=4)
    assert collections.Counter(tr.kind for tr in a.trajectories()) == {ch: 4 for ch in CHARS}
    np.testing.assert_array_equal(a.q, b.q)
    assert [t.info["record"] for t in a.trajectories()] != [t.info["record"] for t in c.trajectories()]
    assert a.meta["scale"] == c.meta["scale"]  # the scale does not depend on the subset
    train, test = reference_split(a)
    assert sorted(test.kinds) == ["e", "q", "v"] and test.n_trajectories == 12 and train.n_trajectories == 68
