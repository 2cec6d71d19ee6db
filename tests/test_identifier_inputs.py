"""Bad arguments to the identifier API: one clear line naming the problem, never an error from deep inside.

A robot that is no Robot, a dataset that is no Dataset, impossible network widths, a NaN the dataset picked up
after it was built, a saved model folder whose robot.urdf is another robot's.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_delan import reacher_data

import sysid
from sysid.identifiers import make_identifier

NAMES = ["lr", "lr-consistent", "ffnn", "delan", "grey", "exact"]


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert text and "\n" not in text, text
    return text


@pytest.fixture(scope="module")
def data(reacher):
    return reacher_data(reacher, 40, np.random.default_rng(0))


# ---------------------------------------------------------------------- the robot argument
def test_make_identifier_takes_a_robot_name_or_urdf_path(reacher):
    assert make_identifier("lr", "reacher").robot.nv == reacher.nv
    assert make_identifier("ffnn", reacher.urdf_path, epochs=1).robot.urdf_text == reacher.urdf_text
    with pytest.raises(sysid.RobotError, match="unknown robot 'no-such-robot'"):
        make_identifier("lr", "no-such-robot")


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("robot", [None, 3, ["reacher"]], ids=["None", "int", "list"])
def test_make_identifier_refuses_what_is_no_robot(name, robot):
    with pytest.raises(TypeError, match=f"takes a sysid Robot .*got {type(robot).__name__}") as exc:
        make_identifier(name, robot)
    _one_line(exc)
    assert isinstance(exc.value, sysid.SysidError)           # the CLI's one line too


def test_an_unknown_identifier_is_named_before_the_robot_is_loaded():
    with pytest.raises(sysid.ModelError, match="unknown identifier 'nosuch'"):
        make_identifier("nosuch", "no-such-robot")


# ---------------------------------------------------------------------- the dataset argument
@pytest.mark.parametrize("name", NAMES)
def test_fit_refuses_a_path_or_an_array_in_one_line(name, reacher, data, tmp_path):
    path = data.save(tmp_path / "data.parquet")
    identifier = make_identifier(name, reacher, epochs=1)
    with pytest.raises(sysid.DatasetError, match=r"fit takes a sysid Dataset, got a path .*data\.parquet.*"
                                                 r"sysid\.Dataset\.load") as exc:
        identifier.fit(str(path))
    _one_line(exc)
    with pytest.raises(sysid.DatasetError, match=r"takes a sysid Dataset, got a path"):
        identifier.fit(path)
    with pytest.raises(sysid.DatasetError, match=r"takes a sysid Dataset, got a numpy array of shape \(10, 6\)") as exc:
        identifier.fit(np.zeros((10, 6)))
    _one_line(exc)
    with pytest.raises(sysid.DatasetError, match="takes a sysid Dataset, got NoneType"):
        identifier.fit(None)


def test_the_diagnostics_refuse_a_path_for_a_dataset_or_a_model(reacher, data, tmp_path):
    from sysid.diagnostics import run_all

    model = make_identifier("lr", reacher).fit(data)
    with pytest.raises(sysid.DatasetError, match="takes a sysid Dataset, got a path") as exc:
        run_all([model], str(tmp_path / "test.parquet"), reacher)
    _one_line(exc)
    with pytest.raises(sysid.ModelError, match="takes fitted sysid models, got str .*sysid.load_model") as exc:
        run_all([str(tmp_path / "models" / "lr")], data, reacher)
    _one_line(exc)


# ---------------------------------------------------------------------- network widths
WIDE_NAMES = ["ffnn", "ffnn-angles", "delan", "delan-free", "delan-zero", "delan-projected", "delan-principled",
              "grey"]


@pytest.mark.parametrize("name", WIDE_NAMES)
@pytest.mark.parametrize("hidden", [[0, -3], [], [64, 2.5], "wide", 64, [True]],
                         ids=["negative", "empty", "fraction", "string", "int", "bool"])
def test_bad_hidden_widths_are_refused_when_the_identifier_is_made(name, hidden, reacher):
    with pytest.raises(sysid.ModelError, match="hidden must be a non-empty list of layer widths, integers >= 1") as exc:
        make_identifier(name, reacher, hidden=hidden, epochs=1)
    _one_line(exc)


@pytest.mark.parametrize("name", ["ffnn", "delan", "grey"])
def test_good_hidden_widths_are_kept_as_ints(name, reacher, data):
    model = make_identifier(name, reacher, hidden=(np.int64(8),), epochs=1).fit(data)
    assert model.config["hidden"] == [8] and type(model.config["hidden"][0]) is int


# ---------------------------------------------------------------------- non-finite values in a fitted field
@pytest.mark.parametrize("name", ["ffnn", "delan", "delan-free", "grey", "lr", "lr-consistent"])
@pytest.mark.parametrize("column", ["u_1", "q_0", "qdd_1"])
def test_a_nan_put_into_the_frame_is_named_before_training(name, column, reacher):
    """A NaN the frame got after the dataset was made: one DatasetError naming its column, not a diverged loss."""
    bad = reacher_data(reacher, 40, np.random.default_rng(0))
    bad.frame.loc[5, column] = float("nan")
    with pytest.raises(sysid.DatasetError, match=rf"NaN or infinite values in columns \['{column}'\] \(first at row 5\)"
                                                 rf", which the {name} identifier's fit reads") as exc:
        make_identifier(name, reacher, epochs=1).fit(bad)
    _one_line(exc)


@pytest.mark.parametrize("name", ["lr", "ffnn", "delan"])
def test_predict_refuses_what_holds_no_numbers_in_one_line(name, reacher, data):
    """A string or a dict where an array goes: a ShapeError naming the argument, not numpy's ValueError."""
    model = make_identifier(name, reacher, **({} if name == "lr" else {"epochs": 1})).fit(data)
    for bad in ("q", {"q": 1}):
        with pytest.raises(sysid.ShapeError, match=r"^q must be an array of numbers, got (str|dict)") as exc:
            model.predict(bad, data.qd, data.qdd)
        _one_line(exc)


def test_a_field_the_fit_does_not_read_may_hold_a_nan(reacher):
    """The feed-forward net trains on u: a NaN in tau is no reason to refuse its data."""
    data = reacher_data(reacher, 40, np.random.default_rng(0))
    data.frame.loc[5, "tau_0"] = float("inf")
    assert make_identifier("ffnn", reacher, epochs=1).fit(data).train_result.epochs_run == 1
    with pytest.raises(sysid.DatasetError, match=r"columns \['tau_0'\]"):
        make_identifier("lr", reacher, target="tau").fit(data)


# ---------------------------------------------------------------------- a saved robot.urdf of another robot
@pytest.fixture(scope="module")
def saved(tmp_path_factory, reacher, data):
    """``{name: folder}`` of models fitted for the reacher (2 joints)."""
    root = tmp_path_factory.mktemp("models")
    return {name: make_identifier(name, reacher, epochs=1).fit(data).save(root / name)
            for name in ("lr", "lr-consistent", "ffnn", "delan", "grey")}


def _swap_urdf(saved, name, tmp_path, keep_sizes=True):
    """A copy of ``saved[name]`` whose robot.urdf is the UR5's (6 joints), its hash dropped from config.json."""
    import json
    import shutil

    folder = shutil.copytree(saved[name], tmp_path / name)
    shutil.copyfile(sysid.load_robot("ur5").urdf_path, folder / "robot.urdf")
    meta = json.loads((folder / "config.json").read_text())
    del meta["urdf_sha256"]
    if not keep_sizes:        # as saved before the sizes were recorded
        del meta["sizes"]
    (folder / "config.json").write_text(json.dumps(meta))
    return folder


@pytest.mark.parametrize("name", ["lr", "lr-consistent", "ffnn", "delan", "grey"])
def test_a_model_whose_robot_urdf_is_another_robots_is_refused_on_load(name, saved, tmp_path):
    from sysid.identifiers import load_model

    folder = _swap_urdf(saved, name, tmp_path)
    expected = (r"fitted for a robot of \(nq, nv, nu, bodies\) = \(2, 2, 2, 2\), but its robot.urdf \('reacher'\) "
                r"has \(6, 6, 6, 6\)")
    with pytest.raises(sysid.ModelError, match=expected) as exc:
        load_model(folder)
    assert str(folder) in _one_line(exc)


@pytest.mark.parametrize("name, fragment", [("lr", r"parameters.npz does not fit .*: 20 parameters, but robot "
                                                    r"'reacher' \(6 bodies, nv = 6\) with its drive model takes 60"),
                                            ("lr-consistent", r"parameters.npz does not fit .*: 20 parameters"),
                                            ("ffnn", r"weights.pt does not fit .*nv, nu = 6, 6, 6\): .* has shape"),
                                            ("grey", r"weights.pt does not fit .*: .* has shape")])
def test_without_recorded_sizes_the_parameters_sizes_are_checked(name, fragment, saved, tmp_path):
    """A model saved before config.json recorded the robot's sizes: its parameters' own sizes are compared."""
    from sysid.identifiers import load_model

    folder = _swap_urdf(saved, name, tmp_path, keep_sizes=False)
    with pytest.raises(sysid.ModelError, match=fragment) as exc:
        load_model(folder)
    assert str(folder) in _one_line(exc)


def test_malformed_recorded_sizes_name_config_json(saved, tmp_path):
    import json
    import shutil

    from sysid.identifiers import load_model

    folder = shutil.copytree(saved["lr"], tmp_path / "lr")
    meta = json.loads((folder / "config.json").read_text())
    assert meta["sizes"] == {"nq": 2, "nv": 2, "nu": 2, "nbodies": 2}
    meta["sizes"] = {"nv": "two"}
    (folder / "config.json").write_text(json.dumps(meta))
    with pytest.raises(sysid.ModelError, match="config.json: 'sizes' must give the robot's nq, nv, nu, nbodies") as exc:
        load_model(folder)
    _one_line(exc)
