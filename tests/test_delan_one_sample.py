"""One state at a time: every quantity a DeLaN reports for ``N = 1`` equals that state's row of a batch.

On the tangent path (6-7 joints, and every scaled network) ``c``, the forward model and the energy of a single
state used to fail with a ``view`` error: ``qd.t().contiguous()`` of one sample keeps the strides ``(1, n)``,
which a later ``view`` of a product could not merge (no sample at all failed too). A controller or simulator
querying one state at a time hits exactly this. The reacher and the cartpole (2 coordinates) take the full
Jacobian path, whose ``qd.t().contiguous()`` has the same strides for one sample: checked the same way.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import sysid
from sysid.identifiers.delan.model import DeLaNModel


@pytest.mark.parametrize(("robot_name", "config"),
                         [("panda", {"scale": True}), ("panda", {"scale": False}),
                          ("panda", {"scale": True, "potential": True}), ("reacher", {}),
                          ("cartpole", {"potential": True})],
                         ids=["scaled", "unscaled", "potential", "reacher-jacobian", "cartpole-jacobian"])
def test_one_state_equals_its_row_of_a_batch(robot_name, config):
    robot = sysid.load_robot(robot_name)
    torch.manual_seed(0)
    model = DeLaNModel(robot, {"dtype": "float64", **config})
    rng = np.random.default_rng(0)
    q, qd, qdd = (rng.normal(size=(3, robot.nv)) for _ in range(3))
    u = rng.normal(size=(3, robot.nu))
    quantities = {"tau": lambda *x: model.predict(x[0], x[1], x[2]).tau,
                  "mass_matrix": lambda *x: model.mass_matrix(x[0]),
                  "mass_matrix_dot": lambda *x: model.mass_matrix_dot(x[0], x[1]),
                  "coriolis": lambda *x: model.coriolis(x[0], x[1]),
                  "gravity": lambda *x: model.gravity(x[0]),
                  "forward_dynamics": lambda *x: model.forward_dynamics(x[0], x[1], x[3])}
    if model.has("energy"):
        quantities["energy"] = lambda *x: model.energy(x[0], x[1])
    for name, f in quantities.items():
        batch = f(q, qd, qdd, u)
        assert f(q[:0], qd[:0], qdd[:0], u[:0]).shape == (0, *batch.shape[1:]), name
        for i in range(3):
            one = f(q[i:i + 1], qd[i:i + 1], qdd[i:i + 1], u[i:i + 1])
            np.testing.assert_allclose(one, batch[i:i + 1], rtol=1e-10, atol=1e-12, err_msg=name)
