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
* ``grey`` (``lr-consistent`` plus the gated residual).

Prints per joint the held-out rel RMSE (RMSE / std of the measured test torque) and the training rel RMSE, the
training time of each, and the targets of issue 13: DeLaN with drive terms <= 1.1 x ``lr`` on joints 1-4, grey
<= ``lr-consistent`` on every joint. Torch runs one thread (``OMP_NUM_THREADS=1`` and the identifiers' default
``threads=1``).

    OMP_NUM_THREADS=1 python benchmarks/bench_tx40_networks.py [--cutoff 100] [--decimate 10]
        [--delan-epochs 1000] [--grey-epochs 200] [--seed 0] [--data DIR] [--set KEY=VALUE ...]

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


def run(data: Path = DATA, cutoff: float = 100.0, decimate: int = 10, delan_epochs: int = 1000,
        grey_epochs: int = 200, seed: int = 0, delan_options: dict | None = None) -> dict:
    """Fit every model and score it; returns ``{name: {"test", "train", "seconds", "model"}}``.

    ``delan_options`` go to both DeLaN runs (over their own).
    """
    from sysid.identifiers.registry import make_identifier

    robot, train, test = load(data, cutoff, decimate)
    runs = {"lr": ("lr", {}), "lr-consistent": ("lr-consistent", {}),
            "delan (no drive)": ("delan", {**NO_DRIVE, "epochs": delan_epochs, "seed": seed, **(delan_options or {})}),
            "delan + drive": ("delan", {"epochs": delan_epochs, "seed": seed, **(delan_options or {})}),
            "grey": ("grey", {"epochs": grey_epochs, "seed": seed})}
    out: dict = {"samples": (len(train), len(test))}
    for label, (name, options) in runs.items():
        t0 = time.perf_counter()
        model = make_identifier(name, robot, **options).fit(train)
        seconds = time.perf_counter() - t0
        out[label] = {"model": model, "seconds": seconds, "options": options,
                      "test": rel_rmse(model.predict(test.q, test.qd, test.qdd).tau, test.tau),
                      "train": rel_rmse(model.predict(train.q, train.qd, train.qdd).tau, train.tau)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--cutoff", type=float, default=100.0)
    ap.add_argument("--decimate", type=int, default=10)
    ap.add_argument("--delan-epochs", type=int, default=1000)
    ap.add_argument("--grey-epochs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a DeLaN option (JSON value) for both DeLaN runs, e.g. invariant=true; repeatable")
    args = ap.parse_args()
    import torch
    torch.set_num_threads(1)
    from bench_delan_arms import parse_sets
    r = run(args.data, args.cutoff, args.decimate, args.delan_epochs, args.grey_epochs, args.seed,
            parse_sets(args.set))
    print(f"TX40 log: cutoff {args.cutoff:g} Hz (torque the same), decimate {args.decimate}; train {r['samples'][0]}, "
          f"test {r['samples'][1]} samples; torch threads {torch.get_num_threads()} "
          f"(OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS')}), training threads 1 (identifier default)")
    names = [k for k in r if k != "samples"]
    for part in ("test", "train"):
        print(f"{'held-out' if part == 'test' else 'training'} rel RMSE per joint:")
        print(f"  {'model':<18}" + "".join(f"{'j' + str(k + 1):>7}" for k in range(6)) + "   seconds  options")
        for name in names:
            e = r[name]
            print(f"  {name:<18}" + "".join(f"{v:7.3f}" for v in e[part]) + f"  {e['seconds']:8.1f}  {e['options']}")
    lr, cons = r["lr"]["test"], r["lr-consistent"]["test"]
    d = r["delan + drive"]["test"]
    ratio = d[:4] / lr[:4]
    print(f"DeLaN + drive / lr, joints 1-4: {np.round(ratio, 2).tolist()} (target <= {DELAN_RATIO}): "
          f"{'met' if np.all(ratio <= DELAN_RATIO) else 'MISSED'}; without drive terms: "
          f"{np.round(r['delan (no drive)']['test'][:4] / lr[:4], 2).tolist()}")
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
