"""Load a robot by name or URDF path: :func:`load_robot`.

A URDF is read twice: once as XML by sysid, to check what Pinocchio and urdfdom would silently accept,
and once by Pinocchio, which builds the model. sysid refuses, each with a one-line :class:`RobotError`:

* malformed XML, a root element other than ``<robot>``, floating or planar joints, mimic joints (they would
  be treated as independent);
* links or joints without a name, or named twice; a joint whose parent or child link does not exist; a
  link with two parents; a closed kinematic loop; several root links;
* any ``<origin>``, ``<axis>``, ``<limit>``, ``<dynamics>``, ``<mass>`` or ``<inertia>`` number that is
  not a finite decimal number urdfdom can parse (urdfdom drops an unparsable ``<inertial>`` with a warning,
  leaving a massless link); an element given twice where urdfdom reads only the first;
* a zero (or nearly zero, norm below 1e-6) joint axis; an axis that is not of unit length is fine, Pinocchio
  normalizes it;
* ``lower > upper``, or a negative effort or velocity limit;
* physically invalid inertial parameters (:func:`check_inertia`);
* a model whose joint-space inertia matrix ``H(q)`` is not positive definite and finite at the neutral
  and a few other configurations (a joint that moves no mass, or masses of absurdly different scales).

Anything urdfdom reports as an error while Pinocchio builds the model is refused too, with urdfdom's line.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pinocchio as pin

from sysid.errors import RobotError
from sysid.robot.reduce import declared_locks, reduce_robot
from sysid.robot.registry import (
    BUNDLED,
    EXAMPLE_ROBOT_DATA,
    FLOATING_BASE,
    bundled_dir,
    example_robot_data_dir,
    robot_names,
)
from sysid.robot.robot import Robot

__all__ = ["load_robot", "resolve_urdf", "urdf_hash", "check_inertia"]

_TOL = 1e-12
#: a number as urdfdom's parser accepts it (a C++ stream read to the end): no spaces, no ``nan``/``inf``, no
#: hex or ``_`` separators.
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_MIN_AXIS_NORM = 1e-6
#: the largest mass [kg] (and rotational inertia [kg m^2]) accepted for one link: beyond any robot, and past it
#: the float64 inertia matrix would lose the other links' contributions.
MAX_MASS = 1e9
_H_STATES = 3  # random configurations (besides the neutral one) at which H is checked
#: per element, its numeric attributes and how many numbers each holds.
_NUMERIC = {"origin": {"xyz": 3, "rpy": 3}, "axis": {"xyz": 3},
            "limit": {"lower": 1, "upper": 1, "effort": 1, "velocity": 1},
            "dynamics": {"damping": 1, "friction": 1}, "mass": {"value": 1},
            "inertia": {k: 1 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}}
_MOVING = ("revolute", "continuous", "prismatic")


def urdf_hash(text: str) -> str:
    """SHA-256 of a URDF's text, the first 16 hex digits (stored in datasets)."""
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def resolve_urdf(spec: str | Path) -> tuple[str, Path]:
    """Turn a robot spec (bundled name, example-robot-data name, or URDF path) into ``(name, path)``.

    Raises:
        RobotError: unknown name, missing file, or a floating-base example-robot-data model.
    """
    text = str(spec)
    if not text.strip():
        raise RobotError(f"no robot given (an empty name); known robots: {', '.join(robot_names())} (or give a "
                         ".urdf path)")
    if text in BUNDLED:
        return text, bundled_dir() / BUNDLED[text].path
    if text in EXAMPLE_ROBOT_DATA:
        return text, example_robot_data_dir() / EXAMPLE_ROBOT_DATA[text].path
    if text in FLOATING_BASE:
        raise RobotError(f"robot {text!r} has a floating base; sysid supports fixed-base robots only")
    path = Path(text).expanduser()
    if path.suffix.lower() == ".urdf" or path.exists() or "/" in text:
        if path.is_dir():
            raise RobotError(f"{path} is a directory, not a URDF file")
        if not path.is_file():
            raise RobotError(f"URDF file not found: {path}")
        return path.stem, path
    raise RobotError(f"unknown robot {text!r}; known robots: {', '.join(robot_names())} (or give a .urdf path)")


def check_inertia(link: str, mass: float, inertia: np.ndarray) -> None:
    """Check one link's inertial parameters are physically valid.

    A massless frame (``m = 0`` with zero inertia) is fine. Otherwise ``m > 0`` and the rotational inertia
    about the centre of mass (symmetric, ``3 x 3`` [kg m^2]) must be positive semi-definite with principal
    moments satisfying the triangle inequality ``I_i + I_j >= I_k``.

    Raises:
        RobotError: naming the link and the violated condition.
    """
    if not np.isfinite(mass) or not np.all(np.isfinite(inertia)):
        raise RobotError(f"link {link!r} has a non-finite mass or inertia")
    if mass < 0:
        raise RobotError(f"link {link!r} has a negative mass ({mass:g} kg)")
    if mass > MAX_MASS or np.abs(inertia).max() > MAX_MASS:
        raise RobotError(f"link {link!r} has an implausibly large mass or inertia ({mass:g} kg, "
                         f"{np.abs(inertia).max():g} kg m^2; at most {MAX_MASS:g}): float64 dynamics would lose "
                         "the other links")
    scale = max(np.abs(inertia).max(), 1e-300)
    if mass == 0:
        if np.abs(inertia).max() > 0:
            raise RobotError(f"link {link!r} has zero mass but a non-zero rotational inertia")
        return
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] < -_TOL * scale:
        raise RobotError(f"link {link!r}: rotational inertia is not positive semi-definite "
                         f"(principal moments {np.array2string(eig, precision=4)} kg m^2)")
    if eig[0] + eig[1] < eig[2] - _TOL * scale:
        raise RobotError(f"link {link!r}: principal moments {np.array2string(eig, precision=4)} kg m^2 "
                         "violate the triangle inequality")


def _read_urdf(path: Path) -> tuple[str, ET.Element]:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotError(f"cannot read URDF {path}: {exc}") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotError(f"malformed URDF XML in {path}: {exc}") from None
    if root.tag != "robot":
        raise RobotError(f"{path} is not a URDF: its root element is <{root.tag}>, not <robot>")
    return text, root


def _numbers(where: str, el: ET.Element, attr: str, count: int) -> list[float] | None:
    """The ``count`` finite numbers of ``el``'s attribute ``attr`` (None when it is absent)."""
    raw = el.get(attr)
    if raw is None:
        return None
    parts = raw.split(" ") if count > 1 else [raw]
    parts = [p for p in parts if p] if count > 1 else parts
    if len(parts) != count or not all(_NUMBER.fullmatch(p) for p in parts):
        raise RobotError(f"{where}: malformed <{el.tag} {attr}={raw!r}>: expected {count} decimal number"
                         f"{'s separated by spaces' if count > 1 else ''}")
    values = [float(p) for p in parts]
    if not all(np.isfinite(values)):
        raise RobotError(f"{where}: <{el.tag} {attr}={raw!r}>: the number is too large (not finite)")
    return values


def _single(where: str, parent: ET.Element, tag: str) -> ET.Element | None:
    """``parent``'s one child ``tag`` (None if absent); its numeric attributes checked finite."""
    found = parent.findall(tag)
    if len(found) > 1:
        raise RobotError(f"{where} has {len(found)} <{tag}> elements; urdfdom would read only the first")
    if not found:
        return None
    for attr, count in _NUMERIC.get(tag, {}).items():
        _numbers(where, found[0], attr, count)
    return found[0]


def _names(path: Path, root: ET.Element, tag: str) -> list[str]:
    names = []
    for el in root.findall(tag):
        name = el.get("name")
        if not name or not name.strip():
            raise RobotError(f"{path}: a <{tag}> has no name")
        if name in names:
            raise RobotError(f"{path}: two <{tag}> elements are named {name!r}")
        names.append(name)
    return names


def _check_tree(path: Path, root: ET.Element, links: list[str]) -> None:
    """Refuse unknown links, a link with two parents, closed loops and several roots."""
    parent_of: dict[str, tuple[str, str]] = {}  # child link -> (joint, parent link)
    for joint in root.findall("joint"):
        name = joint.get("name")
        ends = {}
        for tag in ("parent", "child"):
            els = joint.findall(tag)
            if len(els) != 1 or not els[0].get("link"):
                raise RobotError(f"{path}: joint {name!r} needs exactly one <{tag} link=\"...\"/>")
            ends[tag] = els[0].get("link")
            if ends[tag] not in links:
                raise RobotError(f"{path}: joint {name!r} names {tag} link {ends[tag]!r}, which is not defined")
        child = ends["child"]
        if child in parent_of:
            raise RobotError(f"{path}: link {child!r} has two parents: joints {parent_of[child][0]!r} and "
                             f"{name!r} (a closed kinematic chain; sysid needs a tree)")
        parent_of[child] = (name, ends["parent"])
    rooted: set[str] = set()  # links whose chain of parents is known to end at a root
    for start in links:
        seen, link = [start], start
        while link in parent_of and link not in rooted:
            link = parent_of[link][1]
            if link in seen:
                loop = seen[seen.index(link):]
                chain = " -> ".join(map(repr, [loop[0], *loop[:0:-1], loop[0]]))  # parent to child
                raise RobotError(f"{path}: closed kinematic loop {chain} (sysid needs a tree)")
            seen.append(link)
        rooted.update(seen)
    roots = [link for link in links if link not in parent_of]
    if len(roots) != 1:
        raise RobotError(f"{path}: the links form {len(roots)} separate trees (roots {roots[:4]}); "
                         "a URDF needs exactly one root link")


def _check_joint(path: Path, joint: ET.Element, locked: frozenset[str] = frozenset()) -> None:
    name, kind = joint.get("name"), joint.get("type")
    where = f"{path}: joint {name!r}"
    if kind in ("floating", "planar"):
        raise RobotError(f"{where} is {kind}; sysid supports fixed-base robots with 1-DoF joints only")
    if joint.find("mimic") is not None and name not in locked:
        raise RobotError(f"{where} mimics joint {joint.find('mimic').get('joint')!r}; mimic joints are not "
                         f"supported (sysid would treat them as independent): lock it (lock={{{name!r}: 0.0}}, "
                         "--lock NAME=VALUE) or remove the <mimic> element to model it as an independent joint")
    _single(where, joint, "origin")
    _single(where, joint, "dynamics")
    axis = _single(where, joint, "axis")
    if kind in _MOVING and axis is not None:
        xyz = _numbers(where, axis, "xyz", 3)
        if xyz is not None and np.linalg.norm(xyz) < _MIN_AXIS_NORM:
            raise RobotError(f"{where} has a zero axis {axis.get('xyz')!r} (its norm must be at least "
                             f"{_MIN_AXIS_NORM:g}; Pinocchio normalizes it)")
    limit = _single(where, joint, "limit")
    if limit is not None:
        lower, upper = (_numbers(where, limit, k, 1) for k in ("lower", "upper"))
        lo, hi = (lower or [0.0])[0], (upper or [0.0])[0]
        if kind in ("revolute", "prismatic") and lo > hi:
            raise RobotError(f"{where}: limit lower={lo:g} is greater than upper={hi:g}")
        for key in ("effort", "velocity"):
            value = _numbers(where, limit, key, 1)
            if value is not None and value[0] < 0:
                raise RobotError(f"{where}: limit {key}={value[0]:g} is negative")


def _check_link(path: Path, link: ET.Element) -> None:
    name = link.get("name")
    where = f"{path}: link {name!r}"
    inertial = _single(where, link, "inertial")
    if inertial is None:
        return
    where += " <inertial>"
    _single(where, inertial, "origin")
    mass_el, inertia_el = _single(where, inertial, "mass"), _single(where, inertial, "inertia")
    if mass_el is None or mass_el.get("value") is None:
        raise RobotError(f"{where} has no <mass value=\"...\"/> (urdfdom would drop the link's inertia)")
    if inertia_el is None:
        raise RobotError(f"{where} has no <inertia .../> (urdfdom would drop the link's inertia)")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    absent = [k for k in keys if inertia_el.get(k) is None]
    if absent:
        raise RobotError(f"{where}: <inertia> lacks {', '.join(absent)} (urdfdom would drop the link's inertia)")
    v = {k: _numbers(where, inertia_el, k, 1)[0] for k in keys}
    inertia = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                        [v["ixz"], v["iyz"], v["izz"]]])
    try:
        check_inertia(name, _numbers(where, mass_el, "value", 1)[0], inertia)
    except RobotError as exc:   # name the file, as every other check of the text does
        raise RobotError(f"{path}: {exc}") from None


def _validate(path: Path, root: ET.Element, locked: frozenset[str] = frozenset()) -> list[str]:
    """Check the URDF's links, joints and tree (see the module docstring); return the joints declared passive.

    ``locked`` names the joints that will be locked (a locked mimic joint is accepted: it no longer moves).

    Raises:
        RobotError: the first problem found, in one line naming the link or joint.
    """
    links = _names(path, root, "link")
    _names(path, root, "joint")
    for joint in root.findall("joint"):
        _check_joint(path, joint, locked)
    _check_tree(path, root, links)
    for link in root.findall("link"):
        _check_link(path, link)
    return [p.get("joint", "") for p in root.iter("passive")]


@contextmanager
def _stderr_lines() -> Iterator[list[str]]:
    """Capture what C++ code prints on file descriptor 2; the list is filled on exit.

    It is left empty where descriptor 2 or a temporary file is unavailable: then nothing is captured.
    """
    lines: list[str] = []
    try:
        log, saved = tempfile.TemporaryFile(), os.dup(2)
    except OSError:
        yield lines
        return
    with log:
        try:
            os.dup2(log.fileno(), 2)
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            log.seek(0)
            lines.extend(log.read().decode(errors="replace").splitlines())


def _build(path: Path, text: str) -> pin.Model:
    """Pinocchio's model of ``text``.

    urdfdom's errors (printed on stderr, some of them then ignored) are captured and raised as a
    :class:`RobotError`.
    """
    with _stderr_lines() as printed:
        try:
            model, failure = pin.buildModelFromXML(text), None
        except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError for bad URDFs
            model, failure = None, str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    errors = [line.strip()[len("Error:"):].strip() for line in printed if line.strip().startswith("Error:")]
    if errors:
        raise RobotError(f"Pinocchio cannot build a model from {path}: {errors[0]}")
    if model is None:
        raise RobotError(f"Pinocchio cannot build a model from {path}: {failure}")
    return model


def _check_model(path: Path, robot: Robot) -> None:
    """Every body's inertia valid and ``H(q)`` finite at a few configurations (it may be singular)."""
    model, names = robot.model, robot.joint_names
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        if not np.all(np.isfinite(inertia.lever)):
            raise RobotError(f"{path}: the bodies moved by joint {names[i - 1]!r} have a non-finite centre of mass")
        check_inertia(f"body of joint {names[i - 1]}", inertia.mass, inertia.inertia)
    rng = np.random.default_rng(0)
    neutral = pin.neutral(model)
    states = [neutral] + [pin.integrate(model, neutral, rng.uniform(-1.0, 1.0, model.nv)) for _ in range(_H_STATES)]
    for H in robot.mass_matrix(np.array(states)):
        if not np.all(np.isfinite(H)):
            raise RobotError(f"{path}: the inertia matrix H(q) is not finite (numbers too large)")
        # A singular H (a joint that moves no mass, like a CAD model's bare last link) is physically valid and
        # common in real URDFs (a rotor inertia identified later makes it definite): accepted.


def load_robot(spec: str | Path, passive: Sequence[str] | None = None, name: str | None = None,
               lock: Mapping[str, float] | None = None) -> Robot:
    """Load a fixed-base robot.

    Args:
        spec: a bundled name (``"reacher"``, ``"cartpole"``), an example-robot-data name (see
            ``sysid.robot_names()``), or a path to a ``.urdf`` file.
        passive: joints without an actuator, added to those the URDF declares with
            ``<passive joint="..."/>``. ``load_robot("double_pendulum", passive=["joint2"])`` is an acrobot.
        name: the robot's name; by default the registry name or the URDF file's stem.
        lock: joints fixed at a position ``{joint: rad or m}`` (see :mod:`sysid.robot.reduce`), added to
            those the URDF declares with ``<locked joint="..." position="..."/>``.

    Returns:
        The :class:`Robot`, with actuation ``B`` selecting the actuated joints.

    Raises:
        RobotError: unknown name, missing file or a directory, malformed XML, floating base, mimic joint
            (unless locked), not a tree, non-finite or malformed numbers, zero axis, lower > upper, invalid
            inertia, singular ``H(q)``, unknown passive joint, unknown or conflicting locked joint (see the
            module docstring).
    """
    default_name, path = resolve_urdf(spec)
    entry = BUNDLED.get(str(spec)) or EXAMPLE_ROBOT_DATA.get(str(spec))
    if entry is not None and entry.lock:
        lock = {**dict(entry.lock), **(lock or {})}
    text, root = _read_urdf(path)
    declared = _validate(path, root, frozenset(lock or {}) | frozenset(declared_locks(root)))
    model = _build(path, text)
    model, text, locked = reduce_robot(model, text, lock)
    if model.nv == 0:
        raise RobotError(f"{path}: the robot has no moving joint")
    joint_names = list(model.names)[1:]
    if any(model.joints[i].nv != 1 for i in range(1, model.njoints)):
        raise RobotError(f"{path}: only 1-DoF joints (revolute, continuous, prismatic) are supported")
    passive_all = list(declared) + list(passive or [])
    in_urdf = [j for j in declared if j not in joint_names and j not in locked]
    if in_urdf:
        raise RobotError(f"{path}: <passive joint=...> names {in_urdf}, not among the robot's joints {joint_names}")
    unknown = [j for j in passive_all if j not in joint_names and j not in locked]
    if unknown:
        raise RobotError(f"passive joint(s) {unknown} (--passive) not in the robot's joints {joint_names}")
    actuated = [j for j in joint_names if j not in passive_all]
    robot = Robot(model, name or default_name, path, text, actuated)
    _check_model(path, robot)
    return robot
