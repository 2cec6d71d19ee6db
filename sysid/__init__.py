"""sysid: identify the rigid-body dynamics of robots from data, and measure how physical the result is.

Layers, each importing only those below it::

    sysid.robot        URDF -> Pinocchio model, exact H, C, g, tau, regressor
    sysid.data         datasets (Parquet), characters, cartpole MPC, excitation, noise
    sysid.identifiers  DeLaN, feed-forward net, linear regression — one interface
    sysid.diagnostics  physics-consistency checks against the exact model
    sysid.report       figures and the HTML report
    sysid.experiments  the paper's experiments and sweeps
    sysid.cli          the ``sysid`` command
"""

from sysid.errors import DatasetError, ModelError, RobotError, ShapeError, SysidError
from sysid.robot import Robot, load_robot, robot_names

__version__ = "0.1.0"

__all__ = ["Robot", "load_robot", "robot_names", "Dataset", "make_identifier", "load_model", "SysidError",
           "RobotError", "DatasetError", "ModelError", "ShapeError", "__version__"]

# Imported on first use: the identifiers bring torch, which a robot-only user need not pay for.
_LAZY = {"Dataset": "sysid.data", "make_identifier": "sysid.identifiers", "load_model": "sysid.identifiers"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sysid' has no attribute {name!r}")
