"""Saved model folders that are corrupt, edited or mismatched: one ModelError line naming the file.

Never a traceback (or click's bare "Aborted." for the EOFError of an empty weights file).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from test_delan import reacher_data

from sysid.errors import ModelError
from sysid.identifiers import load_model, make_identifier, model_types


@pytest.fixture(scope="module")
def saved(tmp_path_factory, reacher):
    """``{name: folder}`` of a DeLaN, a feed-forward net and a linear model fitted for the reacher."""
    root = tmp_path_factory.mktemp("models")
    data = reacher_data(reacher, 200, np.random.default_rng(0))
    return {name: make_identifier(name, reacher, epochs=1).fit(data).save(root / name)
            for name in ("delan", "ffnn", "lr")}


@pytest.fixture
def folder(saved, tmp_path):
    """A fresh copy of a saved model folder, to damage."""
    def copy(name: str):
        return shutil.copytree(saved[name], tmp_path / name)
    return copy


def _edit_config(path, **changes):
    meta = json.loads((path / "config.json").read_text())
    for key, value in changes.items():
        if key in ("type", "passive"):
            meta[key] = value
        else:
            meta["config"][key] = value
    (path / "config.json").write_text(json.dumps(meta))


def _refused(path, *fragments):
    with pytest.raises(ModelError) as info:
        load_model(path)
    text = str(info.value)
    assert "\n" not in text, text
    for fragment in fragments:
        assert fragment in text, text
    return text


def test_intact_folders_load(saved):
    for path in saved.values():
        assert load_model(path).name in saved


@pytest.mark.parametrize("name", ["delan", "ffnn"])
def test_truncated_weights(folder, name):
    path = folder(name)
    weights = path / "weights.pt"
    weights.write_bytes(weights.read_bytes()[: weights.stat().st_size // 2])
    _refused(path, str(weights), "not a readable weights file")


@pytest.mark.parametrize("name", ["delan", "ffnn"])
def test_empty_weights(folder, name):
    path = folder(name)
    (path / "weights.pt").write_bytes(b"")
    _refused(path, str(path / "weights.pt"), "is empty")


@pytest.mark.parametrize("name", ["delan", "ffnn"])
def test_edited_hidden_size(folder, name):
    path = folder(name)
    _edit_config(path, hidden=[32, 64])
    _refused(path, str(path / "weights.pt"), "does not fit", "config.json")


@pytest.mark.parametrize("name", ["delan", "ffnn"])
def test_float16_dtype(folder, name):
    path = folder(name)
    _edit_config(path, dtype="float16")
    _refused(path, str(path / "config.json"), "dtype 'float16'")


@pytest.mark.parametrize("name", ["delan", "ffnn"])
def test_malformed_option_values(folder, name):
    path = folder(name)
    _edit_config(path, hidden="wide")
    _refused(path, str(path / "config.json"))


@pytest.mark.parametrize("into, source", [("delan", "ffnn"), ("ffnn", "delan")])
def test_another_models_weights(folder, saved, into, source):
    path = folder(into)
    shutil.copyfile(saved[source] / "weights.pt", path / "weights.pt")
    _refused(path, str(path / "weights.pt"), "another model's weights")


def test_another_model_type_in_config(folder):
    path = folder("ffnn")
    # the feed-forward folder now claims to hold a DeLaN: refused in one line naming the file that does not fit
    # (its options, e.g. an activation DeLaN has not, or else its weights)
    _edit_config(path, type="delan")
    text = _refused(path, str(path))
    assert str(path / "weights.pt") in text or str(path / "config.json") in text, text


@pytest.mark.parametrize("content", [b"PK\x03\x04 not a zip", b"", None], ids=["garbage", "empty", "truncated"])
def test_corrupt_linear_parameters(folder, content):
    """The line names parameters.npz, the file that is broken (not config.json)."""
    path = folder("lr")
    npz = path / "parameters.npz"
    npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2] if content is None else content)
    text = _refused(path, str(npz), "not a readable parameters file")
    assert "config.json" not in text, text


def test_garbage_weights_get_no_unsafe_advice(folder):
    """A garbage weights.pt: one line naming it, without torch's advice to load it with weights_only=False."""
    path = folder("ffnn")
    (path / "weights.pt").write_bytes(b"\x80\x02garbage that is no torch file" * 8)
    text = _refused(path, str(path / "weights.pt"), "not a readable weights file")
    assert "weights_only" not in text and "arbitrary code" not in text, text


@pytest.mark.parametrize("bad", ["no-such-model", ["delan"], None, 3])
def test_unknown_model_type(folder, bad):
    path = folder("lr")
    _edit_config(path, type=bad)
    _refused(path, str(path / "config.json"), "unknown or missing model type")


def test_bad_passive_list(folder):
    path = folder("lr")
    _edit_config(path, passive="shoulder")
    _refused(path, str(path / "config.json"), "'passive'")


def test_model_types_are_known_without_importing_them():
    assert {"delan", "ffnn", "lr", "exact"} <= set(model_types())
