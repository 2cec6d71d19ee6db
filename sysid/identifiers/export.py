r"""The identified model out: a URDF, a sidecar for what URDF cannot say, and a table of every parameter.

:func:`export_model` writes, for a model with physical parameters (the linear-regression models)::

    OUT.urdf                the robot's URDF with the identified bodies and joint <dynamics>
    OUT.sysid.toml          what the URDF cannot hold: drive terms, Coulomb smoothing, the model and its fit
    OUT.parameters.csv      every standard and base parameter: value, %sigma, the source URDF's value

**URDF** (:func:`sysid.robot.urdf_export.build_urdf`): each moving joint's body (mass, centre of mass, inertia
tensor; the composite of the links it carries rigidly) and ``<dynamics damping="fv" friction="fc">`` from the
per-joint viscous (``<joint>.fv``) and Coulomb (``<joint>.fc``) columns, and from the motor-side friction of a
motor that turns one joint only (``r^2 fv`` and ``|r| fc`` on that joint, ``r`` its ratio; a coupled motor's
friction stays in the sidecar). A friction term the model does not have is written as ``0``, so that the URDF states the
identified model and not the source URDF's guesses. The URDF's Coulomb friction is a plain ``fc sign(qd)``: when the fit
used ``tanh(qd / eps)``, ``eps`` is in the sidecar. The text is read back by Pinocchio before anything is written, and
its bodies must equal the model's to ``1e-9`` (relative).

**Which models.** The physically consistent fit (``lr-consistent``) has a physically valid body per joint.
OLS and ridge store *one realization* of their base parameters (``theta_1 = theta_b``, zeros for the dependent
columns), which in general has massless or non-physical bodies: such a model is refused, with the advice to
fit ``lr-consistent``; if its realization happens to pass :func:`sysid.robot.check_inertia` it is exported
(the URDF then reproduces the model's rigid-body torques only where ``theta_b`` determines them, see
``info["structural"]``). A model without physical parameters (DeLaN, the feed-forward nets, the exact
reference) raises :class:`sysid.errors.ModelError`.

**Sidecar** (TOML, read it with :mod:`tomllib`): ``[source]`` (robot, source URDF and its hash, training data
hash), ``[model]`` (type, method, friction model, Coulomb smoothing ``coulomb_eps`` with ``tau_c = fc tanh(qd /
eps)``, or ``sign`` when ``eps = 0``, the drive), ``[fit]`` (rank, condition number, residuals, solver
status ...), ``[urdf_dynamics]`` (what each joint's ``<dynamics>`` holds), ``[transmission]`` (the drive's ``R``,
``theta_motor = R q``, and the rotor inertia it puts on the joints, ``armature = R^T diag(Ia) R`` [kg m^2],
which a simulator adds to ``H(q)``) and ``[parameters]``: every identified
term beyond the rigid bodies (friction, and whatever drive columns the model has: rotor inertia, offsets, coupled
motors), by regressor column name.

**Table** (``parameters.csv``, one row per parameter): ``kind`` (``standard`` / ``base``), ``name``, ``value``,
``sigma_percent`` (the relative standard deviation ``100 sigma / |value|`` where the model provides it, NaN
otherwise — standard parameters that are not base parameters have none: the data do not determine them),
``urdf`` (the source URDF's value: its inertial parameters and ``<dynamics>``; NaN for a term a URDF cannot
hold), ``exported`` (the value the exported files hold, read back from the URDF), ``stored_in`` (``urdf`` or
``sidecar``) and, for base parameters, ``definition`` (``theta_b = theta_1 + beta theta_2`` written out).

Nothing is written unless every file can be: an existing output without ``overwrite`` is refused before
anything is built, and each file is written atomically.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sysid import __version__
from sysid._io import atomic_write_bytes
from sysid.errors import ModelError, RobotError
from sysid.identifiers.base import Model
from sysid.identifiers.linear import LinearModel
from sysid.robot.loading import urdf_hash
from sysid.robot.regression import parameter_names
from sysid.robot.urdf_export import build_urdf, urdf_joint_dynamics, urdf_parameters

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


def _column_names(model: LinearModel) -> list[str]:
    names = model.info.get("parameter_names") or parameter_names(model.robot, model.drive)
    if len(names) != model.theta.shape[0]:
        raise ModelError(f"model {model.name!r}: {model.theta.shape[0]} parameters but {len(names)} column names")
    return [str(n) for n in names]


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
    """``value`` with numpy types as Python ones and ``None`` entries dropped (TOML has no null)."""
    if isinstance(value, dict):
        return {str(k): _toml_ready(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_toml_ready(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def _transmission(model: LinearModel) -> np.ndarray | None:
    """The drive's transmission ``R`` ``(nm, nv)`` (``theta_motor = R q``), or ``None`` (``R = 1``)."""
    return None if model.drive.transmission is None else model.drive.matrix(model.robot.nv)


def _motor_row(name: str) -> int | None:
    owner = name.rsplit(".", 1)[0]
    if owner.startswith("motor_") and owner[6:].isdigit():
        return int(owner[6:]) - 1
    return None


def _joint_friction(joints: list[str], names: list[str], phi: np.ndarray, R: np.ndarray | None
                    ) -> tuple[np.ndarray, np.ndarray, set[str]]:
    r"""Per-joint URDF damping and Coulomb friction of the drive terms, and the names that went into them.

    A joint-side term ``<joint>.fv|fc`` is the joint's own. A motor-side term of motor ``k`` that turns one
    joint only (row ``k`` of ``R`` with one non-zero ``r``) acts on that joint as ``r^2 fv`` (viscous, through
    ``R^T fv R qd``) and ``|r| fc`` (Coulomb, ``R^T fc tanh(r qd / (|r| eps)) = |r| fc tanh(qd / eps)``); a
    coupled motor's terms act on several joints at once, which a URDF cannot say: they stay in the sidecar.
    """
    nv = len(joints)
    damping, coulomb, used = np.zeros(nv), np.zeros(nv), set()
    col = {j: k for k, j in enumerate(joints)}
    for name, value in zip(names, phi):
        owner, _, kind = name.rpartition(".")
        if kind not in ("fv", "fc"):
            continue
        target = damping if kind == "fv" else coulomb
        if owner in col:
            target[col[owner]] += value
            used.add(name)
            continue
        k = _motor_row(name)
        Rm = np.eye(nv) if R is None else R
        if k is None or k >= Rm.shape[0] or np.count_nonzero(Rm[k]) != 1:
            continue
        j = int(np.flatnonzero(Rm[k])[0])
        target[j] += (Rm[k, j] ** 2 if kind == "fv" else abs(Rm[k, j])) * value
        used.add(name)
    return damping, coulomb, used


def _armature(names: list[str], phi: np.ndarray, R: np.ndarray | None, nv: int) -> np.ndarray | None:
    """``R^T diag(Ia) R`` ``(nv, nv)`` of the rotor inertias ``motor_<k>.Ia`` (None without any)."""
    Rm = np.eye(nv) if R is None else R
    A, found = np.zeros((nv, nv)), False
    for name, value in zip(names, phi):
        k = _motor_row(name)
        if name.endswith(".Ia") and k is not None and k < Rm.shape[0]:
            A += value * np.outer(Rm[k], Rm[k])
            found = True
    return A if found else None


def _stored_in(terms: list[str], in_urdf: set[str]) -> str:
    inside = [t in in_urdf for t in terms]
    return "urdf" if all(inside) else "sidecar" if not any(inside) else "urdf+sidecar"


def _combination(names: list[str], base: int, dependent: np.ndarray, beta_row: np.ndarray) -> str:
    terms = [names[base]] + [f"{b:+.6g} {names[j]}" for j, b in zip(dependent, beta_row) if abs(b) > 1e-12]
    return " ".join(terms)


def _write_urdf(model: LinearModel, names: list[str], R: np.ndarray | None
                ) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, set[str]]:
    """``(URDF text, its bodies read back (10 nb,), damping (nv,), Coulomb (nv,), names held by the URDF)``."""
    robot, ni = model.robot, 10 * model.robot.nbodies
    theta = np.asarray(model.theta, dtype=float)
    damping, coulomb, in_urdf = _joint_friction(robot.joint_names, names[ni:], theta[ni:], R)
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
    robot, ni = model.robot, 10 * model.robot.nbodies
    theta, basis, sigma = np.asarray(model.theta, dtype=float), model.base, _base_sigma_percent(model)
    index = {n: k for k, n in enumerate(names)}
    nominal = np.full(theta.shape, np.nan)  # the source URDF's values; NaN for what a URDF cannot hold
    nominal[:ni] = robot.parameters
    for k, (fv, fc) in enumerate(zip(*urdf_joint_dynamics(robot))):
        for suffix, value in (("fv", fv), ("fc", fc)):
            if f"{robot.joint_names[k]}.{suffix}" in index:
                nominal[index[f"{robot.joint_names[k]}.{suffix}"]] = value
    exported = theta.copy()
    exported[:ni] = back
    own = {int(b): sigma[i] for i, b in enumerate(basis.base) if not np.any(basis.beta[i])}
    rows = [{"kind": "standard", "name": n, "value": theta[k], "sigma_percent": own.get(k, np.nan),
             "urdf": nominal[k], "exported": exported[k], "stored_in": "urdf" if n in in_urdf else "sidecar",
             "definition": ""} for k, n in enumerate(names)]
    # a base parameter's URDF value: NaN only where it combines a parameter the URDF does not have (drive terms)
    dep = nominal[basis.dependent]
    unknown = np.isnan(dep)
    nominal_b = nominal[basis.base] + basis.beta @ np.where(unknown, 0.0, dep)
    nominal_b[(np.abs(basis.beta[:, unknown]) > 1e-12).any(axis=1)] = np.nan  # as the definitions read
    exported_b = basis.project(exported)
    for i, b in enumerate(basis.base):
        terms = [names[b]] + [names[j] for j, c in zip(basis.dependent, basis.beta[i]) if abs(c) > 1e-12]
        rows.append({"kind": "base", "name": f"base.{names[b]}", "value": model.theta_base[i],
                     "sigma_percent": sigma[i], "urdf": nominal_b[i], "exported": exported_b[i],
                     "stored_in": _stored_in(terms, in_urdf),
                     "definition": _combination(names, int(b), basis.dependent, basis.beta[i])})
    return pd.DataFrame(rows, columns=["kind", "name", "value", "sigma_percent", "urdf", "exported", "stored_in",
                                       "definition"])


def _notes(model: LinearModel, names: list[str], in_urdf: set[str]) -> list[str]:
    notes = []
    extra = [n for n in names[10 * model.robot.nbodies:] if n not in in_urdf]
    if extra:
        notes.append(f"URDF cannot hold {len(extra)} drive term(s) ({', '.join(extra[:4])}"
                     f"{' ...' if len(extra) > 4 else ''}): they are in the sidecar")
    if model.friction in ("coulomb", "both") and model.friction_eps > 0:
        notes.append(f"the URDF's Coulomb friction is fc sign(qd); the model used tanh(qd / {model.friction_eps:g}) "
                     "(coulomb_eps in the sidecar)")
    if model.info.get("verified") is False:
        notes.append("the consistent fit's pseudo-inertias were not verified above their margin (see [fit]); "
                     "the URDF's bodies pass sysid's inertia check")
    if np.all(np.isnan(_base_sigma_percent(model))):
        notes.append("the model gives no %sigma of its base parameters: sigma_percent is NaN")
    return notes


_FIT_KEYS = ("rank", "n_parameters", "structural_rank", "structural", "samples", "rows", "condition_number",
             "rms_residual", "solver", "status", "objective", "min_pseudo_inertia_eigenvalue", "verified",
             "fit_seconds")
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
    names, R = _column_names(model), _transmission(model)
    text, back, damping, coulomb, in_urdf = _write_urdf(model, names, R)
    notes = _notes(model, names, in_urdf)
    drive_phi = np.asarray(model.theta, dtype=float)[ni:]
    options = {k: v for k, v in model.config.items()
               if k not in _NOT_OPTIONS and (v is None or isinstance(v, (str, int, float, bool)))}
    sidecar = {
        "format": FORMAT,
        "written_by": f"sysid {__version__}",
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "urdf": urdf_name,
        "urdf_hash": urdf_hash(text),
        "source": {"robot": robot.name, "urdf": str(robot.urdf_path), "urdf_hash": urdf_hash(robot.urdf_text),
                   "joints": list(robot.joint_names), "passive_joints": list(robot.passive_joints),
                   "dataset_hash": dataset_hash or model.info.get("dataset_hash")},
        "model": {"type": model.type_name, "label": model.name, "method": model.method, "friction": model.friction,
                  "coulomb": "none" if model.friction in ("none", "viscous") else
                  ("sign(qd)" if model.friction_eps <= 0 else "tanh(qd / coulomb_eps)"),
                  "coulomb_eps": model.friction_eps, "options": options, "drive": model.drive.to_dict()},
        "fit": {k: model.info[k] for k in _FIT_KEYS if k in model.info},
        "urdf_dynamics": {"joints": list(robot.joint_names), "damping": damping, "friction": coulomb},
        "transmission": {"matrix": R, "armature": _armature(names[ni:], drive_phi, R, robot.nv)},
        "parameters": dict(zip(names[ni:], drive_phi.tolist())),
        "notes": notes,
    }
    return ExportFiles(text, _toml_ready(sidecar), _parameter_table(model, names, back, in_urdf), notes)


# ====================================================================== files
def export_model(model: Model, out_urdf: str | Path, overwrite: bool = False, dataset: Any = None) -> ExportResult:
    """Write a model's URDF, sidecar and parameter table (see the module docstring).

    Args:
        model: a fitted model with physical parameters (``lr``, ``lr-ridge``, ``lr-consistent``).
        out_urdf: the URDF to write; the sidecar and table go beside it (:func:`export_paths`).
        overwrite: replace existing output files.
        dataset: the training data, to record its hash: a file path (its bytes are hashed) or a
            :class:`sysid.data.Dataset` (its samples are hashed); ``None``: the model's own record if any.

    Returns:
        The :class:`ExportResult`.

    Raises:
        ModelError: an existing output without ``overwrite`` (nothing is written), an output path that is a
            directory, or see :func:`build_export`.
    """
    paths = export_paths(out_urdf)
    for path in paths:
        if path.is_dir():
            raise ModelError(f"{path} is a directory; give the URDF file to write, e.g. {path / 'model.urdf'}")
    existing = [str(p) for p in paths if p.exists()]
    if existing and not overwrite:
        raise ModelError(f"{', '.join(existing)} exist(s); pass --overwrite (overwrite=True) to replace")
    import tomli_w  # only the writer needs it (reading is the standard library's tomllib)

    files = build_export(model, paths[0].name, _dataset_hash(dataset))
    atomic_write_bytes(paths[0], files.urdf.encode())
    atomic_write_bytes(paths[1], (f"# what {paths[0].name} cannot say (sysid export)\n"
                                  + tomli_w.dumps(files.sidecar)).encode())
    atomic_write_bytes(paths[2], files.table.to_csv(index=False, float_format="%.17g").encode())
    return ExportResult(paths[0], paths[1], paths[2], files.notes)
