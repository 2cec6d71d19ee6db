"""The :class:`Robot`: a Pinocchio model with batched, exact rigid-body dynamics.

Conventions (used everywhere in sysid):
    * ``q`` has shape ``(..., nq)``, ``qd`` and ``qdd`` shape ``(..., nv)``: any number of leading batch
      dimensions, the last one the robot's coordinates. Outputs keep the leading dimensions.
    * Units are SI: rad or m for ``q``, rad/s or m/s for ``qd``, rad/s^2 or m/s^2 for ``qdd``,
      N m or N for generalized forces ``tau``, J for energies.
    * The equation of motion is ``H(q) qdd + C(q, qd) qd + g(q) = tau = B u``, with ``H`` the joint-space
      inertia (mass) matrix, ``C`` Pinocchio's Coriolis matrix (``dH/dt - 2 C`` is skew-symmetric), ``g``
      the gravity torque, ``B`` the actuation matrix (``nv x nu``) and ``u`` the actuator inputs.

All maths is done by Pinocchio in float64. Inverse and forward dynamics use Pinocchio's OpenMP batched
entry points (``rneaInParallel``, ``abaInParallel``); the other quantities loop in C-order over samples.
Configuration-space arithmetic (``q ⊕ v``, ``q1 ⊖ q0``, which differ from ``+``/``-`` for continuous joints)
and one RK4 step on it are methods too, so that every simulation in sysid integrates positions the same way.
The regression built on :meth:`Robot.regressor` lives in :mod:`sysid.robot.regression`.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from sysid.errors import ShapeError

__all__ = ["Robot", "body_inertial", "as_float_array"]

_PARALLEL_MIN = 64  # below this batch size the thread pool costs more than it saves


def body_inertial(theta: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    r"""Mass, centre of mass and rotational inertia about it of one body's standard parameters.

    Args:
        theta: ``(10,)`` ``[m, hx, hy, hz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` (kg, kg m, kg m^2 about the frame origin).

    Returns:
        ``(m [kg], c (3,) [m], I_c (3, 3) [kg m^2])`` with ``c = h / m`` and
        ``I_c = I_bar - m (|c|^2 1 - c c^T)``; ``c = 0`` and ``I_c = I_bar`` when ``m = 0``.
    """
    theta = np.asarray(theta, dtype=float)
    m, h = float(theta[0]), theta[1:4]
    ixx, ixy, iyy, ixz, iyz, izz = theta[4:10]
    ibar = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if m == 0:
        return m, np.zeros(3), ibar
    c = h / m
    return m, c, ibar - m * (float(c @ c) * np.eye(3) - np.outer(c, c))


def as_float_array(x: object, what: str) -> np.ndarray:
    """``x`` as a float array, or a :class:`ShapeError` naming ``what`` when it holds no numbers (a string, a dict)."""
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        import reprlib

        raise ShapeError(f"{what} must be an array of numbers, got {type(x).__name__} {reprlib.repr(x)}") from None


class Robot:
    """A fixed-base robot model with exact, batched dynamics.

    Build one with :func:`sysid.load_robot`; the constructor takes an already built Pinocchio model.

    Args:
        model: the Pinocchio model (fixed base, 1-DoF joints or continuous joints).
        name: the robot's name.
        urdf_path: the URDF it was built from.
        urdf_text: that URDF's text (hashed into datasets so that data and robot can be matched).
        actuated: names of the actuated joints, in the order of the columns of ``B``.

    Attributes:
        name: robot name.
        nq, nv, nu: sizes of ``q``, of ``qd`` (and ``tau``), and of ``u``.
        joint_names: names of the moving joints, in ``v`` order (one per velocity coordinate).
        actuation: ``B``, shape ``(nv, nu)``: ``tau = B @ u``.
        passive_joints: joints without an actuator.
        revolute: ``(nv,)`` flags, True for revolute coordinates.
        position_limits: ``(lower, upper)``, each ``(nq,)`` [rad or m].
        velocity_limits: ``(nv,)`` [rad/s or m/s].
        effort_limits: ``(nv,)`` [N m or N]; 0 for passive joints.
        parameters: standard inertial parameters, ``(10 * nbodies,)``; per body
            ``[m, m cx, m cy, m cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`` (kg, kg m, kg m^2, inertia about the
            joint frame origin), so that ``regressor(q, qd, qdd) @ parameters == inverse_dynamics(q, qd, qdd)``.
    """

    def __init__(self, model: pin.Model, name: str, urdf_path: Path, urdf_text: str, actuated: Sequence[str]):
        self.model = model
        self.name = name
        self.urdf_path = Path(urdf_path)
        self.urdf_text = urdf_text
        self._data = model.createData()
        self.nq = int(model.nq)
        self.nv = int(model.nv)
        self.nbodies = int(model.njoints) - 1
        names = list(model.names)[1:]
        if any(model.joints[i].nv != 1 for i in range(1, model.njoints)):
            raise ValueError("only joints with one velocity coordinate are supported")
        self.joint_names: list[str] = names
        actuated = list(actuated)
        self.actuated_joints = [n for n in names if n in actuated]
        self.passive_joints = [n for n in names if n not in actuated]
        self.nu = len(self.actuated_joints)
        self.actuation = np.zeros((self.nv, self.nu))
        for k, joint in enumerate(self.actuated_joints):
            self.actuation[model.joints[model.getJointId(joint)].idx_v, k] = 1.0
        self.actuation.setflags(write=False)
        self.position_limits = (np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit))
        self.velocity_limits = np.array(model.velocityLimit)
        effort = np.array(model.effortLimit, dtype=float)
        effort[self.actuation.sum(axis=1) == 0] = 0.0
        self.effort_limits = effort
        self.parameters = np.concatenate(
            [model.inertias[i].toDynamicParameters() for i in range(1, model.njoints)])
        self.parameters.setflags(write=False)
        self.gravity_vector = np.array(model.gravity.linear)
        #: ``(nv,)`` True for revolute coordinates (angles, fed to networks as cos/sin), False for prismatic ones.
        self.revolute = [False] * self.nv
        for i in range(1, model.njoints):
            self.revolute[model.joints[i].idx_v] = model.joints[i].shortname().startswith("JointModelR")
        self._pool: pin.ModelPool | None = None
        self.num_threads = max(1, os.cpu_count() or 1)

    def __getstate__(self) -> dict:
        """Pickle without Pinocchio's Data and thread pool (rebuilt on demand), so robots cross processes."""
        state = dict(self.__dict__)
        state["_data"], state["_pool"] = None, None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._data = self.model.createData()

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nq={self.nq}, nv={self.nv}, nu={self.nu}, joints={self.joint_names})"

    # ------------------------------------------------------------------ helpers
    def _check(self, x: np.ndarray, size: int, what: str) -> np.ndarray:
        x = self._shape(x, size, what)
        if not np.all(np.isfinite(x)):
            raise ShapeError(f"{what} contains NaN or infinite values")
        return x

    def check_positions(self, q: np.ndarray, what: str = "q") -> np.ndarray:
        """``q`` as a float array ``(..., nq)``.

        Raises:
            ShapeError: the last dimension is not ``nq``, or ``q`` has NaN or infinite values.
        """
        return self._check(q, self.nq, what)

    def check_velocities(self, v: np.ndarray, what: str = "qd") -> np.ndarray:
        """``v`` (velocities, accelerations or generalized forces) as a float array ``(..., nv)``.

        Raises:
            ShapeError: the last dimension is not ``nv``, or ``v`` has NaN or infinite values.
        """
        return self._check(v, self.nv, what)

    def _inputs(self, *args: tuple[np.ndarray, int, str], finite: bool = True
                ) -> tuple[tuple[int, ...], list[np.ndarray]]:
        """Validate inputs, broadcast their leading dimensions, flatten them to ``(N, size)``.

        ``finite``: also refuse NaN and infinite values.
        """
        arrays = [self._check(x, n, w) if finite else self._shape(x, n, w) for x, n, w in args]
        lead = self._lead(arrays, [w for _, _, w in args])
        flat = [np.ascontiguousarray(np.broadcast_to(a, lead + a.shape[-1:]).reshape(-1, a.shape[-1]))
                for a in arrays]
        return lead, flat

    def _shape(self, x: np.ndarray, size: int, what: str) -> np.ndarray:
        x = as_float_array(x, what)
        if x.ndim == 0 or x.shape[-1] != size:
            raise ShapeError(f"{what} must have shape (..., {size}) for robot {self.name!r}, got {x.shape}")
        return x

    @staticmethod
    def _lead(arrays: list[np.ndarray], whats: list[str]) -> tuple[int, ...]:
        try:
            return np.broadcast_shapes(*(a.shape[:-1] for a in arrays))
        except ValueError:
            raise ShapeError("leading (batch) dimensions do not match: "
                             + ", ".join(f"{w} {a.shape}" for a, w in zip(arrays, whats))) from None

    def _loop(self, fn: Callable[..., np.ndarray], lead: tuple[int, ...], flat: list[np.ndarray],
              out_shape: tuple[int, ...]) -> np.ndarray:
        n = flat[0].shape[0] if flat else 1
        out = np.empty((n,) + out_shape)
        model, data = self.model, self._data
        for k in range(n):
            out[k] = fn(model, data, *(a[k] for a in flat))
        return out.reshape(lead + out_shape)

    def _pool_get(self) -> pin.ModelPool:
        if self._pool is None:
            self._pool = pin.ModelPool(self.model, self.num_threads)
        return self._pool

    def _parallel(self, which: str, lead: tuple[int, ...], flat: list[np.ndarray]) -> np.ndarray:
        n = flat[0].shape[0]
        if n < _PARALLEL_MIN:
            fn = pin.rnea if which == "rnea" else pin.aba
            return self._loop(lambda m, d, *a: fn(m, d, *a), lead, flat, (self.nv,))
        cols = [np.asfortranarray(a.T) for a in flat]  # Pinocchio's batched calls take (size, N)
        out = np.empty((self.nv, n), order="F")
        fn = pin.rneaInParallel if which == "rnea" else pin.abaInParallel
        # Pinocchio's parallel calls set the process's OpenMP thread count, which torch shares: put torch's
        # back, so that a caller's torch.set_num_threads survives a batched RNEA/ABA (torch is not imported here)
        torch = sys.modules.get("torch")
        threads = torch.get_num_threads() if torch is not None else None
        try:
            fn(self.num_threads, self._pool_get(), *cols, out)
        finally:
            if threads is not None:
                torch.set_num_threads(threads)
        return out.T.reshape(lead + (self.nv,))

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix ``H(q)`` (CRBA), symmetric positive definite.

        Args:
            q: positions, ``(..., nq)``.

        Returns:
            ``(..., nv, nv)`` [kg m^2, kg m or kg by entry].
        """
        lead, flat = self._inputs((q, self.nq, "q"))

        def crba(model, data, qk):
            H = pin.crba(model, data, qk)
            return np.triu(H) + np.triu(H, 1).T

        return self._loop(crba, lead, flat, (self.nv, self.nv))

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Pinocchio's Coriolis matrix ``C(q, qd)``, with ``dH/dt - 2 C`` skew-symmetric.

        Args:
            q: positions, ``(..., nq)``.
            qd: velocities, ``(..., nv)``.

        Returns:
            ``(..., nv, nv)``, so that ``C @ qd`` is the Coriolis and centrifugal force [N m or N].
        """
        lead, flat = self._inputs((q, self.nq, "q"), (qd, self.nv, "qd"))
        return self._loop(lambda m, d, qk, vk: pin.computeCoriolisMatrix(m, d, qk, vk).copy(), lead, flat,
                          (self.nv, self.nv))

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Generalized forces ``tau = H(q) qdd + c(q, qd) + g(q)`` (RNEA).

        Args:
            q: positions, ``(..., nq)``.
            qd: velocities, ``(..., nv)``.
            qdd: accelerations, ``(..., nv)``.

        Returns:
            ``(..., nv)`` [N m or N].
        """
        lead, flat = self._inputs((q, self.nq, "q"), (qd, self.nv, "qd"), (qdd, self.nv, "qdd"))
        return self._parallel("rnea", lead, flat)

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis and centrifugal forces ``c(q, qd) = C(q, qd) qd``, ``(..., nv)`` [N m or N]."""
        lead, flat = self._inputs((q, self.nq, "q"), (qd, self.nv, "qd"))
        zero = np.zeros_like(flat[1])
        with_velocity = self._parallel("rnea", lead, [flat[0], flat[1], zero])
        return with_velocity - self._parallel("rnea", lead, [flat[0], zero, zero])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity forces ``g(q) = dV/dq``, ``(..., nv)`` [N m or N]."""
        lead, flat = self._inputs((q, self.nq, "q"))
        zero = np.zeros((flat[0].shape[0], self.nv))
        return self._parallel("rnea", lead, [flat[0], zero, zero])

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Accelerations ``qdd = H(q)^-1 (tau - c(q, qd) - g(q))`` (ABA).

        Args:
            q: positions, ``(..., nq)``.
            qd: velocities, ``(..., nv)``.
            tau: generalized forces, ``(..., nv)`` [N m or N]; for actuator inputs use ``u @ B.T``.

        Returns:
            ``(..., nv)`` [rad/s^2 or m/s^2].
        """
        lead, flat = self._inputs((q, self.nq, "q"), (qd, self.nv, "qd"), (tau, self.nv, "tau"))
        return self._parallel("aba", lead, flat)

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Kinetic energy ``T = qd^T H(q) qd / 2``, ``(...)`` [J]."""
        lead, flat = self._inputs((q, self.nq, "q"), (qd, self.nv, "qd"))
        return self._loop(lambda m, d, qk, vk: pin.computeKineticEnergy(m, d, qk, vk), lead, flat, ())

    def potential_energy(self, q: np.ndarray) -> np.ndarray:
        """Gravitational potential energy ``V(q)`` (zero at the joint frames' origins), ``(...)`` [J]."""
        lead, flat = self._inputs((q, self.nq, "q"))
        return self._loop(lambda m, d, qk: pin.computePotentialEnergy(m, d, qk), lead, flat, ())

    def regressor(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint-torque regressor ``Y(q, qd, qdd)`` with ``Y @ parameters = inverse_dynamics(q, qd, qdd)``.

        The equation of motion is linear in the standard inertial parameters (Pinocchio's
        ``computeJointTorqueRegressor``); every sample gives ``nv`` rows.

        Args:
            q: ``(..., nq)`` positions [rad or m].
            qd: ``(..., nv)`` velocities [rad/s or m/s].
            qdd: ``(..., nv)`` accelerations [rad/s^2 or m/s^2].

        Returns:
            ``(..., nv, 10 * nbodies)``: columns ordered as :attr:`parameters` (per body ``m``, ``m c``
            [kg m], rotational inertia at the joint frame [kg m^2]).
        """
        lead, flat = self._inputs((q, self.nq, "q"), (qd, self.nv, "qd"), (qdd, self.nv, "qdd"))
        return self._loop(lambda m, d, *a: pin.computeJointTorqueRegressor(m, d, *a).copy(), lead, flat,
                          (self.nv, 10 * self.nbodies))

    def energy_regressor(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Energy regressor ``e(q, qd)`` with ``e @ parameters = kinetic_energy(q, qd) + potential_energy(q)``.

        The kinetic and potential energies are linear in the standard parameters:
        ``T + V = (e_T(q, qd) + e_V(q)) theta`` (Pinocchio's kinetic and potential energy regressors).

        Args:
            q: positions, ``(..., nq)``.
            qd: velocities, ``(..., nv)``.

        Returns:
            ``(..., 10 * nbodies)`` [J per parameter unit]; columns ordered as :attr:`parameters`.
        """
        lead, flat = self._inputs((q, self.nq, "q"), (qd, self.nv, "qd"))
        return self._loop(lambda m, d, qk, vk: pin.computeKineticEnergyRegressor(m, d, qk, vk)
                          + pin.computePotentialEnergyRegressor(m, d, qk), lead, flat, (10 * self.nbodies,))

    # ------------------------------------------------------------------ configuration space
    def integrate(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``q ⊕ v``: configurations moved along tangent (velocity-coordinate) displacements.

        Per sample this is ``pinocchio.integrate(model, q, v)``: a revolute or prismatic coordinate is
        added to (``q + v`` when ``nq == nv``, computed as that sum), a continuous joint's ``(cos, sin)`` pair
        is rotated by its angle. Non-finite values are not refused: they propagate, so that a diverging
        simulation can be stepped and detected by its caller.

        Args:
            q: configurations, ``(..., nq)``.
            v: displacements, ``(..., nv)`` [rad or m]; the leading dimensions broadcast with ``q``'s.

        Returns:
            ``(..., nq)``.

        Raises:
            ShapeError: a wrong last dimension, or leading dimensions that do not broadcast.
        """
        lead, flat = self._inputs((q, self.nq, "q"), (v, self.nv, "v"), finite=False)
        if self.nq == self.nv:
            return (flat[0] + flat[1]).reshape(lead + (self.nq,))
        return self._loop(lambda m, d, qk, vk: pin.integrate(m, qk, vk), lead, flat, (self.nq,))

    def difference(self, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
        """``q1 ⊖ q0``: the tangent displacement ``v`` with ``q0 ⊕ v = q1`` (``pinocchio.difference``).

        ``q1 - q0`` when ``nq == nv``; a continuous joint gives the angle from ``q0`` to ``q1`` in
        ``[-pi, pi]``. Non-finite values propagate, as in :meth:`integrate`.

        Args:
            q0: configurations, ``(..., nq)``.
            q1: configurations, ``(..., nq)``; the leading dimensions broadcast with ``q0``'s.

        Returns:
            ``(..., nv)`` [rad or m].

        Raises:
            ShapeError: a wrong last dimension, or leading dimensions that do not broadcast.
        """
        lead, flat = self._inputs((q0, self.nq, "q0"), (q1, self.nq, "q1"), finite=False)
        if self.nq == self.nv:
            return (flat[1] - flat[0]).reshape(lead + (self.nv,))
        return self._loop(lambda m, d, ak, bk: pin.difference(m, ak, bk), lead, flat, (self.nv,))

    def rk4_step(self, q: np.ndarray, qd: np.ndarray, acceleration: Callable[[np.ndarray, np.ndarray], np.ndarray],
                 h: float) -> tuple[np.ndarray, np.ndarray]:
        """One classical Runge-Kutta (RK4) step of ``qdd = acceleration(q, qd)``, positions on the manifold.

        With ``f = acceleration`` and ``⊕`` = :meth:`integrate`::

            a1 = f(q, qd)
            q2 = q ⊕ (h/2) qd,  v2 = qd + (h/2) a1,  a2 = f(q2, v2)
            q3 = q ⊕ (h/2) v2,  v3 = qd + (h/2) a2,  a3 = f(q3, v3)
            q4 = q ⊕ h v3,      v4 = qd + h a3,      a4 = f(q4, v4)
            q+ = q ⊕ (h/6)(qd + 2 v2 + 2 v3 + v4),   qd+ = qd + (h/6)(a1 + 2 a2 + 2 a3 + a4)

        Local error ``O(h^5)``. An input held over the step (zero-order hold) goes into ``acceleration``, e.g.
        ``lambda q, qd: robot.forward_dynamics(q, qd, tau)``.

        Args:
            q: positions, ``(..., nq)``.
            qd: velocities, ``(..., nv)``.
            acceleration: ``(q (..., nq), qd (..., nv)) -> qdd (..., nv)`` [rad/s^2 or m/s^2].
            h: step [s].

        Returns:
            ``(q+ (..., nq), qd+ (..., nv))`` after ``h``. Non-finite values propagate (no check).
        """
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        a1 = acceleration(q, qd)
        q2, v2 = self.integrate(q, 0.5 * h * qd), qd + 0.5 * h * a1
        a2 = acceleration(q2, v2)
        q3, v3 = self.integrate(q, 0.5 * h * v2), qd + 0.5 * h * a2
        a3 = acceleration(q3, v3)
        q4, v4 = self.integrate(q, h * v3), qd + h * a3
        a4 = acceleration(q4, v4)
        return (self.integrate(q, h / 6.0 * (qd + 2 * v2 + 2 * v3 + v4)),
                qd + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4))

    def frame_position(self, q: np.ndarray, frame: str) -> np.ndarray:
        """World position of a frame (forward kinematics), ``(..., 3)`` [m].

        Args:
            q: positions, ``(..., nq)``.
            frame: a frame name of the model (a link or joint of the URDF).
        """
        if not self.model.existFrame(frame):
            raise ShapeError(f"robot {self.name!r} has no frame {frame!r}")
        fid = self.model.getFrameId(frame)
        lead, flat = self._inputs((q, self.nq, "q"))

        def fk(model, data, qk):
            pin.framesForwardKinematics(model, data, qk)
            return data.oMf[fid].translation

        return self._loop(fk, lead, flat, (3,))

    def locked_joints(self) -> dict[str, float]:
        """The URDF's joints locked out of the model (``load_robot(..., lock=)``): ``{joint: position [rad or m]}``."""
        import xml.etree.ElementTree as ET

        from sysid.robot.reduce import declared_locks

        return declared_locks(ET.fromstring(self.urdf_text))

    def body_links(self) -> list[list[str]]:
        """Per moving joint (:attr:`joint_names` order) the URDF links of the body it moves.

        Its child link first, then the links rigidly attached below it (through fixed or locked joints), whose
        inertias Pinocchio merges into the joint's body (:attr:`parameters` are that composite's).
        """
        out = []
        for name in self.joint_names:
            jid = self.model.getJointId(name)
            out.append([f.name for f in self.model.frames if f.type == pin.FrameType.BODY and f.parentJoint == jid])
        return out

    def bounded_position_limits(self, fallback: tuple = (-np.pi, np.pi), big: float = 1e6
                                ) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` ``(nq,)`` position limits with the unbounded ones replaced by ``fallback``.

        A limit counts as unbounded when it is infinite or beyond ``big`` in magnitude (URDF continuous joints
        and Pinocchio's defaults use ``+-inf`` or ``+-1.79e308``).

        Args:
            fallback: ``(lower, upper)``, scalars or ``(nq,)`` arrays [rad or m].
            big: the magnitude above which a limit is unbounded.
        """
        lo, hi = (np.array(x, dtype=float) for x in self.position_limits)
        flo, fhi = (np.broadcast_to(np.asarray(f, dtype=float), lo.shape) for f in fallback)
        return (np.where(np.isfinite(lo) & (lo > -big), lo, flo),
                np.where(np.isfinite(hi) & (hi < big), hi, fhi))

    def actuator_inputs(self, tau: np.ndarray) -> np.ndarray:
        """The actuator inputs ``u = (B^T B)^-1 B^T tau`` that best produce ``tau`` (least squares).

        Args:
            tau: ``(..., nv)`` generalized forces [N m or N].

        Returns:
            ``(..., nu)``; exact where ``tau`` lies in the range of ``B`` (zero on the passive joints).
        """
        tau = np.asarray(tau, dtype=float)
        u = np.linalg.lstsq(self.actuation, tau.reshape(-1, self.nv).T, rcond=None)[0].T
        return u.reshape(tau.shape[:-1] + (self.nu,))

    def neutral(self) -> np.ndarray:
        """The neutral configuration, ``(nq,)``."""
        return np.array(pin.neutral(self.model))

    def body_inertials(self, parameters: np.ndarray | None = None) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """Each body's mass, centre of mass and inertia about it (:func:`body_inertial`), in ``v`` order.

        Args:
            parameters: ``(10 * nbodies,)``, ordered as :attr:`parameters` (default: this robot's own).

        Returns:
            per body ``(m [kg], c (3,) [m], I_c (3, 3) [kg m^2])``, in the axes of its joint's frame.

        Raises:
            ShapeError: ``parameters`` of another shape.
        """
        theta = self.parameters if parameters is None else np.asarray(parameters, dtype=float)
        if theta.shape != (10 * self.nbodies,):
            raise ShapeError(f"parameters must have shape ({10 * self.nbodies},), got {theta.shape}")
        return [body_inertial(row) for row in theta.reshape(self.nbodies, 10)]

    def with_parameters(self, parameters: np.ndarray) -> Robot:
        """A copy of this robot with other standard inertial parameters (same kinematics and actuation).

        Args:
            parameters: ``(10 * nbodies,)``, ordered as :attr:`parameters`.
        """
        parameters = np.asarray(parameters, dtype=float)
        if parameters.shape != (10 * self.nbodies,):
            raise ShapeError(f"parameters must have shape ({10 * self.nbodies},), got {parameters.shape}")
        model = self.model.copy()
        for i in range(1, model.njoints):
            model.inertias[i] = pin.Inertia.FromDynamicParameters(parameters[10 * (i - 1): 10 * i])
        return Robot(model, self.name, self.urdf_path, self.urdf_text, self.actuated_joints)
