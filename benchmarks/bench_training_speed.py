"""Training-step cost: a DeLaN step vs a feed-forward step, same width, batch 512, as the joints grow.

One step = forward, loss, backward and Adam update (``zero_grad``, ``backward``, ``step``), through the same
loss functions and optimizer the identifiers train with (float32, fused Adam where available, the identifiers'
default options: DeLaN tanh, FFNN SiLU, both hidden ``[64, 64]``; DeLaN with its per-joint scales on the arms,
as ``scale="auto"`` trains it on their data; the ratio against a ReLU FFNN, the former default whose step is
cheaper, is printed too). Each is warmed up, then timed in runs of
``steps`` steps, DeLaN and FFNN runs interleaved. Prints the best ms/step of each and the ratio DeLaN / FFNN,
taken as the median over runs of the ratio of back-to-back runs: on a shared machine whose speed drifts during
the benchmark, the two best runs can come from different moments (their ratio is printed too, for reference),
while two runs measured back to back see the same machine.

Robots: the reacher (2 joints), the UR5 (6) and the Panda (7), each with random batches of its size. Targets
(issue 13): DeLaN / FFNN <= 2.0 at 2 joints and <= 2.5 at 6-7 joints, on the same number of threads.

DeLaN's network has two ways to its Euler-Lagrange terms (:meth:`sysid.identifiers.delan.net.LagrangianNet.forward`):
the full Jacobian ``dL/dq`` (``jacobian``) and one tangent row plus one reverse pass (``tangent``); by default it
takes the first up to ``LagrangianNet.JACOBIAN_MAX_N`` joints (a scaled network always the second). The ratio is the
default's; the unscaled network on its other path is timed in the same interleaved runs and printed beside it (on
the arms: the full Jacobian, the unscaled network of before the tangent path).

``--kernels`` also counts what one step dispatches (kernels, and views such as slices and transposes, through a
``TorchDispatchMode``), a figure that does not depend on the machine's load.

``--breakdown`` also splits each default step (DeLaN's and the FFNN's, one thread) into its forward pass and loss,
its backward pass and its Adam update (interleaved runs of each prefix of the step), and times the step's matrix
products on their own: every ``mm`` / ``addmm`` of one step recorded with its operands' shapes and strides and
replayed alone (:func:`product_time`), with their multiply-adds, and times both steps on a batch of 8, where
almost nothing is arithmetic. It prints what the rest of DeLaN's step (the elementwise kernels, views, Python and
the autograd engine) would have to cost for the target to hold.

``--loop EPOCHS`` times the training loop around the step instead (one thread; ``steps``, ``runs``, ``--threads``,
``--clock`` and ``--kernels`` do not apply): each robot's DeLaN (its defaults, ``scale="auto"`` on these data;
batch 512) fits a generated excitation dataset (240 trajectories of 5 s at 25 Hz, 30,000 samples,
``sysid.data.generate_excitation``) for ``EPOCHS`` epochs, and the whole loop's time per step (the step plus the
loop's own work: batch gathering, loss bookkeeping, the schedule) is printed beside the bare step of the same model
on a batch of the same data, fits and bare runs alternated (:func:`loop_overhead`). Their ratio minus 1 is the
loop's own cost.

Usage::

    python benchmarks/bench_training_speed.py [steps] [runs] [--robots reacher,ur5,panda] [--threads 1,2]
        [--clock wall|cpu] [--kernels] [--breakdown] [--loop EPOCHS]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import torch

import sysid
from sysid.identifiers import DeLaN, FeedForward
from sysid.identifiers.training import make_adam

BATCH = 512
#: DeLaN step / FFNN step, by number of joints (issue 13)
TARGETS = {2: 2.0, 6: 2.5, 7: 2.5}


def make_step(module: torch.nn.Module, loss_fn, batch: dict[str, torch.Tensor]):
    """One training step of ``module`` (forward, loss, backward, Adam update), as a closure."""
    module.train()
    opt = make_adam(module, 1e-4)

    def step():
        loss, _ = loss_fn(module, batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step


#: aten functions that only make a view (no kernel)
VIEW_OPS = frozenset({"view", "_unsafe_view", "reshape", "_reshape_alias", "slice", "select", "unsqueeze", "squeeze",
                      "t", "transpose", "expand", "permute", "alias", "as_strided", "detach", "split", "unbind"})


def count_dispatches(step) -> dict[str, int]:
    """``{"kernels": ..., "views": ...}`` that one call of ``step`` dispatches to aten."""
    from torch.utils._python_dispatch import TorchDispatchMode

    counts = {"kernels": 0, "views": 0}

    class _Count(TorchDispatchMode):
        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            counts["views" if func.__name__.split(".")[0] in VIEW_OPS else "kernels"] += 1
            return func(*args, **(kwargs or {}))

    with _Count():
        step()
    return counts


def time_steps(steps_by_name: dict, steps: int, runs: int, warmup: int = 20, clock=time.perf_counter):
    """Per name, the best time of one step [ms] over ``runs`` interleaved runs, and the per-run times.

    Each run has ``steps`` steps; run ``r`` of every name is measured back to back, so their ratio sees the same
    machine. ``clock``: ``time.perf_counter`` (wall) or ``time.thread_time`` (this thread's CPU time, which
    leaves out the time the thread waits for a core on a loaded machine).
    """
    for step in steps_by_name.values():
        for _ in range(warmup):
            step()
    per_run: dict[str, list[float]] = {name: [] for name in steps_by_name}
    for _ in range(runs):
        for name, step in steps_by_name.items():
            t0 = clock()
            for _ in range(steps):
                step()
            per_run[name].append((clock() - t0) / steps * 1e3)
    return {name: min(t) for name, t in per_run.items()}, per_run


def measure(robot_name: str, threads: int, steps: int, runs: int, clock=time.perf_counter,
            kernels: bool = False) -> dict:
    """Step times of the default DeLaN and FFNN of ``robot_name`` on ``threads`` threads.

    The best ms/step of each (``best``), their ratio, and the median ratio of back-to-back runs (``paired``).
    """
    robot = sysid.load_robot(robot_name)
    g = torch.Generator().manual_seed(0)
    n = robot.nv
    batch = {k: torch.randn(BATCH, n, generator=g) for k in ("q", "qd", "qdd", "tau", "u")}
    # the identifiers' own untrained models (defaults, float32) and training losses
    # DeLaN as it trains on this robot's data: scale="auto" turns the per-joint scales on for the arms (their
    # joints' torques span three orders of magnitude) and off for the reacher; random batches would turn it off
    scaled = n >= 6
    identifiers = {"delan": DeLaN(robot, scale=scaled), "ffnn": FeedForward(robot),
                   "delan_other": DeLaN(robot, scale=False), "ffnn_relu": FeedForward(robot, activation="relu")}
    models = {name: ident.build_model() for name, ident in identifiers.items()}
    losses = {name: ident.loss(models[name]) for name, ident in identifiers.items()}
    cfg = {name: m.config for name, m in models.items()}
    net = models["delan"].module.net
    method = "jacobian" if n <= net.JACOBIAN_MAX_N and not scaled else "tangent"
    other = models["delan_other"].module.net
    other.JACOBIAN_MAX_N = n if method == "tangent" else n - 1              # this instance takes the other path
    if cfg["delan"]["hidden"] != cfg["ffnn"]["hidden"]:
        raise SystemExit(f"unfair comparison: DeLaN hidden {cfg['delan']['hidden']} vs FFNN {cfg['ffnn']['hidden']}")
    previous = torch.get_num_threads()
    try:
        torch.set_num_threads(threads)
        step_fns = {name: make_step(m.module, losses[name], batch) for name, m in models.items()}
        t, per_run = time_steps(step_fns, steps, runs, clock=clock)
        counts = {name: count_dispatches(step_fns[name]) for name in ("delan", "ffnn")} if kernels else None
    finally:
        torch.set_num_threads(previous)
    return {"n": n, "best": t, "ratio": t["delan"] / t["ffnn"], "cfg": cfg, "method": method,
            "paired": statistics.median(d / f for d, f in zip(per_run["delan"], per_run["ffnn"])),
            "paired_other": statistics.median(d / f for d, f in zip(per_run["delan_other"], per_run["ffnn"])),
            "paired_relu": statistics.median(d / f for d, f in zip(per_run["delan"], per_run["ffnn_relu"])),
            "scaled": scaled, "counts": counts}


#: the batch of :func:`breakdown`'s per-step cost that does not grow with the batch
SMALL_BATCH = 8
#: aten matrix products (the rest of a step is elementwise kernels, reductions, views and Python)
PRODUCT_OPS = frozenset({"mm", "addmm", "addmm_", "bmm", "baddbmm"})


def record_products(step) -> list:
    """The matrix products one call of ``step`` dispatches: ``[(func, args, kwargs), ...]``, operands copied.

    Copies keep each operand's shape and strides (a broadcast operand, stride 0, is copied dense).
    """
    from torch.utils._python_dispatch import TorchDispatchMode

    def copy(x):
        if not isinstance(x, torch.Tensor):
            return x
        if 0 in x.stride() and x.numel() > 1:
            return x.detach().clone()
        y = torch.empty_strided(x.shape, x.stride(), dtype=x.dtype, device=x.device)
        return y.copy_(x.detach())

    calls = []

    class _Record(TorchDispatchMode):
        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            if func.__name__.split(".")[0] in PRODUCT_OPS:
                calls.append((func, [copy(a) for a in args], dict(kwargs or {})))
            return func(*args, **(kwargs or {}))

    with _Record():
        step()
    return calls


def product_time(step, repeats: int = 200, rounds: int = 5) -> dict:
    """The matrix products of one ``step`` replayed alone: ``{"ms": ..., "count": ..., "macs": ...}``.

    Each recorded product (:func:`record_products`) is run ``repeats`` times on its own operands (warm in cache,
    as in the step, where the operands were just written), best of ``rounds``; ``ms`` is their sum for one step,
    ``macs`` their multiply-adds.
    """
    calls = record_products(step)
    total, macs = 0.0, 0
    for func, args, kwargs in calls:
        a, b = [x for x in args if isinstance(x, torch.Tensor)][-2:]
        macs += a.shape[-2] * a.shape[-1] * b.shape[-1] * (a.shape[0] if a.dim() == 3 else 1)
        best = math.inf
        for _ in range(rounds):
            t0 = time.perf_counter()
            for _ in range(repeats):
                func(*args, **kwargs)
            best = min(best, (time.perf_counter() - t0) / repeats)
        total += best
    return {"ms": total * 1e3, "count": len(calls), "macs": macs}


def breakdown(robot_name: str, steps: int, runs: int) -> dict:
    """One thread: the default DeLaN's and FFNN's step split into phases, and their matrix products alone.

    Per model (``"delan"``, ``"ffnn"``): ``forward`` (the loss: features, network, Euler-Lagrange terms),
    ``backward`` and ``update`` (``zero_grad`` and Adam) [ms], each the difference of the best times of the step's
    prefixes (forward; forward and backward; the whole step), all interleaved; ``products``
    (:func:`product_time`); and ``small``, the whole step's best time [ms] on a batch of ``SMALL_BATCH`` samples
    (timed in the same interleaved runs), where the arithmetic is nearly nil: what a step costs whatever its batch
    (dispatching kernels and views, Python, the autograd engine).
    """
    robot = sysid.load_robot(robot_name)
    g = torch.Generator().manual_seed(0)
    n = robot.nv
    batches = {size: {k: torch.randn(size, n, generator=g) for k in ("q", "qd", "qdd", "tau", "u")}
               for size in (BATCH, SMALL_BATCH)}
    identifiers = {"delan": DeLaN(robot, scale=n >= 6), "ffnn": FeedForward(robot)}
    previous = torch.get_num_threads()
    out = {}
    try:
        torch.set_num_threads(1)
        prefixes = {}
        for name, ident in identifiers.items():
            model = ident.build_model()
            module, loss_fn = model.module, ident.loss(model)
            module.train()
            opt = make_adam(module, 1e-4)
            prefixes[(name, "small")] = make_step(module, loss_fn, batches[SMALL_BATCH])
            batch = batches[BATCH]

            def forward(module=module, loss_fn=loss_fn, batch=batch):
                return loss_fn(module, batch)[0]

            def backward(forward=forward, opt=opt):
                loss = forward()
                opt.zero_grad(set_to_none=True)
                loss.backward()

            def full(backward=backward, opt=opt):
                backward()
                opt.step()

            prefixes.update({(name, "forward"): forward, (name, "backward"): backward, (name, "full"): full})
        t, _ = time_steps(prefixes, steps, runs)
        for name in identifiers:
            fwd, fb, full = t[(name, "forward")], t[(name, "backward")], t[(name, "full")]
            out[name] = {"forward": fwd, "backward": fb - fwd, "update": full - fb, "step": full,
                         "products": product_time(prefixes[(name, "full")]), "small": t[(name, "small")]}
    finally:
        torch.set_num_threads(previous)
    return {"n": n, **out}


def loop_overhead(robot_name: str, epochs: int, repeats: int = 3) -> dict:
    """Per step [ms]: DeLaN's whole training loop on generated data, and the bare step of the same model.

    ``repeats`` rounds, each one fit of ``epochs`` epochs (no validation split: every sample trains) and then 5
    runs of 50 bare steps of the fitted model on one batch of the same data, so that the two are measured close
    together; the best of each over the rounds. A loop step is one iteration of the loop (the last batch of an
    epoch is smaller: ``ceil(N / 512)`` steps per epoch).
    """
    from sysid.data import generate_excitation

    robot = sysid.load_robot(robot_name)
    data = generate_excitation(robot, count=240, seed=0, rate=25.0, duration=5.0, amplitude=0.25)
    loop, bare = [], []
    previous = torch.get_num_threads()
    for _ in range(repeats):
        ident = DeLaN(robot, epochs=epochs, batch_size=BATCH, threads=1, seed=0, validation=0.0)
        model = ident.fit(data)
        res = model.train_result
        loop.append(res.seconds / (res.epochs_run * -(-len(data) // BATCH)) * 1e3)
        idx = torch.randperm(len(data), generator=torch.Generator().manual_seed(0))[:BATCH]
        batch = {k: torch.tensor(getattr(data, k), dtype=model.dtype)[idx].contiguous()
                 for k in ident.loss_fields(model)}
        try:
            torch.set_num_threads(1)
            t, _ = time_steps({"bare": make_step(model.module, ident.loss(model), batch)}, 50, 5)
        finally:
            torch.set_num_threads(previous)
        bare.append(t["bare"])
    return {"n": robot.nv, "loop": min(loop), "bare": min(bare), "samples": len(data),
            "scaled": bool(model.config["scale"])}


def print_breakdown(name: str, b: dict) -> None:
    """Print :func:`breakdown`'s phases, and what the rest of DeLaN's step would have to cost for the target."""
    for model in ("delan", "ffnn"):
        r, p = b[model], b[model]["products"]
        print(f"  {name} {model}, one thread: step {r['step']:.3f} ms = forward and loss {r['forward']:.3f} + "
              f"backward {r['backward']:.3f} + update {r['update']:.3f}; its {p['count']} matrix products alone "
              f"{p['ms']:.3f} ms ({p['macs'] / 1e6:.1f} M multiply-adds), the rest {r['step'] - p['ms']:.3f} ms; "
              f"the step on a batch of {SMALL_BATCH} {r['small']:.3f} ms", flush=True)
    target = TARGETS.get(b["n"])
    if target is not None:
        d, f = b["delan"], b["ffnn"]
        allowed = target * f["step"] - d["products"]["ms"]
        rest = d["step"] - d["products"]["ms"]
        gap = f"{1 - allowed / rest:.0%} less" if allowed < rest else "already within it"
        print(f"  {name}: for DeLaN / FFNN <= {target} on these best times, the rest of DeLaN's step (all but its "
              f"products) must fit in {target} x {f['step']:.3f} - {d['products']['ms']:.3f} = {allowed:.3f} ms; "
              f"it takes {rest:.3f} ms ({gap})", flush=True)
        grow_d, grow_f = d["step"] - d["small"], f["step"] - f["small"]
        print(f"  {name}: the step on a batch of {SMALL_BATCH} (almost no arithmetic), DeLaN / FFNN "
              f"{d['small']:.3f} / {f['small']:.3f} = {d['small'] / f['small']:.2f}; what the batch of {BATCH} adds "
              f"to it {grow_d:.3f} / {grow_f:.3f} = {grow_d / grow_f:.2f}; matrix products alone "
              f"{d['products']['ms'] / f['products']['ms']:.2f} (multiply-adds "
              f"{d['products']['macs'] / f['products']['macs']:.2f})", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("steps", type=int, nargs="?", default=50)
    ap.add_argument("runs", type=int, nargs="?", default=31)
    ap.add_argument("--robots", default="reacher,ur5,panda")
    ap.add_argument("--threads", default="1")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="wall time, or the thread's CPU time (steadier on a loaded machine)")
    ap.add_argument("--kernels", action="store_true", help="also count the kernels and views of one step")
    ap.add_argument("--breakdown", action="store_true",
                    help="also split each step into forward, backward and update, and time its matrix products alone")
    ap.add_argument("--loop", type=int, metavar="EPOCHS", default=None,
                    help="time DeLaN's training loop per step (EPOCHS epochs on generated data) against its bare step")
    args = ap.parse_args()
    clock = time.perf_counter if args.clock == "wall" else time.thread_time
    robots, threads = args.robots.split(","), [int(t) for t in args.threads.split(",")]
    env = {k: os.environ.get(k, "unset") for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    if args.loop is not None:
        threads = [1]
        what = f"training loop: {args.loop} epochs, best of 3 fits; bare step: 5 runs x 50 steps after each fit (wall)"
    else:
        what = f"{args.runs} interleaved runs x {args.steps} steps ({args.clock} clock)"
    print(f"batch {BATCH}, float32, identifiers' default options, {what}; "
          f"robots {robots}; torch threads {threads} (torch.set_num_threads; interop "
          f"{torch.get_num_interop_threads()}; " + ", ".join(f"{k}={v}" for k, v in env.items()) + f"); torch "
          f"{torch.__version__}; load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.loop is not None:
        for name in robots:
            r = loop_overhead(name, args.loop)
            print(f"{name} ({r['n']} joints, {r['samples']} samples, DeLaN scaled: {r['scaled']}), one thread: "
                  f"training loop {r['loop']:.3f} ms/step (best of 3 fits of {args.loop} epochs), bare step "
                  f"{r['bare']:.3f} ms/step; ratio loop / bare {r['loop'] / r['bare']:.2f}", flush=True)
        return
    for th in threads:
        for name in robots:
            r = measure(name, th, args.steps, args.runs, clock, args.kernels)
            target = TARGETS.get(r["n"])
            verdict = "" if target is None else f"; target <= {target}: {'met' if r['paired'] <= target else 'NOT met'}"
            c = r["cfg"]
            other = ("jacobian" if r["method"] == "tangent" else "tangent") + ", unscaled"
            print(f"{name} ({r['n']} joints), threads={th}, hidden {c['delan']['hidden']} (DeLaN "
                  f"{c['delan']['activation']}, FFNN {c['ffnn']['activation']}): DeLaN ({r['method']}) "
                  f"{r['best']['delan']:.3f} ms/step   FFNN {r['best']['ffnn']:.3f} ms/step (best runs; their ratio "
                  f"{r['ratio']:.2f})   ratio {r['paired']:.2f} (median of back-to-back runs{verdict}); "
                  f"DeLaN ({other}) {r['best']['delan_other']:.3f} ms/step, ratio {r['paired_other']:.2f}; "
                  f"against a ReLU FFNN ({r['best']['ffnn_relu']:.3f} ms/step, the former default) "
                  f"{r['paired_relu']:.2f}; DeLaN scaled: {r['scaled']}", flush=True)
            if r["counts"]:
                print("  per step: " + ", ".join(f"{k} {c['kernels']} kernels + {c['views']} views"
                                                 for k, c in r["counts"].items()), flush=True)
            if args.breakdown and th == threads[0]:
                print_breakdown(name, breakdown(name, args.steps, args.runs))


if __name__ == "__main__":
    main()
