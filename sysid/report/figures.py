"""Figures of the report: matplotlib :class:`~matplotlib.figure.Figure` objects, rendered with Agg.

Every function returns a new figure and touches no global pyplot state and no file. The torque and split
figures evaluate the models on one test trajectory; the others draw the diagnostics' tables
(:func:`sysid.diagnostics.run_all`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sysid.diagnostics import DEFAULT_THRESHOLD, REFERENCE_LABEL, SPLIT_TERMS, split_terms

__all__ = ["torque_figure", "split_figure", "eigenvalue_figure", "energy_figure", "rollout_figure",
           "residual_figure", "residual_spectrum_figure", "recorded_cutoff", "make_figures", "make_measured_figures",
           "new_figure", "plain_text", "SPECTRUM_CUTOFFS"]

_TRUTH = dict(color="black", lw=2.0, alpha=0.6, label="truth")
_FLOOR = 1e-16  # log-scale floor for exactly-zero errors


def plain_text(text: Any) -> str:
    r"""``text`` as matplotlib draws it literally.

    ``$`` escaped (no mathtext, so a joint named ``$\frac{$`` cannot crash the figure) and a leading ``_`` protected
    (a legend would hide such a label).
    """
    text = str(text).replace("$", r"\$")
    return "\u200b" + text if text.startswith("_") else text


def _names(names: Sequence[Any]) -> str:
    return ", ".join(plain_text(n) for n in names)


def new_figure(nrows: int = 1, ncols: int = 1, width: float = 4.0, height: float = 2.6) -> tuple[Figure, np.ndarray]:
    """A figure on an Agg canvas with an ``(nrows, ncols)`` array of axes."""
    fig = Figure(figsize=(width * ncols, height * nrows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_2d(np.asarray(fig.subplots(nrows, ncols, squeeze=False)))
    return fig, axes


def _colors(names: Sequence[str]) -> dict[str, Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return {n: cmap(i % 10) for i, n in enumerate(names)}


def _trajectory(dataset: Any, traj: int | None) -> tuple[int, np.ndarray]:
    ids = dataset.trajectory_ids
    tid = ids[0] if traj is None else traj
    return tid, np.flatnonzero(dataset.traj == tid)


def torque_figure(models: Sequence[Any], dataset: Any, robot: Any, traj: int | None = None,
                  truth_label: str = "truth", max_points: int | None = None) -> Figure:
    """Predicted vs recorded actuator inputs ``u`` per actuated joint on one trajectory, models overlaid.

    Args:
        models: fitted models (each drawn in its colour; a model whose prediction fails is left out).
        dataset: the test dataset.
        robot: the exact robot (joint names).
        traj: trajectory id (default: the first).
        truth_label: legend of the recorded inputs ("truth" for simulated data, "measured" for a log).
        max_points: draw at most this many evenly spaced samples (None: all).
    """
    tid, idx = _trajectory(dataset, traj)
    if max_points is not None:
        idx = idx[:: max(1, int(np.ceil(len(idx) / max_points)))]
    t = dataset.t[idx]
    u = dataset.u[idx]
    names = list(robot.actuated_joints)
    fig, axes = new_figure(len(names), 1, width=8.0, height=2.4)
    colors = _colors([m.name for m in models])
    preds = {}
    for m in models:
        try:
            preds[m.name] = np.asarray(m.predict(dataset.q[idx], dataset.qd[idx], dataset.qdd[idx]).u, dtype=float)
        except Exception:  # a model that cannot predict is simply not drawn
            continue
    for j, name in enumerate(names):
        ax = axes[j, 0]
        ax.plot(t, u[:, j], **{**_TRUTH, "label": truth_label})
        for mname, p in preds.items():
            ax.plot(t, p[:, j], color=colors[mname], lw=1.2, label=plain_text(mname))
        ax.set_ylabel(f"u[{plain_text(name)}]")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7, ncol=min(4, len(preds) + 1), loc="upper right")
    kind = plain_text(dataset.frame["kind"].iloc[idx[0]])
    fig.suptitle(f"Predicted vs recorded actuator inputs (test trajectory {tid}, kind {kind})")
    return fig


def split_figure(models: Sequence[Any], dataset: Any, robot: Any, traj: int | None = None) -> Figure:
    """The ``H q̈``, ``c`` and ``g`` terms of each model vs the exact ones, per joint, on one trajectory.

    Rows are the terms, columns the joints. Models without a term are listed in the row's title.
    """
    tid, idx = _trajectory(dataset, traj)
    t = dataset.t[idx]
    q, qd, qdd = dataset.q[idx], dataset.qd[idx], dataset.qdd[idx]
    exact = split_terms(robot, q, qd, qdd)
    mine = {m.name: split_terms(m, q, qd, qdd) for m in models}
    colors = _colors([m.name for m in models])
    fig, axes = new_figure(3, robot.nv, width=3.6, height=2.2)
    for r, term in enumerate(SPLIT_TERMS):
        missing = [n for n, d in mine.items() if d[term][0] is None]
        for j, joint in enumerate(robot.joint_names):
            ax = axes[r, j]
            ax.plot(t, exact[term][0][:, j], **_TRUTH)
            for n, d in mine.items():
                val = d[term][0]
                if val is not None and val.shape == exact[term][0].shape:
                    ax.plot(t, val[:, j], color=colors[n], lw=1.1, label=plain_text(n))
            title = f"{SPLIT_TERMS[term].split(' =')[0]} — {plain_text(joint)}"
            if missing and j == 0:
                title += f"\n(n/a: {_names(missing)})"
            ax.set_title(title, fontsize=8)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
    for j in range(robot.nv):
        axes[-1, j].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"Force split vs the exact terms (test trajectory {tid})")
    return fig


def eigenvalue_figure(eigenvalues: pd.DataFrame) -> Figure:
    """Histograms of ``λ_min(Ĥ)`` per model, on the data and across the joint limits (the sets the table has).

    The line marks 0.
    """
    sets = [w for w in ("data", "limits") if (eigenvalues["where"] == w).any()] or ["data", "limits"]
    fig, axes = new_figure(1, len(sets), width=4.6, height=3.0)
    names = list(dict.fromkeys(eigenvalues["model"]))
    colors = _colors(names)
    for k, where in enumerate(sets):
        ax = axes[0, k]
        sub = eigenvalues[(eigenvalues["where"] == where)]
        ok = sub[sub["status"] == "ok"]
        na = [n for n in names if n not in set(ok["model"])]
        for n, g in ok.groupby("model", sort=False):
            vals = g["lambda_min"].to_numpy(dtype=float)
            vals = vals[np.isfinite(vals)]
            if len(vals):
                ax.hist(vals, bins=40, histtype="step", lw=1.5, color=colors[n], label=plain_text(n))
        ax.axvline(0.0, color="red", lw=1.0, ls="--")
        ax.set_xlabel("λ_min(Ĥ)")
        ax.set_ylabel("positions")
        ax.set_title(f"{where}" + (f" (n/a: {_names(na)})" if na else ""), fontsize=9)
        ax.grid(alpha=0.3)
        if len(ok):
            ax.legend(fontsize=7)
    fig.suptitle("Smallest eigenvalue of the inertia matrix")
    return fig


def energy_figure(tables: dict[str, pd.DataFrame]) -> Figure:
    """The power balance: the residual on the first test trajectory, and its RMS and the energy drift per model.

    Left: the power-balance residual ``dÊ/dt − q̇ᵀτ`` on the first test trajectory, with ``q̇ᵀτ`` for scale;
    right: the normalized RMS residual and, where the tables have it (``"energy_drift"``: simulated data, not
    measured ones), the free-rollout energy drift per model (log scale).
    """
    fig, axes = new_figure(1, 2, width=5.0, height=3.2)
    series = tables.get("power_series", pd.DataFrame(columns=["model", "traj", "t", "power", "residual", "status"]))
    ok = series[series["status"] == "ok"]
    names = list(dict.fromkeys(series["model"]))
    colors = _colors(names)
    ax = axes[0, 0]
    if len(ok):
        tid = ok["traj"].iloc[0]
        first = ok[ok["traj"] == tid]
        ref = first[first["model"] == first["model"].iloc[0]]
        ref = ref[ref["method"] == ref["method"].iloc[0]]
        ax.plot(ref["t"], ref["power"], **{**_TRUTH, "label": "q̇ᵀτ"})
        for n, g in first.groupby("model", sort=False):
            g = g[g["method"] == g["method"].iloc[0]]  # the headline method of each model
            ax.plot(g["t"], g["residual"], color=colors[n], lw=1.1,
                    label=plain_text(f"{n}: residual ({g['method'].iloc[0]})"))
        ax.set_title(f"power balance, test trajectory {tid}", fontsize=9)
        ax.legend(fontsize=7)
    else:
        ax.set_title("power balance: not available for any model", fontsize=9)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[W]")
    ax.grid(alpha=0.3)
    ax = axes[0, 1]
    power = tables.get("power")
    drift = tables.get("energy_drift")
    labels, p_vals, d_vals = [], [], []
    for n in names:
        labels.append(n)
        pv = power[(power["model"] == n) & (power["status"] == "ok")]["normalized"] if power is not None else []
        dv = drift[(drift["model"] == n) & (drift["status"] == "ok")]["drift_max_rel"] if drift is not None else []
        pv = pv[np.isfinite(pv)] if len(pv) else pv
        p_vals.append(float(pv.iloc[0]) if len(pv) else np.nan)  # the headline (first) method
        d_vals.append(float(np.nanmax(dv)) if len(dv) and np.isfinite(dv).any() else np.nan)
    x = np.arange(len(labels))
    pv = np.maximum(np.nan_to_num(np.array(p_vals), nan=0.0), _FLOOR)
    dv = np.maximum(np.nan_to_num(np.array(d_vals), nan=0.0), _FLOOR)
    shift, width = (0.2, 0.4) if drift is not None else (0.0, 0.6)  # no drift computed (measured data): no bar
    ax.bar(x - shift, np.where(np.isnan(p_vals), 0.0, pv), width=width, label="power residual / RMS(q̇ᵀτ)")
    if drift is not None:
        ax.bar(x + shift, np.where(np.isnan(d_vals), 0.0, dv), width=width, label="free-rollout drift (max, rel.)")
    for i, (a, b) in enumerate(zip(p_vals, d_vals)):
        if np.isnan(a) and np.isnan(b):
            ax.text(i, _FLOOR * 10, "n/a", ha="center", fontsize=8)
    ax.set_yscale("log")
    ax.set_ylim(bottom=_FLOOR)
    ax.set_xticks(x, [plain_text(n) for n in labels], rotation=20, fontsize=8)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    ax.set_title("energy consistency (lower is better)", fontsize=9)
    fig.suptitle("Energy")
    return fig


def rollout_figure(rollout: pd.DataFrame, threshold: float = DEFAULT_THRESHOLD) -> Figure:
    """Position error over time of the input-driven rollouts, one line per (model, trajectory), log scale."""
    fig, axes = new_figure(1, 1, width=8.0, height=3.4)
    ax = axes[0, 0]
    names = list(dict.fromkeys(rollout["model"]))
    colors = _colors(names)
    na = []
    for n in names:
        g = rollout[rollout["model"] == n]
        if g["t"].isna().all():
            na.append(n)
            continue
        style = (dict(color="black", ls="--", lw=0.9, alpha=0.7) if n == REFERENCE_LABEL
                 else dict(color=colors[n], lw=1.0, alpha=0.8))
        for k, (_tid, gt) in enumerate(g.groupby("traj", sort=False)):
            e = np.maximum(gt["error"].to_numpy(dtype=float), _FLOOR)
            ax.plot(gt["t"], e, label=plain_text(n) if k == 0 else None, **style)
            if gt["status"].iloc[0] == "diverged":
                last = np.flatnonzero(np.isfinite(e))
                if len(last):
                    ax.plot(gt["t"].iloc[last[-1]], e[last[-1]], "x", color=style["color"])
    ax.axhline(threshold, color="red", ls="--", lw=1.0, label=f"threshold {threshold:g}")
    ax.set_yscale("log")
    ax.set_xlabel("t [s] from the trajectory's start")
    ax.set_ylabel("‖q̂ − q‖ [rad or m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title("Rollouts driven by the recorded inputs" + (f" (no forward model: {_names(na)})" if na else ""),
                 fontsize=9)
    return fig


def make_figures(models: Sequence[Any], dataset: Any, robot: Any, tables: dict[str, pd.DataFrame],
                 threshold: float = DEFAULT_THRESHOLD) -> dict[str, Figure]:
    """All the report's figures: ``{"torques", "split", "eigenvalues", "energy", "rollouts"}``.

    Args:
        models: the fitted models.
        dataset: the test dataset.
        robot: the exact robot.
        tables: :func:`sysid.diagnostics.run_all`'s tables (those missing are skipped).
        threshold: the rollout threshold drawn in the rollout figure.
    """
    figs = {"torques": torque_figure(models, dataset, robot), "split": split_figure(models, dataset, robot)}
    if "eigenvalues" in tables:
        figs["eigenvalues"] = eigenvalue_figure(tables["eigenvalues"])
    if "power_series" in tables:
        figs["energy"] = energy_figure(tables)
    if "rollout" in tables:
        figs["rollouts"] = rollout_figure(tables["rollout"], threshold)
    return figs


def _residuals(models: Sequence[Any], dataset: Any, idx: np.ndarray) -> dict[str, np.ndarray]:
    """``{model name: (len(idx), nu) measured u - predicted u}`` for the models that predict."""
    out = {}
    for m in models:
        try:
            p = np.asarray(m.predict(dataset.q[idx], dataset.qd[idx], dataset.qdd[idx]).u, dtype=float)
        except Exception:  # a model that cannot predict is simply not drawn
            continue
        if p.shape == dataset.u[idx].shape and np.all(np.isfinite(p)):
            out[m.name] = dataset.u[idx] - p
    return out


def residual_figure(models: Sequence[Any], dataset: Any, robot: Any, traj: int | None = None,
                    max_points: int = 4000) -> Figure:
    """The residual ``u − û`` (measured minus predicted input) over time per actuated joint, models overlaid.

    Args:
        models: the models, the nominal baseline included.
        dataset: the measured test data.
        traj: the trajectory id drawn (default: the first).
        robot: the robot (joint names).
        max_points: at most this many evenly spaced samples are drawn (a long log is thinned for the figure).
    """
    tid, idx = _trajectory(dataset, traj)
    idx = idx[:: max(1, int(np.ceil(len(idx) / max_points)))]
    t = dataset.t[idx]
    res = _residuals(models, dataset, idx)
    names = list(robot.actuated_joints)
    colors = _colors([m.name for m in models])
    fig, axes = new_figure(len(names), 1, width=8.0, height=1.9)
    for j, name in enumerate(names):
        ax = axes[j, 0]
        for mname, r in res.items():
            ax.plot(t, r[:, j], color=colors[mname], lw=0.8, alpha=0.8, label=plain_text(mname))
        ax.axhline(0.0, color="black", lw=0.6)
        ax.set_ylabel(f"u − û [{plain_text(name)}]", fontsize=7)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    axes[-1, 0].set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7, ncol=min(4, max(1, len(res))), loc="upper right")
    fig.suptitle(f"Residual (measured − predicted input), test trajectory {tid}")
    return fig


#: the residual spectra run up to this many times the low-pass cutoff the import recorded (at most to Nyquist).
SPECTRUM_CUTOFFS = 3.0


def recorded_cutoff(dataset: Any, traj: int | None = None) -> float | None:
    """The low-pass cutoff [Hz] the import filtered a trajectory with, from the dataset's metadata; ``None``: none.

    ``meta["info"][<traj>]["signals"]`` (:func:`sysid.data.signals.process_signals`'s record): the larger of the
    positions' ``cutoff_hz`` and the torque's ``tau_cutoff_hz`` (the residual ``u − û`` holds both signals). Without
    ``traj``, or when that trajectory has no record, the largest over the trajectories that have one.
    """
    info = (getattr(dataset, "meta", None) or {}).get("info")
    if not isinstance(info, dict):
        return None

    def of(entry: Any) -> float | None:
        sig = entry.get("signals") if isinstance(entry, dict) else None
        if not isinstance(sig, dict):
            return None
        vals = [float(v) for v in (sig.get("cutoff_hz"), sig.get("tau_cutoff_hz"))
                if isinstance(v, (int, float)) and np.isfinite(v) and v > 0]
        return max(vals) if vals else None

    own = of(info.get(str(traj))) if traj is not None else None
    if own is not None:
        return own
    found = [c for c in map(of, info.values()) if c is not None]
    return max(found) if found else None


def residual_spectrum_figure(models: Sequence[Any], dataset: Any, robot: Any, traj: int | None = None) -> Figure:
    """Power spectral density (Welch, :func:`scipy.signal.welch`) of the residual ``u − û`` per actuated joint.

    A peak marks an unmodelled periodic effect (a transmission's ripple, a resonance); a flat floor is noise.
    Needs a constant sample rate on the trajectory (the median interval is used). When the data were low-pass
    filtered on import (:func:`recorded_cutoff`), the frequency axis ends at :data:`SPECTRUM_CUTOFFS` times that
    cutoff (beyond it the filter leaves nothing to see) and a dashed line marks the cutoff; else at Nyquist.
    """
    from scipy.signal import welch

    tid, idx = _trajectory(dataset, traj)
    cutoff = recorded_cutoff(dataset, tid)
    dt = float(np.median(np.diff(dataset.t[idx]))) if len(idx) > 1 else 1.0
    res = _residuals(models, dataset, idx)
    names = list(robot.actuated_joints)
    colors = _colors([m.name for m in models])
    ncols = min(3, len(names))
    nrows = int(np.ceil(len(names) / ncols))
    fig, axes = new_figure(nrows, ncols, width=3.4, height=2.4)
    nper = int(min(len(idx), 1024))
    f_max = 0.5 / dt if cutoff is None else min(SPECTRUM_CUTOFFS * cutoff, 0.5 / dt)
    for j, name in enumerate(names):
        ax = axes[j // ncols, j % ncols]
        for mname, r in res.items():
            if nper >= 8:
                f, pxx = welch(r[:, j], fs=1.0 / dt, nperseg=nper)
                keep = (f > 0) & (f <= f_max * (1 + 1e-9))      # drawn (and so autoscaled) up to f_max only
                ax.semilogy(f[keep], np.maximum(pxx[keep], _FLOOR), color=colors[mname], lw=0.9,
                            label=plain_text(mname))
        if cutoff is not None:
            ax.axvline(cutoff, color="gray", ls="--", lw=0.8,
                       label=f"import cutoff {cutoff:.4g} Hz" if j == 0 else None)
        ax.set_xlim(0.0, f_max)
        ax.set_title(plain_text(name), fontsize=8)
        ax.set_xlabel("f [Hz]", fontsize=7)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    for k in range(len(names), nrows * ncols):
        axes[k // ncols, k % ncols].set_visible(False)
    axes[0, 0].set_ylabel("PSD [(N m)²/Hz]", fontsize=7)
    axes[0, 0].legend(fontsize=6)
    fig.suptitle(f"Residual spectra (Welch), test trajectory {tid}")
    return fig


def make_measured_figures(models: Sequence[Any], dataset: Any, robot: Any,
                          tables: dict[str, pd.DataFrame]) -> dict[str, Figure]:
    """The figures of a report on measured data: ``{"torques", "residuals", "spectra", "eigenvalues", "energy"}``.

    Args:
        models: the models to draw, the nominal baseline first (see :mod:`sysid.diagnostics.measured`).
        dataset: the measured test data.
        robot: the robot.
        tables: :func:`sysid.diagnostics.measured.run_measured`'s tables (those missing are skipped).
    """
    figs = {"torques": torque_figure(models, dataset, robot, truth_label="measured", max_points=4000),
            "residuals": residual_figure(models, dataset, robot),
            "spectra": residual_spectrum_figure(models, dataset, robot)}
    if "eigenvalues" in tables:
        figs["eigenvalues"] = eigenvalue_figure(tables["eigenvalues"])
    if "power_series" in tables:
        figs["energy"] = energy_figure(tables)
    return figs
