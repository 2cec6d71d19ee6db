"""DeLaN, the Deep Lagrangian Network: ``H(q) = L L^T``, ``g(q)``, torques through the Euler-Lagrange equation.

Files, from the identifier down to the kernels:

* :mod:`~sysid.identifiers.delan.identifier`: :class:`DeLaN` (options, losses, the underactuated modes, the
  per-joint scales, the URDF prior, fitting);
* :mod:`~sysid.identifiers.delan.model`: :class:`DeLaNModel` and its torch module (the fitted model behind
  :class:`~sysid.identifiers.base.Model`: ``H``, ``c``, ``g``, forward dynamics, energy, drive forces);
* :mod:`~sysid.identifiers.delan.drive_net`: the drive part (friction, offsets, rotor inertia, signed);
* :mod:`~sysid.identifiers.delan.net`: :class:`LagrangianNet`, the network and its two ways to the
  Euler-Lagrange terms;
* :mod:`~sysid.identifiers.delan.jacobian_mlp` and :mod:`~sysid.identifiers.delan.euler_lagrange`: the full
  Jacobian ``dL/dq`` path (few joints);
* :mod:`~sysid.identifiers.delan.tangent` and :mod:`~sysid.identifiers.delan.tangent_kernels`: one tangent row
  and one reverse pass instead (6-7 joints, the scaled network).
"""

from sysid.identifiers.delan.identifier import (
    AUTO_HOLDOUT,
    AUTO_PRIOR_WEIGHTS,
    DELAN_DEFAULTS,
    MODE_WEIGHTS,
    MODES,
    PRIOR_DIAG_BIAS,
    SCALE_SPREAD,
    SCALED_FLOOR,
    SCALED_LAST_GAIN,
    SCALED_LR,
    SCALED_WARMUP,
    DeLaN,
    DeLaNModel,
    initial_scales,
    resolve_scale,
    torque_spread,
)
from sysid.identifiers.delan.model import PRIORS, DeLaNModule
from sysid.identifiers.delan.net import LagrangianNet

__all__ = ["DeLaN", "DeLaNModel", "DeLaNModule", "LagrangianNet", "DELAN_DEFAULTS", "MODES", "MODE_WEIGHTS", "PRIORS",
           "PRIOR_DIAG_BIAS", "AUTO_PRIOR_WEIGHTS", "AUTO_HOLDOUT", "SCALE_SPREAD", "SCALED_LR", "SCALED_WARMUP",
           "SCALED_FLOOR", "SCALED_LAST_GAIN", "initial_scales", "resolve_scale", "torque_spread"]
