"""Handwritten characters for the reacher: the data set of the DeLaN paper, and its generator.

The files (the UCI pen-tip records, their download, the DeLaN reference data) are read by
:mod:`sysid.data.character_files`; this module is the numerical pipeline: :func:`characters_to_dataset`
turns ``(label, (3, T) pen velocity)`` records into reacher trajectories with exact torques, and
:func:`reference_split` is the original work's train/test split.

The pipeline of :func:`characters_to_dataset`, per record:

1. **Positions.** Leading and trailing all-zero velocity samples (pen at rest / padding) are trimmed, one
   resting sample is kept in front, and positions are the cumulative sum ``p_k = sum_{j<=k} v_j``
   [tablet units]; the tablet's y axis becomes the arm plane's z axis.
2. **Placement.** One scale ``s`` [m per tablet unit] for the whole data set (default
   :func:`default_scale`, fixed by the link lengths, not by the data, so characters keep their relative
   sizes and any subset of the data gets the same scale). Each character's bounding-box centre is moved to
   the centre of the workspace box (:func:`workspace_box`), a rectangle in front of the shoulder at
   shoulder height, well inside the reachable annulus ``|l1 - l2| < r < l1 + l2`` and inside the joint
   limits.
3. **Inverse kinematics** (:meth:`TwoLinkArm.inverse_kinematics`), analytic, one elbow branch for all
   samples: ``elbow="down"`` (default, the branch of the reference data) is ``q2 > 0``.
4. **Time.** The arm draws ``slowdown`` (default 8) times slower than the hand wrote: pen sample ``k``
   (``k / 200`` s) is reached at ``t_k = slowdown * k / 200`` s, i.e. one knot every 0.04 s, so that the
   trimmed recordings (61-182 samples) last 2.4-7.3 s like the reference data (81-191 samples at 25 Hz,
   3.2-7.6 s), with joint speeds of a few rad/s at most.
5. **Smooth q(t).** An interpolating quintic B-spline (``scipy.interpolate.make_interp_spline``, ``k=5``,
   not-a-knot ends) through the IK solutions at the knots ``t_k``; q, q̇, q̈ are the spline and its first two
   derivatives evaluated at ``rate`` Hz (``t = 0, 1/rate, ...`` up to the last knot). The spline
   interpolates, so at the knots the pen is exactly on the scaled pen path; at the default 25 Hz (and any
   multiple of it) every knot is a sample.
6. **Labels.** ``tau = robot.inverse_dynamics(q, qd, qdd)``, and ``u = tau`` (the reacher is fully
   actuated, ``B = I``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.interpolate import make_interp_spline

from sysid.data.character_files import CharacterRecord
from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import DatasetError

if TYPE_CHECKING:
    from sysid.robot import Robot

__all__ = [
    "UCI_RATE",
    "UCI_EXTENT",
    "DEFAULT_SLOWDOWN",
    "REFERENCE_TEST_CHARACTERS",
    "TwoLinkArm",
    "pen_positions",
    "workspace_box",
    "default_scale",
    "character_trajectory",
    "characters_to_dataset",
    "reference_split",
    "has_reference_split",
]

#: the tablet's sample rate [Hz].
UCI_RATE = 200.0
#: nominal extent of a UCI character, ``(width, height)`` [tablet units]; the largest of the labelled half
#: are 139.4 wide and 92.2 tall. :func:`default_scale` fits this extent into the workspace box.
UCI_EXTENT = (150.0, 100.0)
#: arm time per pen time (pen sample k at ``DEFAULT_SLOWDOWN * k / UCI_RATE`` s, i.e. every 0.04 s).
DEFAULT_SLOWDOWN = 8.0
#: the test characters of the original work's split.
REFERENCE_TEST_CHARACTERS = ("e", "q", "v")

_Q2_SINGULAR_MARGIN = 0.6  # [rad] keep |q2| at least this far from 0 (stretched arm, singular)
_Q2_LIMIT_MARGIN = 0.25  # [rad] keep |q2| this far inside its joint limit (folded arm)
_BOX_ASPECT = UCI_EXTENT[0] / UCI_EXTENT[1]


# ====================================================================== kinematics
@dataclass(frozen=True)
class TwoLinkArm:
    """Planar two-link arm kinematics in the vertical x-z plane.

    ``p(q) = o + l1 [cos q1, sin q1] + l2 [cos(q1 + q2), sin(q1 + q2)]``, with ``p = (x, z)`` the pen
    position [m], ``o`` the shoulder, ``q1`` the angle of link 1 from +x, ``q2`` of link 2 relative to link 1.

    Attributes:
        l1: shoulder-to-elbow length [m].
        l2: elbow-to-pen length [m].
        origin: shoulder position ``(x, z)`` [m].
        lower, upper: joint position limits, ``(2,)`` [rad].
    """

    l1: float
    l2: float
    origin: tuple[float, float] = (0.0, 0.0)
    lower: tuple[float, float] = (-np.pi, -np.pi)
    upper: tuple[float, float] = (np.pi, np.pi)

    @classmethod
    def from_robot(cls, robot: Robot, frame: str = "pen") -> TwoLinkArm:
        """Read the link lengths and shoulder from ``robot``'s Pinocchio model, and check them.

        ``l1`` is the distance from joint 1 to joint 2, ``l2`` from joint 2 to ``frame``; the result is
        verified against ``robot.frame_position`` at a few configurations.

        Raises:
            DatasetError: ``robot`` is not a planar two-link arm in the x-z plane with that frame.
        """
        model = robot.model
        if robot.nq != 2 or robot.nv != 2 or model.njoints != 3:
            raise DatasetError(f"robot {robot.name!r} is not a two-link arm (nq={robot.nq}, nv={robot.nv})")
        if not model.existFrame(frame):
            raise DatasetError(f"robot {robot.name!r} has no frame {frame!r}")
        fr = model.frames[model.getFrameId(frame)]
        if fr.parentJoint != 2:
            raise DatasetError(f"frame {frame!r} of robot {robot.name!r} is not on the second link")
        l1 = float(np.linalg.norm(model.jointPlacements[2].translation))
        l2 = float(np.linalg.norm(fr.placement.translation))
        shoulder = np.array(model.jointPlacements[1].translation)
        lo, hi = robot.position_limits
        arm = cls(l1=l1, l2=l2, origin=(float(shoulder[0]), float(shoulder[2])),
                  lower=(float(lo[0]), float(lo[1])), upper=(float(hi[0]), float(hi[1])))
        qs = np.array([[0.0, 0.0], [0.3, 0.7], [-1.1, 2.0], [2.5, -1.3]])
        fk = robot.frame_position(qs, frame)
        if not (np.allclose(fk[:, [0, 2]], arm.forward_kinematics(qs), atol=1e-9 * (l1 + l2))
                and np.allclose(fk[:, 1], fk[0, 1], atol=1e-12)):
            raise DatasetError(f"robot {robot.name!r} is not a planar two-link arm in the x-z plane "
                               f"(q1 from +x, q2 relative, both lifting)")
        return arm

    @property
    def reach(self) -> tuple[float, float]:
        """The reachable annulus ``(|l1 - l2|, l1 + l2)`` of pen distances from the shoulder [m]."""
        return abs(self.l1 - self.l2), self.l1 + self.l2

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """Pen position ``(..., 2)`` = ``(x, z)`` [m] of ``q`` ``(..., 2)`` [rad]."""
        q = np.asarray(q, dtype=float)
        a = q[..., 0]
        b = a + q[..., 1]
        return np.stack([self.origin[0] + self.l1 * np.cos(a) + self.l2 * np.cos(b),
                         self.origin[1] + self.l1 * np.sin(a) + self.l2 * np.sin(b)], axis=-1)

    def inverse_kinematics(self, p: np.ndarray, elbow: str = "down") -> np.ndarray:
        """Analytic inverse kinematics on one elbow branch.

        With ``d = p - o``, ``r = |d|``: ``cos q2 = (r^2 - l1^2 - l2^2) / (2 l1 l2)``,
        ``q2 = +-arccos(cos q2)`` (``+`` for ``elbow="down"``, ``-`` for ``"up"``), and
        ``q1 = atan2(d_z, d_x) - atan2(l2 sin q2, l1 + l2 cos q2)``. Along a path (``p`` of shape
        ``(T, 2)``) ``q1`` is unwrapped so that it is continuous; otherwise it is in ``[-pi, pi)``.

        Args:
            p: pen positions ``(..., 2)`` = ``(x, z)`` [m].
            elbow: ``"down"`` (``q2 >= 0``; the elbow below the shoulder-pen line when the pen is in front)
                or ``"up"`` (``q2 <= 0``).

        Returns:
            ``q``, ``(..., 2)`` [rad].

        Raises:
            DatasetError: a point is outside the reachable annulus, or ``p`` is not finite.
        """
        if elbow not in ("down", "up"):
            raise DatasetError(f"elbow must be 'down' or 'up', got {elbow!r}")
        p = np.asarray(p, dtype=float)
        if p.ndim == 0 or p.shape[-1] != 2:
            raise DatasetError(f"pen positions must have shape (..., 2), got {p.shape}")
        if not np.all(np.isfinite(p)):
            raise DatasetError("pen positions contain NaN or infinite values")
        dx = p[..., 0] - self.origin[0]
        dz = p[..., 1] - self.origin[1]
        r2 = dx * dx + dz * dz
        c2 = (r2 - self.l1 ** 2 - self.l2 ** 2) / (2.0 * self.l1 * self.l2)
        bad = np.abs(c2) > 1.0 + 1e-12
        if np.any(bad):
            k = np.unravel_index(np.argmax(bad), bad.shape)
            r_lo, r_hi = self.reach
            raise DatasetError(f"pen position (x, z) = ({p[k][0]:.4g}, {p[k][1]:.4g}) m is unreachable: distance "
                               f"{np.sqrt(r2[k]):.4g} m from the shoulder, reachable {r_lo:.4g} < r < {r_hi:.4g}")
        q2 = np.arccos(np.clip(c2, -1.0, 1.0))
        if elbow == "up":
            q2 = -q2
        q1 = np.arctan2(dz, dx) - np.arctan2(self.l2 * np.sin(q2), self.l1 + self.l2 * np.cos(q2))
        q1 = np.mod(q1 + np.pi, 2.0 * np.pi) - np.pi  # principal value in [-pi, pi)
        if q1.ndim == 1 and q1.shape[0] > 1:
            q1 = np.unwrap(q1, axis=0)
        return np.stack([q1, q2], axis=-1)


def workspace_box(arm: TwoLinkArm) -> tuple[np.ndarray, np.ndarray]:
    """The rectangle the characters are placed in: ``(centre, size)``, each ``(2,)`` = ``(x, z)`` [m].

    The box lies in front of the shoulder, symmetric about shoulder height, with aspect ratio
    ``UCI_EXTENT[0] / UCI_EXTENT[1]`` (1.5). Its near edge is at ``r_in``, the pen distance at
    ``|q2| = q2_max - 0.25 rad`` (the folded arm, inside the elbow limit), and its far corners at ``r_out``,
    the distance at ``|q2| = 0.6 rad`` (away from the stretched, singular arm), where
    ``r(q2)^2 = l1^2 + l2^2 + 2 l1 l2 cos q2``. So every point of the box has ``r_in <= r <= r_out``:
    ``(r_in + W)^2 + (H / 2)^2 = r_out^2`` with ``H = W / 1.5`` gives the width ``W``. For the reacher
    (3.27 m, 4.0 m): x in [1.90, 6.75] m, z in [-1.62, 1.62] m.
    """
    l1, l2 = arm.l1, arm.l2
    q2_max = min(abs(arm.lower[1]), abs(arm.upper[1]), np.pi)
    q2_in = max(q2_max - _Q2_LIMIT_MARGIN, _Q2_SINGULAR_MARGIN + 0.1)

    def radius(q2: float) -> float:
        return float(np.sqrt(max(l1 * l1 + l2 * l2 + 2 * l1 * l2 * np.cos(q2), 0.0)))

    r_in = max(radius(q2_in), 0.05 * (l1 + l2))
    r_out = radius(_Q2_SINGULAR_MARGIN)
    # (r_in + W)^2 + (W / (2 aspect))^2 = r_out^2, solved for W > 0
    a = 1.0 + 1.0 / (2.0 * _BOX_ASPECT) ** 2
    b = 2.0 * r_in
    c = r_in ** 2 - r_out ** 2
    width = (-b + np.sqrt(b * b - 4 * a * c)) / (2 * a)
    height = width / _BOX_ASPECT
    centre = np.array([arm.origin[0] + r_in + width / 2, arm.origin[1]])
    return centre, np.array([width, height])


def default_scale(arm: TwoLinkArm) -> float:
    """Scale [m per tablet unit]: the nominal character extent :data:`UCI_EXTENT` fits the workspace box.

    ``s = min(W / 150, H / 100)``; 0.0323 m per unit for the reacher, so a median character (48 x 38
    units) is about 1.5 m x 1.2 m and the largest of the labelled half (139 x 92) about 4.5 m x 3.0 m.
    """
    _, size = workspace_box(arm)
    return float(min(size[0] / UCI_EXTENT[0], size[1] / UCI_EXTENT[1]))


# ====================================================================== pipeline (numerical)
def pen_positions(velocity: np.ndarray) -> np.ndarray:
    """Pen-tip positions from UCI pen velocities, with the rest samples trimmed.

    Leading and trailing samples whose x and y velocities are both exactly zero are dropped; one resting
    sample (position 0) is kept in front when there were leading zeros. Then
    ``p_k = sum_{j <= k} v_j``.

    Args:
        velocity: ``(3, T)`` (or ``(2, T)``) rows x velocity, y velocity [tablet units per sample], force.

    Returns:
        ``(T', 2)`` positions ``(x, y)`` [tablet units], ``T' >= 2``.

    Raises:
        DatasetError: wrong shape, non-finite values, or fewer than two moving samples.
    """
    v = np.asarray(velocity, dtype=float)
    if v.ndim != 2 or v.shape[0] not in (2, 3):
        raise DatasetError(f"pen velocities must have shape (3, T), got {v.shape}")
    v = v[:2]
    if not np.all(np.isfinite(v)):
        raise DatasetError("pen velocities contain NaN or infinite values")
    moving = np.nonzero(np.any(v != 0.0, axis=0))[0]
    if len(moving) < 2:
        raise DatasetError(f"pen velocities have {len(moving)} nonzero samples; need at least 2")
    first, last = int(moving[0]), int(moving[-1])
    v = v[:, first:last + 1]
    p = np.cumsum(v, axis=1).T
    if first > 0:
        p = np.vstack([np.zeros((1, 2)), p])
    return p


def character_trajectory(velocity: np.ndarray, arm: TwoLinkArm, scale: float, centre: np.ndarray,
                         rate: float = 25.0, slowdown: float = DEFAULT_SLOWDOWN,
                         elbow: str = "down") -> dict[str, np.ndarray]:
    """Joint trajectory of the arm drawing one character (steps 1-5 of the module docstring).

    Args:
        velocity: ``(3, T)`` UCI pen velocities [tablet units per 200 Hz sample].
        arm: the arm's kinematics.
        scale: [m per tablet unit].
        centre: ``(2,)`` ``(x, z)`` [m] where the character's bounding-box centre goes.
        rate: output sample rate [Hz].
        slowdown: arm time per pen time.
        elbow: IK branch, ``"down"`` (``q2 > 0``) or ``"up"``.

    Returns:
        dict with ``t`` ``(N,)`` [s], ``q``, ``qd``, ``qdd`` ``(N, 2)`` [rad, rad/s, rad/s^2], and the knots:
        ``t_knots`` ``(K,)`` [s], ``p_knots`` ``(K, 2)`` [m] (the placed pen path), ``q_knots`` ``(K, 2)``.

    Raises:
        DatasetError: bad velocities, a non-positive rate, slowdown or scale, an unreachable point, or a
            trajectory leaving the joint limits.
    """
    if not (np.isfinite(rate) and rate > 0 and np.isfinite(slowdown) and slowdown > 0
            and np.isfinite(scale) and scale > 0):
        raise DatasetError(f"rate, slowdown and scale must be positive, got {rate}, {slowdown}, {scale}")
    raw = pen_positions(velocity)
    box_mid = 0.5 * (raw.min(axis=0) + raw.max(axis=0))
    p = np.asarray(centre, dtype=float) + scale * (raw - box_mid)
    q_knots = arm.inverse_kinematics(p, elbow=elbow)
    dt_knot = slowdown / UCI_RATE
    t_knots = dt_knot * np.arange(len(p))
    k = min(5, len(p) - 1)  # quintic; fewer knots: the highest odd degree they allow
    k = k if k % 2 == 1 else k - 1
    spline = make_interp_spline(t_knots, q_knots, k=k, axis=0)
    n = int(np.floor(t_knots[-1] * rate + 1e-9)) + 1
    t = np.arange(n) / rate
    q = spline(t)
    qd = spline(t, 1)
    qdd = spline(t, 2) if k > 1 else np.zeros_like(q)
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    if np.any(q < lo) or np.any(q > hi):
        j = int(np.argmax(np.any((q < lo) | (q > hi), axis=0)))
        raise DatasetError(f"character trajectory leaves the limits of joint {j + 1}: q{j + 1} in "
                           f"[{q[:, j].min():.4g}, {q[:, j].max():.4g}] rad, limits [{lo[j]:.4g}, {hi[j]:.4g}]")
    return {"t": t, "q": q, "qd": qd, "qdd": qdd, "t_knots": t_knots, "p_knots": p, "q_knots": q_knots}


def _choose(records: Sequence[CharacterRecord], per_character: int | None, seed: int) -> list[int]:
    labels = [str(lab) for lab, _ in records]
    if per_character is None:
        return list(range(len(records)))
    if per_character < 1:
        raise DatasetError(f"per_character must be at least 1, got {per_character}")
    rng = np.random.default_rng(seed)
    chosen: list[int] = []
    for lab in dict.fromkeys(labels):
        ids = [i for i, x in enumerate(labels) if x == lab]
        if len(ids) < per_character:
            raise DatasetError(f"character {lab!r} has {len(ids)} records, fewer than the {per_character} asked for")
        chosen.extend(rng.choice(ids, size=per_character, replace=False).tolist())
    return sorted(chosen)


def characters_to_dataset(records: Sequence[CharacterRecord], robot: Robot, rate: float = 25.0,
                          per_character: int | None = None, seed: int = 0, slowdown: float = DEFAULT_SLOWDOWN,
                          scale: float | None = None, elbow: str = "down", frame: str = "pen",
                          skip_invalid: bool = False) -> Dataset:
    """Reacher trajectories drawing UCI characters, with exact torques (the module docstring's pipeline).

    Args:
        records: ``(label, (3, T) velocity)`` pairs from :func:`read_uci_mat` or :func:`read_uci_npz`.
        robot: a planar two-link :class:`sysid.Robot` (the reacher), fully actuated (``B = I``).
        rate: output sample rate [Hz] (25 like the reference data).
        per_character: draw this many records of each character at random (``seed``); ``None``: all.
        seed: seed of that draw.
        slowdown: arm time per pen time (default 8: one pen sample per 0.04 s).
        scale: [m per tablet unit]; ``None``: :func:`default_scale` of the robot.
        elbow: IK branch, ``"down"`` (``q2 > 0``, like the reference) or ``"up"``.
        frame: the robot's pen frame.
        skip_invalid: drop records that are unreachable, leave the joint limits or are malformed, instead of
            raising (their indices go to ``meta["skipped"]``).

    Returns:
        A :class:`Dataset`, one trajectory per record, ``kind`` the character; per-trajectory ``info`` holds
        the record's index, its knot count and the placed character's size [m].

    Raises:
        DatasetError: no records, a robot that is not a fully actuated two-link arm, or (unless
            ``skip_invalid``) a record that cannot be drawn.
    """
    if len(records) == 0:
        raise DatasetError("no character records given")
    arm = TwoLinkArm.from_robot(robot, frame)
    if robot.nu != robot.nv or not np.array_equal(robot.actuation, np.eye(robot.nv)):
        raise DatasetError(f"robot {robot.name!r} is not fully actuated with B = I; characters need u = tau")
    centre, size = workspace_box(arm)
    s = default_scale(arm) if scale is None else float(scale)
    drawn: list[tuple[int, str, dict[str, np.ndarray]]] = []
    skipped: list[int] = []
    for i in _choose(records, per_character, seed):
        label, velocity = records[i]
        try:
            tr = character_trajectory(velocity, arm, s, centre, rate=rate, slowdown=slowdown, elbow=elbow)
        except DatasetError as exc:
            if skip_invalid:
                skipped.append(i)
                continue
            raise DatasetError(f"record {i} ({label!r}): {exc}") from None
        drawn.append((i, str(label), tr))
    if not drawn:
        raise DatasetError(f"none of the {len(records)} character records could be drawn")
    # one batched inverse-dynamics call for all samples (far cheaper than one call per trajectory)
    tau_all = robot.inverse_dynamics(*(np.concatenate([tr[f] for _, _, tr in drawn]) for f in ("q", "qd", "qdd")))
    ends = np.cumsum([len(tr["t"]) for _, _, tr in drawn])[:-1]
    trajs: list[Trajectory] = []
    for (i, label, tr), tau in zip(drawn, np.split(tau_all, ends)):
        extent = tr["p_knots"].max(axis=0) - tr["p_knots"].min(axis=0)
        trajs.append(Trajectory(kind=label, t=tr["t"], q=tr["q"], qd=tr["qd"], qdd=tr["qdd"], tau=tau,
                                u=tau.copy(), info={"record": int(i), "knots": int(len(tr["t_knots"])),
                                                    "size_m": [float(extent[0]), float(extent[1])]}))
    return Dataset.from_trajectories(
        trajs, robot, rate=float(rate), generator="uci_characters", seed=int(seed), noise=None,
        per_character=per_character, slowdown=float(slowdown), scale=s, elbow=elbow, frame=frame,
        box_centre=[float(c) for c in centre], box_size=[float(x) for x in size], skipped=skipped)


def has_reference_split(dataset: Dataset) -> bool:
    """Whether ``dataset`` holds every test character of the reference split and at least one other."""
    kinds = set(dataset.kinds)
    return set(REFERENCE_TEST_CHARACTERS) <= kinds and len(kinds) > len(REFERENCE_TEST_CHARACTERS)


def reference_split(dataset: Dataset) -> tuple[Dataset, Dataset]:
    """``(train, test)`` of the original work: test characters ``e``, ``q``, ``v``; train on the others.

    Raises:
        DatasetError: the dataset has none of the test characters, or nothing else.
    """
    test = list(REFERENCE_TEST_CHARACTERS)
    return dataset.exclude(test), dataset.select(kinds=test)
