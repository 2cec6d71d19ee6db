"""Linear regression on the Pinocchio regressor: base parameters, OLS/ridge, physically consistent LMI."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest
from conftest import random_states

import sysid
from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import DatasetError, ModelError, SysidError
from sysid.identifiers.base import NotAvailable, load_model
from sysid.identifiers.consistent import pseudo_inertia, pseudo_inertia_eigenvalues, realizability_margin
from sysid.identifiers.linear import LinearModel, LinearRegression
from sysid.robot import check_inertia
from sysid.robot.regression import (
    RANK_TOL,
    build_base,
    build_problem,
    build_regressor,
    friction_columns,
    parameter_names,
    stacked_regressor,
    structural_rank,
)


def inverse_data(robot, n, seed, friction=None):
    """Random states within limits, random accelerations, tau by inverse dynamics (fully actuated), u = tau."""
    rng = np.random.default_rng(seed)
    q, qd = random_states(robot, n, rng, np.inf, accelerations=False)
    qdd = 2.0 * rng.standard_normal((n, robot.nv))
    tau = robot.inverse_dynamics(q, qd, qdd)
    if friction is not None:
        tau = tau + friction[0] * qd + friction[1] * np.sign(qd)
    return q, qd, qdd, tau


def forward_data(robot, n, seed, noise=0.0):
    """Random states and inputs u, qdd by forward dynamics (valid for underactuated robots), noisy u."""
    rng = np.random.default_rng(seed)
    q, qd = random_states(robot, n, rng, np.inf, accelerations=False)
    B = robot.actuation
    u = 3.0 * rng.standard_normal((n, robot.nu))
    qdd = robot.forward_dynamics(q, qd, u @ B.T)
    u = u + noise * rng.standard_normal(u.shape)
    return dataset(robot, q, qd, qdd, u @ B.T, u)


def dataset(robot, q, qd, qdd, tau, u=None):
    u = tau if u is None else u
    tr = Trajectory("x", 0.01 * np.arange(len(q)), q, qd, qdd, tau, u)
    return Dataset.from_trajectories([tr], robot)


@pytest.fixture(scope="module")
def ur5():
    return sysid.load_robot("ur5")


# ---------------------------------------------------------------------- building blocks
def test_pseudo_inertia_matches_definition(reacher):
    theta = reacher.parameters[:10]
    inertia = pin.Inertia.FromDynamicParameters(theta)
    m, c = inertia.mass, inertia.lever
    ibar = inertia.inertia + m * (c @ c * np.eye(3) - np.outer(c, c))  # about the frame origin
    J = pseudo_inertia(theta)
    np.testing.assert_allclose(J[:3, :3], 0.5 * np.trace(ibar) * np.eye(3) - ibar, atol=1e-15)
    np.testing.assert_allclose(J[:3, 3], m * c)
    assert J[3, 3] == m
    assert np.all(pseudo_inertia_eigenvalues(reacher.parameters) > 0)  # the URDF is physical


def test_friction_columns_and_names(reacher):
    qd = np.array([[0.5, -2.0]])
    F = friction_columns(qd, "both")
    np.testing.assert_array_equal(F[0], [[0.5, 0, 1, 0], [0, -2.0, 0, -1]])
    np.testing.assert_allclose(friction_columns(qd, "coulomb", 0.1)[0].diagonal(), np.tanh(qd[0] / 0.1))
    assert friction_columns(qd, "none").shape == (1, 2, 0)
    names = parameter_names(reacher, "both")
    assert len(names) == 24 and names[0] == "joint1.m" and names[-1] == "joint2.fc"
    with pytest.raises(ModelError, match="friction"):
        friction_columns(qd, "stribeck")


def test_structural_rank_and_one_rank_tolerance(reacher):
    assert LinearRegression(reacher).config["tol"] == RANK_TOL
    assert structural_rank(reacher) == 6                       # the planar two-link arm's 6 base parameters
    assert structural_rank(reacher, "both") == 6 + 4           # each friction column is identifiable
    q, qd, qdd = random_states(reacher, 7, np.random.default_rng(1))
    W = stacked_regressor(reacher, q, qd, qdd, "viscous")
    assert W.shape == (14, 22)
    np.testing.assert_array_equal(W.reshape(7, 2, 22), build_regressor(reacher, q, qd, qdd, "viscous"))
    assert parameter_names(reacher, "viscous")[20:] == ["joint1.fv", "joint2.fv"]


# ---------------------------------------------------------------------- OLS, noise-free
def test_ols_recovers_reacher_torques_and_base_parameters(reacher):
    q, qd, qdd, tau = inverse_data(reacher, 300, seed=0)
    model = LinearRegression(reacher).fit(dataset(reacher, q, qd, qdd, tau))
    info = model.info
    assert info["rank"] == 6 == info["structural_rank"] and info["structural"]
    assert 1 <= info["condition_number"] < 1e3
    assert max(info["rms_residual"]) < 1e-10

    # the same QR basis applied to the true parameters gives the identified base parameters
    truth = model.base.project(reacher.parameters)
    np.testing.assert_allclose(model.theta_base, truth, rtol=1e-9, atol=1e-11)

    # fresh states: Y_base theta_hat == Y theta_true == inverse dynamics
    qt, qdt, qddt, taut = inverse_data(reacher, 200, seed=1)
    Y = build_regressor(reacher, qt, qdt, qddt)
    np.testing.assert_allclose(Y[..., model.base.base] @ model.theta_base, Y @ reacher.parameters, atol=1e-9)
    pred = model.predict(qt, qdt, qddt)
    assert np.abs(pred.tau - taut).max() < 1e-9
    assert np.abs(pred.u - taut).max() < 1e-9

    # the base parameters determine H, c, g and the energy (up to a constant) exactly
    np.testing.assert_allclose(model.mass_matrix(qt), reacher.mass_matrix(qt), atol=1e-10)
    np.testing.assert_allclose(model.coriolis(qt, qdt), reacher.coriolis(qt, qdt), atol=1e-10)
    np.testing.assert_allclose(model.gravity(qt), reacher.gravity(qt), atol=1e-10)
    np.testing.assert_allclose(model.forward_dynamics(qt, qdt, taut), qddt, atol=1e-8)
    e = model.energy(qt, qdt) - reacher.kinetic_energy(qt, qdt) - reacher.potential_energy(qt)
    assert np.ptp(e) < 1e-10


def test_base_parameters_by_pivoted_qr():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((50, 3))
    W = np.column_stack([A, A[:, 0] - 2 * A[:, 2], np.zeros(50)])
    basis = build_base(W)
    assert basis.rank == 3 and 4 in basis.dependent  # the zero column is never a base column
    np.testing.assert_allclose(W[:, basis.dependent], W[:, basis.base] @ basis.beta, atol=1e-12)
    x = rng.standard_normal(5)
    np.testing.assert_allclose(W @ x, W[:, basis.base] @ basis.project(x), atol=1e-12)
    with pytest.raises(ModelError, match="zero"):
        build_base(np.zeros((5, 2)))


def test_ridge_shrinks_and_info_is_stored(reacher, tmp_path):
    ds = forward_data(reacher, 100, seed=3, noise=0.1)
    ols = LinearRegression(reacher, method="ols").fit(ds)
    ridge = LinearRegression(reacher, method="ridge", ridge=1.0).fit(ds)
    assert np.linalg.norm(ridge.theta_base) < np.linalg.norm(ols.theta_base)
    assert ridge.name == "lr-ridge"
    ridge.save(tmp_path / "m")
    meta = json.loads((tmp_path / "m" / "config.json").read_text())
    assert meta["type"] == "lr" and meta["config"]["info"]["condition_number"] == ridge.info["condition_number"]


# ---------------------------------------------------------------------- underactuated
def test_cartpole_fit_on_u_through_B(cartpole):
    ds = forward_data(cartpole, 300, seed=0)
    assert np.all(ds.tau[:, 1] == 0)  # the pole is passive: zero generalized force on its row
    prob = build_problem(cartpole, ds.q, ds.qd, ds.qdd, ds.u @ cartpole.actuation.T)
    assert prob.W.shape[0] == 2 * len(ds)  # passive rows are stacked too
    model = LinearRegression(cartpole).fit(ds)
    # the cart row alone cannot separate the pole's parameters; with the passive rows the rank is structural
    cart_only = build_base(prob.W[0::2]).rank
    assert model.info["rank"] == model.info["structural_rank"] > cart_only
    test = forward_data(cartpole, 100, seed=1)
    pred = model.predict(test.q, test.qd, test.qdd)
    assert pred.u.shape == (100, 1) and np.abs(pred.u - test.u).max() < 1e-9
    assert np.abs(pred.tau[:, 1]).max() < 1e-9
    np.testing.assert_allclose(model.forward_dynamics(test.q, test.qd, test.u), test.qdd, atol=1e-8)
    consistent = LinearRegression(cartpole, method="consistent").fit(ds)
    assert np.abs(consistent.predict(test.q, test.qd, test.qdd).u - test.u).max() < 1e-5
    np.testing.assert_allclose(consistent.forward_dynamics(test.q, test.qd, test.u), test.qdd, atol=1e-4)


# ---------------------------------------------------------------------- friction
@pytest.mark.parametrize("method", ["ols", "consistent"])
def test_friction_coefficients_recovered(reacher, method):
    fv, fc = np.array([0.3, 0.1]), np.array([0.5, 0.2])
    q, qd, qdd, tau = inverse_data(reacher, 400, seed=4, friction=(fv, fc))
    model = LinearRegression(reacher, method=method, friction="both",          # the data's Coulomb term is sign(qd)
                             friction_eps=0.0).fit(dataset(reacher, q, qd, qdd, tau))
    np.testing.assert_allclose(model.friction_coefficients, np.concatenate([fv, fc]), atol=1e-6)
    qt, qdt, qddt, taut = inverse_data(reacher, 100, seed=5, friction=(fv, fc))
    assert np.abs(model.predict(qt, qdt, qddt).tau - taut).max() < 1e-5
    np.testing.assert_allclose(model.forward_dynamics(qt, qdt, taut), qddt, atol=1e-4)


def test_viscous_only(reacher):
    fv = np.array([0.7, 0.05])
    q, qd, qdd, tau = inverse_data(reacher, 200, seed=6, friction=(fv, 0.0))
    model = LinearRegression(reacher, friction="viscous").fit(dataset(reacher, q, qd, qdd, tau))
    np.testing.assert_allclose(model.friction_coefficients, fv, atol=1e-9)


# ---------------------------------------------------------------------- physical consistency
def test_consistent_valid_where_ols_is_not(ur5):
    """Heavy noise, few samples: OLS base parameters have NO physical realization; the LMI fit's do."""
    ds = forward_data(ur5, 100, seed=0, noise=2.0)
    ols = LinearRegression(ur5).fit(ds)
    cons = LinearRegression(ur5, method="consistent").fit(ds)
    P = ols.base.projection(len(ols.theta))
    assert realizability_margin(P, ols.theta_base, ur5.nbodies) < -1e-3
    assert np.any(pseudo_inertia_eigenvalues(ols.inertial) <= 0)

    eig = cons.pseudo_inertia_eigenvalues()
    assert np.all(eig > 0) and cons.info["min_pseudo_inertia_eigenvalue"] > 0
    for i, theta_i in enumerate(cons.inertial.reshape(-1, 10)):
        inertia = pin.Inertia.FromDynamicParameters(theta_i)
        check_inertia(ur5.joint_names[i], inertia.mass, inertia.inertia)  # raises if not physical
    assert cons.has("mass_matrix") and cons.has("energy")
    test = forward_data(ur5, 300, seed=9)
    rms = lambda m: np.sqrt(np.mean((m.predict(test.q, test.qd, test.qdd).tau - test.tau) ** 2))  # noqa: E731
    assert rms(cons) < 1.2 * rms(ols) and rms(cons) < 0.3 * np.sqrt(np.mean(test.tau ** 2))
    assert np.all(np.linalg.eigvalsh(cons.mass_matrix(test.q[:20])) > 0)


def test_consistent_fit_says_where_the_constraint_decides(ur5):
    """Bodies at the bound, the least-squares fit's realizability and each parameter's shift, with the notes.

    Heavy noise on few samples: the OLS base parameters have no physical realization, the LMI holds some body at
    its bound, and the note says the data ask for non-physical bodies. Light noise on many samples (the URDF, the
    prior, is the model the data came from): no body at the bound, no note, every shift within a few of the data's
    standard deviations of the least-squares value.
    """
    from sysid.diagnostics.measured import fit_facts, fit_notes
    from sysid.identifiers.consistent import bodies_at_bound

    noisy = LinearRegression(ur5, method="consistent").fit(forward_data(ur5, 100, seed=0, noise=2.0))
    ols = LinearRegression(ur5).fit(forward_data(ur5, 100, seed=0, noise=2.0))
    at = noisy.info["bodies_at_bound"]
    assert at and set(at) <= set(ur5.joint_names)
    assert noisy.info["least_squares_margin"] < -1e-3
    np.testing.assert_allclose(noisy.info["least_squares_base"], ols.theta_base, rtol=1e-8, atol=1e-10)
    table = noisy.identifiability()
    assert list(table.columns) == ["name", "value", "sigma", "percent_sigma", "least_squares", "shift_sigma", "unit",
                                   "side", "definition"]
    shift = (table["value"] - table["least_squares"]) / np.asarray(noisy.info["least_squares_sigma"])
    np.testing.assert_allclose(table["shift_sigma"], shift)
    facts = fit_facts(noisy)
    assert facts["bodies_at_bound"].iloc[0] == ", ".join(at) and facts["least_squares_margin"].iloc[0] < 0
    (note,) = fit_notes(facts)
    assert "no physical realization" in note and at[0] in note
    assert [c for c in table.columns if c not in ("least_squares", "shift_sigma")] == list(
        ols.identifiability().columns)                                          # OLS: no least-squares columns
    assert fit_facts(ols)["bodies_at_bound"].iloc[0] == "n/a" and fit_notes(fit_facts(ols)) == []

    clean = LinearRegression(ur5, method="consistent").fit(forward_data(ur5, 2000, seed=1, noise=0.05))
    assert clean.info["bodies_at_bound"] == [] and clean.info["least_squares_margin"] is None
    assert bodies_at_bound(clean.theta, ur5.nbodies, clean.config["epsilon"]).size == 0
    assert fit_notes(fit_facts(clean)) == []
    assert np.nanmax(np.abs(clean.identifiability()["shift_sigma"])) < 3.0


def test_consistent_noise_free_and_prior(reacher):
    ds = forward_data(reacher, 200, seed=2)
    test = forward_data(reacher, 100, seed=8)
    for prior in (None, "urdf"):
        model = LinearRegression(reacher, method="consistent", prior=prior).fit(ds)
        assert model.info["status"] == "optimal"
        assert np.abs(model.predict(test.q, test.qd, test.qdd).tau - test.tau).max() < 1e-6
        assert np.all(model.pseudo_inertia_eigenvalues() > 0)
    with pytest.raises(ModelError, match="prior"):
        LinearRegression(reacher, method="consistent", prior=[1.0, 2.0]).fit(ds)


# ---------------------------------------------------------------------- persistence
@pytest.mark.parametrize("kwargs", [{"method": "ols", "friction": "both"},
                                    {"method": "consistent", "friction": "coulomb", "friction_eps": 0.05}])
def test_save_load_bit_identical(reacher, tmp_path, kwargs):
    ds = forward_data(reacher, 150, seed=1, noise=0.05)
    model = LinearRegression(reacher, **kwargs).fit(ds)
    loaded = load_model(model.save(tmp_path / "model"))
    assert isinstance(loaded, LinearModel) and loaded.provides == model.provides
    test = forward_data(reacher, 50, seed=2)
    a, b = model.predict(test.q, test.qd, test.qdd), loaded.predict(test.q, test.qd, test.qdd)
    np.testing.assert_array_equal(a.tau, b.tau)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(model.mass_matrix(test.q), loaded.mass_matrix(test.q))
    np.testing.assert_array_equal(model.forward_dynamics(test.q, test.qd, test.u),
                                  loaded.forward_dynamics(test.q, test.qd, test.u))
    assert loaded.info == json.loads(json.dumps(model.info))


# ---------------------------------------------------------------------- errors and availability
def test_not_available_when_data_not_exciting(reacher):
    rng = np.random.default_rng(0)
    n = 50
    q = rng.uniform(-1, 1, (n, 2))
    qd = qdd = np.zeros((n, 2))  # static data: only the gravity combinations are excited
    model = LinearRegression(reacher).fit(dataset(reacher, q, qd, qdd, reacher.inverse_dynamics(q, qd, qdd)))
    assert not model.info["structural"] and model.info["rank"] < model.info["structural_rank"]
    assert model.has("tau") and not model.has("mass_matrix")
    with pytest.raises(NotAvailable, match="mass matrix"):
        model.mass_matrix(q)
    assert np.abs(model.predict(q, qd, qdd).tau - reacher.inverse_dynamics(q, qd, qdd)).max() < 1e-9


def test_bad_input_raises_sysid_errors(reacher, cartpole):
    q, qd, qdd, tau = inverse_data(reacher, 20, seed=0)
    bad = tau.copy()
    bad[3, 1] = np.nan
    with pytest.raises(DatasetError, match="NaN") as exc:
        dataset(reacher, q, qd, qdd, bad)
    assert "\n" not in str(exc.value)
    with pytest.raises(DatasetError, match="robot") as exc:
        LinearRegression(reacher).fit(forward_data(cartpole, 20, seed=0))
    assert "\n" not in str(exc.value)
    with pytest.raises(ModelError, match="method"):
        LinearRegression(reacher, method="lasso")
    with pytest.raises(ModelError, match="option"):
        LinearRegression(reacher, lamda=1.0)
    with pytest.raises(ModelError, match="ridge"):
        LinearRegression(reacher, method="ridge", ridge=-1.0)
    with pytest.raises(ModelError, match="tol"):
        LinearRegression(reacher, tol="small")
    model = LinearRegression(reacher).fit(dataset(reacher, q, qd, qdd, tau))
    with pytest.raises(SysidError, match="NaN"):
        model.predict(np.full_like(q, np.nan), qd, qdd)
    with pytest.raises(ModelError, match="NaN"):
        build_problem(reacher, q, qd, qdd, bad)


def test_consistent_model_exposes_a_skew_coriolis_matrix(reacher):
    from sysid import diagnostics
    from sysid.identifiers import make_identifier

    rng = np.random.default_rng(5)
    q, qd, qdd = random_states(reacher, 200, rng, 1.0)
    tau = reacher.inverse_dynamics(q, qd, qdd)
    ds = Dataset.from_trajectories([Trajectory("a", np.arange(200) * 0.04, q, qd, qdd, tau, tau)], reacher)
    consistent, ols = make_identifier("lr-consistent", reacher).fit(ds), make_identifier("lr", reacher).fit(ds)
    np.testing.assert_allclose(consistent.coriolis_matrix(q, qd), reacher.coriolis_matrix(q, qd), atol=1e-6)
    skew = diagnostics.skew_symmetry(consistent, ds, reacher)
    assert skew.loc[skew["check"] == "skew", "residual"].item() < 1e-6
    with pytest.raises(NotAvailable):
        ols.coriolis_matrix(q, qd)
