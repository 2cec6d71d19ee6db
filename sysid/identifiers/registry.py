"""Identifier names as small data: what ``--models delan,ffnn,lr`` means.

A new identifier goes in its own module under ``sysid/identifiers/`` and gets one line here.
"""

from __future__ import annotations

from typing import Any

from sysid.errors import ModelError

__all__ = ["IDENTIFIERS", "SHARED_OPTIONS", "make_identifier", "identifier_names"]

#: options a caller may pass to every identifier; dropped where one does not take them.
SHARED_OPTIONS = frozenset({"epochs", "seed", "device", "threads", "batch_size", "lr", "progress", "dtype"})

#: name -> (module, class, preset options, description)
IDENTIFIERS: dict[str, tuple[str, str, dict[str, Any], str]] = {
    "delan": ("delan", "DeLaN", {}, "DeLaN; on underactuated robots the principled mode"),
    "delan-free": ("delan", "DeLaN", {"mode": "free"}, "DeLaN trained on tau with zeros for passive joints"),
    "delan-zero": ("delan", "DeLaN", {"mode": "passive_zero"}, "DeLaN with passive tau set to 0 (paper)"),
    "delan-projected": ("delan", "DeLaN", {"mode": "projected"}, "DeLaN with u = (B^T B)^-1 B^T tau (paper eq. 16)"),
    "delan-principled": ("delan", "DeLaN", {"mode": "principled"}, "DeLaN trained on u through B and the forward model"),
    "ffnn": ("ffnn", "FeedForward", {}, "feed-forward net (q, qd, qdd) -> u, the paper's baseline"),
    "ffnn-angles": ("ffnn", "FeedForward", {"angle_features": True},
                    "feed-forward net with revolute angles fed as (cos, sin), like DeLaN's input"),
    "lr": ("linear", "LinearRegression", {"method": "ols"}, "least squares on Pinocchio's regressor (base parameters)"),
    "lr-ridge": ("linear", "LinearRegression", {"method": "ridge"}, "ridge least squares on the regressor"),
    "lr-consistent": ("linear", "LinearRegression", {"method": "consistent"},
                      "physically consistent least squares (pseudo-inertia LMI)"),
    "exact": ("exact", "Exact", {}, "the robot's exact model (a reference, not an identifier)"),
}


def identifier_names() -> list[str]:
    return list(IDENTIFIERS)


def make_identifier(name: str, robot: Any, **options: Any) -> Any:
    """Build the identifier called ``name`` for ``robot`` with ``options`` over its preset.

    The shared training options (:data:`SHARED_OPTIONS`: ``epochs``, ``seed``, ``device``, ...) are dropped for
    an identifier that does not take them (linear regression has no epochs); any other unknown option is an
    error, so a misspelt one is never silently ignored.

    Raises:
        ModelError: unknown name or option.
    """
    import importlib

    if name not in IDENTIFIERS:
        raise ModelError(f"unknown identifier {name!r}; known: {', '.join(IDENTIFIERS)}")
    module, cls_name, preset, _ = IDENTIFIERS[name]
    cls = getattr(importlib.import_module(f"sysid.identifiers.{module}"), cls_name)
    config = {**preset, **{k: v for k, v in options.items() if v is not None}}
    accepted = getattr(cls, "options", None)
    if accepted is not None:
        config = {k: v for k, v in config.items() if k in accepted or k not in SHARED_OPTIONS}
    config.setdefault("label", name)
    return cls(robot, **config)
