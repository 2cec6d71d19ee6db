"""Identifiers: each in its own module behind the interface of :mod:`sysid.identifiers.base`."""

from sysid.identifiers.base import (QUANTITIES, Identifier, Model, NotAvailable, Prediction, load_model,
                                    model_types, register_model)
from sysid.identifiers.delan import DeLaN, DeLaNModel
from sysid.identifiers.exact import Exact, ExactModel
from sysid.identifiers.export import ExportResult, export_model
from sysid.identifiers.ffnn import FeedForward, FeedForwardModel
from sysid.identifiers.linear import LinearModel, LinearRegression
from sysid.identifiers.registry import IDENTIFIERS, identifier_names, make_identifier

__all__ = ["Identifier", "Model", "Prediction", "NotAvailable", "QUANTITIES", "load_model", "model_types",
           "register_model", "Exact", "ExactModel", "DeLaN", "DeLaNModel", "FeedForward", "FeedForwardModel", "LinearRegression", "LinearModel", "IDENTIFIERS",
           "identifier_names", "make_identifier", "export_model", "ExportResult"]
