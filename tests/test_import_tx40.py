"""The Stäubli TX40's real log (../shared/data/real/staubli_tx40), imported and identified.

Motor-side positions and currents at 5 kHz, no time column, a coupled wrist. Imported with
robots/drives/tx40.toml, then identified.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT

import sysid
from sysid.data import Dataset, Drive, SignalOptions, import_logs
from sysid.data.signals import lowpass

DRIVE = ROOT / "robots" / "drives" / "tx40.toml"
R_RATIOS = [32.0, 32.0, 45.0, -48.0, 45.0, 32.0]
#: URDF-nominal relative test RMSE per joint of the data README (last 30 %).
README_NOMINAL = [1.00, 0.71, 0.78, 1.03, 1.00, 1.01]
OPTS = SignalOptions(rate=5000.0, cutoff=100.0, tau_cutoff="same")


@pytest.fixture(scope="module")
def tx40(tx40_dir) -> sysid.Robot:
    return sysid.load_robot(tx40_dir / "tx40_mdh_modified.urdf")


def rel_rmse(pred: np.ndarray, ds: Dataset) -> np.ndarray:
    return np.sqrt(((pred - ds.tau) ** 2).mean(0)) / ds.tau.std(0)


def test_drive_file_has_the_readme_matrices(tx40):
    d = Drive.from_toml(DRIVE, tx40.joint_names)
    R = np.diag(R_RATIOS)
    R[5, 4] = R_RATIOS[5]                                    # theta_m6 = r6 (q5 + q6)
    np.testing.assert_array_equal(d.position_matrix, R)
    np.testing.assert_array_equal(d.torque_matrix, R.T)      # R_tau[4, 5] = r6
    np.testing.assert_allclose(d.offsets, [0, np.pi / 2, -np.pi / 2, 0, 0, 0])
    assert d.side == "motor" and d.nominal["Iam6"] == pytest.approx(0.00964)


def test_import_gives_R_tau_i_and_R_inverse_theta(tx40, tx40_dir):
    ds = import_logs(tx40, positions=[tx40_dir / "pos_read_data.csv"], currents=[tx40_dir / "curr_data.csv"],
                     drive=DRIVE, options=OPTS)
    theta = pd.read_csv(tx40_dir / "pos_read_data.csv").to_numpy()
    current = pd.read_csv(tx40_dir / "curr_data.csv").to_numpy()
    d = Drive.from_toml(DRIVE)
    q_raw = np.linalg.solve(d.position_matrix, theta.T).T - d.offsets
    tau_raw = current @ d.torque_matrix.T
    assert len(ds) == 45000 and ds.t[-1] == pytest.approx(44999 / 5000)
    np.testing.assert_allclose(ds.q, lowpass(q_raw, 5000.0, 100.0), atol=1e-9)
    np.testing.assert_allclose(ds.tau, lowpass(tau_raw, 5000.0, 100.0), atol=1e-9)
    np.testing.assert_array_equal(ds.u, ds.tau)
    # the whole chain agrees with the README's figures: the URDF's torques on the last 30 %
    _, test = ds.split_spec()
    assert test.t[0] == pytest.approx(6.3, abs=1e-3)
    np.testing.assert_allclose(rel_rmse(tx40.inverse_dynamics(test.q, test.qd, test.qdd), test), README_NOMINAL,
                               atol=0.02)
    sig = ds.meta["info"]["0"]["signals"]
    assert sig["rest"]["segments_s"][-1][1] == pytest.approx(ds.t[-1]) and ds.meta["drive"]["name"] == "tx40"


def test_cli_import_then_identify(tx40, tx40_dir, tmp_path):
    out = tmp_path / "tx40.parquet"
    cmd = [sys.executable, "-m", "sysid.cli", "import", str(tx40_dir / "tx40_mdh_modified.urdf"),
           "--positions", str(tx40_dir / "pos_read_data.csv"), "--currents", str(tx40_dir / "curr_data.csv"),
           "--drive", str(DRIVE), "--rate", "5000", "--cutoff", "100", "--tau-cutoff", "same", "--decimate", "10",
           "--out", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "cutoff 100 Hz (given)" in r.stdout and "rest: 7.70-9.00 s" in r.stdout  # the README: last ~1.3 s at rest
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 1 and "exists" in again.stderr
    ds = Dataset.load(out, tx40)
    assert ds.measured and ds.meta["rate"] == 500.0 and len(ds) == 4500
    # identify on it as a user would: the measured default split (last 30 %), the drive model, the report
    run = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "sysid.cli", "identify", str(tx40_dir / "tx40_mdh_modified.urdf"),
                        "--data", str(out), "--models", "lr", "--out", str(run)],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    assert (run / "report.html").is_file() and (run / "models" / "lr").is_dir()
    from sysid.identifiers import load_model

    model = load_model(run / "models" / "lr")
    _, test = ds.split_spec()
    rel = rel_rmse(model.predict(test.q, test.qd, test.qdd).tau, test)
    # friction, offsets, rotor inertia: half the URDF's error
    assert np.all(rel[:4] < 0.5 * np.asarray(README_NOMINAL[:4]))
