r"""A drive model as a torch module with physically signed coefficients: DeLaN's structured drive part.

The torques of :class:`~sysid.robot.regression.DriveModel` (the same columns linear regression fits), with every
coefficient that must be ``>= 0`` behind a softplus, so the sign holds for any weights:

.. math::

    \tau_d(\dot q, \ddot q) = A^\top\bigl(f_v \circ v + f_c \circ \tanh(v / \varepsilon)\bigr) + \tau_0
        + R^\top \operatorname{diag}(I_a) R \ddot q, \qquad v = A \dot q,

with ``A = R`` (the motors reaching the selected joints; friction per motor, ``eps_k = |R_kk| eps``) or
``A = E`` (the selected joints' rows of the identity; friction per joint), and

* ``f_v = s_v softplus(phi_v)``, ``f_c = s_c softplus(phi_c)``, ``I_a = s_I softplus(phi_I)`` (all ``>= 0``),
* ``tau_0 = s_0 phi_0`` (an offset has no sign).

The scales ``s`` (buffers, set by :meth:`DriveTerms.set_scales` from the training data) make a unit raw
parameter move the torque by about one standard deviation, so Adam's steps suit every term whatever its
units (a TX40 motor's rotor inertia is ``1e-4`` kg m^2).

What the terms mean for the dynamics (all exact, no approximation):

* the rotor inertia adds the constant ``H_r = R^T diag(I_a) R >= 0`` to the mass matrix, and its kinetic energy
  ``qd^T H_r qd / 2`` to the energy;
* friction dissipates ``P_d = qd^T tau_f = v^T (f_v v + f_c tanh(v / eps)) >= 0`` (each term is ``>= 0``);
* an offset is a constant force: its power ``qd^T tau_0`` is the rate of ``tau_0^T q`` (a linear potential).

So the input power is ``qd^T B u = d/dt (E_rigid + E_rotor - tau_0^T q) + P_d``, which is ``qd^T tau`` of the whole
inverse model; DeLaN's energy loss compares exactly that with ``qd^T B u`` (see :mod:`sysid.identifiers.delan`).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from sysid.robot.regression import DriveModel

__all__ = ["DriveTerms", "INIT_RAW"]

#: initial raw value of the signed coefficients: ``softplus(-2) = 0.13`` of their scale.
INIT_RAW = -2.0


def _inv_softplus(x: np.ndarray) -> np.ndarray:
    return np.where(x > 20, x, np.log(np.expm1(np.maximum(x, 1e-30))))


class DriveTerms(nn.Module):
    """The drive torques of a :class:`~sysid.robot.regression.DriveModel` (non-empty) for ``nv`` joints.

    Args:
        drive: the drive model (which terms, the transmission, the smoothing).
        nv: number of joints.

    Raises:
        ModelError: the drive does not fit ``nv`` joints (from :meth:`DriveModel.matrix`).
    """

    def __init__(self, drive: DriveModel, nv: int):
        super().__init__()
        self.drive = drive
        R = drive.matrix(nv)
        joints, motors = drive.selected_joints(nv), drive.selected_motors(nv)
        E = np.eye(nv)[joints]
        if drive.side == "joint":
            A, eps = E, np.full(len(joints), drive.friction_eps)
        else:
            A, eps = R[motors], drive._smoothing(R)[motors]
        self.viscous = drive.friction in ("viscous", "both")
        self.coulomb = drive.friction in ("coulomb", "both")
        self.sign = drive.friction_eps <= 0
        for name, value in (("A", A), ("eps", np.where(eps > 0, eps, 1.0)), ("E", E), ("Rm", R[motors])):
            self.register_buffer(name, torch.tensor(value, dtype=torch.float64), persistent=False)
        nf, nj, nm = A.shape[0], len(joints), len(motors)
        sizes = {"fv": nf if self.viscous else 0, "fc": nf if self.coulomb else 0,
                 "off": nj if drive.offset else 0, "Ia": nm if drive.rotor_inertia else 0}
        self.terms = [k for k, n in sizes.items() if n]
        for k in self.terms:
            init = 0.0 if k == "off" else INIT_RAW
            setattr(self, f"phi_{k}", nn.Parameter(torch.full((sizes[k],), init, dtype=torch.float64)))
            self.register_buffer(f"scale_{k}", torch.ones(sizes[k], dtype=torch.float64))

    # ------------------------------------------------------------------ coefficients
    def coefficient(self, term: str) -> torch.Tensor:
        """The physical coefficients of ``term`` (``fv``, ``fc``, ``off``, ``Ia``).

        ``s softplus(phi)``, or ``s phi`` for the offsets.
        """
        phi, scale = getattr(self, f"phi_{term}"), getattr(self, f"scale_{term}")
        return scale * (phi if term == "off" else F.softplus(phi))

    def parameters_vector(self) -> np.ndarray:
        """``(k,)`` the coefficients in the order of :meth:`DriveModel.names` (``fv, fc, off, Ia``)."""
        with torch.no_grad():
            return np.concatenate([self.coefficient(k).to("cpu", torch.float64).numpy() for k in self.terms])

    def rotor_mass_matrix(self) -> torch.Tensor:
        """``H_r = R^T diag(I_a) R`` ``(nv, nv)`` (zero without rotor inertia)."""
        if "Ia" not in self.terms:
            nv = self.E.shape[1]
            return torch.zeros(nv, nv, dtype=self.E.dtype, device=self.E.device)
        return self.Rm.t() @ (self.coefficient("Ia")[:, None] * self.Rm)

    # ------------------------------------------------------------------ torques
    def velocity_torque(self, qd: torch.Tensor) -> torch.Tensor:
        """``(N, nv)`` friction and offsets, ``A^T (f_v v + f_c tanh(v / eps)) + tau_0`` (no rotor inertia)."""
        tau = torch.zeros_like(qd)
        if self.viscous or self.coulomb:
            v = qd @ self.A.t()
            f = torch.zeros_like(v)
            if self.viscous:
                f = f + self.coefficient("fv") * v
            if self.coulomb:
                f = f + self.coefficient("fc") * (torch.sign(v) if self.sign else torch.tanh(v / self.eps))
            tau = tau + f @ self.A
        if "off" in self.terms:
            tau = tau + self.coefficient("off") @ self.E
        return tau

    def forward(self, qd: torch.Tensor, qdd: torch.Tensor | None = None) -> torch.Tensor:
        """``(N, nv)`` the drive torque ``tau_d(qd, qdd)`` (the rotor inertia's part only when ``qdd`` is given)."""
        tau = self.velocity_torque(qd)
        if qdd is not None and "Ia" in self.terms:
            tau = tau + (self.coefficient("Ia") * (qdd @ self.Rm.t())) @ self.Rm
        return tau

    @torch.no_grad()
    def start_from(self, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray, weight: np.ndarray) -> np.ndarray:
        """Set the coefficients to the bounded least-squares fit of the drive torque to ``tau``; returns them.

        ``min_phi sum_n,j ((D_j(qd_n, qdd_n) phi - tau_nj) / weight_j)^2`` with the signed coefficients ``>= 0``
        (:func:`scipy.optimize.lsq_linear`); each raw parameter is then ``softplus^-1(phi / s)`` (a coefficient at
        its bound starts at ``1e-6`` of its scale) or ``phi / s`` (offsets). Call after :meth:`set_scales`.

        Args:
            qd: ``(N, nv)`` velocities.
            qdd: ``(N, nv)`` accelerations.
            tau: ``(N, nv)`` the torque the drive alone should explain (e.g. a prior model's residual).
            weight: ``(nv,)`` per-joint divisors (the torques' standard deviations).
        """
        from scipy.optimize import lsq_linear

        w = np.asarray(weight, dtype=float)
        D = self.drive.columns(qd, qdd) / w[:, None]                                        # (N, nv, k)
        signed = np.concatenate([np.full(getattr(self, f"phi_{k}").numel(), k != "off") for k in self.terms])
        lower = np.where(signed, 0.0, -np.inf)
        phi = lsq_linear(D.reshape(-1, D.shape[-1]), (np.asarray(tau, dtype=float) / w).ravel(),
                         bounds=(lower, np.inf)).x
        start = 0
        for k in self.terms:
            raw, scale = getattr(self, f"phi_{k}"), getattr(self, f"scale_{k}").cpu().numpy()
            c = phi[start:start + raw.numel()] / scale
            start += raw.numel()
            raw.copy_(torch.as_tensor(c if k == "off" else _inv_softplus(np.maximum(c, 1e-6))))
        return phi

    # ------------------------------------------------------------------ scales
    @torch.no_grad()
    def set_scales(self, qd: np.ndarray, qdd: np.ndarray, tau_scale: np.ndarray) -> None:
        """Scale each coefficient so that a unit raw value moves the torque by about its standard deviation.

        ``s_k = 1 / rms_n,j(D_jk(qd_n, qdd_n) / tau_scale_j)`` of its column ``D_k`` (``1`` for an unexcited one).

        Args:
            qd: ``(N, nv)`` training velocities.
            qdd: ``(N, nv)`` training accelerations.
            tau_scale: ``(nv,)`` the torques' standard deviations per joint.
        """
        D = self.drive.columns(qd, qdd) / np.asarray(tau_scale, dtype=float)[:, None]     # (N, nv, k)
        rms = np.sqrt(np.mean(D ** 2, axis=(0, 1)))
        scale = np.where(rms > 1e-12, 1.0 / np.where(rms > 1e-12, rms, 1.0), 1.0)
        start = 0
        for k in self.terms:
            buf = getattr(self, f"scale_{k}")
            buf.copy_(torch.as_tensor(scale[start:start + buf.numel()]))
            start += buf.numel()
