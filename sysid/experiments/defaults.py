"""Each robot's default data: characters for the reacher, the MPC tasks for the cartpole, excitation else."""

from __future__ import annotations

import math
import numbers
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sysid.errors import DatasetError

if TYPE_CHECKING:
    from sysid.robot import Robot

__all__ = ["default_dataset", "default_kinds", "parse_noise", "find_characters", "check_seed", "check_characters"]


def parse_noise(text: str | None) -> dict[str, float] | None:
    """Parse ``"q_std,tau_std"`` (e.g. ``"1e-3,0.05"``) into keyword arguments of ``add_noise``."""
    if text is None:
        return None
    if not text.strip():
        raise DatasetError("--noise is empty; give 'q_std,tau_std' (two numbers, e.g. '1e-3,0.05'), or leave it out "
                           "for clean data")
    try:
        parts = [float(x) for x in text.split(",")]
    except ValueError:
        raise DatasetError(f"--noise takes 'q_std,tau_std' (two numbers), got {text!r}") from None
    if len(parts) != 2 or min(parts) < 0:
        raise DatasetError(f"--noise takes two non-negative numbers 'q_std,tau_std', got {text!r}")
    return {"q_std": parts[0], "tau_std": parts[1]}


def check_seed(seed: Any) -> None:
    """Refuse a seed numpy's or torch's generators cannot take: it must be a whole number in ``[0, 2**64)``.

    Raises:
        DatasetError: naming the seed.
    """
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= seed < 2**64:
        raise DatasetError(f"seed must be a whole number from 0 to 2**64 - 1, got {seed!r}")


def find_characters(path: Path | None = None) -> Path:
    """The character data file: ``path``, else ``$SYSID_REFERENCE_DATA``'s, else the download cache.

    Raises:
        DatasetError: none is found.
    """
    from sysid.data.character_files import uci_cache_path

    if path is not None:
        if not Path(path).is_file():
            raise DatasetError(f"character data file not found: {path}")
        return Path(path)
    env = os.environ.get("SYSID_REFERENCE_DATA")
    candidates = []
    if env:
        candidates += [Path(env) / "uci_characters_labelled_half.npz", Path(env) / "delan_characters.npz"]
    candidates.append(uci_cache_path())
    for c in candidates:
        if c.is_file():
            return c
    raise DatasetError("the reacher's data are handwritten characters: pass --characters FILE "
                       "(UCI mixoutALL_shifted.mat or a sysid .npz), or fetch the UCI file once with "
                       "`python -c 'import sysid.data as d; d.download_uci_characters()'`")


def _is_cartpole(robot: Robot) -> bool:
    """Whether ``robot`` has the cartpole's structure (a driven prismatic cart, a passive revolute pole)."""
    from sysid.data.cartpole_mpc import cartpole_parameters

    try:
        cartpole_parameters(robot)
    except DatasetError:
        return False
    return True


def _is_reacher(robot: Robot) -> bool:
    """Whether ``robot`` is the bundled reacher (its URDF file), whose data are the handwritten characters.

    By file, not by name: a user's own ``reacher.urdf`` is another arm, and gets Fourier excitation.
    """
    from sysid.robot.registry import BUNDLED, bundled_dir

    entry = BUNDLED.get(robot.name)
    if entry is None or entry.name != "reacher" or robot.urdf_path is None:
        return False
    return Path(robot.urdf_path).resolve() == (bundled_dir() / entry.path).resolve()


def _is_joint_space(path: Path) -> bool:
    """Whether an ``.npz`` holds joint-space character data (``delan_characters.npz``) or pen-tip records."""
    import numpy as np

    try:
        with np.load(path, allow_pickle=False) as data:
            return any(k.endswith("/qp") for k in data.files)
    except (OSError, ValueError):
        raise DatasetError(f"{path} is not a readable .npz file") from None


def check_characters(robot: Robot, characters: Path | None) -> None:
    """Refuse a character file for a robot whose default data are not the reacher's characters.

    Raises:
        DatasetError: ``characters`` given for a robot that gets MPC task or Fourier excitation data.
    """
    if characters is not None and not _is_reacher(robot):
        raise DatasetError(f"character data are the reacher's; robot {robot.name!r} gets "
                           f"{'MPC task' if _is_cartpole(robot) else 'Fourier excitation'} data: drop --characters")


def default_kinds(robot: Robot) -> list[str] | None:
    """The kinds of ``robot``'s default data, known without generating them; ``None`` for the reacher's.

    The cartpole's MPC tasks (``move_pos``, ``swingup``, ...), Fourier excitation's one kind ``fourier``; the
    reacher's are the letters its character file holds.
    """
    if _is_reacher(robot):
        return None
    if _is_cartpole(robot):
        from sysid.data.cartpole import TASK_TYPES

        return list(TASK_TYPES.values())
    return ["fourier"]


def default_dataset(robot: Robot, kinds: list[str] | None = None, count: int = 5, rate: float | None = None,
                    seed: int = 0, noise: dict[str, float] | None = None, characters: Path | None = None,
                    progress: bool = False, amplitude: float | None = None, duration: float | None = None) -> Any:
    """Generate the default dataset of ``robot``.

    Args:
        robot: a :class:`sysid.Robot`.
        kinds: kinds to generate (cartpole task names, character letters); all by default.
        count: trajectories per kind (characters: samples per character).
        rate: sample rate [Hz]; the generator's default if None.
        seed: random seed.
        noise: keyword arguments of :func:`sysid.data.noise.add_noise`, or None for clean data.
        characters: the character data file, for the reacher.
        progress: show a progress bar.
        amplitude: Fourier excitation only: keep the motion within this fraction of each joint's half-range
            about the range's middle (:func:`sysid.data.excitation.working_range`); None: the full range.
        duration: Fourier excitation only: the period of each trajectory [s] (one period each); None: the
            generator's default (10 s). A shorter period at a small ``amplitude`` keeps the joints' speeds up.

    Returns:
        A :class:`sysid.data.Dataset`.
    """
    if count < 1:
        raise DatasetError(f"count must be at least 1, got {count}")
    check_seed(seed)
    if rate is not None and not (isinstance(rate, numbers.Real) and math.isfinite(rate) and rate > 0):
        raise DatasetError(f"rate must be a positive number of Hz, got {rate!r}")
    check_characters(robot, characters)
    for name, value in (("amplitude", amplitude), ("duration", duration)):
        if value is not None and (_is_reacher(robot) or _is_cartpole(robot)):
            raise DatasetError(f"{name} applies to Fourier excitation; robot {robot.name!r} gets "
                               f"{'character' if _is_reacher(robot) else 'MPC task'} data")
    if _is_reacher(robot):
        from sysid.data import character_files as files
        from sysid.data import characters as ch

        path = find_characters(characters)
        if path.suffix == ".npz" and _is_joint_space(path):
            ds = files.read_delan_characters(path, robot)
            if kinds:
                ds = ds.select(kinds=kinds)
        else:
            records = files.read_uci_mat(path) if path.suffix == ".mat" else files.read_uci_npz(path)
            if kinds:
                records = [r for r in records if r[0] in kinds]
            ds = ch.characters_to_dataset(records, robot, rate=25.0 if rate is None else rate, per_character=count,
                                          seed=seed)
    elif _is_cartpole(robot):
        from sysid.data.cartpole import generate_cartpole

        ds = generate_cartpole(robot, kinds=kinds, count=count, rate=20.0 if rate is None else rate, seed=seed,
                               progress=progress)
    else:
        from sysid.data.excitation import generate_excitation

        if kinds:
            raise DatasetError(f"robot {robot.name!r} gets Fourier excitation data, which has no kinds; drop --kind")
        period = {} if duration is None else {"duration": duration}
        ds = generate_excitation(robot, count=count, rate=100.0 if rate is None else rate, seed=seed, progress=progress,
                                 amplitude=amplitude, **period)
    if noise:
        from sysid.data.noise import add_noise

        ds = add_noise(ds, robot, seed=seed, **noise)
    return ds
