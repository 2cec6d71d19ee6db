"""Diagnostics of models identified from *measured* data, where no true model exists.

On a real robot the URDF's nominal (CAD) dynamics is a prior, not the truth: it is scored as one more row, the
*nominal* baseline (labelled :data:`NOMINAL_LABEL`), against the measured torque, like every identified model.
What can be checked from the data and the identified model itself:

* **Prediction error** per joint on the held-out part: ``RMSE_j = sqrt(mean_k (û_kj − u_kj)²)`` [N m or N] and
  ``rel_RMSE_j = RMSE_j / std_k(u_kj)`` (a constant prediction equal to the mean scores 1);
* **the identified parameters** of the linear models: each base parameter ``base.<leading column>`` with its
  unit, side, definition ``θ_b = θ_1 + β θ_2`` and relative standard deviation ``%σ``
  (:meth:`sysid.identifiers.LinearModel.identifiability`) beside the URDF's value of the same combination (the
  drive terms a URDF cannot hold counted 0, as in the nominal model; see :func:`parameter_table`);
* **positive definiteness** of each identified ``Ĥ(q)`` at positions drawn uniformly within the bounded joint
  limits (:func:`sysid.diagnostics.definiteness.sample_positions`): the model's own eigenvalues, no reference;
* **power balance** of the identified model: ``dÊ/dt − q̇ᵀ (τ − τ̂_f)``, with the model's own drive forces
  ``τ̂_f`` taken out of the measured input power (:func:`sysid.diagnostics.energy.power_residual_series` with
  ``drive=True``);
* **structure**: the energy identity and skew-symmetry of the model's own ``Ḣ − 2Ĉ``.

What needs a true model and is therefore not computed is listed in :data:`NOT_CHECKABLE`. Pure numerics.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sysid.diagnostics._common import OK, call, check_inputs, failure, joint_names_u, varies
from sysid.diagnostics.definiteness import sample_positions, summarize_definiteness
from sysid.diagnostics.energy import power_residual_series, summarize_power
from sysid.diagnostics.structure import skew_symmetry
from sysid.diagnostics.torque import torque_error
from sysid.errors import NotAvailable
from sysid.identifiers.exact import ExactModel
from sysid.identifiers.linear_model import LinearModel
from sysid.robot.regression import base_known_values

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.identifiers import Model
    from sysid.robot import Robot

__all__ = ["run_measured", "joint_rmse", "parameter_table", "link_masses", "structured_part", "fit_facts", "fit_notes",
           "constant_notes",
           "limits_eigenvalues", "measured_summary_table", "nominal_model", "nominal_inertia", "nominal_notes",
           "DEGENERATE", "NOMINAL_LABEL", "MEASURED_TABLES", "NOT_CHECKABLE", "JOINT_RMSE_COLUMNS", "PARAMETER_COLUMNS"]

#: label of the URDF's nominal model, scored as a baseline row.
NOMINAL_LABEL = "URDF nominal (CAD prior)"

#: what needs a true model, and so is not computed on measured data.
NOT_CHECKABLE = (
    "errors of Ĥ, ĉ, ĝ (the force split) and of the inertia matrix against the true dynamics",
    "the identified parameters' errors against the true parameters (only their %σ and the URDF's values are shown)",
    "rollouts and energy drift against the true motion (open-loop rollouts from measured torques compare to "
    "noisy, friction-affected measurements, not to a true model)",
    "positive definiteness of the true inertia matrix (the URDF's nominal H is a prior, not counted against)",
)

#: the tables :func:`run_measured` returns.
MEASURED_TABLES = {
    "torque": "MSE / nMSE of u and tau against the measured signals, per joint (torque_error), nominal row included",
    "joint_rmse": "RMSE and rel RMSE (RMSE / std of the measured signal) of u per joint (joint_rmse)",
    "parameters": "identified base parameters (base.<leading column>, unit, side, definition) with %sigma beside the "
                  "URDF's value of the same combination (parameter_table)",
    "eigenvalues": "lambda_min, lambda_max, cond of each identified H at positions within the joint limits",
    "definiteness": "lambda_min, condition number, count of lambda_min <= 0 per identified model",
    "power_series": "power-balance residual dE/dt - qd^T (tau - drive forces) per sample",
    "power": "RMS power-balance residual, normalized, from each model itself",
    "structure": "skew-symmetry of Hdot - 2C and the energy identity of each model itself",
    "masses": "link masses of the physically consistent fits beside the URDF's (link_masses)",
    "nominal": "the URDF's own inertias: principal moments of each body about its CoM, and lambda_min / lambda_max "
               "of its H(q) at positions within the joint limits (nominal_inertia)",
    "fit": "facts of each fit (a grey model's: its structured linear part's): condition number of the base regressor, "
           "rank, feasibility verified (fit_facts)",
}

JOINT_RMSE_COLUMNS = ["model", "split", "joint", "rmse", "std", "rel_rmse", "n", "status"]
PARAMETER_COLUMNS = ["model", "name", "unit", "side", "value", "sigma", "percent_sigma", "urdf_value", "least_squares",
                     "shift_sigma", "urdf_lacks", "definition"]


def nominal_model(robot: Robot) -> ExactModel:
    """The URDF's nominal model, the baseline row :data:`NOMINAL_LABEL`.

    Its rigid body (``rnea``) plus the joint friction its ``<dynamics damping friction>`` declares
    (``d qd + f sign(qd)``; none declared: ``rnea`` alone).
    """
    return ExactModel(robot, {"label": NOMINAL_LABEL, "joint_friction": True})


def joint_rmse(model: Model, dataset: Dataset, robot: Robot, split: str = "test") -> pd.DataFrame:
    """Per-joint RMSE and relative RMSE of the predicted actuator inputs against the recorded ones.

    Args:
        model: a fitted model (or the nominal :class:`~sysid.identifiers.ExactModel`).
        dataset: the measured samples (every sample is used).
        robot: the robot (joint names).
        split: label of the ``split`` column.

    Returns:
        Columns :data:`JOINT_RMSE_COLUMNS`: one row per actuated joint plus ``joint = "mean"`` (the mean over
        the joints of ``rmse`` and ``rel_rmse``); ``rel_rmse`` NaN where the measured signal is constant.
    """
    names = joint_names_u(robot)
    u = dataset.u
    try:
        pred, status = np.asarray(model.predict(dataset.q, dataset.qd, dataset.qdd).u, dtype=float), OK
        if pred.shape != u.shape or not np.all(np.isfinite(pred)):
            pred, status = None, "failed: wrong shape or non-finite values"
    except NotAvailable:
        pred, status = None, "not available"
    except Exception as exc:  # a broken model is reported, not propagated
        pred, status = None, failure(exc)
    std = u.std(axis=0)
    if pred is None:
        rmse = rel = np.full(len(names), np.nan)
    else:
        rmse = np.sqrt(((pred - u) ** 2).mean(axis=0))
        ok = varies(u)
        rel = np.where(ok, rmse / np.where(ok, std, 1.0), np.nan)
    rows = [{"model": model.name, "split": split, "joint": j, "rmse": float(rmse[i]), "std": float(std[i]),
             "rel_rmse": float(rel[i]), "n": len(u), "status": status} for i, j in enumerate(names)]
    finite = np.isfinite(rel)
    rows.append({"model": model.name, "split": split, "joint": "mean", "rmse": float(np.mean(rmse)),
                 "std": float(np.mean(std)), "rel_rmse": float(rel[finite].mean()) if finite.any() else np.nan,
                 "n": len(u), "status": status})
    return pd.DataFrame(rows, columns=JOINT_RMSE_COLUMNS)


def parameter_table(model: Model, robot: Robot) -> pd.DataFrame:
    """The identified base parameters with ``%σ`` beside the URDF's value of the same combination.

    Only the linear fits (:class:`~sysid.identifiers.LinearModel`) have base parameters, and a grey model through
    its structured part (rows labelled ``"<name> (structured part)"``); other models give an empty frame. The rows
    are :meth:`~sysid.identifiers.LinearModel.identifiability`'s: ``name`` is ``base.<leading column>``, the
    combination ``definition`` (the names of the export's ``parameters.csv``), ``unit`` and
    ``side`` (``body``, ``joint``, ``motor``: before the transmission). ``urdf_value`` is the URDF's value of the
    same combination (:func:`sysid.robot.regression.base_known_values` of
    :meth:`~sysid.identifiers.LinearModel.urdf_values`): the URDF's inertias and ``<dynamics>`` friction, with
    the terms a URDF cannot hold (rotor inertia, offsets, motor-side friction, listed in ``urdf_lacks``) counted
    as 0, which is what the nominal baseline (:func:`nominal_model`) has; NaN only for a combination of such
    terms alone (the URDF says nothing about it). So ``value - urdf_value`` of ``base.motor_1.Ia`` is the
    identified rotor inertia plus what the data change in the rigid terms of its definition.

    Args:
        model: a fitted model.
        robot: the robot (unused beyond the model's own; kept for a uniform signature).

    Returns:
        Columns :data:`PARAMETER_COLUMNS` (``least_squares``, ``shift_sigma``: the consistent fit's, else NaN).
    """
    model, label = _described_by(model)
    if not isinstance(model, LinearModel):
        return pd.DataFrame(columns=PARAMETER_COLUMNS)
    frame = model.identifiability()
    names = model.column_names()
    urdf, lacks = base_known_values(model.base, model.urdf_values())
    frame.insert(0, "model", label)
    frame["urdf_value"] = urdf
    frame["urdf_lacks"] = [" ".join(names[j] for j in row) for row in lacks]
    for column in ("least_squares", "shift_sigma"):                     # a consistent fit's only
        if column not in frame:
            frame[column] = np.nan
    return frame[PARAMETER_COLUMNS].reset_index(drop=True)


def link_masses(model: Model, robot: Robot) -> pd.DataFrame:
    """``model, body, mass, urdf_mass, ratio`` [kg] per body (named by the joint that moves it).

    For a consistent fit (a model whose ``method`` is ``"consistent"`` with standard parameters ``inertial``; a grey
    model's structured part, labelled ``"<name> (structured part)"``); empty for other models, whose full parameter
    vector is one realization of the base parameters, not a set of bodies.
    """
    model, label = _described_by(model)
    inertial = getattr(model, "inertial", None)
    if getattr(model, "method", None) != "consistent" or inertial is None:
        return pd.DataFrame(columns=["model", "body", "mass", "urdf_mass", "ratio"])
    names = [str(n) for n in list(robot.model.names)[1: robot.nbodies + 1]]
    mass, urdf = np.asarray(inertial, dtype=float)[0::10], robot.parameters[0::10]
    return pd.DataFrame({"model": label, "body": names, "mass": mass, "urdf_mass": urdf,
                         "ratio": np.where(urdf > 0, mass / np.where(urdf > 0, urdf, 1.0), np.nan)})


def structured_part(model: Model) -> tuple[Model, str]:
    """The model whose fit facts stand for ``model``, and what it is.

    A grey-box model (:class:`~sysid.identifiers.grey.GreyModel`: a ``linear`` consistent fit plus a learned
    residual) is described by its structured part, ``(model.linear, "structured (linear) part: <its name>,
    <method> fit")``; any other model by itself, ``(model, "whole model")``.
    """
    linear = getattr(model, "linear", None)
    if isinstance(linear, LinearModel) and not isinstance(model, LinearModel):
        return linear, f"structured (linear) part: {linear.name}, {linear.method} fit"
    return model, "whole model"


def _described_by(model: Model) -> tuple[Model, str]:
    """``(the model whose parameters stand for model, the row label)``.

    A grey model's structured part, labelled ``"<grey's name> (structured part)"``; any other model itself, under
    its own name.
    """
    part, _ = structured_part(model)
    return (part, f"{model.name} (structured part)") if part is not model else (model, model.name)


def fit_facts(model: Model) -> pd.DataFrame:
    """One row of the model's fit facts, from its ``info`` (a grey-box model's: its structured part's).

    Columns ``model, part, condition_number, rank, verified, bodies_at_bound, least_squares_margin, largest_shift,
    largest_shift_sigma, status``. ``part`` says whose facts they are (:func:`structured_part`): ``"whole model"``,
    or for a grey-box model its linear part (the consistent fit the residual corrects). Linear fits: the condition
    number of the base regressor and its rank. The
    consistent fit: whether every pseudo-inertia was verified positive definite; the bodies the constraint holds at
    its bound (:func:`sysid.identifiers.consistent.bodies_at_bound`; ``"none"``) and then the realizability margin
    of the unconstrained least-squares base parameters [kg m^2] (:func:`~sysid.identifiers.consistent.
    realizability_margin`: negative when no set of physical bodies reproduces them, i.e. the data themselves ask
    for non-physical bodies; NaN when not computed); the base parameter the constraint and the prior moved
    farthest from the least-squares value, in least-squares standard deviations
    (:meth:`~sysid.identifiers.LinearModel.identifiability`). ``"n/a"`` / NaN where the model has no such fact.
    """
    source, part = structured_part(model)
    info = getattr(source, "info", None) or {}
    consistent = getattr(source, "method", None) == "consistent"
    name, shift = "n/a", np.nan
    ident = getattr(source, "identifiability", None)
    if consistent and callable(ident):
        table = ident()
        if "shift_sigma" in table and np.isfinite(table["shift_sigma"]).any():
            k = int(np.nanargmax(np.abs(table["shift_sigma"].to_numpy())))
            name, shift = str(table["name"].iloc[k]), float(abs(table["shift_sigma"].iloc[k]))
    at_bound = "n/a"
    if consistent and "bodies_at_bound" in info:
        at_bound = ", ".join(info["bodies_at_bound"]) or "none"
    margin = info.get("least_squares_margin") if consistent else None
    return pd.DataFrame([{"model": model.name, "part": part,
                          "condition_number": float(info.get("condition_number", np.nan)),
                          "rank": float(info.get("rank", np.nan)),
                          "verified": info.get("verified") if consistent else "n/a",
                          "bodies_at_bound": at_bound,
                          "least_squares_margin": np.nan if margin is None else float(margin),
                          "largest_shift": name, "largest_shift_sigma": shift,
                          "status": OK if info else "not available"}])


def fit_notes(fit: pd.DataFrame | None) -> list[str]:
    """One sentence per consistent fit whose constraint holds some body at its bound (from :func:`fit_facts`).

    A grey-box model's sentence is about its structured part (named so, from the ``part`` column).

    With the unconstrained least-squares fit's realizability margin: negative, the data ask for non-physical
    bodies (the rigid-body-plus-drive model does not explain them fully, and those bodies' smallest second moments
    are the constraint's choice, not identified); ``>= 0``, the prior toward the URDF's values holds them there.
    Empty when no consistent fit has a body at the bound.
    """
    notes: list[str] = []
    if fit is None or fit.empty or "bodies_at_bound" not in fit:
        return notes
    for _, row in fit.iterrows():
        bound = row.get("bodies_at_bound")
        if not isinstance(bound, str) or bound in ("none", "n/a", ""):
            continue
        part = row.get("part")
        whose = f" ({part})" if isinstance(part, str) and part not in ("whole model", "") else ""
        note = (f"{row['model']}{whose}: bodies {bound} are at the physical-consistency bound (their smallest "
                "principal second moment, a pseudo-inertia eigenvalue, at epsilon)")
        margin = row.get("least_squares_margin")
        if isinstance(margin, float) and np.isfinite(margin) and margin < 0:
            note += (f"; the unconstrained least-squares fit has no physical realization (margin {margin:.3g} kg "
                     "m^2: no set of bodies reproduces its base parameters). The data ask for non-physical bodies: "
                     "the rigid-body + drive model does not explain them fully (another friction law, a wrong "
                     "transmission or a delay between signals are usual causes), and these bodies' inertias are the "
                     "constraint's choice, not identified")
        elif isinstance(margin, float) and np.isfinite(margin):
            note += (f", although the unconstrained least-squares fit has a physical realization (margin "
                     f"{margin:.3g} kg m^2): the pull toward the URDF's values (prior_weight) holds them there")
        notes.append(note + " (shift_sigma in the parameter table: how far the constraint and the prior moved each "
                     "base parameter from the least-squares value, in its standard deviations).")
    return notes


def limits_eigenvalues(model: Model, dataset: Dataset, robot: Robot, n_limits: int = 1000,
                       seed: int = 0) -> pd.DataFrame:
    """Extreme eigenvalues of the model's own ``Ĥ`` at ``n_limits`` positions within the bounded joint limits.

    Same columns as :func:`sysid.diagnostics.mass_matrix_eigenvalues` (``where = "limits"``); the positions are
    :func:`~sysid.diagnostics.definiteness.sample_positions` (capped by the data's range where a limit is
    unbounded).
    """
    q = sample_positions(robot, n_limits, seed, dataset.q)
    H, status = call(model.mass_matrix, q) if model.has("mass_matrix") else (None, "not available")
    if H is not None and (H.shape != (len(q), robot.nv, robot.nv) or not np.all(np.isfinite(H))):
        H, status = None, "failed: wrong shape or non-finite values"
    if H is None:
        return pd.DataFrame([{"model": model.name, "where": "limits", "sample": -1, "lambda_min": np.nan,
                              "lambda_max": np.nan, "cond": np.nan, "status": status}])
    lam = np.linalg.eigvalsh(0.5 * (H + np.swapaxes(H, 1, 2)))
    lmin, lmax = lam[:, 0], lam[:, -1]
    cond = np.where(lmin > 0, lmax / np.where(lmin > 0, lmin, 1.0), np.inf)
    return pd.DataFrame({"model": model.name, "where": "limits", "sample": np.arange(len(q)), "lambda_min": lmin,
                         "lambda_max": lmax, "cond": cond, "status": status})


#: a principal moment or an eigenvalue of ``H`` at or below this fraction of the largest counts as zero
DEGENERATE = 1e-9
NOMINAL_COLUMNS = ["item", "mass", "moment_min", "moment_mid", "moment_max", "lambda_min", "lambda_max", "positions",
                   "degenerate"]


def nominal_inertia(robot: Robot, dataset: Dataset, n_limits: int = 1000, seed: int = 0) -> pd.DataFrame:
    """The URDF's own inertias, checked as a prior: a body or an ``H(q)`` with a zero moment is flagged.

    One row per moving body (``item`` = its joint's name): its mass [kg] and principal moments about its centre of
    mass [kg m^2] (``moment_min <= moment_mid <= moment_max``); then the row ``item = "H(q)"``: the smallest and
    largest eigenvalue of the URDF's ``H(q)`` over ``positions`` positions within the joint limits (as the
    identified models' are sampled). ``degenerate``: a moment, or ``lambda_min``, at or below
    :data:`DEGENERATE` of the largest (a body with a zero moment has its mass on a line or a point; an ``H`` with
    a zero eigenvalue has no forward dynamics there).
    """
    rows = []
    for name, (m, _, inertia) in zip(robot.joint_names, robot.body_inertials()):
        mom = np.linalg.eigvalsh(inertia)
        rows.append({"item": name, "mass": m, "moment_min": mom[0], "moment_mid": mom[1], "moment_max": mom[2],
                     "lambda_min": np.nan, "lambda_max": np.nan, "positions": np.nan,
                     "degenerate": bool(m > 0 and mom[0] <= DEGENERATE * max(mom[2], 1e-300))})
    q = sample_positions(robot, n_limits, seed, dataset.q)
    lam = np.linalg.eigvalsh(robot.mass_matrix(q))
    lmin, lmax = float(lam[:, 0].min()), float(lam[:, -1].max())
    rows.append({"item": "H(q)", "mass": np.nan, "moment_min": np.nan, "moment_mid": np.nan, "moment_max": np.nan,
                 "lambda_min": lmin, "lambda_max": lmax, "positions": len(q),
                 "degenerate": bool(lmin <= DEGENERATE * lmax)})
    return pd.DataFrame(rows, columns=NOMINAL_COLUMNS)


#: the URDF's nominal model above this held-out rel RMSE on a joint points to the drive or the robot: its missing
#: friction and offsets make it about as good as a constant (the TX40's: 0.70-1.03), not several times worse
NOMINAL_REL_TOL = 2.0


def constant_notes(joint_rmse_table: pd.DataFrame | None) -> list[str]:
    """One sentence per identified model that does worse than a constant on some held-out joint (rel RMSE > 1).

    A constant prediction equal to the held-out mean scores 1 (:func:`joint_rmse`); above it the model does not
    explain that joint at all. The URDF's nominal row is a baseline: it is named only above
    :data:`NOMINAL_REL_TOL`, where the torque's scale, not its missing drive terms, is wrong (a gear ratio or a
    torque constant, or another robot's URDF).
    """
    if joint_rmse_table is None or joint_rmse_table.empty:
        return []
    test = joint_rmse_table[(joint_rmse_table["split"] == "test") & (joint_rmse_table["joint"] != "mean")]
    notes = []
    for model, rows in test.groupby("model", sort=False):
        nominal = model == NOMINAL_LABEL
        bad = rows[rows["rel_rmse"] > (NOMINAL_REL_TOL if nominal else 1.0)]
        if not len(bad):
            continue
        joints = ", ".join(f"{r.joint} ({r.rel_rmse:.3g})" for r in bad.itertuples())
        if nominal:
            notes.append(f"the URDF's nominal model does more than {NOMINAL_REL_TOL:g} times worse than a constant on "
                         f"{joints}: more than its missing friction and offsets explain; are the drive's ratios and "
                         "torque constants right, and is the URDF this robot's?")
        else:
            notes.append(f"{model} does worse than a constant on {joints}: held-out RMSE above the measured torque's "
                         "std, so it does not explain these joints (their drive terms, a coupling, the signals' "
                         "alignment, or another robot's URDF?)")
    return notes


def nominal_notes(nominal: pd.DataFrame | None) -> list[str]:
    """One sentence when the URDF's inertias are degenerate (from :func:`nominal_inertia`); else none."""
    if nominal is None or nominal.empty or not nominal["degenerate"].any():
        return []
    bodies = nominal[(nominal["item"] != "H(q)") & nominal["degenerate"]]
    H = nominal[nominal["item"] == "H(q)"]
    parts = []
    if len(bodies):
        parts.append("the URDF gives " + ", ".join(
            f"the body {r.item} moves principal moments {r.moment_min:.3g} / {r.moment_mid:.3g} / "
            f"{r.moment_max:.3g} kg m^2 about its centre of mass" for r in bodies.itertuples())
            + " (a zero moment puts a body's mass on a line, three at a point)")
    if len(H) and bool(H["degenerate"].iloc[0]):
        r = H.iloc[0]
        parts.append(f"its H(q) is singular or nearly so (lambda_min {r.lambda_min:.3g} against lambda_max "
                     f"{r.lambda_max:.3g} kg m^2 over {int(r.positions)} positions within the limits): the CAD "
                     "model has no forward dynamics there")
    return ["The CAD prior is not physically valid as it stands: " + "; ".join(parts) + ". The fits take the URDF "
            "as a prior only (the consistent fit keeps every body's pseudo-inertia positive definite)."]


def run_measured(models: Sequence[Model], dataset: Dataset, robot: Robot, *, train: Dataset | None = None,
                 nominal: bool = True, n_limits: int = 1000, max_samples: int | None = 2000,
                 power_samples: int | None = 5000, seed: int = 0) -> dict[str, pd.DataFrame]:
    """Every diagnostic that needs no true model, on measured data (see the module docstring).

    Args:
        models: fitted models.
        dataset: the held-out measured data.
        robot: the robot (its URDF gives the nominal row and the parameters' URDF values; never a truth).
        train: optionally the training part: adds ``split = "train"`` rows to the error tables.
        nominal: add the URDF's nominal model as the row :data:`NOMINAL_LABEL` (error, power and structure tables;
            not the definiteness, which is asked of the identified models).
        n_limits: positions drawn within the joint limits for the eigenvalues.
        max_samples: cap on the samples of the structure check (None: all).
        power_samples: cap on the samples of the power balance (None: all).
        seed: seed of every random subset and draw.

    Returns:
        ``{name: DataFrame}`` for the names in :data:`MEASURED_TABLES`.

    Raises:
        ModelError: a model fitted for another robot. DatasetError: data of another robot.
    """
    models = list(models)
    check_inputs(models, robot, dataset, train)
    rows = ([nominal_model(robot)] if nominal else []) + models
    out: dict[str, list[pd.DataFrame]] = {k: [] for k in MEASURED_TABLES}
    for m in rows:
        for split, ds in ((("train", train),) if train is not None else ()) + (("test", dataset),):
            out["torque"].append(torque_error(m, ds, robot, split=split))
            out["joint_rmse"].append(joint_rmse(m, ds, robot, split=split))
        out["power_series"].append(power_residual_series(m, dataset, robot, power_samples, drive=True))
        out["structure"].append(skew_symmetry(m, dataset, robot, max_samples, seed))
    for m in models:
        out["parameters"].append(parameter_table(m, robot))
        out["eigenvalues"].append(limits_eigenvalues(m, dataset, robot, n_limits, seed))
        out["fit"].append(fit_facts(m))
        out["masses"].append(link_masses(m, robot))
    tables = {k: pd.concat([f for f in v if not f.empty] or v[:1], ignore_index=True) for k, v in out.items() if v}
    if "eigenvalues" in tables:
        tables["definiteness"] = summarize_definiteness(tables["eigenvalues"])
    tables["power"] = summarize_power(tables["power_series"])
    if nominal:
        tables["nominal"] = nominal_inertia(robot, dataset, n_limits, seed)
    return {k: tables[k] for k in MEASURED_TABLES if k in tables}


def _pick(frame: pd.DataFrame | None, model: str, column: str, **where: object) -> float | str:
    if frame is None or frame.empty:
        return "n/a"
    g = frame[(frame["model"] == model) & (frame["status"] == OK)]
    for k, v in where.items():
        g = g[g[k] == v]
    vals = pd.to_numeric(g[column], errors="coerce").dropna()
    return float(vals.iloc[0]) if len(vals) else "n/a"


def measured_summary_table(tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """One row per model (the nominal baseline included), ranked by the mean held-out rel RMSE of ``u``.

    Columns: ``rank, model, rel_rmse_mean, rel_rmse_<joint>...`` (test, per actuated joint), ``u_mse``,
    ``lambda_min`` (smallest eigenvalue of the model's own ``Ĥ`` within the limits), ``pd_violations`` (its count
    of ``λ_min ≤ 0`` there; ``"n/a"`` for the nominal baseline and for models without ``Ĥ``),
    ``power_residual`` (normalized, the model's own), ``condition_number`` (linear fits).
    """
    jr = tables.get("joint_rmse")
    if jr is None or jr.empty:
        return pd.DataFrame(columns=["rank", "model"])
    test = jr[jr["split"] == "test"]
    joints = [j for j in dict.fromkeys(test["joint"]) if j != "mean"]
    rows = []
    for name in dict.fromkeys(test["model"]):
        row: dict[str, object] = {"model": name, "rel_rmse_mean": _pick(test, name, "rel_rmse", joint="mean")}
        for j in joints:
            row[f"rel_rmse_{j}"] = _pick(test, name, "rel_rmse", joint=j)
        row["u_mse"] = _pick(tables.get("torque"), name, "mse", split="test", quantity="u", joint="all")
        d = tables.get("definiteness")
        row["lambda_min"] = _pick(d, name, "lambda_min")
        v = _pick(d, name, "violations")
        row["pd_violations"] = int(v) if isinstance(v, float) else v
        row["power_residual"] = _pick(tables.get("power"), name, "normalized")
        row["condition_number"] = _pick(tables.get("fit"), name, "condition_number")
        rows.append(row)
    frame = pd.DataFrame(rows)
    key = pd.to_numeric(frame["rel_rmse_mean"], errors="coerce").fillna(np.inf).to_numpy()
    frame = frame.iloc[np.argsort(key, kind="stable")].reset_index(drop=True)
    frame.insert(0, "rank", np.arange(1, len(frame) + 1))
    return frame

