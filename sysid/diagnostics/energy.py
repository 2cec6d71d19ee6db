"""Energy consistency: the power balance along the data, and the energy drift of free rollouts.

**Power balance.** For a conservative rigid body, ``dE/dt = q̇ᵀ τ`` with ``E = ½ q̇ᵀ H q̇ + V``. The residual
along the data is ``r_k = dÊ/dt(t_k) − q̇_kᵀ τ_k`` [W], with ``τ`` the recorded generalized forces. ``dÊ/dt`` is
computed by every method the model allows (the ``method`` column says which; the first is the headline):

* ``"analytic"``: for models with ``mass_matrix`` and ``gravity``,
  ``dÊ/dt = q̇ᵀ (Ĥ q̈ + ½ Ḣ q̇ + ĝ)`` at each sample, with the model's ``Ḣ = mass_matrix_dot`` (DeLaN:
  analytic; else central finite differences of ``mass_matrix`` along ``q̇``). This is the rate of change of an
  energy only where ``ĝ = ∂V̂/∂q`` (the exact and linear models, DeLaN with ``potential=True``); for a model
  whose ``ĝ`` is a free function of ``q`` it equals ``q̇ᵀ τ̂`` (the identity ``q̇ᵀ ĉ = ½ q̇ᵀ Ḣ q̇`` holds for any
  Lagrangian structure), so the residual is then the *power* of the torque error, ``q̇ᵀ (τ̂ − τ)``, and says
  nothing of integrability. It has no time-discretization error: the exact model scores ~1e-9 even on
  coarsely sampled data;
* ``"energy-fd"``: for models with ``energy``, finite differences of ``model.energy`` along each trajectory in
  time (``numpy.gradient``, second order in the interior and at the ends; trajectories of fewer than 3 samples
  are skipped). The exact model then scores the finite-difference error, ``O(Δt²)`` for smooth data, larger
  for data with zero-order-hold inputs or coarse sampling (20 Hz swing-ups: tenths).

Reported: ``rms_residual = RMS_k r_k`` [W] and ``normalized = rms_residual / RMS_k(q̇_kᵀ τ_k)``.

**Drive terms.** A model with a drive part (``model.drive_torque(qd)``: friction and torque offsets, as the linear
models and DeLaN with drive terms have) spends part of the input power on them: the dissipated power
``q̇ᵀ τ_f ≥ 0`` and the offsets' ``q̇ᵀ τ_0``. The balance is then ``dÊ/dt + q̇ᵀ τ_drive(q̇) = q̇ᵀ τ``, so
``r_k = dÊ/dt + P_drive − q̇ᵀ τ`` with ``P_drive = q̇ᵀ τ_drive(q̇)`` (column ``drive_power``; zero without drive
terms, e.g. on simulated data). The rotor inertia is in ``Ĥ`` and ``Ê`` already. The free-rollout drift below
does not account for it: a model with friction loses energy in a free rollout by design.

**Free-rollout drift.** From a few data states, the model's own forward dynamics is integrated with ``u = 0``
(RK4, step ``dt``) for ``duration`` seconds; ``Ê`` should stay constant. Reported per start:
``drift_rel = |Ê(T) − Ê(0)| / scale`` and ``drift_max_rel = max_t |Ê(t) − Ê(0)| / scale`` with
``scale = max − min of Ê over the dataset's states`` (an energy scale that does not depend on Ê's
arbitrary constant; 1 J if that range is zero). Needs ``forward_dynamics`` and ``energy``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sysid.diagnostics._common import NOT_AVAILABLE, OK, call, check_inputs, simulate, subsample, trajectory_heads
from sysid.errors import NotAvailable

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.identifiers import Model
    from sysid.robot import Robot

__all__ = ["power_residual_series", "power_balance", "summarize_power", "free_energy_drift"]


def power_residual_series(model: Model, dataset: Dataset, robot: Robot, max_samples: int | None = None,
                          drive: bool = True) -> pd.DataFrame:
    """The power-balance residual per sample, by every method the model allows.

    Args:
        model: the fitted model.
        dataset: trajectories (consecutive samples are needed for the time derivative).
        robot: the exact robot (unused: the model's ``Ḣ`` is its own; kept for the common signature).
        max_samples: evaluate on about this many samples, the first ones of every trajectory
            (:func:`~sysid.diagnostics._common.trajectory_heads`; None: all).
        drive: account for the model's own drive forces (friction and torque offsets, which do work without
            changing the energy): ``drive_power = q̇ᵀ τ̂_drive(q̇)`` from ``model.drive_torque`` where the model
            has one (zero for a model without drive terms, so simulated rigid-body data are unaffected).

    Returns:
        Long table ``model, method, traj, t, power, dEdt, drive_power, residual, status``: ``power = q̇ᵀτ`` [W],
        ``dEdt`` the model's ``dÊ/dt`` [W], ``drive_power`` its drive terms' ``q̇ᵀ τ_drive(q̇)`` [W] (module
        docstring), ``residual = dEdt + drive_power − power``. Rows of the ``"analytic"`` method (models with
        ``mass_matrix`` and ``gravity``) come first, then ``"energy-fd"`` (models with ``energy``). A method
        that fails gives one row with its status; a model with neither gets one ``method = "none"`` row with
        status ``"not available"``.
    """
    check_inputs([model], robot, dataset)
    keep = trajectory_heads(dataset, max_samples)
    q, qd, qdd, tau, t = dataset.q[keep], dataset.qd[keep], dataset.qdd[keep], dataset.tau[keep], dataset.t[keep]
    traj = dataset.traj[keep]
    power = np.einsum("ni,ni->n", qd, tau)
    drive_power = np.zeros(len(power))
    if drive:
        drive_power = np.einsum("ni,ni->n", qd, np.asarray(model.drive_torque(qd), dtype=float).reshape(qd.shape))
    frames = []

    def na(method: str, status: str) -> pd.DataFrame:
        return pd.DataFrame([{"model": model.name, "method": method, "traj": -1, "t": np.nan, "power": np.nan,
                              "dEdt": np.nan, "drive_power": np.nan, "residual": np.nan, "status": status}])

    def rows(method: str, dEdt: np.ndarray) -> pd.DataFrame:
        return pd.DataFrame({"model": model.name, "method": method, "traj": traj, "t": t, "power": power,
                             "dEdt": dEdt, "drive_power": drive_power, "residual": dEdt + drive_power - power,
                             "status": OK})

    if model.has("mass_matrix") and model.has("gravity"):
        H, s1 = call(model.mass_matrix, q)
        g, s2 = call(model.gravity, q)
        Hd, s3 = call(model.mass_matrix_dot, q, qd) if s1 == OK else (None, s1)
        status = next((s for s in (s1, s2, s3) if s != OK), OK)
        if status == OK:
            dEdt = np.einsum("ni,ni->n", qd,
                             np.einsum("nij,nj->ni", H, qdd) + 0.5 * np.einsum("nij,nj->ni", Hd, qd) + g)
            frames.append(rows("analytic", dEdt))
        else:
            frames.append(na("analytic", status))
    if model.has("energy"):
        E, status = call(model.energy, q, qd)
        if E is not None:
            E = E.reshape(-1)
            dEdt = np.full(len(keep), np.nan)
            for tid in dict.fromkeys(traj.tolist()):
                idx = np.flatnonzero(traj == tid)
                if len(idx) >= 3:
                    dEdt[idx] = np.gradient(E[idx], t[idx], edge_order=2)
            frames.append(rows("energy-fd", dEdt))
        else:
            frames.append(na("energy-fd", status))
    if not frames:
        frames.append(na("none", NOT_AVAILABLE))
    return pd.concat(frames, ignore_index=True)[["model", "method", "traj", "t", "power", "dEdt", "drive_power",
                                                 "residual", "status"]]


def summarize_power(series: pd.DataFrame) -> pd.DataFrame:
    """Per model and method: ``model, method, n, rms_residual, rms_power, normalized, status``.

    Summarizes :func:`power_residual_series` (samples with an undefined derivative are left out).
    """
    rows = []
    for (name, _), g in series.groupby(["model", "method"], sort=False):
        status = g["status"].iloc[0]
        r = g["residual"].to_numpy(dtype=float)
        p = g["power"].to_numpy(dtype=float)
        ok = np.isfinite(r)
        if status != OK or not ok.any():
            rows.append({"model": name, "method": g["method"].iloc[0], "n": 0, "rms_residual": np.nan,
                         "rms_power": np.nan, "normalized": np.nan,
                         "status": status if status != OK else "not available: trajectories too short"})
            continue
        rms_r = float(np.sqrt(np.mean(r[ok] ** 2)))
        rms_p = float(np.sqrt(np.mean(p[ok] ** 2)))
        rows.append({"model": name, "method": g["method"].iloc[0], "n": int(ok.sum()), "rms_residual": rms_r,
                     "rms_power": rms_p, "normalized": rms_r / rms_p if rms_p > 0 else np.nan, "status": OK})
    return pd.DataFrame(rows, columns=["model", "method", "n", "rms_residual", "rms_power", "normalized", "status"])


def power_balance(model: Model, dataset: Dataset, robot: Robot) -> pd.DataFrame:
    """RMS power-balance residual and its normalized value, one row per method (``"analytic"`` first).

    :func:`summarize_power` of :func:`power_residual_series`.
    """
    return summarize_power(power_residual_series(model, dataset, robot))


def free_energy_drift(model: Model, dataset: Dataset, robot: Robot, n_states: int = 3, duration: float = 1.0,
                      dt: float = 1e-3, seed: int = 0, max_state: float = 1e6) -> pd.DataFrame:
    """Energy drift of unforced (``u = 0``) rollouts of the model's own dynamics.

    Args:
        model: the fitted model (needs ``forward_dynamics`` and ``energy``).
        dataset: the start states are drawn from its samples, and ``scale`` from its states.
        robot: the exact robot (configuration space).
        n_states: number of start states.
        duration: rollout length ``T`` [s].
        dt: RK4 step [s].
        seed: seed of the start states.
        max_state: runaway bound (see :func:`sysid.diagnostics._common.simulate`).

    Returns:
        One row per start: ``model, start, sample, duration, E0, ET, drift_rel, drift_max_rel, scale, status``.
    """
    check_inputs([model], robot, dataset)
    cols = ["model", "start", "sample", "duration", "E0", "ET", "drift_rel", "drift_max_rel", "scale", "status"]
    na = {"model": model.name, "start": -1, "sample": -1, "duration": duration, "E0": np.nan, "ET": np.nan,
          "drift_rel": np.nan, "drift_max_rel": np.nan, "scale": np.nan}
    if not (model.has("forward_dynamics") and model.has("energy")):
        return pd.DataFrame([{**na, "status": NOT_AVAILABLE}], columns=cols)
    idx = subsample(len(dataset), n_states, seed)
    q0, qd0 = dataset.q[idx], dataset.qd[idx]
    E_data, status = call(model.energy, dataset.q[subsample(len(dataset), 5000, seed)],
                          dataset.qd[subsample(len(dataset), 5000, seed)])
    if E_data is None:
        return pd.DataFrame([{**na, "status": status}], columns=cols)
    span = float(np.ptp(E_data)) if np.all(np.isfinite(E_data)) else 0.0
    scale = span if span > 0 else 1.0
    n_steps = max(1, int(round(duration / dt)))
    zeros = np.zeros((n_steps, len(idx), robot.nu))
    try:
        qs, vs, alive, st = simulate(model.forward_dynamics, robot, q0, qd0, zeros, np.full(n_steps, dt), 1,
                                     max_state)
    except NotAvailable:
        return pd.DataFrame([{**na, "status": NOT_AVAILABLE}], columns=cols)
    rows = []
    for b in range(len(idx)):
        live = alive[:, b]
        E, s = call(model.energy, qs[live, b], vs[live, b])
        status_b = st[b] if st[b] != OK else s
        if E is None:
            rows.append({**na, "start": b, "sample": int(idx[b]), "scale": scale, "status": status_b})
            continue
        E = E.reshape(-1)
        complete = bool(live[-1])
        rows.append({"model": model.name, "start": b, "sample": int(idx[b]), "duration": duration, "E0": float(E[0]),
                     "ET": float(E[-1]) if complete else np.nan,
                     "drift_rel": float(abs(E[-1] - E[0]) / scale) if complete else np.nan,
                     "drift_max_rel": float(np.max(np.abs(E - E[0])) / scale), "scale": scale, "status": status_b})
    return pd.DataFrame(rows, columns=cols)
