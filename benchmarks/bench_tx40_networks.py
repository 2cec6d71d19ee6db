"""Benchmark: the networks on the Stäubli TX40's real log — DeLaN without and with drive terms, and the grey box.

The log is imported as in ``benchmarks/bench_tx40.py`` (``robots/drives/tx40.toml``, 5 kHz, positions and
torques low-passed at ``--cutoff`` Hz, decimated by ``--decimate``), split first 70 % train / last 30 % test
(``Dataset.split_tail(0.3)``), and fitted by

* ``lr`` and ``lr-consistent`` (measured-data defaults: motor-side viscous + Coulomb friction, offsets, rotor
  inertia through the coupled transmission), the baselines;
* ``delan`` without drive terms (``friction="none", offset=False, rotor_inertia=False``: the rigid-body network
  alone, as before issue 13);
* ``delan`` with drive terms (the measured-data defaults: the same drive model as ``lr``, signed, learned
  jointly with the network);
* ``delan`` with drive terms and the URDF as a prior (``prior="urdf"``: the network learns a correction to the
  URDF's rigid-body model, penalized by ``prior_weight``; one row per ``--prior-weights`` value, ``auto``: chosen on
  the tail of the training part);
* ``grey`` (``lr-consistent`` plus the gated residual);
* for reference, ``urdf + drive``: the URDF's own (CAD) rigid-body model, not fitted, plus ``lr``'s drive columns
  fitted to its residual by least squares (what a network that learned nothing of the rigid body would need).

It also prints how far the test part's moving samples (``max_j |qd_j| > 0.02`` rad/s) lie from the training
part's postures: the distance in joint positions (joints 1-4, rad) to the nearest training sample. A network's
``H(q)``, ``g(q)`` must extrapolate there; a model with the rigid-body structure does not.

Prints per joint the held-out rel RMSE (RMSE / std of the measured test torque) and the training rel RMSE, the
training time of each, and the targets of issue 13: DeLaN with drive terms <= 1.1 x ``lr`` on joints 1-4, grey
<= ``lr-consistent`` on every joint. Torch runs one thread (``OMP_NUM_THREADS=1`` and the identifiers' default
``threads=1``).

    OMP_NUM_THREADS=1 python benchmarks/bench_tx40_networks.py [--cutoff 100] [--decimate 10]
        [--delan-epochs 1000] [--grey-epochs 200] [--seed 0] [--data DIR] [--set KEY=VALUE ...]
        [--prior-weights 0,10,auto]

``--set`` passes a DeLaN option (a JSON value) to both DeLaN runs, e.g. ``--set invariant=true`` (the base joint,
vertical, out of the network's input: :func:`sysid.robot.invariant_coordinates`).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_tx40 import DATA, DRIVE, rel_rmse

DELAN_RATIO = 1.1   #: target: DeLaN with drive terms <= 1.1 x lr's rel RMSE on joints 1-4
NO_DRIVE = {"friction": "none", "offset": False, "rotor_inertia": False}


def load(data: Path, cutoff: float, decimate: int):
    """``(robot, train, test)`` of the TX40 log (the import of ``bench_tx40.py``)."""
    import sysid
    from sysid.data import SignalOptions, import_logs

    robot = sysid.load_robot(data / "tx40_mdh_modified.urdf")
    opts = SignalOptions(rate=5000.0, cutoff=cutoff, tau_cutoff="same", decimate=decimate)
    ds = import_logs(robot, positions=[data / "pos_read_data.csv"], currents=[data / "curr_data.csv"],
                     drive=DRIVE, options=opts)
    train, test = ds.split_tail(0.3)
    return robot, train, test


def urdf_plus_drive(robot, drive, train, test) -> tuple[np.ndarray, np.ndarray]:
    """``(tau_test, tau_train)`` of the URDF's rigid-body model plus ``drive``'s columns fitted to its residual.

    ``tau = RNEA_urdf(q, qd, qdd) + D(qd, qdd) theta_d`` with ``theta_d`` the least-squares fit of the training
    residual ``tau - RNEA_urdf`` (all joints stacked).
    """
    rnea = {k: robot.inverse_dynamics(d.q, d.qd, d.qdd) for k, d in (("train", train), ("test", test))}
    D = {k: drive.columns(d.qd, d.qdd) for k, d in (("train", train), ("test", test))}       # (N, nv, k)
    theta = np.linalg.lstsq(D["train"].reshape(-1, D["train"].shape[-1]), (train.tau - rnea["train"]).ravel(),
                            rcond=None)[0]
    return rnea["test"] + D["test"] @ theta, rnea["train"] + D["train"] @ theta


def coverage(train, test, joints: slice = slice(0, 4), rest: float = 0.02) -> np.ndarray:
    """``(M,)`` distance [rad] of each moving test sample's joint positions to the nearest training sample's.

    Moving: ``max_j |qd_j| > rest``; positions of ``joints`` only (the TX40's wrist barely loads joints 1-4).
    """
    from scipy.spatial import cKDTree

    moving = np.abs(test.qd).max(axis=1) > rest
    return cKDTree(train.q[:, joints]).query(test.q[moving][:, joints])[0]


def run(data: Path = DATA, cutoff: float = 100.0, decimate: int = 10, delan_epochs: int = 1000,
        grey_epochs: int = 200, seed: int = 0, delan_options: dict | None = None,
        prior_weights: tuple[float | str, ...] = (0.0, 10.0, "auto")) -> dict:
    """Fit every model and score it; returns ``{name: {"test", "train", "seconds", "model"}}``.

    ``delan_options`` go to every DeLaN run (over their own); one prior DeLaN per ``prior_weights`` value.
    """
    from sysid.identifiers.registry import make_identifier

    robot, train, test = load(data, cutoff, decimate)
    runs = {"lr": ("lr", {}), "lr-consistent": ("lr-consistent", {}),
            "delan (no drive)": ("delan", {**NO_DRIVE, "epochs": delan_epochs, "seed": seed, **(delan_options or {})}),
            "delan + drive": ("delan", {"epochs": delan_epochs, "seed": seed, **(delan_options or {})}),
            **{f"delan + drive + urdf prior, w {w if w == 'auto' else format(w, 'g')}": (
                "delan", {"epochs": delan_epochs, "seed": seed, "prior": "urdf", "prior_weight": w,
                          **(delan_options or {})}) for w in prior_weights},
            "grey": ("grey", {"epochs": grey_epochs, "seed": seed})}
    out: dict = {"samples": (len(train), len(test)), "coverage": coverage(train, test)}
    for label, (name, options) in runs.items():
        t0 = time.perf_counter()
        model = make_identifier(name, robot, **options).fit(train)
        seconds = time.perf_counter() - t0
        out[label] = {"model": model, "seconds": seconds, "options": options,
                      "test": rel_rmse(model.predict(test.q, test.qd, test.qdd).tau, test.tau),
                      "train": rel_rmse(model.predict(train.q, train.qd, train.qdd).tau, train.tau)}
    t0 = time.perf_counter()
    tau_test, tau_train = urdf_plus_drive(robot, out["lr"]["model"].drive, train, test)
    out["urdf + drive"] = {"model": None, "seconds": time.perf_counter() - t0, "options": {"drive": "lr's, fitted"},
                           "test": rel_rmse(tau_test, test.tau), "train": rel_rmse(tau_train, train.tau)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--cutoff", type=float, default=100.0)
    ap.add_argument("--decimate", type=int, default=10)
    ap.add_argument("--delan-epochs", type=int, default=1000)
    ap.add_argument("--grey-epochs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--prior-weights", default="0,10,auto",
                    help="comma-separated prior_weight values (or auto) of the prior DeLaN runs")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a DeLaN option (JSON value) for both DeLaN runs, e.g. invariant=true; repeatable")
    args = ap.parse_args()
    import torch
    torch.set_num_threads(1)
    from bench_delan_arms import parse_sets
    r = run(args.data, args.cutoff, args.decimate, args.delan_epochs, args.grey_epochs, args.seed,
            parse_sets(args.set), tuple(w.strip() if w.strip() == "auto" else float(w)
                                        for w in args.prior_weights.split(",") if w.strip()))
    print(f"TX40 log: cutoff {args.cutoff:g} Hz (torque the same), decimate {args.decimate}; train {r['samples'][0]}, "
          f"test {r['samples'][1]} samples; torch threads {torch.get_num_threads()} "
          f"(OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}), training threads 1 (identifier default)")
    names = [k for k in r if k not in ("samples", "coverage")]
    for part in ("test", "train"):
        print(f"{'held-out' if part == 'test' else 'training'} rel RMSE per joint:")
        print(f"  {'model':<34}" + "".join(f"{'j' + str(k + 1):>7}" for k in range(6)) + "   seconds  options")
        for name in names:
            e = r[name]
            print(f"  {name:<34}" + "".join(f"{v:7.3f}" for v in e[part]) + f"  {e['seconds']:8.1f}  {e['options']}")
    d = r["coverage"]
    print(f"test part: {len(d)} of {r['samples'][1]} samples moving; their distance to the nearest training posture "
          f"(joints 1-4): median {np.median(d):.2f} rad, 90 % {np.quantile(d, 0.9):.2f}, max {d.max():.2f}; "
          f"{np.mean(d > 0.2):.0%} farther than 0.2 rad")
    lr, cons = r["lr"]["test"], r["lr-consistent"]["test"]
    d = r["delan + drive"]["test"]
    ratio = d[:4] / lr[:4]
    print(f"DeLaN + drive / lr, joints 1-4: {np.round(ratio, 2).tolist()} (target <= {DELAN_RATIO}): "
          f"{'met' if np.all(ratio <= DELAN_RATIO) else 'MISSED'}; without drive terms: "
          f"{np.round(r['delan (no drive)']['test'][:4] / lr[:4], 2).tolist()}")
    for name in (k for k in names if "prior" in k):
        ratio = r[name]["test"][:4] / lr[:4]
        verdict = "met" if np.all(ratio <= DELAN_RATIO) else "MISSED"
        chosen = f" (chose {r[name]['model'].config['prior_weight']:g})" if name.endswith("auto") else ""
        print(f"{name} / lr, joints 1-4: {np.round(ratio, 2).tolist()}: {verdict}{chosen}")
    ratio = r["urdf + drive"]["test"][:4] / lr[:4]
    print(f"(urdf + drive, no network, / lr: {np.round(ratio, 2).tolist()})")
    g = r["grey"]
    ok = np.all(g["test"] <= cons + 1e-12)
    print(f"grey vs lr-consistent, every joint: {np.round(g['test'] - cons, 4).tolist()} (target <= 0): "
          f"{'met' if ok else 'MISSED'}; gate per joint {np.round(g['model'].gate, 3).tolist()}")
    model = r["delan + drive"]["model"]
    names_d = model.drive.names(list(model.robot.joint_names))
    coef = dict(zip(names_d, model.drive_parameters))
    signed = [n for n, s in zip(names_d, model.drive.nonnegative(list(model.robot.joint_names))) if s]
    print("DeLaN drive coefficients (softplus-signed ones >= 0: "
          f"{all(coef[n] >= 0 for n in signed)}): " + ", ".join(f"{n}={v:.3g}" for n, v in coef.items()))


if __name__ == "__main__":
    main()
