"""Structure of the learned Coriolis term: the skew-symmetry of ``Ḣ − 2C``.

For Lagrangian dynamics with Christoffel-consistent ``C``, ``N(q, q̇) = Ḣ(q, q̇) − 2 C(q, q̇)`` is
skew-symmetric: ``N + Nᵀ = 0``. Two checks (``check`` column), both with the model's ``Ḣ =
mass_matrix_dot(q, q̇)`` (analytic for DeLaN; else central finite differences of ``mass_matrix`` along ``q̇``,
displacement ``1e-5`` rad or m, so an exact model scores ~1e-8 to 1e-6, not 0):

* ``"skew"``: where the model provides a Coriolis *matrix* ``coriolis_matrix(q, qd)`` (the exact model:
  Pinocchio's ``C``; the physically consistent linear fit) the per-sample ``‖N + Nᵀ‖_F / ‖N‖_F`` (samples
  with ``‖N‖_F`` at round-off level are left out); ``residual`` is its mean, ``residual_max`` its maximum.
  Most models only give ``c = C q̇``, so this is often not available.
* ``"energy-identity"``: the weaker, universal consequence ``q̇ᵀ N q̇ = 0 ⇔ q̇ᵀ ĉ = ½ q̇ᵀ Ḣ q̇``, which needs only
  ``mass_matrix`` and ``coriolis``. With ``r_k = q̇ᵀĉ − ½ q̇ᵀḢq̇`` [W]: ``residual = RMS(r) / RMS(½ q̇ᵀḢq̇)``
  and ``residual_max = max |r| / RMS(½ q̇ᵀḢq̇)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sysid.diagnostics._common import NOT_AVAILABLE, OK, call, check_inputs, subsample

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.identifiers import Model
    from sysid.robot import Robot

__all__ = ["skew_symmetry", "STRUCTURE_COLUMNS"]

STRUCTURE_COLUMNS = ["model", "check", "n", "residual", "residual_max", "status"]


def skew_symmetry(model: Model, dataset: Dataset, robot: Robot, max_samples: int | None = 2000,
                  seed: int = 0) -> pd.DataFrame:
    """Skew-symmetry of ``Ḣ − 2Ĉ`` and the energy identity ``q̇ᵀĉ = ½ q̇ᵀḢq̇`` over the data.

    Args:
        model: the fitted model.
        dataset: states ``q, q̇`` (a random subset of at most ``max_samples``).
        robot: the exact robot (the model's must be the same; not checked here, see ``run_all``).
        max_samples: cap on the number of samples (None: all).
        seed: seed of the subset.

    Returns:
        Two rows (``check = "skew"`` and ``"energy-identity"``), columns :data:`STRUCTURE_COLUMNS`.
    """
    check_inputs([model], robot, dataset)
    idx = subsample(len(dataset), max_samples, seed)
    q, qd = dataset.q[idx], dataset.qd[idx]
    n = len(idx)
    rows = []
    Hd, sH = call(model.mass_matrix_dot, q, qd) if model.has("mass_matrix") else (None, NOT_AVAILABLE)

    # skew-symmetry of N = Hdot - 2 C
    C, sC = call(model.coriolis_matrix, q, qd) if model.has("coriolis_matrix") else (None, NOT_AVAILABLE)
    row = {"model": model.name, "check": "skew", "n": n, "residual": np.nan, "residual_max": np.nan,
           "status": sH if sH != OK else sC}
    if Hd is not None and C is not None:
        N = Hd - 2.0 * C
        norm = np.linalg.norm(N, axis=(1, 2))
        sym = np.linalg.norm(N + np.swapaxes(N, 1, 2), axis=(1, 2))
        keep = norm > 1e-12 * max(1.0, float(norm.max()))
        if keep.any():
            ratio = sym[keep] / norm[keep]
            row.update(n=int(keep.sum()), residual=float(ratio.mean()), residual_max=float(ratio.max()))
        else:
            row.update(n=0, status="not available: N = 0 on every sample (no motion)")
    rows.append(row)

    # the energy identity qd' c = 1/2 qd' Hdot qd
    c, sc = call(model.coriolis, q, qd)
    row = {"model": model.name, "check": "energy-identity", "n": n, "residual": np.nan, "residual_max": np.nan,
           "status": sH if sH != OK else sc}
    if Hd is not None and c is not None:
        half = 0.5 * np.einsum("ni,nij,nj->n", qd, Hd, qd)
        r = np.einsum("ni,ni->n", qd, c) - half
        scale = float(np.sqrt(np.mean(half ** 2)))
        if scale > 0:
            row.update(residual=float(np.sqrt(np.mean(r ** 2)) / scale), residual_max=float(np.max(np.abs(r)) / scale))
        else:
            row.update(status="not available: H does not change along the data")
    rows.append(row)
    return pd.DataFrame(rows, columns=STRUCTURE_COLUMNS)
