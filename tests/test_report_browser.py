"""The report opens in a real browser with no server and no network.

Headless Chromium renders report.html from a file:// URL and every embedded figure decodes (the report's inline script
records ``data-images-loaded="<loaded>/<total>"`` on <body>, which we read back from the dumped DOM).

Without Chromium the test skips outside CI and fails under ``CI=true``.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
from conftest import skip_or_fail

import sysid
from sysid import diagnostics as D
from sysid.data.dataset import Dataset, Trajectory
from sysid.identifiers import ExactModel, Model, Prediction
from sysid.report import make_figures, write_report


def _chromium() -> str | None:
    if Path("/usr/bin/chromium").is_file():
        return "/usr/bin/chromium"
    return shutil.which("chromium")


def require_chromium() -> str:
    """The Chromium executable; skip (outside CI) or fail (``CI=true``) the calling test without one."""
    exe = _chromium()
    if exe is None:
        skip_or_fail("chromium not found (/usr/bin/chromium or on PATH); install the Debian package `chromium`")
    return exe


class _PredictOnly(Model):
    type_name = "test-browser-predict-only"

    def predict(self, q, qd, qdd):
        return Prediction(u=np.zeros((np.asarray(q).shape[0], self.robot.nu)))

    def _save(self, directory):
        pass

    @classmethod
    def _load(cls, robot, config, directory):
        return cls(robot, config)


def _small_report(run_dir: Path) -> tuple[Path, int]:
    """A real report of the reacher: smooth sine trajectories, the exact, a perturbed and a predict-only model."""
    robot = sysid.load_robot("reacher")
    rng = np.random.default_rng(0)
    t = np.arange(31) / 50.0
    trajs = []
    for _ in range(2):
        A, w, p = rng.uniform(0.2, 0.7, (3, 2)), rng.uniform(1, 4, (3, 2)), rng.uniform(0, 6, (3, 2))
        arg = w[None] * t[:, None, None] + p[None]
        q, qd, qdd = (A * np.sin(arg)).sum(1), (A * w * np.cos(arg)).sum(1), (-A * w ** 2 * np.sin(arg)).sum(1)
        tau = robot.inverse_dynamics(q, qd, qdd)
        trajs.append(Trajectory("sines", t, q, qd, qdd, tau, tau.copy()))
    ds = Dataset.from_trajectories(trajs, robot, rate=50.0, generator="test-browser")
    pert = ExactModel(robot.with_parameters(robot.parameters * 1.2), {"label": "perturbed"})
    models = [ExactModel(robot, {"label": "exact"}), pert, _PredictOnly(robot, {"label": "ff"})]
    tables = D.run_all(models, ds, robot, n_limits=30, substeps=4, drift_duration=0.1, drift_dt=5e-3)
    figs = make_figures(models, ds, robot, tables)
    return write_report(run_dir, tables, figs, {"robot": "reacher"}, {"test": ds.meta}), len(figs)


def test_report_renders_in_headless_chromium(tmp_path):
    chromium = require_chromium()
    path, n = _small_report(tmp_path / "run")
    cmd = [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=5000", "--dump-dom",
           path.resolve().as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    dom = proc.stdout
    assert "<body" in dom, f"no DOM dumped; stderr: {proc.stderr[-2000:]}"
    m = re.search(r'data-images-loaded="(\d+)/(\d+)"', dom)
    assert m, "the report's load script did not run (no data-images-loaded on <body>)"
    loaded, total = int(m.group(1)), int(m.group(2))
    assert total == n and loaded == total, f"{loaded} of {total} figures loaded (expected {n})"
