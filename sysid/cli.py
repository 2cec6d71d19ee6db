"""The ``sysid`` command: thin over the library.

Every user error is a :class:`sysid.SysidError`; the command prints its one line (``error: ...``) on stderr
and exits with status 1, without a traceback.
"""

from __future__ import annotations

import errno
import importlib
import os
import sys
from pathlib import Path
from typing import Annotated, Optional

import rich
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table
from typer.core import TyperGroup

from sysid.errors import SysidError

__all__ = ["app", "main", "UsageLine"]

class UsageLine(SysidError):
    """A command line typer could not parse (``--count abc``), as one line; :func:`main` exits 2 with it."""


#: the click typer runs on: its own copy since typer 0.24 (``typer._click``), the click package before
_CLICK_ERRORS = (getattr(typer.core, "_click", None) or importlib.import_module("click")).exceptions


class _Group(TyperGroup):
    """The command group: a subcommand's usage error becomes one :class:`UsageLine` instead of typer's box."""

    def invoke(self, ctx: object) -> object:
        try:
            return super().invoke(ctx)
        except getattr(_CLICK_ERRORS, "NoArgsIsHelpError", ()):   # a bare subcommand's help is no error
            raise
        except _CLICK_ERRORS.UsageError as exc:
            where = exc.ctx.command_path if exc.ctx is not None else "sysid"
            raise UsageLine(f"{exc.format_message()} (see `{where} --help`)") from None


app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, cls=_Group,
                  help="Identify robot rigid-body dynamics from data and report how physical the result is.")


def _make_console() -> Console:
    """Rich's console on stdout, wide enough off a terminal that no table truncates its numbers.

    Off a terminal (a pipe, a file, a CI log) and without ``COLUMNS`` set, rich would assume 80 columns. The global
    console is the one reconfigured, so the library's progress bars (which print on it) keep their losses too.
    """
    if not rich.get_console().is_terminal and "COLUMNS" not in os.environ:
        rich.reconfigure(width=200)
    return rich.get_console()


console = _make_console()


def _fail(message: str) -> None:
    """``error: <message>`` (:func:`_print_error`) and exit status 1."""
    _print_error(message)
    raise typer.Exit(code=1)


@app.command()
def robots() -> None:
    """List the robots sysid knows by name (any .urdf path works too)."""
    from sysid.robot import BUNDLED, EXAMPLE_ROBOT_DATA

    table = Table("name", "source", "description")
    for entry in list(BUNDLED.values()) + list(EXAMPLE_ROBOT_DATA.values()):
        table.add_row(entry.name, entry.source, entry.description)
    console.print(table)


#: values below this fraction of their group's largest magnitude are printed as 0 (float noise).
_NOISE = 1e-12


def _denoise(x, scale: float | None = None):
    """``x`` with entries below :data:`_NOISE` times ``scale`` (default: ``max |x|``) set to 0."""
    import numpy as np

    x = np.asarray(x, dtype=float)
    s = float(np.max(np.abs(x), initial=0.0)) if scale is None else scale
    return np.where(np.abs(x) < _NOISE * s, 0.0, x)


def _neutral_within_limits(r):
    """The neutral configuration with each bounded 1-coordinate joint moved into its URDF limits, and those moved.

    Returns:
        ``(q (nq,), {joint: position [rad or m]})``.
    """
    import numpy as np

    q = r.neutral()
    lo, hi = r.position_limits
    moved = {}
    for name in r.joint_names:
        j = r.model.joints[r.model.getJointId(name)]
        i = j.idx_q
        if j.nq == 1 and np.isfinite(lo[i]) and np.isfinite(hi[i]) and lo[i] < hi[i] and not lo[i] <= q[i] <= hi[i]:
            q[i] = min(max(q[i], lo[i]), hi[i])
            moved[name] = float(q[i])
    return q, moved


def _inertial_table(r) -> Table:
    """Each moving body as its URDF gives it: mass, centre of mass and the inertia about it, in the joint's frame.

    The joint's frame is its child link's (:mod:`sysid.robot.urdf_export`); a body carrying rigidly attached links
    is their composite (named ``link (+ k attached)``). Noise below 1e-12 of a column group's largest value is 0.
    """
    import numpy as np

    bodies = r.body_inertials()
    c_scale = max((float(np.abs(c).max()) for _, c, _ in bodies), default=0.0)
    i_scale = max((float(np.abs(I).max()) for _, _, I in bodies), default=0.0)
    table = Table(*map(escape, ("joint", "body it moves (links)", "m [kg]", "CoM c [m]", "Ixx", "Ixy", "Iyy", "Ixz",
                                "Iyz", "Izz [kg m^2, about the CoM]")),
                  title=escape("bodies: mass, centre of mass c and the inertia about it, in the axes of the joint's "
                               "frame (its child link's; a URDF <inertial> with rpy != 0 gives them in rotated axes)"))
    for name, links, (m, c, I) in zip(r.joint_names, r.body_links(), bodies):
        body = (links[0] + (f" (+ {len(links) - 1} attached)" if len(links) > 1 else "")) if links else "?"
        inertia = _denoise(I[[0, 0, 1, 0, 1, 2], [0, 1, 1, 2, 2, 2]], i_scale)
        table.add_row(escape(name), escape(body), f"{m:.5g}", np.array2string(_denoise(c, c_scale), precision=4),
                      *(f"{x:.4g}" for x in inertia))
    return table


@app.command()
def inspect(
    robot: Annotated[str, typer.Argument(help="robot name or .urdf path")],
    passive: Annotated[Optional[list[str]], typer.Option(help="declare a joint passive (repeatable)")] = None,
    lock: Annotated[Optional[list[str]], typer.Option(help="lock a joint, JOINT=POSITION (repeatable)")] = None,
) -> None:
    """Show a robot's DoF, joints, limits, actuation and inertial parameters."""
    import numpy as np

    from sysid.robot import load_robot
    from sysid.robot.reduce import parse_lock

    r = load_robot(robot, passive=passive, lock=parse_lock(lock))
    console.print(f"[bold]{escape(r.name)}[/]  ({escape(str(r.urdf_path))})")
    console.print(f"nq = {r.nq}, nv = {r.nv}, nu = {r.nu}   passive: {escape(', '.join(r.passive_joints) or 'none')}")
    joints = Table(*map(escape, ("joint", "type", "lower [rad or m]", "upper [rad or m]", "velocity [rad/s or m/s]",
                                 "effort [N m or N]", "actuated")))
    lo, hi = r.position_limits
    for k, name in enumerate(r.joint_names):
        jid = r.model.getJointId(name)
        iq = r.model.joints[jid].idx_q
        joints.add_row(escape(name), r.model.joints[jid].shortname(), f"{lo[iq]:.4g}", f"{hi[iq]:.4g}",
                       f"{r.velocity_limits[k]:.4g}", f"{r.effort_limits[k]:.4g}",
                       "yes" if name in r.actuated_joints else "no")
    console.print(joints)
    console.print("actuation B (tau = B u):")
    console.print(np.array2string(r.actuation, precision=3))
    console.print(_inertial_table(r))
    q, moved = _neutral_within_limits(r)
    H = r.mass_matrix(q)
    g = r.gravity(q)
    where = "neutral" if not moved else "neutral with " + ", ".join(
        f"{j} at {v:.4g}" for j, v in moved.items()) + " (moved into its URDF limits, which exclude 0)"
    console.print(escape(f"at q = {where}: H [kg m^2, kg m or kg] =\n{np.array2string(_denoise(H), precision=4)}\n"
                         f"g [N m or N] = {np.array2string(_denoise(g), precision=4)}"), highlight=False)
    from sysid.diagnostics.measured import DEGENERATE

    lam, vectors = np.linalg.eigh(H)
    if lam[0] <= DEGENERATE * lam[-1]:   # a URDF's rigid body alone can leave a joint without inertia
        null = vectors[:, 0]
        names = ", ".join(r.joint_names[k] for k in np.flatnonzero(np.abs(null) > 0.1))
        console.print(f"note: H is singular here (smallest eigenvalue {lam[0]:.3g}): no inertia along "
                      f"{escape(names)}; this URDF alone has no forward dynamics there (a rotor inertia, armature, "
                      "would give it one)", highlight=False, soft_wrap=True)


@app.command()
def generate(
    robot: Annotated[str, typer.Argument(help="robot name or .urdf path")],
    out: Annotated[Path, typer.Option("--out", help="output Parquet file")],
    kind: Annotated[Optional[list[str]], typer.Option("--kind", help="trajectory kind (repeatable)")] = None,
    count: Annotated[int, typer.Option(help="trajectories per kind")] = 5,
    rate: Annotated[Optional[float], typer.Option(help="sample rate [Hz]")] = None,
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    noise: Annotated[Optional[str], typer.Option(help="sensor noise 'q_std,tau_std', e.g. '1e-3,0.05'")] = None,
    characters: Annotated[Optional[Path], typer.Option(help="character data file (reacher)")] = None,
    passive: Annotated[Optional[list[str]], typer.Option(help="declare a joint passive (repeatable)")] = None,
    amplitude: Annotated[Optional[float], typer.Option(
        help="Fourier excitation: keep each joint within this fraction (0, 1] of its half-range about the "
             "range's middle (default: the full range)")] = None,
    duration: Annotated[Optional[float], typer.Option(
        help="Fourier excitation: the period of each trajectory [s] (default 10)")] = None,
    overwrite: Annotated[bool, typer.Option(help="replace an existing --out file")] = False,
) -> None:
    """Generate a dataset: characters (reacher), MPC tasks (cartpole), Fourier excitation (other URDFs)."""
    from sysid.data.logs.output import check_output, write_dataset
    from sysid.experiments.defaults import default_dataset, parse_noise
    from sysid.experiments.run_dir import check_writable_folder
    from sysid.robot import load_robot

    check_writable_folder(out)  # first: names too long, unwritable places
    if out.suffix.lower() != ".parquet":
        _fail(f"--out {out}: a dataset is a Parquet file; give a name ending in .parquet")
    check_output(out, (), overwrite)  # a folder, an existing file without --overwrite
    if count < 1:
        _fail(f"--count must be at least 1, got {count}")
    noise_options = parse_noise(noise)
    r = load_robot(robot, passive=passive)
    try:
        ds = default_dataset(r, kinds=kind, count=count, rate=rate, seed=seed, noise=noise_options,
                             characters=characters, progress=True, amplitude=amplitude, duration=duration)
        created = write_dataset(ds, out, overwrite=overwrite)
    except KeyboardInterrupt:
        _interrupted(f"nothing written to {out}")
    made = f" (created the directories {', '.join(map(str, created))})" if created else ""
    console.print(f"wrote {out}{made}: {ds}", highlight=False, soft_wrap=True)


@app.command("import")
def import_(
    robot: Annotated[str, typer.Argument(help="robot name or .urdf path")],
    files: Annotated[Optional[list[Path]], typer.Argument(
        help="log files, one trajectory each: CSV, Parquet, .npz (columns t, q_<joint>, qd_*, qdd_*, tau_* or "
             "i_*), ROS bags or MCAP (sensor_msgs/JointState)")] = None,
    out: Annotated[Path, typer.Option("--out", help=(
        "output dataset (Parquet, a name ending in .parquet); checked before any log is read: never one of the "
        "inputs, and its missing parent directories are created (and reported) when the nearest existing one is "
        "writable"))] = Path(
        "data.parquet"),
    positions: Annotated[Optional[list[Path]], typer.Option(
        "--positions",
        help="file of positions only, one column per joint in order (repeatable, per trajectory)")] = None,
    torques: Annotated[Optional[list[Path]], typer.Option(
        "--torques", help="file of torques only, one column per joint in order (repeatable)")] = None,
    currents: Annotated[Optional[list[Path]], typer.Option(
        "--currents", help="file of motor currents only, one column per joint in order (repeatable)")] = None,
    label: Annotated[Optional[list[str]], typer.Option(
        "--label", help="trajectory kind (repeatable; default: file stem)")] = None,
    columns: Annotated[Optional[str], typer.Option(help="column mapping TARGET=SOURCE,... or a .toml file")] = None,
    drive: Annotated[Optional[Path], typer.Option(
        help="drive file (TOML): reductions, coupling, signs, offsets, gains; or a bundled drive's name "
             "(tx40)")] = None,
    topic: Annotated[Optional[str], typer.Option(help="JointState topic of a bag")] = None,
    rate: Annotated[Optional[float], typer.Option(
        help="sample rate [Hz] of logs without a t column; else the rate to resample to, at most 1.05 x the log's "
             "own (1 / its median stamp step: resampling up only invents samples; to lower the rate after "
             "filtering, --decimate)")] = None,
    cutoff: Annotated[Optional[float], typer.Option(
        help="low-pass cutoff [Hz] (default: from the positions' spectrum)")] = None,
    tau_cutoff: Annotated[Optional[str], typer.Option(
        help="the torque's cutoff [Hz], or 'same' as the positions'")] = None,
    band: Annotated[Optional[float], typer.Option(
        help="the excitation's highest frequency [Hz], for the automatic cutoff")] = None,
    decimate: Annotated[int, typer.Option(help="keep every n-th sample after filtering")] = 1,
    rest: Annotated[str, typer.Option(help="rest segments: keep or trim")] = "keep",
    drop_nonfinite: Annotated[bool, typer.Option("--drop-nonfinite", help="drop samples with NaN/inf values")] = False,
    max_gap: Annotated[Optional[float], typer.Option(
        help="the longest time-stamp gap [s] to interpolate across (default: 10 median steps; 'inf': any)")] = None,
    recorded: Annotated[str, typer.Option(
        help="the log's own velocities/accelerations: check (against the positions' derivatives, then use them) "
             "or ignore (estimate them from the positions)")] = "check",
    lock: Annotated[Optional[list[str]], typer.Option(help="lock a joint, JOINT=POSITION (repeatable)")] = None,
    passive: Annotated[Optional[list[str]], typer.Option(help="declare a joint passive (repeatable)")] = None,
    overwrite: Annotated[bool, typer.Option(help="replace an existing --out file")] = False,
) -> None:
    """Import a robot's measured logs as a dataset (motor side to joint side, filtering, derivatives)."""
    from sysid.data.logs import SignalOptions, check_output, import_inputs, import_logs, write_dataset
    from sysid.robot import load_robot
    from sysid.robot.reduce import parse_lock

    check_output(out, import_inputs(robot, files or [], positions=positions or [], torques=torques or [],
                                    currents=currents or [], columns=columns, drive=drive), overwrite,
                 suffix=".parquet")  # an input, a folder, not .parquet (as generate), existing without --overwrite
    r = load_robot(robot, passive=passive, lock=parse_lock(lock))
    if tau_cutoff not in (None, "same"):
        try:
            tau_cutoff = float(tau_cutoff)
        except ValueError:
            _fail(f"--tau-cutoff {tau_cutoff!r}: expected a number of Hz or 'same'")
    options = SignalOptions(rate=rate, cutoff=cutoff, tau_cutoff=tau_cutoff, band=band, decimate=decimate, rest=rest,
                            drop_nonfinite=drop_nonfinite, max_gap=max_gap, recorded=recorded)
    ds = import_logs(r, files or [], positions=positions or [], torques=torques or [], currents=currents or [],
                     labels=label, columns=columns, drive=drive, topic=topic, options=options)
    for k, tr in enumerate(ds.trajectories()):
        sig = tr.info["signals"]
        rests = ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in sig["rest"]["segments_s"]) or "none"
        res = sig["resample"]
        stamps = (f"stamps: median step {res['step_median'] * 1e3:.4g} ms, largest {res['step_max'] * 1e3:.4g} ms, "
                  f"{res.get('gaps', 0)} step(s) over 1.5 x the median (jitter or dropped samples, interpolated "
                  "across); ")
        console.print(f"trajectory {k} ({tr.kind}): {tr.info['files']}\n"
                      f"  {stamps}{len(tr)} samples at {sig['rate']:.6g} Hz (resampling: {res['method']}, "
                      f"decimated by {sig['decimate']}); cutoff {sig['cutoff_hz']:.4g} Hz ({sig['cutoff']['how']}), "
                      f"torque cutoff {sig['tau_cutoff_hz']:.4g} Hz; rest: {rests} ({sig['rest']['mode']})",
                      highlight=False, soft_wrap=True)
        der = sig["derivatives"]
        for name, e in der.get("mismatch", {}).items():
            worst = max((v for v in e if v is not None), default=None)
            agree = f"within {100 * worst:.2g} % (rms) of" if worst is not None else \
                "not compared with (no joint moves)"
            console.print(f"  recorded {name} used: {agree} the positions' derivatives", highlight=False,
                          soft_wrap=True)
        if der.get("ignored"):
            console.print(f"  recorded {', '.join(der['ignored'])} ignored (--recorded ignore): estimated from the "
                          "positions", highlight=False, soft_wrap=True)
        for note in tr.info.get("notes", []):
            console.print(f"  note: {note}", highlight=False, soft_wrap=True)
        if tr.info.get("ignored_joints"):
            console.print(f"  note: joints the robot does not have, left out: {', '.join(tr.info['ignored_joints'])}",
                          highlight=False, soft_wrap=True)
        beyond = tr.info.get("beyond_limits") or {}
        if beyond:
            console.print("  note: beyond the URDF's position limits: " + ", ".join(
                f"{j} by up to {v:.3g}" for j, v in beyond.items()) + " (rad or m; an offset or the URDF's limits?)",
                highlight=False, soft_wrap=True)
    created = write_dataset(ds, out, overwrite=overwrite)
    made = f" (created the directories {', '.join(map(str, created))})" if created else ""
    console.print(f"wrote {out}{made}: {ds}", highlight=False, soft_wrap=True)


def _interrupted(what: str) -> None:
    """Ctrl-C: raise it on with the one line :func:`main` prints (what was kept); the exit status is 130."""
    raise KeyboardInterrupt(f"interrupted; {what}")


def _identifier_names() -> str:
    """``"one of: delan, ..."``: the registry's names, for ``identify --help`` (no torch import)."""
    from sysid.identifiers.registry import IDENTIFIERS

    return "one of: " + ", ".join(IDENTIFIERS)


_IDENTIFIER_NAMES = _identifier_names()


@app.command()
def identify(
    robot: Annotated[str, typer.Argument(help="robot name or .urdf path")],
    data: Annotated[Optional[Path], typer.Option(
        help="dataset (Parquet from `sysid generate` or `sysid import`; default: generate the robot's default "
             "data)")] = None,
    models: Annotated[Optional[str], typer.Option(
        help="comma-separated identifiers, replacing the default list (default: delan,ffnn,lr; on measured data "
             "lr,lr-consistent); " + _IDENTIFIER_NAMES)] = None,
    epochs: Annotated[Optional[int], typer.Option(help="training epochs of the networks (>= 1)")] = None,
    time_budget: Annotated[Optional[float], typer.Option(
        help="wall-clock seconds of training per network (> 0; stops after the epoch that exceeds it; without "
             "--epochs the budget alone ends training)")] = None,
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    out: Annotated[Optional[Path], typer.Option(help="run directory (default: runs/ROBOT, the robot's name)")] = None,
    test_kind: Annotated[Optional[list[str]], typer.Option("--test-kind", help="held-out kind (repeatable)")] = None,
    characters: Annotated[Optional[Path], typer.Option(help="character data file (reacher)")] = None,
    passive: Annotated[Optional[list[str]], typer.Option(help="declare a joint passive (repeatable)")] = None,
    overwrite: Annotated[bool, typer.Option(
        help="replace the run sysid wrote in --out (other files are kept)")] = False,
    split: Annotated[Optional[str], typer.Option(
        help="held-out part: tail:F (last fraction of each trajectory), traj:F or auto "
             "(measured data's default)")] = None,
    friction: Annotated[Optional[str], typer.Option(
        help="friction of the drive model: none, viscous, coulomb, both (default: both on measured data)")] = None,
    friction_eps: Annotated[Optional[float], typer.Option(
        help="Coulomb smoothing tanh(qd/eps) [rad/s]; 0 for sign(qd) (default 0.01)")] = None,
    offset: Annotated[Optional[bool], typer.Option(
        "--offset/--no-offset", help="a torque offset per joint (default: on for measured data)")] = None,
    rotor_inertia: Annotated[Optional[bool], typer.Option(
        "--rotor-inertia/--no-rotor-inertia",
        help="rotor inertia per motor through the drive's transmission "
             "(default: on when the data's drive has one)")] = None,
    drive: Annotated[Optional[str], typer.Option(
        help="drive file (TOML, or a bundled drive's name: tx40) whose transmission the drive model uses, or 'none' "
             "(default: the dataset's own)")] = None,
    drive_joint: Annotated[Optional[list[str]], typer.Option(
        "--drive-joint", help="give drive terms to these joints only (repeatable)")] = None,
    lock: Annotated[Optional[list[str]], typer.Option(help="lock a joint, JOINT=POSITION (repeatable)")] = None,
    prior: Annotated[Optional[str], typer.Option(
        help="'urdf': the robot's own rigid-body model (its URDF's, e.g. CAD, inertias) as a prior; DeLaN then "
             "learns a correction to it, which can add inertia but not remove it (fully actuated robots); the "
             "consistent linear fit (lr-consistent) is regularized toward the URDF's parameters whether or not "
             "this is given")] = None,
) -> None:
    """Fit every identifier, run the diagnostics, write the report.

    On generated data the models are compared with the exact model; on measured data the URDF is a baseline and the
    models are scored on the measured torques.
    """
    from sysid.experiments.identify import check_identify_options, run_identify
    from sysid.experiments.run_dir import RunDir, check_writable_folder
    from sysid.robot import load_robot
    from sysid.robot.reduce import parse_lock

    check_identify_options(data, epochs, time_budget, seed)
    r = load_robot(robot, passive=passive, lock=parse_lock(lock))
    drive_options = {"friction": friction, "friction_eps": friction_eps, "offset": offset,
                     "rotor_inertia": rotor_inertia, "drive_joints": drive_joint,
                     "drive": _drive_option(drive, r)}
    out = out or Path("runs") / r.name
    check_writable_folder(out)  # names too long, unwritable places: before the lock file beside it
    run = RunDir(out)
    with run.lock():  # before any work, after recovering what a killed run left (run_identify checks again)
        run.check_writable(overwrite)
    before = RunDir(out).manifest()
    try:
        names = [m.strip() for m in models.split(",") if m.strip()] if models is not None else None
        result = run_identify(r, data=data, models=names, epochs=epochs, seed=seed, out=out, test_kinds=test_kind,
                              characters=characters, overwrite=overwrite, progress=True, console=console,
                              split=split, drive_options=drive_options, time_budget=time_budget, prior=prior)
    except KeyboardInterrupt:
        after = RunDir(out).manifest()
        _interrupted(f"nothing written to {out}" if after == before else f"the finished run is kept in {out}")
    _print_summary(result.summary, r)
    for note in result.notes:
        console.print(f"note: {note}", highlight=False, soft_wrap=True)
    console.print(f"report: {result.report}")


def _drive_option(drive: str | None, robot) -> object:
    """``--drive``: None (the dataset's own drive record), ``"none"``, or a drive file read for ``robot``."""
    if drive is None or drive == "none":
        return drive
    from sysid.data import Drive

    return Drive.from_toml(drive, list(robot.joint_names), locked=sorted(robot.locked_joints())).to_meta()


_SUMMARY_COLUMNS = {"rank": "rank", "model": "model", "u_mse": "u MSE", "tau_mse": "tau MSE",
                    "H_frob_rel": "H rel. err", "lambda_min": "min eig H", "pd_violations": "PD viol.",
                    "power_residual": "power resid. (rel.)", "rollout_time_to_threshold": "rollout ok [s]",
                    "reference_rollout_time": "exact's rollout ok [s]"}
_MEASURED_COLUMNS = {"rank": "rank", "model": "model", "rel_rmse_mean": "rel RMSE (mean)", "lambda_min": "min eig H",
                     "pd_violations": "PD viol.", "power_residual": "power resid. (rel.)", "condition_number": "cond"}


def _units(robot) -> str:
    """The units of the summary's MSE and eigenvalue columns for ``robot``'s joints (revolute, prismatic, both)."""
    kinds = set(robot.revolute)
    if kinds == {True}:
        return "MSE in (N m)^2, min eig H in kg m^2"
    if kinds == {False}:
        return "MSE in N^2, min eig H in kg"
    return ("MSE in N^2 for a prismatic joint's force and (N m)^2 for a revolute joint's torque, min eig H of an H "
            "mixing kg and kg m^2")


def _print_summary(summary, robot) -> None:
    """Print the run's summary table.

    Against the exact model; on measured data (``rel_rmse_*`` columns) per joint against the measured torque,
    the URDF's nominal model a baseline row.
    """
    measured = "rel_rmse_mean" in summary.columns
    if measured:
        joints = [c for c in summary.columns if c.startswith("rel_rmse_") and c != "rel_rmse_mean"]
        columns = {**_MEASURED_COLUMNS, **{c: c[len("rel_rmse_"):] for c in joints}}
        title = ("measured data: held-out RMSE / std of the measured torque per joint (no exact model; the URDF "
                 f"is a baseline; {_units(robot).split(', ')[-1]})")
    else:
        columns = _SUMMARY_COLUMNS
        title = (f"models ranked by test u MSE against the exact model ({_units(robot)}; n/a: the model has no "
                 "such quantity)")
    table = Table(*columns.values(), title=title)
    table.columns[list(columns).index("model")].no_wrap = True
    for _, row in summary.iterrows():
        cells = []
        for key in columns:
            v = row.get(key, "n/a")
            cells.append(f"{v:.3g}" if isinstance(v, float) else str(v))
        table.add_row(*cells)
    console.print(table)


@app.command()
def report(run_dir: Annotated[Path, typer.Argument(help="a run directory written by `sysid identify`")]) -> None:
    """(Re)build report.html and the CSV tables of a run directory."""
    from sysid.experiments.identify import report_from_run_dir

    try:
        console.print(f"report: {report_from_run_dir(run_dir)}")
    except KeyboardInterrupt:
        _interrupted(f"the run in {run_dir} is unchanged (each report file is replaced whole)")


@app.command()
def export(
    model_dir: Annotated[Path, typer.Argument(help="a saved model, e.g. RUN_DIR/models/lr-consistent")],
    urdf: Annotated[Path, typer.Option(
        "--urdf", help="the URDF to write (OUT.sysid.toml, OUT.parameters.csv beside it)")],
    overwrite: Annotated[bool, typer.Option(help="replace existing output files")] = False,
) -> None:
    """Write an identified model as a URDF, a sidecar (drive terms, fit) and a table of its parameters."""
    from sysid.data.logs.output import missing_parents
    from sysid.experiments.run_dir import MODELS_DIR, RunDir
    from sysid.identifiers import load_model
    from sysid.identifiers.export import export_model

    if urdf.suffix.lower() != ".urdf":
        _fail(f"--urdf {urdf}: the model is written as a URDF; give a name ending in .urdf")
    model = load_model(model_dir)
    run, in_run = RunDir(model_dir.parent.parent), model_dir.parent.name == MODELS_DIR   # the run it was saved in
    train = run.data_path("train")  # the run directory's training data, if any
    train = train if in_run and train.is_file() else None
    source = run.config().get("urdf") if in_run and run.config_path.is_file() else None
    created = missing_parents(urdf)
    result = export_model(model, urdf, overwrite=overwrite, dataset=train, overwrite_hint="--overwrite",
                          inputs=[("the URDF the run was identified from", source)] if source else [])
    made = f" (created the directories {', '.join(map(str, created))})" if created else ""
    console.print(f"wrote {result.urdf}, {result.sidecar}, {result.parameters}{made}", highlight=False, markup=False)
    for note in result.notes:
        console.print(f"note: {note}", highlight=False, soft_wrap=True, markup=False)


_WRITE_ERRNOS = {errno.EROFS, errno.ENOSPC, errno.EDQUOT, errno.EFBIG}


def _os_error_line(exc: OSError) -> str:
    """One line for an OS error: ``cannot write runs/x: No space left on device``."""
    what = "cannot write" if exc.errno in _WRITE_ERRNOS else "cannot access"
    reason = exc.strerror or str(exc) or type(exc).__name__
    if exc.filename is None:
        return f"{what} a file: {reason}"
    target = f"{exc.filename}" + (f" -> {exc.filename2}" if exc.filename2 is not None else "")
    return f"{what} {target}: {reason}"


def _interrupt_of(exc: BaseException | None) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt behind ``exc`` (typer turns one into ``Exit(130)``), if any."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def main() -> None:
    """Entry point: run the app, turning user errors into one line on stderr.

    Exit status 2 for a command line that does not parse (:class:`UsageLine`: an unknown option, a value of the
    wrong type), 1 for a :class:`SysidError`, an OS error (read-only or full disk, a too long path, a
    missing folder: ``error: cannot write <path>: <reason>``) and running out of memory; 130 for Ctrl-C, with
    one line: the interrupt's own message if it carries one (``interrupted; nothing written to runs/x``), else
    ``interrupted``.
    """
    try:
        try:
            app()
        except SystemExit as exc:  # typer exits 130 on a KeyboardInterrupt, with the interrupt chained
            if exc.code != 130:
                raise
            raise _interrupt_of(exc) or KeyboardInterrupt() from None
    except SysidError as exc:
        _print_error(str(exc))
        sys.exit(2 if isinstance(exc, UsageLine) else 1)
    except OSError as exc:
        _print_error(_os_error_line(exc))
        sys.exit(1)
    except MemoryError as exc:   # numpy's names the size: "Unable to allocate 745. GiB for an array ..."
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else "an allocation failed"
        _print_error(f"out of memory: {detail}; ask for less data (fewer or shorter trajectories, a lower rate)")
        sys.exit(1)
    except KeyboardInterrupt as exc:
        print(str(exc).strip().splitlines()[0] if str(exc).strip() else "interrupted", file=sys.stderr, flush=True)
        sys.exit(130)
    except Exception as exc:  # a Ctrl-C inside a C extension can surface as another error that chains it
        if _interrupt_of(exc) is None:
            raise
        print("interrupted", file=sys.stderr, flush=True)
        sys.exit(130)


def _print_error(message: str) -> None:
    """``error: <message>`` on stderr, the message printed as is (rich markup such as ``[abc]`` escaped)."""
    Console(stderr=True).print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)


if __name__ == "__main__":
    main()
