"""UR5 noisy protocol: held-out torque RMSE of OLS on signals processed by ``process_signals``'s defaults.

Protocol (issue "Measured logs in"):

* robot: the UR5 of example-robot-data (``sysid.load_robot("ur5")``), 6 revolute joints;
* trajectories: per joint ``j`` a 5-harmonic sum of sines
  ``q_j(t) = sum_{k=1..5} a_jk sin(2 pi k f_0 t)``, ``f_0 = 0.05 Hz`` (one period in the record), so
  ``q(0) = 0``; ``a_jk ~ N(0, 0.3^2)`` drawn by ``numpy.random.default_rng(seed).normal``, seed 0 for
  training and seed 1 for the held-out trajectory; ``qd``, ``qdd`` analytic; 100 Hz, 20 s (2000 samples);
* exact torques by RNEA (``robot.inverse_dynamics``);
* training data only: Gaussian noise ``sigma = 1e-3 rad`` on ``q`` and ``1e-2 N m`` on ``tau``
  (``default_rng(100)``); its clean ``qd``/``qdd`` are thrown away;
* signals: the noisy log written as an ``.npz`` file (``t``, ``q``, ``tau``) and read back by
  ``sysid.data.import_logs(robot, [file])`` with no setting: the importer's defaults, i.e.
  ``sysid.data.signals.process_signals`` with none (the same path as ``sysid import ur5 train.npz``);
* identification: ``LinearRegression(robot, method="ols", target="tau")`` on the base parameters;
* score: RMSE over all joints and samples of the predicted torque on the held-out trajectory's exact states
  against its exact torques, unmasked (edges included).

Also printed: the same chain with the torque filtered at the positions' cutoff (``tau_cutoff="same"``).
Baseline, measured in the same run: sysid's former default, ``estimate_derivatives`` at ``f_s / 5`` (20 Hz)
on the noisy positions, torque unfiltered (as ``add_noise`` does). Goal: RMSE <= 0.015 N m.

The defaults' RMSE is also reported over further noise draws (``--seeds``, seeds 101, 102, ...).

    python benchmarks/bench_ur5_noisy.py [--seeds 9]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

import sysid
from sysid.data import Dataset, SignalOptions, Trajectory, import_logs
from sysid.data.signals import estimate_derivatives, process_signals
from sysid.identifiers.linear import LinearRegression

F0, HARMONICS, SCALE, RATE, DURATION = 0.05, 5, 0.3, 100.0, 20.0
Q_STD, TAU_STD, NOISE_SEED = 1e-3, 1e-2, 100
GOAL = 0.015


def sum_of_sines(nv: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(t, q, qd, qdd)`` of the protocol's trajectory for ``seed``: ``(T,)``, then ``(T, nv)`` each."""
    a = np.random.default_rng(seed).normal(0.0, SCALE, size=(nv, HARMONICS))
    t = np.arange(round(DURATION * RATE)) / RATE
    w = 2 * np.pi * F0 * np.arange(1, HARMONICS + 1)                       # (H,)
    s, c = np.sin(t[:, None] * w), np.cos(t[:, None] * w)                   # (T, H)
    return t, s @ a.T, (c * w) @ a.T, -(s * w ** 2) @ a.T


def fit_rmse(robot, data: Dataset | Trajectory, test: tuple[np.ndarray, ...]) -> float:
    """Held-out torque RMSE [N m] of OLS on ``data``'s base parameters, on the exact ``(q, qd, qdd, tau)``."""
    if isinstance(data, Trajectory):
        data = Dataset.from_trajectories([data], robot)
    model = LinearRegression(robot, method="ols", target="tau").fit(data)
    q, qd, qdd, tau = test
    return float(np.sqrt(np.mean((model.predict(q, qd, qdd).tau - tau) ** 2)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=9, help="further noise seeds to report the spread over")
    args = parser.parse_args()
    robot = sysid.load_robot("ur5")
    t, q, qd, qdd = sum_of_sines(robot.nv, seed=0)
    tau = robot.inverse_dynamics(q, qd, qdd)
    _, q1, qd1, qdd1 = sum_of_sines(robot.nv, seed=1)
    test = (q1, qd1, qdd1, robot.inverse_dynamics(q1, qd1, qdd1))
    rng = np.random.default_rng(NOISE_SEED)
    q_noisy = q + rng.normal(0.0, Q_STD, q.shape)
    tau_noisy = tau + rng.normal(0.0, TAU_STD, tau.shape)

    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "train.npz"
        np.savez(log, t=t, q=q_noisy, tau=tau_noisy)
        t0 = time.perf_counter()
        imported = import_logs(robot, [log])
        seconds = time.perf_counter() - t0
        same_ds = import_logs(robot, [log], options=SignalOptions(tau_cutoff="same"))
    res = imported.meta["info"]["0"]["signals"]
    new = fit_rmse(robot, imported, test)
    new_same = fit_rmse(robot, same_ds, test)
    direct = process_signals(t, q_noisy, tau_noisy)          # the same chain called directly: the same data
    assert np.allclose(direct.qdd, imported.qdd, rtol=0, atol=1e-12), "import_logs and process_signals disagree"

    _, qd_old, qdd_old = estimate_derivatives(q_noisy, RATE, RATE / 5.0)
    old = fit_rmse(robot, Trajectory("train", t, q_noisy, qd_old, qdd_old, tau_noisy, tau_noisy), test)

    edges = [None if e is None else round(e, 4) for e in res["cutoff"]["per_joint_band_hz"]]
    print(f"import_logs chose: cutoff {res['cutoff_hz']:.4g} Hz ({res['cutoff']['how']}; band edges per joint "
          f"{json.dumps(edges)} Hz), torque cutoff {res['tau_cutoff_hz']:.4g} Hz ({res['tau_cutoff']['how']}); "
          f"import {seconds * 1e3:.0f} ms")
    print(f"held-out torque RMSE, importer defaults : {new:.5f} N m   (goal <= {GOAL} N m: "
          f"{'met' if new <= GOAL else 'NOT met'})")
    print(f"held-out torque RMSE, torque at the positions' cutoff (tau_cutoff='same'): {new_same:.5f} N m")
    print(f"held-out torque RMSE, former default f_s/5 = {RATE / 5:g} Hz: {old:.5f} N m")
    print(f"ratio former / new: {old / new:.1f}")

    spread = []
    for seed in range(NOISE_SEED + 1, NOISE_SEED + 1 + args.seeds):
        rng = np.random.default_rng(seed)
        qn, tn = q + rng.normal(0.0, Q_STD, q.shape), tau + rng.normal(0.0, TAU_STD, tau.shape)
        r = process_signals(t, qn, tn)                    # what import_logs does, without the file
        spread.append(fit_rmse(robot, Trajectory("train", r.t, r.q, r.qd, r.qdd, r.tau, r.tau), test))
    if spread:
        print(f"over {len(spread)} more noise seeds ({NOISE_SEED + 1}..{NOISE_SEED + len(spread)}): RMSE median "
              f"{np.median(spread):.5f}, max {max(spread):.5f} N m; goal met in {sum(x <= GOAL for x in spread)}"
              f"/{len(spread)}")


if __name__ == "__main__":
    main()
