"""Exceptions raised by sysid.

Every error a user can cause (a bad file, a wrong shape, an unknown name) is a :class:`SysidError`
with a one-line message naming the problem; the CLI prints that line and exits non-zero.
"""

from __future__ import annotations

__all__ = ["SysidError", "RobotError", "DatasetError", "ModelError", "NotAvailable", "ShapeError", "NotARobotError"]


class SysidError(Exception):
    """Base class of the errors sysid raises for bad input."""


class RobotError(SysidError):
    """A robot cannot be loaded: unknown name, missing or malformed URDF, invalid inertia, floating base."""


class DatasetError(SysidError):
    """A dataset is malformed, mismatched with its robot, or a selection of it is empty."""


class ModelError(SysidError):
    """An identifier cannot be fitted, saved, loaded or asked for a quantity."""


class NotAvailable(ModelError):
    """The model has no such quantity (a feed-forward net has no inertia matrix).

    Not a fault of the user's input: the diagnostics report it as "not available".
    """


class ShapeError(SysidError, ValueError):
    """An array has the wrong shape, or non-finite values, for the call it was given to."""


class NotARobotError(RobotError, TypeError):
    """A call that takes a :class:`sysid.Robot` was given something else (``None``, an array, ...)."""
