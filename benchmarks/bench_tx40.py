"""Benchmark: identify the Stäubli TX40 from its real log (../shared/data/real/staubli_tx40).

The raw files (motor-side positions and currents at 5 kHz) are imported with ``robots/drives/tx40.toml`` through
``sysid.data.import_logs`` with its defaults (only the sample rate is given: the log has no time column), split
first 70 % train / last 30 % test (``Dataset.split_tail(0.3)``), and fitted by ``lr`` and ``lr-consistent`` with
the measured-data defaults (motor-side viscous + Coulomb friction, torque offsets, rotor inertia through the
coupled transmission; the consistent fit regularized toward the URDF). Prints, per joint, the held-out rel RMSE
(RMSE / std of the measured test torque) of the URDF's nominal model, both fits and FIGAROH's published row
(from the data README), the targets, the consistent link masses against CAD, the pseudo-inertias' verification
and the fit times (beside the time of the URDF's own inverse dynamics on the training part, the baseline).

``--cutoff HZ`` (with the torque filtered at the same cutoff) and ``--decimate D`` change the import's settings.

    python benchmarks/bench_tx40.py [--cutoff 100] [--decimate 10] [--data DIR]

(the data folder: ``$SYSID_REFERENCE_DATA/real/staubli_tx40`` or ``../shared/data/real/staubli_tx40``)
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(os.environ.get("SYSID_REFERENCE_DATA") or ROOT.parent / "shared" / "data") / "real" / "staubli_tx40"
DRIVE = ROOT / "robots" / "drives" / "tx40.toml"
TARGET_REL = np.array([0.25, 0.30, 0.25, 0.20, 0.80, 0.50])
TARGET_FIT_S = 5.0
FIGAROH = np.array([0.32, 0.39, 0.53, 0.45, 4.05, 0.76])   # the data README, FIGAROH 1.0.2's example pipeline


def rel_rmse(pred: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Per joint ``RMSE / std`` of the measured torque."""
    return np.sqrt(((pred - tau) ** 2).mean(0)) / tau.std(0)


def run(data: Path = DATA, cutoff: float | None = None, decimate: int = 1) -> dict:
    """Import, split, fit and score; returns the figures (also used by the tests)."""
    import sysid
    from sysid.data import SignalOptions, import_logs
    from sysid.identifiers.registry import make_identifier

    robot = sysid.load_robot(data / "tx40_mdh_modified.urdf")
    opts = SignalOptions(rate=5000.0, cutoff=cutoff, tau_cutoff="same" if cutoff else None, decimate=decimate)
    t0 = time.perf_counter()
    ds = import_logs(robot, positions=[data / "pos_read_data.csv"], currents=[data / "curr_data.csv"],
                     drive=DRIVE, options=opts)
    t_import = time.perf_counter() - t0
    train, test = ds.split_tail(0.3)
    t0 = time.perf_counter()
    robot.inverse_dynamics(train.q, train.qd, train.qdd)
    t_nominal = time.perf_counter() - t0
    out = {"signals": ds.meta["info"]["0"]["signals"], "samples": (len(train), len(test)), "import_s": t_import,
           "nominal_s": t_nominal,
           "rel": {"URDF nominal": rel_rmse(robot.inverse_dynamics(test.q, test.qd, test.qdd), test.tau)}}
    for name in ("lr", "lr-consistent"):
        t0 = time.perf_counter()
        model = make_identifier(name, robot).fit(train)
        out[f"{name}_s"] = time.perf_counter() - t0
        out["rel"][name] = rel_rmse(model.predict(test.q, test.qd, test.qdd).tau, test.tau)
        out[name] = model
    out["rel"]["FIGAROH 1.0.2 (README)"] = FIGAROH
    out["cad_masses"] = robot.parameters[::10]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--cutoff", type=float, default=None, help="position and torque cutoff [Hz] (default: automatic)")
    ap.add_argument("--decimate", type=int, default=1)
    args = ap.parse_args()
    r = run(args.data, args.cutoff, args.decimate)
    sig = r["signals"]
    print(f"import {r['import_s']:.1f} s: rate {sig['rate']:g} Hz, cutoff {sig['cutoff_hz']:g} Hz, torque cutoff "
          f"{sig['tau_cutoff_hz']:g} Hz, decimate {sig['decimate']}; train {r['samples'][0]}, test {r['samples'][1]}")
    print("held-out rel RMSE per joint (RMSE / std of the measured test torque):")
    print(f"  {'model':<24}" + "".join(f"{'j' + str(k + 1):>7}" for k in range(6)))
    for name, rel in r["rel"].items():
        print(f"  {name:<24}" + "".join(f"{v:7.3f}" for v in rel))
    print(f"  {'target':<24}" + "".join(f"{v:7.2f}" for v in TARGET_REL))
    for name in ("lr", "lr-consistent"):
        ok = np.all(r["rel"][name] <= TARGET_REL)
        over = [f"j{k + 1}" for k in np.flatnonzero(r["rel"][name] > TARGET_REL)]
        print(f"{name}: accuracy target {'met' if ok else 'MISSED on ' + ', '.join(over)}; "
              f"fit {r[name + '_s']:.2f} s ({r[name + '_s'] / r['nominal_s']:.0f}x the URDF's inverse dynamics "
              f"on the training part, {r['nominal_s']:.2f} s; target {TARGET_FIT_S:g} s: "
              f"{'met' if r[name + '_s'] <= TARGET_FIT_S else 'MISSED'}); rank {r[name].info['rank']}, "
              f"condition number {r[name].info['condition_number']:.3g}")
    cons = r["lr-consistent"]
    masses, cad = cons.inertial[::10], r["cad_masses"]
    ratio = masses / cad
    print("consistent link masses [kg]: " + ", ".join(f"{m:.3g} (CAD {c:.3g})" for m, c in zip(masses, cad)) +
          f"; within a factor 2 of CAD: {bool(np.all((ratio >= 0.5) & (ratio <= 2)))}")
    eig = cons.pseudo_inertia_eigenvalues().min()
    print(f"consistent pseudo-inertias: verified {cons.info['verified']} by {cons.info['solver']}, smallest "
          f"eigenvalue {eig:.3g} kg m^2 (margin {cons.config['epsilon']:g})")
    pct = cons.identifiability()
    poor = pct[pct["percent_sigma"] > 30]
    print(f"base parameters with %sigma > 30 % (lr-consistent): {len(poor)} of {len(pct)}")


if __name__ == "__main__":
    main()
