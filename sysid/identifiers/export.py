r"""The identified model out: a URDF, a sidecar for what URDF cannot say, and a table of every parameter.

:func:`export_model` writes, for a model with physical parameters (the linear-regression models)::

    OUT.urdf                the robot's URDF with the identified bodies and joint <dynamics>
    OUT.sysid.toml          what the URDF cannot hold: drive terms, Coulomb smoothing, the model and its fit
    OUT.parameters.csv      every standard and base parameter: value, %sigma, the source URDF's value

**URDF** (:func:`sysid.robot.urdf_export.build_urdf`): each moving joint's body (mass, centre of mass, inertia
tensor; the composite of the links it carries rigidly) and ``<dynamics damping="fv" friction="fc">``. A joint's
``<dynamics>`` holds friction only when every friction term of the model that reaches the joint can be written
per joint (:meth:`sysid.robot.regression.DriveModel.per_joint_friction`): the joint's own columns
(``<joint>.fv|fc``), and motors whose row of the transmission ``R`` turns that joint alone, which act on it as
``r^2 fv`` and ``|r| fc`` (``r`` the ratio; several such motors add up). A motor that turns several joints (the
TX40's motor 6 turns joints 5 and 6) couples them: its friction is a function of ``R qd``, not of one joint's
velocity, and the uncoupled part of such joints' friction alone (motor 5's on joint 5) is not the model's friction
on them either. So every joint of a coupled group (the joints friction-carrying motors turn together,
:meth:`~sysid.robot.regression.DriveModel.coupled_friction_groups`) gets ``0`` in the URDF, and *all* the
friction reaching the group is in the sidecar (``[urdf_dynamics] coupled_joints``, ``sidecar_friction``). A
friction term the model does not have is written as ``0``, so that the URDF states the identified model and not
the source URDF's guesses. The URDF's Coulomb friction is a plain ``fc sign(qd)``: when the fit used
``tanh(qd / eps)``, ``eps`` is in the sidecar. The text is read back by Pinocchio before anything is written, and
its bodies must equal the model's to ``1e-9`` (relative).

**The URDF alone is not the model** when the model has terms a URDF cannot hold: rotor inertia (the armature
``R^T diag(Ia) R``, which a simulator adds to ``H(q)``), a coupled group's friction, torque offsets. The notes
(:attr:`ExportFiles.notes`, printed by ``sysid export``) then say so in their first line, and list every such term
with where it is: the armature per joint with its size and its share of the model's ``H_jj`` at the neutral
configuration, the coupled joints, the motors coupling them and their friction terms, the offsets. The
model's torque is the URDF's ``rnea + fv qd + fc tanh(qd / eps)`` plus ``armature qdd``, plus the sidecar's
friction terms (``R^T (fv theta_dot + fc tanh(theta_dot / (|R_kk| eps)))``, ``theta_dot = R qd``) and offsets.

**Which models.** The physically consistent fit (``lr-consistent``) has a physically valid body per joint.
OLS and ridge store *one realization* of their base parameters (``theta_1 = theta_b``, zeros for the dependent
columns), which in general has massless or non-physical bodies: such a model is refused, with the advice to
fit ``lr-consistent``; if its realization happens to pass :func:`sysid.robot.check_inertia` it is exported
(the URDF then reproduces the model's rigid-body torques only where ``theta_b`` determines them, see
``info["structural"]``). A model without physical parameters (DeLaN, the feed-forward nets, the exact
reference) raises :class:`sysid.errors.ModelError`.

**Sidecar** (TOML, read it with :mod:`tomllib`): ``[source]`` (robot, source URDF as an absolute path, ``urdf``,
and as given, ``urdf_given``, its hash, training data hash), ``[model]`` (type, method, friction model, Coulomb
smoothing ``coulomb_eps`` with ``tau_c = fc tanh(qd / eps)``, or ``sign`` when ``eps = 0``, the drive), ``[fit]``
(rank, condition number, residuals, solver status ...), ``[urdf_dynamics]`` (what each joint's ``<dynamics>``
holds, ``coupled_joints``, and ``sidecar_friction``: the friction terms in the sidecar only), ``[transmission]``
(the drive's ``R``, ``theta_motor = R q``, and the rotor inertia it puts on the joints, ``armature = R^T diag(Ia)
R`` [kg m^2], which a simulator adds to ``H(q)``) and ``[parameters]``: every identified term beyond the rigid
bodies (friction, and whatever drive columns the model has: rotor inertia, offsets, coupled motors), by regressor
column name.

**Table** (``parameters.csv``, one row per parameter): ``kind`` (``standard`` / ``base``), ``name``, ``value``,
``sigma_percent`` (the relative standard deviation ``100 sigma / |value|`` where the model provides it, NaN
otherwise — standard parameters that are not base parameters have none: the data do not determine them),
``urdf`` (the source URDF's value: its inertial parameters and ``<dynamics>``; NaN for a term a URDF cannot
hold), ``exported`` (the value the exported files hold, read back from the URDF), ``stored_in`` (``urdf`` or
``sidecar``), ``unit`` and ``side`` (``body``, ``joint`` or ``motor``: a motor-side term is before the
transmission; :func:`sysid.robot.regression.parameter_units`) and, for base parameters, ``definition``
(``theta_b = theta_1 + beta theta_2`` written out) and ``urdf_lacks``. A base parameter is named
``base.<its leading column>`` (:func:`sysid.robot.regression.base_parameter_names`, as everywhere in sysid); its
``urdf`` value is the combination of the URDF's values with the terms a URDF cannot hold (rotor inertia,
offsets, motor-side friction: listed in ``urdf_lacks``) counted as 0, which is what the URDF's nominal model has
(:func:`sysid.robot.regression.base_known_values`), and NaN only when the URDF holds none of its terms.

Nothing is written unless every file can be: an existing output without ``overwrite`` is refused before
anything is built, and each file is written atomically.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sysid import __version__
from sysid._io import atomic_write_bytes, same_file
from sysid.errors import ModelError, RobotError
from sysid.identifiers.base import Model
from sysid.identifiers.linear import LinearModel
from sysid.robot.loading import urdf_hash
from sysid.robot.regression import base_definitions, base_known_values, base_parameter_names, parameter_units
from sysid.robot.urdf_export import build_urdf, urdf_parameters

__all__ = ["ExportFiles", "ExportResult", "export_paths", "build_export", "export_model", "ROUND_TRIP_TOL"]

#: relative tolerance of the read-back check: ``max |theta_urdf - theta| <= tol max(1, max |theta|)``.
ROUND_TRIP_TOL = 1e-9
FORMAT = "sysid-export-1"


@dataclass
class ExportFiles:
    """What an export writes, built in memory (:func:`build_export`).

    Attributes:
        urdf: the URDF text.
        sidecar: the sidecar's content (a TOML table).
        table: the parameter table (columns of the module docstring).
        notes: one line each on what the URDF could not hold or the table lacks.
    """

    urdf: str
    sidecar: dict[str, Any]
    table: pd.DataFrame
    notes: list[str] = field(default_factory=list)


@dataclass
class ExportResult:
    """The files :func:`export_model` wrote.

    Attributes:
        urdf: the URDF.
        sidecar: the ``<stem>.sysid.toml`` sidecar.
        parameters: the ``<stem>.parameters.csv`` table.
        notes: see :attr:`ExportFiles.notes`.
    """

    urdf: Path
    sidecar: Path
    parameters: Path
    notes: list[str] = field(default_factory=list)


def export_paths(out_urdf: str | Path) -> tuple[Path, Path, Path]:
    """``(OUT.urdf, OUT.sysid.toml, OUT.parameters.csv)`` for an output URDF path."""
    out = Path(out_urdf)
    stem = out.name[: -len(".urdf")] if out.name.lower().endswith(".urdf") else out.name
    return out, out.with_name(f"{stem}.sysid.toml"), out.with_name(f"{stem}.parameters.csv")


# ====================================================================== pure
def _check_exportable(model: Model) -> LinearModel:
    if not isinstance(model, LinearModel):
        raise ModelError(f"model {model.name!r} ({model.type_name}) has no physical parameters to export; only "
                         "the linear-regression models (lr, lr-ridge, lr-consistent) can be written as a URDF")
    return model


def _base_sigma_percent(model: LinearModel) -> np.ndarray:
    """``(r,)`` %sigma of the base parameters (the fit's ``info["percent_sigma"]``), NaN where absent."""
    pct = model.info.get("percent_sigma")
    arr = np.asarray(pct if pct is not None else np.nan, dtype=float)
    return arr if arr.shape == model.theta_base.shape else np.full(model.theta_base.shape, np.nan)


def _dataset_hash(dataset: Any) -> str | None:
    """A short hash of the training data: a file's bytes, or a :class:`sysid.data.Dataset`'s samples."""
    if dataset is None:
        return None
    if isinstance(dataset, (str, Path)):
        path = Path(dataset)
        if not path.is_file():
            raise ModelError(f"training data file not found: {path}")
        return hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    frame = getattr(dataset, "frame", None)
    if frame is None:
        raise ModelError(f"dataset must be a file path or a sysid Dataset, got {type(dataset).__name__}")
    return hashlib.sha256(pd.util.hash_pandas_object(frame, index=False).to_numpy().tobytes()).hexdigest()[:16]


def _toml_ready(value: Any) -> Any:
    """``value`` with numpy types as Python ones, ``None`` entries dropped (TOML has no null), ``-0.0`` as ``0.0``."""
    if isinstance(value, dict):
        return {str(k): _toml_ready(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_toml_ready(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and value == 0.0:   # a coupling matrix's -0.0 (an inverse's) reads as a sign
        return 0.0
    return value


def _transmission(model: LinearModel) -> np.ndarray | None:
    """The drive's transmission ``R`` ``(nm, nv)`` (``theta_motor = R q``), or ``None`` (``R = 1``)."""
    return None if model.drive.transmission is None else model.drive.matrix(model.robot.nv)


def _motor_row(name: str) -> int | None:
    owner = name.rsplit(".", 1)[0]
    if owner.startswith("motor_") and owner[6:].isdecimal():
        return int(owner[6:]) - 1
    return None


def _stored_in(terms: list[str], in_urdf: set[str]) -> str:
    inside = [t in in_urdf for t in terms]
    return "urdf" if all(inside) else "sidecar" if not any(inside) else "urdf+sidecar"


def _write_urdf(model: LinearModel, names: list[str]) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, set[str]]:
    """``(URDF text, its bodies read back (10 nb,), damping (nv,), Coulomb (nv,), names held by the URDF)``."""
    robot, ni = model.robot, 10 * model.robot.nbodies
    theta = np.asarray(model.theta, dtype=float)
    damping, coulomb, folded = model.drive.per_joint_friction(theta[ni:], robot.nv)
    in_urdf = {n for n, f in zip(names[ni:], folded) if f}
    label = f"{model.name} ({model.type_name}, method {model.method})"
    try:
        text = build_urdf(robot, theta[:ni], damping, coulomb,
                          comment=f"inertials and joint dynamics identified by sysid: model {label}")
    except RobotError as exc:
        advice = ("; the consistent fit's result is not physically valid (an inaccurate solve?): refit it"
                  if model.method == "consistent" else
                  f"; method {model.method!r} stores one realization of the base parameters, not physical bodies: "
                  "fit lr-consistent to export a URDF")
        raise ModelError(f"cannot export model {label}: {exc}{advice}") from None
    back = urdf_parameters(robot, text)
    err = float(np.max(np.abs(back - theta[:ni])))
    if err > ROUND_TRIP_TOL * max(1.0, float(np.max(np.abs(theta[:ni])))):
        raise ModelError(f"cannot export model {label}: the written URDF reads back with bodies off by {err:.3g} "
                         "(its link frames are not the joint frames sysid assumes)")
    return text, back, damping, coulomb, in_urdf | set(names[:ni])


def _parameter_table(model: LinearModel, names: list[str], back: np.ndarray, in_urdf: set[str]) -> pd.DataFrame:
    """The rows of ``parameters.csv`` (module docstring): standard parameters, then base parameters."""
    ni = 10 * model.robot.nbodies
    theta, basis, sigma = np.asarray(model.theta, dtype=float), model.base, _base_sigma_percent(model)
    nominal = model.urdf_values()  # the source URDF's values; NaN for what a URDF cannot hold
    units = parameter_units(model.robot, model.drive)
    exported = theta.copy()
    exported[:ni] = back
    own = {int(b): sigma[i] for i, b in enumerate(basis.base) if not np.any(basis.beta[i])}
    rows = [{"kind": "standard", "name": n, "value": theta[k], "sigma_percent": own.get(k, np.nan),
             "urdf": nominal[k], "exported": exported[k], "stored_in": "urdf" if n in in_urdf else "sidecar",
             "unit": units[k][0], "side": units[k][1], "definition": "", "urdf_lacks": ""}
            for k, n in enumerate(names)]
    nominal_b, lacks = base_known_values(basis, nominal)
    exported_b = basis.project(exported)
    for i, (b, name, definition) in enumerate(zip(basis.base, base_parameter_names(basis, names),
                                                  base_definitions(basis, names))):
        terms = [names[b]] + [names[j] for j, c in zip(basis.dependent, basis.beta[i]) if abs(c) > 1e-12]
        rows.append({"kind": "base", "name": name, "value": model.theta_base[i],
                     "sigma_percent": sigma[i], "urdf": nominal_b[i], "exported": exported_b[i],
                     "stored_in": _stored_in(terms, in_urdf), "unit": units[b][0], "side": units[b][1],
                     "definition": definition, "urdf_lacks": " ".join(names[j] for j in lacks[i])})
    return pd.DataFrame(rows, columns=["kind", "name", "value", "sigma_percent", "urdf", "exported", "stored_in",
                                       "unit", "side", "definition", "urdf_lacks"])


def _and(items: list[str]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]


def _armature_note(model: LinearModel) -> str:
    """The rotor inertia per joint, its share of the model's ``H_jj`` at the neutral configuration, off-diagonals."""
    joints, A = model.robot.joint_names, model.rotor_mass_matrix()
    H0 = model.mass_matrix(model.robot.neutral()[None])[0] if model.has("mass_matrix") else None
    diag = [f"{j} {A[k, k]:.3g}" + (f" ({100 * A[k, k] / H0[k, k]:.0f} %)" if H0 is not None and H0[k, k] > 0 else "")
            for k, j in enumerate(joints) if A[k, k] != 0]
    off = [f"{joints[a]}-{joints[b]} {A[a, b]:.3g}" for a in range(len(joints)) for b in range(a + 1, len(joints))
           if A[a, b] != 0]
    share = ", with its share of the model's H_jj at q = 0" if H0 is not None else ""
    return (f"rotor inertia ([transmission].armature = R^T diag(Ia) R [kg m^2], to add to H(q)); per joint{share}: "
            + ", ".join(diag) + (f"; off the diagonal (coupled motors): {', '.join(off)}" if off else ""))


def _friction_note(model: LinearModel, left: list[str]) -> str:
    """Which motors couple which joints' friction, and the sidecar terms that hold that friction."""
    joints, nv = model.robot.joint_names, model.robot.nv
    R = model.drive.matrix(nv)
    motors = sorted({k for k in map(_motor_row, left) if k is not None and k < R.shape[0]})
    by = "; ".join(f"motor_{k + 1} turns {_and([joints[j] for j in np.flatnonzero(R[k])])}"
                   for k in motors if np.count_nonzero(R[k]) > 1)
    groups = [_and([joints[j] for j in g]) for g in model.drive.coupled_friction_groups(nv)]
    return (f"coupled friction ({by}): the URDF's <dynamics> of {_and(groups)} hold 0 and all their friction is in "
            f"[parameters]: {', '.join(left)} (motor side: tau = R^T (fv theta_dot + fc tanh(theta_dot / "
            "(|R_kk| coulomb_eps))), theta_dot = R qd, R = [transmission].matrix)")


def _notes(model: LinearModel, names: list[str], in_urdf: set[str], sidecar_name: str) -> list[str]:
    """The export's notes: first whether the URDF alone is the model (one line), then what it leaves out and where."""
    joints = model.robot.joint_names
    left = [n for n in names[10 * model.robot.nbodies:] if n not in in_urdf]
    rotor = [n for n in left if n.endswith(".Ia")]
    friction = [n for n in left if n.endswith((".fv", ".fc"))]
    offsets = [n for n in left if n.endswith(".off")]
    other = [n for n in left if n not in rotor + friction + offsets]
    kinds, details, to_tau = [], [], []

    def count(n: int, what: str) -> str:
        return f"{n} {what}{'s' if n != 1 else ''}"

    if rotor:
        joints_with_rotor = int(np.count_nonzero(np.diag(model.rotor_mass_matrix())))
        kinds.append(f"the rotor inertia of {count(joints_with_rotor, 'joint')}")
        details.append(_armature_note(model))
    if friction:
        groups = [[joints[j] for j in g] for g in model.drive.coupled_friction_groups(model.robot.nv)]
        kinds.append(f"the coupled friction of {_and([_and(g) for g in groups]) if groups else 'some joints'}")
        to_tau.append("friction")
        details.append(_friction_note(model, friction))
    if offsets:
        kinds.append(f"the torque offsets of {count(len(offsets), 'joint')}")
        to_tau.append("torque offsets")
        details.append(f"torque offsets (tau0 [N m or N], added to tau): [parameters] {', '.join(offsets)}")
    if other:
        kinds.append(count(len(other), "other drive term"))
        to_tau.append("other drive terms")
        details.append(f"other drive terms: [parameters] {', '.join(other)}")
    notes = []
    if kinds:
        add = (["[transmission].armature to H(q)"] if rotor else []) + \
              ([f"the sidecar's {_and(to_tau)} to tau"] if to_tau else [])
        notes.append(f"the URDF alone is not the identified model: it leaves out {_and(kinds)} (all in "
                     f"{sidecar_name}); a simulator must add {_and(add)} to reproduce the model")
        notes += details
    if model.friction in ("coulomb", "both") and model.friction_eps > 0:
        notes.append(f"the URDF's Coulomb friction is fc sign(qd); the model used tanh(qd / {model.friction_eps:g}) "
                     "(coulomb_eps in the sidecar)")
    if model.info.get("verified") is False:
        notes.append("the consistent fit's pseudo-inertias were not verified above their margin (see [fit]); "
                     "the URDF's bodies pass sysid's inertia check")
    at_bound = model.info.get("bodies_at_bound") or []
    if at_bound:
        margin = model.info.get("least_squares_margin")
        why = (f"the data ask for non-physical bodies (the unconstrained least-squares fit has no physical "
               f"realization, margin {margin:.3g} kg m^2), so " if isinstance(margin, float) and margin < 0 else "")
        notes.append(f"the bodies of {_and(list(at_bound))} are at the physical-consistency bound: {why}their "
                     "smallest principal second moments are the constraint's (about epsilon), not identified; "
                     "their inertias in the URDF are near-singular by the fit's choice, not by measurement")
    if np.all(np.isnan(_base_sigma_percent(model))):
        notes.append("the model gives no %sigma of its base parameters: sigma_percent is NaN")
    return notes


_FIT_KEYS = ("rank", "n_parameters", "structural_rank", "structural", "samples", "rows", "condition_number",
             "rms_residual", "solver", "status", "objective", "min_pseudo_inertia_eigenvalue", "verified",
             "bodies_at_bound", "least_squares_margin", "fit_seconds")
_NOT_OPTIONS = ("info", "label", "method", "friction", "friction_eps", "drive", "drive_model")


def build_export(model: Model, urdf_name: str = "model.urdf", dataset_hash: str | None = None) -> ExportFiles:
    """Build the three outputs of an export in memory (see the module docstring); nothing is written.

    Args:
        model: a fitted model; only a :class:`sysid.identifiers.LinearModel` has physical parameters.
        urdf_name: the URDF's file name, recorded in the sidecar.
        dataset_hash: a hash of the training data, recorded in the sidecar (``None``: the model's own
            ``info["dataset_hash"]`` if it has one).

    Raises:
        ModelError: a model without physical parameters, a non-physical body (OLS / ridge realizations: fit
            ``lr-consistent``), or a URDF that does not read back as the model's bodies.
    """
    model = _check_exportable(model)
    robot, ni = model.robot, 10 * model.robot.nbodies
    names, R = model.column_names(), _transmission(model)
    text, back, damping, coulomb, in_urdf = _write_urdf(model, names)
    notes = _notes(model, names, in_urdf, export_paths(urdf_name)[1].name)
    drive_phi = np.asarray(model.theta, dtype=float)[ni:]
    options = {k: v for k, v in model.config.items()
               if k not in _NOT_OPTIONS and (v is None or isinstance(v, (str, int, float, bool)))}
    sidecar = {
        "format": FORMAT,
        "written_by": f"sysid {__version__}",
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "urdf": urdf_name,
        "urdf_hash": urdf_hash(text),
        "source": {"robot": robot.name, "urdf": str(Path(robot.urdf_path).resolve()),
                   "urdf_given": str(robot.urdf_path), "urdf_hash": urdf_hash(robot.urdf_text),
                   "joints": list(robot.joint_names), "passive_joints": list(robot.passive_joints),
                   "dataset_hash": dataset_hash or model.info.get("dataset_hash")},
        "model": {"type": model.type_name, "label": model.name, "method": model.method, "friction": model.friction,
                  "coulomb": "none" if model.friction in ("none", "viscous") else
                  ("sign(qd)" if model.friction_eps <= 0 else "tanh(qd / coulomb_eps)"
                   + ("; a motor's (motor_k.fc): tanh(theta_dot_k / (|R_kk| coulomb_eps)), theta_dot = R qd, R = "
                      "[transmission].matrix" if model.drive.transmission is not None else "")),
                  "coulomb_eps": model.friction_eps, "options": options, "drive": model.drive.to_dict()},
        "fit": {k: model.info[k] for k in _FIT_KEYS if model.info.get(k) is not None},
        "urdf_dynamics": {"joints": list(robot.joint_names), "damping": damping, "friction": coulomb,
                          "coupled_joints": [robot.joint_names[j] for g in
                                             model.drive.coupled_friction_groups(robot.nv) for j in g],
                          "sidecar_friction": [n for n in names[ni:] if n.endswith((".fv", ".fc"))
                                               and n not in in_urdf]},
        "transmission": {"matrix": R, "armature": model.rotor_mass_matrix() if model.drive.rotor_inertia else None},
        "parameters": dict(zip(names[ni:], drive_phi.tolist())),
        "notes": notes,
    }
    return ExportFiles(text, _toml_ready(sidecar), _parameter_table(model, names, back, in_urdf), notes)


# ====================================================================== files
def export_model(model: Model, out_urdf: str | Path, overwrite: bool = False, dataset: Any = None,
                 overwrite_hint: str = "overwrite=True", inputs: Sequence[tuple[str, str | Path]] = ()
                 ) -> ExportResult:
    """Write a model's URDF, sidecar and parameter table (see the module docstring).

    Args:
        model: a fitted model with physical parameters (``lr``, ``lr-ridge``, ``lr-consistent``).
        out_urdf: the URDF to write; the sidecar and table go beside it (:func:`export_paths`).
        overwrite: replace existing output files (never an input: the model's own URDF, the ``dataset`` file).
        dataset: the training data, to record its hash: a file path (its bytes are hashed) or a
            :class:`sysid.data.Dataset` (its samples are hashed); ``None``: the model's own record if any.
        overwrite_hint: how the messages name the overwrite switch (``sysid export``: ``"--overwrite"``).
        inputs: further ``(what, path)`` files never to replace (``sysid export``: the URDF the run was identified
            from).

    Returns:
        The :class:`ExportResult`.

    Raises:
        ModelError: an output that is an input (even with ``overwrite``), an existing output without
            ``overwrite`` (nothing is written), an output path that is a directory, or see :func:`build_export`.
    """
    paths = export_paths(out_urdf)
    for path in paths:
        if path.is_dir():
            raise ModelError(f"{path} is a directory; give the URDF file to write, e.g. {path / 'model.urdf'}")
    protected = [(what, Path(path)) for what, path in inputs]
    protected += ([("the model's own URDF", Path(model.robot.urdf_path))] if getattr(model.robot, "urdf_path", None)
                  else [])
    if isinstance(dataset, (str, Path)):
        protected.append(("the training data", Path(dataset)))
    for path in paths:
        for what, source in protected:
            if path.exists() and source.exists() and same_file(path, source):
                raise ModelError(f"{path} is {what}; an input is never replaced, even with {overwrite_hint}: write "
                                 "the export elsewhere")
    existing = [str(p) for p in paths if os.path.lexists(p)]   # a dangling symlink is never replaced unasked
    if existing and not overwrite:
        raise ModelError(f"{', '.join(existing)} already exist{'s' if len(existing) == 1 else ''}; pass "
                         f"{overwrite_hint} to replace {'it' if len(existing) == 1 else 'them'}")
    import tomli_w  # only the writer needs it (reading is the standard library's tomllib)

    files = build_export(model, paths[0].name, _dataset_hash(dataset))
    atomic_write_bytes(paths[0], files.urdf.encode())
    atomic_write_bytes(paths[1], (f"# what {paths[0].name} cannot say (sysid export)\n"
                                  + tomli_w.dumps(files.sidecar)).encode())
    atomic_write_bytes(paths[2], files.table.to_csv(index=False, float_format="%.17g").encode())
    return ExportResult(paths[0], paths[1], paths[2], files.notes)
