"""The grey-box identifier: lr-consistent where the rigid body explains the data, better where it does not.

Exactly lr-consistent where the rigid body explains the data (the validation gate), better where it does not (an
unmodelled smooth torque), the consistent model's structure, save/load, bad input.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_benchmark, random_states

from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import ModelError
from sysid.identifiers import load_model
from sysid.identifiers.grey import GreyBox, _gate
from sysid.identifiers.registry import make_identifier


def spring(q: np.ndarray) -> np.ndarray:
    """An unmodelled smooth position-dependent torque (a nonlinear spring on each joint) [N m]."""
    return 3.0 * np.tanh(1.5 * q) * np.array([1.0, 0.6])


def states_data(robot, n, seed, extra=None, trajectories=1):
    """Random states; ``tau`` = the robot's inverse dynamics (+ ``extra(q)``), as a simulated dataset."""
    rng = np.random.default_rng(seed)
    q, qd, qdd = random_states(robot, n, rng)
    tau = robot.inverse_dynamics(q, qd, qdd) + (0.0 if extra is None else extra(q))
    parts = np.array_split(np.arange(n), trajectories)
    trs = [Trajectory("x", 0.01 * np.arange(len(i)), q[i], qd[i], qdd[i], tau[i], tau[i]) for i in parts]
    return Dataset.from_trajectories(trs, robot, source="simulated")


@pytest.fixture(scope="module")
def explained(reacher):
    return states_data(reacher, 1500, seed=1, trajectories=3), states_data(reacher, 300, seed=2)


@pytest.fixture(scope="module")
def unexplained(reacher):
    return states_data(reacher, 2500, seed=3, extra=spring), states_data(reacher, 400, seed=4, extra=spring)


def test_grey_equals_lr_consistent_where_the_rigid_body_explains_the_data(reacher, explained):
    train, test = explained
    cons = make_identifier("lr-consistent", reacher).fit(train)
    grey = make_identifier("grey", reacher, epochs=30).fit(train)
    assert np.all(grey.gate == 0.0), grey.info
    np.testing.assert_array_equal(grey.predict(test.q, test.qd, test.qdd).tau,
                                  cons.predict(test.q, test.qd, test.qdd).tau)
    np.testing.assert_array_equal(grey.linear.theta, cons.theta)
    # its structure is the consistent model's: every diagnostic applies
    assert grey.provides == cons.provides and {"mass_matrix", "forward_dynamics", "energy"} <= grey.provides
    np.testing.assert_array_equal(grey.mass_matrix(test.q), cons.mass_matrix(test.q))
    np.testing.assert_array_equal(grey.forward_dynamics(test.q, test.qd, test.u),
                                  cons.forward_dynamics(test.q, test.qd, test.u))


def test_grey_picks_up_an_unmodelled_smooth_torque(reacher, unexplained, tmp_path):
    train, test = unexplained
    cons = make_identifier("lr-consistent", reacher).fit(train)
    grey = make_identifier("grey", reacher, epochs=150, seed=0).fit(train)
    def err(m):
        return np.sqrt(((m.predict(test.q, test.qd, test.qdd).tau - test.tau) ** 2).mean(0))
    e_cons, e_grey = err(cons), err(grey)
    assert np.all(grey.gate > 0.5), grey.info
    assert np.all(e_grey < 0.5 * e_cons), (e_grey, e_cons)
    # the residual is a torque correction only: H, g and the forward dynamics stay the consistent model's
    np.testing.assert_array_equal(grey.gravity(test.q), cons.gravity(test.q))
    # save / load round trip: bit-identical predictions, the linear part in its subfolder
    path = grey.save(tmp_path / "grey")
    assert (path / "linear" / "parameters.npz").is_file() and (path / "weights.pt").is_file()
    back = load_model(path)
    assert back.type_name == "grey" and back.provides == grey.provides
    np.testing.assert_array_equal(back.predict(test.q, test.qd, test.qdd).tau,
                                  grey.predict(test.q, test.qd, test.qdd).tau)
    np.testing.assert_array_equal(back.gate, grey.gate)


def test_gate_keeps_only_what_lowers_the_held_out_error():
    rng = np.random.default_rng(0)
    e = rng.normal(size=(200, 3))
    r = np.stack([e[:, 0], rng.normal(size=200), -e[:, 2]], axis=1)     # right, noise, anti-correlated
    alpha, mse0, mse1 = _gate(e, r, 0.02)
    assert alpha[0] == pytest.approx(1.0) and alpha[1] == 0.0 and alpha[2] == 0.0
    assert mse1[0] < 1e-20 and mse1[1] == mse0[1]


def test_grey_bad_input_and_missing_linear_part(reacher, explained, tmp_path):
    with pytest.raises(ModelError, match="residual_weight must be a finite number >= 0"):
        GreyBox(reacher, residual_weight=-0.1)
    with pytest.raises(ModelError, match="validation must be a fraction in"):
        GreyBox(reacher, validation=0.0)
    with pytest.raises(ModelError, match="gate_gain"):
        GreyBox(reacher, gate_gain=1.0)
    with pytest.raises(ModelError, match="unknown friction model"):
        GreyBox(reacher, friction="wet")
    with pytest.raises(ModelError, match="unknown grey option"):
        GreyBox(reacher, method="ols")
    grey = make_identifier("grey", reacher, epochs=2).fit(explained[0])
    path = grey.save(tmp_path / "g")
    (path / "linear" / "config.json").unlink()
    with pytest.raises(ModelError, match="no linear part") as exc:
        load_model(path)
    assert "\n" not in str(exc.value)


def test_grey_on_the_tx40_log_is_never_worse_than_lr_consistent(tx40_dir):
    """The benchmark's TX40 split (bench_tx40_networks.py): on no joint does the gated residual lose."""
    path = tx40_dir
    bench = load_benchmark("bench_tx40_networks")
    robot, train, test = bench.load(path, 100.0, 10)
    cons = make_identifier("lr-consistent", robot).fit(train)
    grey = make_identifier("grey", robot).fit(train)
    rel = {m: bench.rel_rmse(m.predict(test.q, test.qd, test.qdd).tau, test.tau) for m in (cons, grey)}
    assert np.all(rel[grey] <= rel[cons] + 1e-12), (rel[grey], rel[cons], grey.gate)
    np.testing.assert_array_equal(grey.linear.theta, cons.theta)      # the linear part is lr-consistent's


def test_grey_fit_facts_and_notes_are_its_structured_parts(reacher, explained):
    """The grey model's "Fit facts" row and its note at the consistency bound come from its linear part, labelled so.

    The UR5 on 100 noisy samples: the consistent fit holds some body at its bound (test_linear's case).
    """
    from test_linear import forward_data

    import sysid
    from sysid.diagnostics.measured import fit_facts, fit_notes
    from sysid.report.html import _measured_sections

    ur5 = sysid.load_robot("ur5")
    data = forward_data(ur5, 100, seed=0, noise=2.0)
    grey = make_identifier("grey", ur5, epochs=1, hidden=[4]).fit(data)
    linear = grey.linear
    facts, own = fit_facts(grey).iloc[0], fit_facts(linear).iloc[0]
    assert facts["model"] == "grey" and facts["part"] == f"structured (linear) part: {linear.name}, consistent fit"
    assert own["part"] == "whole model"
    for column in ("condition_number", "rank", "verified", "bodies_at_bound", "least_squares_margin",
                   "largest_shift", "largest_shift_sigma", "status"):
        assert facts[column] == own[column], column
    assert np.isfinite(facts["condition_number"]) and bool(facts["verified"]) and facts["status"] == "ok"
    assert linear.info["bodies_at_bound"] and facts["largest_shift"].startswith("base.")
    (note,) = fit_notes(fit_facts(grey))
    assert note.startswith(f"grey (structured (linear) part: {linear.name}, consistent fit): bodies ")
    assert "no physical realization" in note
    # its parameters and link masses are its structured part's, labelled so
    from sysid.diagnostics.measured import link_masses, parameter_table

    par, own_par = parameter_table(grey, ur5), parameter_table(linear, ur5)
    assert len(par) and set(par["model"]) == {"grey (structured part)"}
    np.testing.assert_array_equal(par["value"].to_numpy(), own_par["value"].to_numpy())
    masses = link_masses(grey, ur5)
    assert set(masses["model"]) == {"grey (structured part)"}
    np.testing.assert_array_equal(masses["mass"].to_numpy(), link_masses(linear, ur5)["mass"].to_numpy())
    # a report of grey alone without a parameter table: the note with its fit facts
    sections = dict(_measured_sections({"fit": fit_facts(grey)}, "nominal", [], len(data)))
    assert "Identified parameters beside the URDF's" not in sections
    assert "structured (linear) part" in sections["Fit facts"] and "physical-consistency bound" in sections["Fit facts"]
    ffnn = make_identifier("ffnn", reacher, epochs=1).fit(explained[0])  # no structured part: nothing to say
    assert fit_facts(ffnn).iloc[0]["part"] == "whole model" and fit_notes(fit_facts(ffnn)) == []
