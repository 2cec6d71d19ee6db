"""DeLaN on 6- and 7-joint arms: held-out torque error within a wall-clock training budget, FFNN as baseline.

Protocol (issue 13, "DeLaN for real arms"):

* robots: ``sysid.load_robot("ur5")`` (6 revolute joints) and ``sysid.load_robot("panda")`` (7, fingers locked);
* data: sysid's own generator, ``sysid.data.generate_excitation`` (what ``sysid generate`` writes): finite
  Fourier series of 5 harmonics, one period per trajectory, scaled to the joint, velocity and effort limits,
  exact RNEA labels; training: 3 trajectories of 20 s at 200 Hz (seed 0, 12,000 samples); held-out test:
  1 trajectory of 20 s at 200 Hz drawn with seed 1 (other coefficients, 4,000 samples);
* working-range protocol (``--amplitude A``, optionally ``--center``): the same, with every trajectory kept
  within ``centre +- A * half-range`` of each joint (``generate_excitation(..., amplitude=A, center=...)``,
  default centre the middle of each range), as a real excitation experiment about a working posture;
* training: each identifier with its defaults (unless ``--set``), ``time_budget=BUDGET`` seconds and
  ``epochs`` large enough that the budget ends training (``--epochs``);
* scores: per joint ``RMSE_j / std_j`` of the predicted torque against the exact one on the test trajectory
  (``std_j`` of the test torque), the maximum over the joints; the same on the training data (against the
  training torque's std); the minimum over the test states of the smallest eigenvalue of DeLaN's ``H(q)`` (and of
  the arm's own); DeLaN's forward model ``qdd = H^-1 (B u - c - g)`` scored the same way against the test ``qdd``
  (the FFNN has no forward model).
* baseline, measured in the same run: the feed-forward net (``FeedForward``, its defaults) trained for the
  same budget; the ratio printed is DeLaN's max rel RMSE over the FFNN's.

Targets: DeLaN held-out max rel RMSE <= 0.03 within 120 s, <= the FFNN's, H positive definite on every test
state. Threads: torch 1 thread (``torch.set_num_threads(1)``, the identifiers' default ``threads=1``) and
``OMP_NUM_THREADS=1`` set before torch is imported. Wall times depend on the machine's load, which is printed.

    python benchmarks/bench_delan_arms.py --robot both --budget 120
    python benchmarks/bench_delan_arms.py --robot ur5 --budget 30 --no-ffnn --set lr=1e-2 --set hidden=[128,128]
    python benchmarks/bench_delan_arms.py --robot both --budget 120 --amplitude 0.25
    python benchmarks/bench_delan_arms.py --robot both --budget 120 --set invariant=true --ffnn-set invariant=true
    python benchmarks/bench_delan_arms.py --robot ur5 --budget 120 --amplitude 0.25 --count 240 --duration 5 \
        --rate 25 --test-rate 200 --test-count 4 --seed 0 --set invariant=true --ffnn-set invariant=true
    python benchmarks/bench_delan_arms.py --robot panda --budget 120 --amplitude 0.25 --count 960 --duration 5 \
        --rate 6.25 --test-rate 200 --test-count 4 --seed 0 --set invariant=true --ffnn-set invariant=true

(the fourth: both networks without the base joint's position, cyclic on both arms: a symmetry prior,
``sysid.robot.invariant_coordinates``); the fifth is the dynamic working-range protocol of
``benchmarks/results/delan_arms.md``: 240 trajectories of 5 s (the full-range protocol's joint speeds within a
quarter of the range) at 25 Hz, held out 4 of seed 1 at 200 Hz; the last, the protocol of the targets, is the
same with about the same samples (29,760) spread over 960 trajectories at 6.25 Hz ("More trajectories, fewer samples
each" in that page). ``--data-seed S`` draws other training trajectories (the held-out ones stay seed 1).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

import sysid  # noqa: E402
from sysid.data import generate_excitation  # noqa: E402
from sysid.identifiers import DeLaN, FeedForward  # noqa: E402

TARGET = 0.03


#: seed of the held-out trajectories (the training ones take ``data_seed``, any other value)
TEST_SEED = 1


def make_data(robot, count: int, duration: float, rate: float, harmonics: int, amplitude: float | None = None,
              center=None, test_rate: float | None = None, test_count: int = 1, data_seed: int = 0):
    """``(train, test)``: ``count`` trajectories of ``data_seed``, ``test_count`` of :data:`TEST_SEED`.

    Both in the working range if given. The test trajectories are sampled at ``test_rate`` [Hz] (default
    ``rate``): the same curves, more samples.

    Raises:
        ValueError: ``data_seed`` equal to :data:`TEST_SEED` (the test curves would be training curves).
    """
    if int(data_seed) == TEST_SEED:
        raise ValueError(f"data_seed {data_seed} is the held-out trajectories' seed; choose another")
    opts = {"duration": duration, "harmonics": harmonics, "amplitude": amplitude, "center": center}
    train = generate_excitation(robot, count=count, seed=int(data_seed), rate=rate, **opts)
    test = generate_excitation(robot, count=test_count, seed=TEST_SEED, rate=test_rate or rate, **opts)
    return train, test


def rel_error(tau: np.ndarray, data, field: str = "tau") -> np.ndarray:
    """``(nv,)`` per-joint RMSE of ``tau`` ``(N, nv)`` against ``data``'s ``field`` (default: torque), over its std."""
    ref = getattr(data, field)
    return np.sqrt(np.mean((tau - ref) ** 2, axis=0)) / ref.std(axis=0)


def rel_rmse(model, data) -> np.ndarray:
    """``(nv,)`` :func:`rel_error` of ``model``'s predicted torque on ``data``."""
    return rel_error(model.predict(data.q, data.qd, data.qdd).tau, data)


def parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def parse_sets(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        out[key.strip()] = parse_value(value.strip())
    return out


def run_one(cls, robot, train, test, budget: float, epochs: int, options: dict) -> dict:
    ident = cls(robot, time_budget=budget, epochs=epochs, **options)
    t0 = time.perf_counter()
    model = ident.fit(train)
    wall = time.perf_counter() - t0
    res = model.train_result
    out = {"test_rel": rel_rmse(model, test), "train_rel": rel_rmse(model, train), "wall": wall,
           "train_seconds": res.seconds, "epochs_run": res.epochs_run}
    if model.has("mass_matrix"):
        H = model.mass_matrix(test.q)
        out["H_min_eig"] = float(np.linalg.eigvalsh(H)[:, 0].min())
        out["H_min_eig_true"] = float(np.linalg.eigvalsh(robot.mass_matrix(test.q))[:, 0].min())
    if model.has("forward_dynamics"):
        out["forward_rel"] = forward_rel_error(model, test)
    return out


def forward_rel_error(model, data) -> np.ndarray:
    """``(nv,)`` per-joint RMSE of the forward model's ``qdd(q, qd, u)`` on ``data``, over the std of its ``qdd``.

    ``qdd = H^-1 (B u - c - g)``: a torque error ``e`` becomes ``H^-1 e``, amplified up to ``1 / lambda_min(H)``.
    """
    return rel_error(model.forward_dynamics(data.q, data.qd, data.u), data, "qdd")


def step_cost(names: list[str], variants: dict[str, dict], rounds: int = 5, steps: int = 20,
              batch: int = 512) -> None:
    """Median seconds per training step (loss, backward, Adam) of each variant, rounds interleaved."""
    from sysid.identifiers.registry import make_identifier
    from sysid.identifiers.training import make_adam

    for name in names:
        robot = sysid.load_robot(name)
        data = generate_excitation(robot, count=1, duration=batch / 50.0, rate=50.0, seed=0)
        runs = {}
        for label, (ident_name, opts) in variants.items():
            ident = make_identifier(ident_name, robot, **opts)
            ident._dataset = data if hasattr(ident, "_dataset") else None
            model = ident.build_model()
            if hasattr(ident, "_dataset"):
                ident._dataset = None
            fields = ident.loss_fields(model)
            b = {k: torch.tensor(getattr(data, k)[:batch], dtype=model.dtype) for k in fields}
            ident.prepare(model, data, b)
            runs[label] = (model.module, ident.loss(model), make_adam(model.module, 1e-3), b)
        times: dict[str, list[float]] = {k: [] for k in runs}
        for _ in range(rounds):
            for label, (module, loss_fn, opt, b) in runs.items():
                t0 = time.perf_counter()
                for _ in range(steps):
                    loss = loss_fn(module, b)[0]
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
                times[label].append((time.perf_counter() - t0) / steps)
        med = {k: float(np.median(v)) for k, v in times.items()}
        base = med.get("ffnn")
        print(f"{name} ({robot.nv} joints), batch {batch}, median of {rounds} interleaved rounds of {steps} steps, "
              f"load {os.getloadavg()[0]:.2f}: " + ", ".join(
                  f"{k} {1e3 * v:.2f} ms" + (f" ({v / base:.2f}x ffnn)" if base and k != "ffnn" else "")
                  for k, v in med.items()), flush=True)


def fmt(v: np.ndarray) -> str:
    return " ".join(f"{x:.4f}" for x in v)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", choices=("ur5", "panda", "both"), default="both")
    parser.add_argument("--budget", type=float, default=120.0, help="training seconds per identifier")
    parser.add_argument("--epochs", type=int, default=1_000_000, help="epoch cap (default: the budget decides)")
    parser.add_argument("--count", type=int, default=3, help="training trajectories")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds per trajectory")
    parser.add_argument("--rate", type=float, default=200.0, help="sample rate [Hz]")
    parser.add_argument("--test-rate", type=float, default=None,
                        help="the test trajectories' sample rate [Hz] (default: --rate)")
    parser.add_argument("--test-count", type=int, default=1, help=f"test trajectories (seed {TEST_SEED})")
    parser.add_argument("--harmonics", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0, help="training seed of both networks")
    parser.add_argument("--data-seed", type=int, default=0,
                        help=f"seed of the training trajectories (not {TEST_SEED}, the held-out ones' seed)")
    parser.add_argument("--amplitude", type=float, default=None,
                        help="working range: fraction of each joint's half-range in (0, 1] (default: full range)")
    parser.add_argument("--center", default=None,
                        help="working range centre: 'mid' (default) or a JSON list of joint positions")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a DeLaN option (JSON value), e.g. lr=1e-2, hidden=[128,128]; repeatable")
    parser.add_argument("--ffnn-set", action="append", default=[], metavar="KEY=VALUE",
                        help="a FeedForward option (JSON value); repeatable")
    parser.add_argument("--no-ffnn", action="store_true", help="skip the FFNN baseline")
    parser.add_argument("--json", help="append one JSON line per robot to this file")
    parser.add_argument("--tag", default="", help="a label stored in the JSON line")
    parser.add_argument("--step-cost", action="store_true",
                        help="only measure the training step's cost: DeLaN unscaled, scaled, FFNN at 2, 6, 7 joints")
    args = parser.parse_args()
    if args.data_seed == TEST_SEED:
        parser.error(f"--data-seed {TEST_SEED} is the held-out trajectories' seed; choose another")

    torch.set_num_threads(1)
    if args.step_cost:
        print(f"threads: torch {torch.get_num_threads()}, OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}")
        step_cost(["reacher", "ur5", "panda"], {"delan": ("delan", {"scale": False}),
                                                "delan-scaled": ("delan", {"scale": True}),
                                                "ffnn": ("ffnn", {})})
        return
    delan_opts = {"seed": args.seed, **parse_sets(args.set)}
    ffnn_opts = {"seed": args.seed, **parse_sets(args.ffnn_set)}
    robots = ["ur5", "panda"] if args.robot == "both" else [args.robot]
    print(f"threads: torch {torch.get_num_threads()}, OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}; "
          f"load average at start {' '.join(f'{x:.2f}' for x in os.getloadavg())}; budget {args.budget:g} s; "
          f"DeLaN options {delan_opts}; FFNN options {ffnn_opts}", flush=True)
    for name in robots:
        robot = sysid.load_robot(name)
        t0 = time.perf_counter()
        center = None if args.center in (None, "mid") else parse_value(args.center)
        train, test = make_data(robot, args.count, args.duration, args.rate, args.harmonics, args.amplitude, center,
                                args.test_rate, args.test_count, args.data_seed)
        span = np.ptp(np.concatenate([train.q, test.q]), axis=0)
        print(f"\n{name}: {robot.nv} joints; train {len(train)} samples ({args.count} x {args.duration:g} s at "
              f"{args.rate:g} Hz, {args.harmonics} harmonics, seed {args.data_seed}), test {len(test)} samples "
              f"({args.test_count} trajectories, seed {TEST_SEED}); "
              f"amplitude {args.amplitude}, centre {args.center or 'mid'}; position span per joint "
              f"{' '.join(f'{x:.2f}' for x in span)} rad; data {time.perf_counter() - t0:.1f} s", flush=True)
        d = run_one(DeLaN, robot, train, test, args.budget, args.epochs, delan_opts)
        print(f"  delan: epochs {d['epochs_run']}, train {d['train_seconds']:.1f} s (fit {d['wall']:.1f} s), "
              f"load {os.getloadavg()[0]:.2f}", flush=True)
        print(f"    held-out rel RMSE per joint {fmt(d['test_rel'])}  max {d['test_rel'].max():.4f}")
        print(f"    training rel RMSE per joint {fmt(d['train_rel'])}  max {d['train_rel'].max():.4f}")
        print(f"    H min eigenvalue over the test states {d['H_min_eig']:.3e} "
              f"({'positive definite' if d['H_min_eig'] > 0 else 'NOT positive definite'}; the arm's own "
              f"{d['H_min_eig_true']:.3e})")
        print(f"    forward model qdd(q, qd, u), held-out rel RMSE per joint {fmt(d['forward_rel'])}  "
              f"max {d['forward_rel'].max():.4f}")
        line = {"robot": name, "tag": args.tag, "budget": args.budget, "delan_options": delan_opts,
                "amplitude": args.amplitude, "center": args.center, "count": args.count, "rate": args.rate,
                "test_rate": args.test_rate or args.rate,
                "duration": args.duration, "test_count": args.test_count, "data_seed": args.data_seed,
                "delan": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in d.items()},
                "load": os.getloadavg()[0]}
        verdict = f"target {TARGET}: {'met' if d['test_rel'].max() <= TARGET else 'missed'}"
        if not args.no_ffnn:
            f = run_one(FeedForward, robot, train, test, args.budget, args.epochs, ffnn_opts)
            print(f"  ffnn: epochs {f['epochs_run']}, train {f['train_seconds']:.1f} s (fit {f['wall']:.1f} s), "
                  f"load {os.getloadavg()[0]:.2f}")
            print(f"    held-out rel RMSE per joint {fmt(f['test_rel'])}  max {f['test_rel'].max():.4f}")
            print(f"    training rel RMSE per joint {fmt(f['train_rel'])}  max {f['train_rel'].max():.4f}")
            ratio = d["test_rel"].max() / f["test_rel"].max()
            verdict += f"; DeLaN / FFNN held-out max rel RMSE = {ratio:.3f} ({'<=' if ratio <= 1 else '>'} 1)"
            line["ffnn"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in f.items()}
            line["ffnn_options"] = ffnn_opts
        print(f"  {verdict}", flush=True)
        if args.json:
            with open(args.json, "a") as fh:
                fh.write(json.dumps(line) + "\n")


if __name__ == "__main__":
    main()
