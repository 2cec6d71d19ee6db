"""The report: one self-contained HTML file plus the tables as CSV.

Figures are embedded as PNG data URIs, no network references; written directly or rebuilt from a run directory.
"""

from __future__ import annotations

import base64
import json
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

import sysid
from sysid import diagnostics as D
from sysid.data.dataset import Dataset, Trajectory
from sysid.experiments.identify import report_from_run_dir
from sysid.experiments.run_dir import RunDir
from sysid.identifiers import ExactModel, Model, Prediction, register_model
from sysid.report import REPORT_NAME, TABLES_DIR, build_report, make_figures, write_report

PNG = b"\x89PNG\r\n\x1a\n"


def cartpole_dataset(robot, n_traj=3, duration=0.5, rate=50.0, substeps=5, seed=0):
    """Exact RK4 rollouts (zero-order-hold force) of the cartpole under a random smooth force: τ = B u."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration * rate)) + 1) / rate
    B = robot.actuation
    trajs = []
    for _ in range(n_traj):
        a, w = rng.uniform(-3, 3, (3, robot.nu)), rng.uniform(1, 5, (3, robot.nu))
        u = (a * np.sin(w * t[:, None, None])).sum(1)
        q, qd = np.empty((len(t), robot.nq)), np.empty((len(t), robot.nv))
        q[0], qd[0] = rng.uniform(-0.3, 0.3, robot.nq), rng.uniform(-0.5, 0.5, robot.nv)
        f = lambda x, v, tau: robot.forward_dynamics(x[None], v[None], tau[None])[0]  # noqa: E731
        for k in range(len(t) - 1):
            h, x, v, tau = (t[k + 1] - t[k]) / substeps, q[k].copy(), qd[k].copy(), B @ u[k]
            for _ in range(substeps):
                k1x, k1v = v, f(x, v, tau)
                k2x, k2v = v + h / 2 * k1v, f(x + h / 2 * k1x, v + h / 2 * k1v, tau)
                k3x, k3v = v + h / 2 * k2v, f(x + h / 2 * k2x, v + h / 2 * k2v, tau)
                k4x, k4v = v + h * k3v, f(x + h * k3x, v + h * k3v, tau)
                x, v = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x), v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            q[k + 1], qd[k + 1] = x, v
        tau = u @ B.T
        trajs.append(Trajectory("driven", t, q, qd, robot.forward_dynamics(q, qd, tau), tau, u))
    return Dataset.from_trajectories(trajs, robot, rate=rate, generator="test-driven", seed=seed)


@register_model
class ConstantNet(Model):
    """Predict-only stand-in for a feed-forward net, saveable (its one parameter in config)."""

    type_name = "test-constant-net"

    def predict(self, q, qd, qdd):
        return Prediction(u=np.full((np.asarray(q).shape[0], self.robot.nu), float(self.config.get("value", 0.0))))

    def _save(self, directory):
        (Path(directory) / "weights.json").write_text(json.dumps({"value": self.config.get("value", 0.0)}))

    @classmethod
    def _load(cls, robot, config, directory):
        return cls(robot, config)


class _Parser(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.links, self.scripts_src, self.tables = [], [], [], 0

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        if tag == "link":
            self.links.append(a)
        if tag == "script" and "src" in a:
            self.scripts_src.append(a["src"])
        if tag == "table":
            self.tables += 1


def check_self_contained(path: Path, n_figures: int) -> _Parser:
    text = path.read_text(encoding="utf-8")
    p = _Parser()
    p.feed(text)
    assert len(p.imgs) == n_figures
    for src in p.imgs:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1], validate=True).startswith(PNG)
    assert "http://" not in text and "https://" not in text
    assert not p.links and not p.scripts_src and "@import" not in text and "url(" not in text
    return p


@pytest.fixture(scope="module")
def setup():
    robot = sysid.load_robot("cartpole")
    train, test = cartpole_dataset(robot, n_traj=2, seed=1), cartpole_dataset(robot, n_traj=2, seed=2)
    rng = np.random.default_rng(3)
    pert = ExactModel(robot.with_parameters(robot.parameters * (1 + 0.3 * rng.uniform(0, 1, robot.parameters.size))),
                      {"label": "perturbed"})
    models = [ExactModel(robot, {"label": "exact"}), pert, ConstantNet(robot, {"label": "ff", "value": 0.2})]
    tables = D.run_all(models, test, robot, train=train, n_limits=50, drift_duration=0.2, drift_dt=2e-3)
    return robot, train, test, models, tables


def test_write_report(setup, tmp_path):
    robot, train, test, models, tables = setup
    figs = make_figures(models, test, robot, tables)
    assert set(figs) == {"torques", "split", "eigenvalues", "energy", "rollouts"}
    assert all(isinstance(f, Figure) for f in figs.values())
    (tmp_path / "keep.txt").write_text("not the report's")
    path = write_report(tmp_path, tables, figs, {"robot": robot.name, "seed": 0},
                        {"test": test.meta, "train": train.meta})
    assert path == tmp_path / REPORT_NAME and path.is_file()
    p = check_self_contained(path, len(figs))
    assert p.tables >= 3
    text = path.read_text()
    assert "imagesLoaded" in text and "perturbed" in text and "test-driven" in text  # script, models, provenance
    csvs = {f.stem for f in (tmp_path / TABLES_DIR).glob("*.csv")}
    assert csvs == set(tables) | {"summary"}
    for name, frame in tables.items():
        assert len(pd.read_csv(tmp_path / TABLES_DIR / f"{name}.csv")) == len(frame)
    summary = pd.read_csv(tmp_path / TABLES_DIR / "summary.csv")
    assert list(summary["model"]) == ["exact", "perturbed", "ff"]
    assert (tmp_path / "keep.txt").read_text() == "not the report's"
    assert sorted(f.name for f in tmp_path.iterdir()) == sorted(["keep.txt", REPORT_NAME, TABLES_DIR])
    assert not list(tmp_path.rglob("*.tmp"))
    # rewriting replaces the report's own files only
    write_report(tmp_path, {"torque": tables["torque"]}, [figs["torques"]], {}, {})
    check_self_contained(path, 1)


def test_build_report_only_renders(setup, tmp_path, monkeypatch):
    """build_report draws the tables it is given: the diagnostics are not run again."""
    robot, train, test, models, tables = setup
    import sysid.diagnostics

    monkeypatch.setattr(sysid.diagnostics, "run_all", None)  # would fail if called
    path = build_report(tmp_path, models, test, robot, tables, {"robot": robot.name}, train=train)
    check_self_contained(path, 5)
    assert {f.stem for f in (tmp_path / TABLES_DIR).glob("*.csv")} == set(tables) | {"summary"}
    # the provenance gives each part's own trajectories, the generator's count as the whole dataset's
    part = test.select(trajectories=[test.trajectory_ids[0]])
    part = type(part)(part.frame, {**part.meta, "count": test.n_trajectories})   # as a generator records it
    path = build_report(tmp_path / "part", models, part, robot, tables, {"robot": robot.name}, train=train)
    text = path.read_text()
    assert f"1 trajectories, {len(part)} samples, kinds {list(part.kinds)}" in text.replace("&#x27;", "'")
    assert "count (whole dataset)" in text


def _write_run(run, train, test, models, config):
    with RunDir(run).writer() as w:
        w.save_dataset("train", train)
        w.save_dataset("test", test)
        for name, model in models.items():
            w.save_model(name, model)
        w.save_config(config)


def test_report_from_run_dir(setup, tmp_path):
    robot, train, test, models, tables = setup
    run = tmp_path / "run"
    _write_run(run, train, test, {"exact": models[0], "ff": models[2]},
               {"robot": "cartpole", "models": ["ff", "exact"], "seed": 0,
                "diagnostics": {"n_limits": 30, "drift_duration": 0.1}})
    (run / "models" / "notes.txt").write_text("the user's")
    before = {p: p.read_bytes() for p in run.rglob("*") if p.is_file() and p.name != "manifest.json"}
    path = report_from_run_dir(run)
    assert path == run / REPORT_NAME
    check_self_contained(path, 5)
    after = {p for p in run.rglob("*") if p.is_file()}
    assert all(p.read_bytes() == b for p, b in before.items())  # nothing else touched
    assert {p.relative_to(run).parts[0] for p in after - set(before)} == {REPORT_NAME, TABLES_DIR, "manifest.json"}
    listed = set(json.loads((run / "manifest.json").read_text())["files"])
    assert REPORT_NAME in listed and "tables/summary.csv" in listed and "models/notes.txt" not in listed
    summary = pd.read_csv(run / TABLES_DIR / "summary.csv", keep_default_na=False)  # keep "n/a" as text
    assert list(summary["model"]) == ["exact", "ff"]
    assert summary.set_index("model").loc["ff", "pd_violations"] == "n/a"


def test_report_from_run_dir_errors(setup, tmp_path):
    robot, train, test, models, tables = setup
    with pytest.raises(sysid.SysidError, match="config.json"):
        report_from_run_dir(tmp_path)
    (tmp_path / "config.json").write_text("{}")
    with pytest.raises(sysid.SysidError, match="not a complete sysid run"):
        report_from_run_dir(tmp_path)
    run = tmp_path / "run"
    _write_run(run, train, test, {}, {"robot": "cartpole"})
    with pytest.raises(sysid.ModelError, match="no saved models"):
        report_from_run_dir(run)
    bogus = tmp_path / "bogus"
    _write_run(bogus, train, test, {"ff": models[2]}, {"robot": "cartpole", "diagnostics": {"bogus": 1}})
    with pytest.raises(sysid.SysidError, match="unknown diagnostics option"):
        report_from_run_dir(bogus)
