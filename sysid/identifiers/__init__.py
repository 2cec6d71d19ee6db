"""Identifiers: each in its own module behind the interface of :mod:`sysid.identifiers.base`.

Modules:

* :mod:`~sysid.identifiers.base` (``Identifier``, ``Model``, ``load_model``) and
  :mod:`~sysid.identifiers.registry` (the names ``make_identifier`` knows, as :class:`IdentifierEntry` records);
* :mod:`~sysid.identifiers.torch_base` (the template of the torch identifiers) over
  :mod:`~sysid.identifiers.training` (their training loop);
* :mod:`~sysid.identifiers.delan`, a subpackage (DeLaN: the identifier in
  :mod:`~sysid.identifiers.delan.identifier`, its model in :mod:`~sysid.identifiers.delan.model`, its drive part
  in :mod:`~sysid.identifiers.delan.drive_net`, its network in :mod:`~sysid.identifiers.delan.net` over the
  Euler-Lagrange kernels of its two derivative paths);
* :mod:`~sysid.identifiers.drive_options` (the drive options every identifier with drive terms takes);
* :mod:`~sysid.identifiers.ffnn` (feed-forward net);
* :mod:`~sysid.identifiers.linear` (regression on the rigid-body + drive regressor; its model in
  :mod:`~sysid.identifiers.linear_model`, the LMI in :mod:`~sysid.identifiers.consistent`);
* :mod:`~sysid.identifiers.grey` (the consistent model plus a gated learned residual);
* :mod:`~sysid.identifiers.exact` (the robot's own dynamics);
* :mod:`~sysid.identifiers.export` (a fitted model out as a URDF, a sidecar and a parameter table).

The identifier classes are imported on first use, so ``import sysid.identifiers`` does not import torch.
"""

from __future__ import annotations

import importlib
from typing import Any

from sysid.errors import NotAvailable
from sysid.identifiers.base import QUANTITIES, Identifier, Model, Prediction, load_model, model_types, register_model
from sysid.identifiers.registry import IDENTIFIERS, IdentifierEntry, identifier_names, make_identifier

__all__ = ["Identifier", "Model", "Prediction", "NotAvailable", "QUANTITIES", "load_model", "model_types",
           "register_model", "Exact", "ExactModel", "DeLaN", "DeLaNModel", "FeedForward", "FeedForwardModel",
           "LinearRegression", "LinearModel", "GreyBox", "GreyModel", "IDENTIFIERS", "IdentifierEntry",
           "identifier_names", "make_identifier",
           "export_model", "ExportResult"]

#: public classes imported on first access: name -> module under ``sysid.identifiers``.
_LAZY = {"Exact": "exact", "ExactModel": "exact", "DeLaN": "delan", "DeLaNModel": "delan",
         "FeedForward": "ffnn", "FeedForwardModel": "ffnn", "LinearRegression": "linear", "LinearModel": "linear",
         "GreyBox": "grey", "GreyModel": "grey",
         "export_model": "export", "ExportResult": "export"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(f"sysid.identifiers.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
