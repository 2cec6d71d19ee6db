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
