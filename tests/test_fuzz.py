"""Property tests: mutated URDFs and datasets give a valid object or one :class:`SysidError` line, nothing else.

Bounded and reproducible: ``derandomize=True`` (the same examples on every run), no example database, a
fixed number of examples (about half a minute in all on one core). A URDF that loads must be physically valid: every
body's inertia passes :func:`sysid.robot.check_inertia`, ``H(q)`` is finite and positive semi-definite at a few
configurations, limits are ordered. A dataset that loads must be finite with strictly increasing times and
at least two samples per trajectory.
"""

from __future__ import annotations

import copy
import io
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sysid
from sysid.data import Dataset, Trajectory
from sysid.data.dataset import MIN_SAMPLES
from sysid.errors import DatasetError, RobotError, SysidError
from sysid.robot import check_inertia

ROBOTS = Path(__file__).resolve().parent.parent / "robots"
BUNDLED = {p.stem: p.read_text() for p in sorted(ROBOTS.glob("*.urdf"))}
FUZZ = settings(max_examples=1000, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

BAD_NUMBERS = ["nan", "NaN", "inf", "-inf", "-1", "-0.5", "0", "-0", "1e300", "-1e300", "1e400", "1e-300",
               "1e-9", "abc", "", " ", "1e", "0x10", "1_0", " 1", "1 ", "+.5", "5."]
MARKUP = ["$\\frac{$", "$x$", "<b>x</b>", "a&b", "", " ", 'x"y', "[bold]", "ü", "a b", "_x", "\\", "{", "%s",
          "x" * 300]


# ---------------------------------------------------------------- URDFs
def _numeric_sites(root: ET.Element) -> list[tuple[ET.Element, str]]:
    sites = []
    for el in root.iter():
        for attr, value in el.attrib.items():
            if attr in ("name", "link", "joint", "type"):
                continue
            try:
                [float(v) for v in value.split()]
            except ValueError:
                continue
            sites.append((el, attr))
    return sites


def _name_sites(root: ET.Element) -> list[tuple[ET.Element, str]]:
    return [(el, attr) for el in root.iter() for attr in ("name", "link", "joint") if attr in el.attrib]


@st.composite
def mutated_urdf(draw) -> str:
    """A bundled URDF with 1-3 mutations: a number replaced, an element removed or duplicated, a name changed."""
    root = ET.fromstring(BUNDLED[draw(st.sampled_from(sorted(BUNDLED)))])
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["number", "number", "number", "remove", "duplicate", "name"]))
        if kind == "number":
            sites = _numeric_sites(root)
            if not sites:
                continue
            el, attr = draw(st.sampled_from(sites))
            parts = el.attrib[attr].split()
            value = draw(st.one_of(st.sampled_from(BAD_NUMBERS),
                                   st.floats(allow_nan=True, allow_infinity=True).map(repr)))
            if len(parts) > 1 and draw(st.booleans()):
                parts[draw(st.integers(0, len(parts) - 1))] = value
                el.attrib[attr] = " ".join(parts)
            else:
                el.attrib[attr] = value
        elif kind in ("remove", "duplicate"):
            parents = [(p, c) for p in root.iter() for c in p]
            parent, child = draw(st.sampled_from(parents))
            if kind == "remove":
                parent.remove(child)
            else:
                parent.insert(list(parent).index(child) + 1, copy.deepcopy(child))
        else:
            el, attr = draw(st.sampled_from(_name_sites(root)))
            el.attrib[attr] = draw(st.one_of(st.sampled_from(MARKUP), st.text(max_size=12)))
    return ET.tostring(root, encoding="unicode")


def assert_physically_valid(robot: sysid.Robot) -> None:
    """What a robot that loaded must satisfy."""
    model = robot.model
    for i in range(1, model.njoints):
        check_inertia(model.names[i], model.inertias[i].mass, model.inertias[i].inertia)  # raises if invalid
        assert np.all(np.isfinite(model.inertias[i].lever))
    assert np.all(np.isfinite(robot.parameters))
    lo, hi = robot.position_limits
    assert np.all(lo <= hi)
    assert np.all(robot.velocity_limits >= 0) and np.all(robot.effort_limits >= 0)
    rng = np.random.default_rng(1)
    qs = np.concatenate([robot.neutral()[None], rng.uniform(-np.pi, np.pi, (4, robot.nq))])
    for q in qs:
        H = robot.mass_matrix(q)
        assert np.all(np.isfinite(H)) and np.all(np.isfinite(robot.gravity(q)))
        eig = np.linalg.eigvalsh(H)
        # semi-definite: a link that moves no mass (a removed <inertial>) is valid, H is then singular
        assert eig[0] >= -1e-12 * max(eig[-1], 1e-300), f"H(q) not positive semi-definite at q = {q}"


def _write_text(folder: Path, text: str) -> Path:
    path = folder / "fuzzed.urdf"
    path.write_text(text, encoding="utf-8")
    return path


@settings(FUZZ, max_examples=1500)
@given(text=mutated_urdf())
def test_mutated_urdfs_load_valid_or_give_one_line(tmp_path_factory, text):
    path = _write_text(tmp_path_factory.mktemp("urdf"), text)
    try:
        robot = sysid.load_robot(path)
    except SysidError as exc:
        assert isinstance(exc, RobotError)
        assert str(exc) and "\n" not in str(exc), repr(str(exc))
        return
    assert_physically_valid(robot)


def test_the_bundled_urdfs_are_valid():
    for name in BUNDLED:
        assert_physically_valid(sysid.load_robot(name))


def test_figures_render_with_markup_in_names(tmp_path):
    r"""A joint, a model and a kind named with mathtext markup (``$\frac{$`` crashed the report)."""
    from sysid.diagnostics import run_all
    from sysid.identifiers import ExactModel
    from sysid.report.figures import make_figures, plain_text

    text = BUNDLED["cartpole"].replace('"slider"', '"$\\frac{$"').replace('"pole_hinge"', '"_$x$"')
    robot = sysid.load_robot(_write_text(tmp_path, text))
    assert robot.joint_names == ["$\\frac{$", "_$x$"]
    trajs = []
    for k in range(2):
        t = np.arange(40) * 0.02
        q = 0.3 * np.sin(np.outer(t, [1.0, 2.0]) + k)
        qd = 0.3 * np.cos(np.outer(t, [1.0, 2.0]) + k) * [1.0, 2.0]
        qdd = -q * np.array([1.0, 4.0])
        tau = robot.inverse_dynamics(q, qd, qdd)
        tau[:, 1] = 0.0
        qdd = robot.forward_dynamics(q, qd, tau)
        trajs.append(Trajectory("$\\alpha$", t, q, qd, qdd, tau, tau[:, :1]))
    ds = Dataset.from_trajectories(trajs, robot)
    models = [ExactModel(robot, {"label": "$\\frac{$ exact"}), ExactModel(robot, {})]
    tables = run_all(models, ds, robot, n_limits=20, max_samples=200, drift_states=1, drift_duration=0.05)
    figs = make_figures(models, ds, robot, tables)
    assert set(figs) >= {"torques", "split", "eigenvalues", "energy", "rollouts"}
    for fig in figs.values():
        fig.savefig(io.BytesIO(), format="png", dpi=40)  # mathtext would fail here on an unescaped '$'
    assert plain_text("$\\frac{$") == "\\$\\frac{\\$" and plain_text("_x").endswith("_x")
    assert not plain_text("_x").startswith("_")


# ---------------------------------------------------------------- datasets
def _base_dataset() -> Dataset:
    robot = sysid.load_robot("cartpole")
    rng = np.random.default_rng(0)
    trajs = [Trajectory(kind, np.arange(5) * 0.1, *(rng.normal(size=(5, 2)) for _ in range(4)), rng.normal(size=(5, 1)))
             for kind in ("a", "a", "b")]
    return Dataset.from_trajectories(trajs, robot, rate=10.0)


BASE = _base_dataset()
BAD_VALUES = [np.nan, np.inf, -np.inf, 1e308, -1e308, 0.0, 1.5, -1, "abc", None, True, 2**63]


@st.composite
def mutated_frame(draw) -> tuple[pd.DataFrame, dict]:
    """The base dataset's frame and metadata with 1-3 mutations.

    Columns dropped, values corrupted, times shuffled or repeated, trajectories cut short, metadata sizes changed.
    """
    frame, meta = BASE.frame.copy(), json.loads(json.dumps(BASE.meta))
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["drop", "value", "shuffle", "repeat", "cut", "meta", "rows"]))
        if kind == "drop" and len(frame.columns):
            frame = frame.drop(columns=[draw(st.sampled_from(list(frame.columns)))])
        elif kind == "value" and len(frame) and len(frame.columns):
            col = draw(st.sampled_from(list(frame.columns)))
            row = draw(st.integers(0, len(frame) - 1))
            value = draw(st.one_of(st.sampled_from(BAD_VALUES), st.floats(allow_nan=True, allow_infinity=True)))
            frame[col] = frame[col].astype(object)
            frame.iloc[row, list(frame.columns).index(col)] = value
        elif kind == "shuffle" and "t" in frame and "traj" in frame and len(frame):
            tid = draw(st.sampled_from(sorted(set(frame["traj"].tolist()), key=repr)))
            rows = np.flatnonzero((frame["traj"] == tid).to_numpy())
            perm = draw(st.permutations(list(range(len(rows)))))
            frame.loc[frame.index[rows], "t"] = frame["t"].to_numpy()[rows][list(perm)]
        elif kind == "repeat" and "t" in frame and len(frame) > 1:
            row = draw(st.integers(1, len(frame) - 1))
            frame.iloc[row, list(frame.columns).index("t")] = frame["t"].iloc[row - 1]
        elif kind == "cut" and len(frame):
            frame = frame.drop(index=frame.index[draw(st.integers(0, len(frame) - 1))])
        elif kind == "meta":
            key = draw(st.sampled_from(["nq", "nv", "nu", "robot"]))
            value = draw(st.sampled_from([None, -1, 0, 1, 3, 2.0, "2", True, [], "x"]))
            if value is None:
                meta.pop(key, None)
            else:
                meta[key] = value
        elif kind == "rows" and len(frame):
            frame = frame.sample(frac=1.0, random_state=draw(st.integers(0, 2**16)))
    return frame, meta


def assert_valid_dataset(ds: Dataset) -> None:
    for name in ("t", "q", "qd", "qdd", "tau", "u"):  # columns beyond the sizes in meta are not data
        assert np.all(np.isfinite(ds.array(name)))
    for tr in ds.trajectories():
        assert len(tr) >= MIN_SAMPLES and np.all(np.diff(tr.t) > 0)
        assert tr.q.shape == (len(tr), ds.meta["nq"]) and tr.u.shape == (len(tr), ds.meta["nu"])
    assert np.array_equal(ds.traj, ds.frame["traj"].to_numpy(dtype=np.int64))


def _one_line(exc: SysidError) -> None:
    assert isinstance(exc, DatasetError)
    assert str(exc) and "\n" not in str(exc), repr(str(exc))


@FUZZ
@given(case=mutated_frame())
def test_mutated_datasets_are_valid_or_give_one_line(case):
    frame, meta = case
    try:
        ds = Dataset(frame, meta)
    except SysidError as exc:
        _one_line(exc)
        return
    assert_valid_dataset(ds)


@settings(FUZZ, max_examples=300)
@given(case=mutated_frame())
def test_mutated_dataset_files_are_valid_or_give_one_line(tmp_path_factory, case):
    """The same through a Parquet file, as a user's file arrives (pyarrow types the columns)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    frame, meta = case
    try:
        table = pa.Table.from_pandas(frame, preserve_index=False)
    except (pa.ArrowException, TypeError, ValueError, OverflowError):
        return  # a frame pyarrow cannot store is no file a user can have
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), b"sysid": json.dumps(meta).encode()})
    path = tmp_path_factory.mktemp("ds") / "d.parquet"
    pq.write_table(table, path)
    try:
        ds = Dataset.load(path)
    except SysidError as exc:
        _one_line(exc)
        return
    assert_valid_dataset(ds)
