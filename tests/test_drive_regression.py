"""The drive model in the regression, and the consistent fit with it.

Friction per joint or per motor, offsets, rotor inertia through a coupled transmission; the consistent fit's prior,
bounds and verification, and the base parameters' %sigma.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_states

import sysid
from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import ModelError
from sysid.identifiers import consistent
from sysid.identifiers.linear import LinearRegression
from sysid.robot.regression import (
    DriveModel,
    build_regressor,
    parameter_names,
    parameter_uncertainty,
    structural_rank,
)

#: a coupled 2-motor transmission: motor 1 turns joint 1 (ratio 2), motor 2 turns with both joints (ratio 3).
R2 = np.array([[2.0, 0.0], [3.0, 3.0]])


@pytest.fixture(scope="module")
def ur5() -> sysid.Robot:
    return sysid.load_robot("ur5")


def drive_data(robot, drive, phi, n, seed, source="simulated", meta_drive=None):
    """Random states, tau = ID + D(qd, qdd) phi (the drive's own columns), as a dataset."""
    rng = np.random.default_rng(seed)
    q, qd = random_states(robot, n, rng, np.inf, accelerations=False)
    qdd = 2.0 * rng.standard_normal((n, robot.nv))
    tau = robot.inverse_dynamics(q, qd, qdd) + drive.columns(qd, qdd) @ phi
    tr = Trajectory("x", 0.01 * np.arange(n), q, qd, qdd, tau, tau)
    extra = {"drive": meta_drive} if meta_drive is not None else {}
    return Dataset.from_trajectories([tr], robot, source=source, **extra)


# ---------------------------------------------------------------------- columns
def test_coupled_transmission_columns_match_the_formula(reacher):
    eps = 0.05
    d = DriveModel(friction="both", friction_eps=eps, offset=True, rotor_inertia=True, transmission=R2)
    qd, qdd = np.array([[0.5, -0.2], [-0.01, 0.03]]), np.array([[1.0, 2.0], [-0.5, 0.25]])
    D = d.columns(qd, qdd)
    for k in range(2):
        v1, v2 = 2 * qd[k, 0], 3 * (qd[k, 0] + qd[k, 1])               # motor velocities R qd
        a1, a2 = 2 * qdd[k, 0], 3 * (qdd[k, 0] + qdd[k, 1])            # motor accelerations R qdd
        c1, c2 = np.tanh(v1 / (2 * eps)), np.tanh(v2 / (3 * eps))      # smoothing |R_kk| eps per motor
        expected = np.array([
            # fv1     fv2     fc1     fc2     off1 off2 Ia1     Ia2      (column of motor k: R^T e_k times ...)
            [2 * v1, 3 * v2, 2 * c1, 3 * c2, 1.0, 0.0, 2 * a1, 3 * a2],
            [0.0, 3 * v2, 0.0, 3 * c2, 0.0, 1.0, 0.0, 3 * a2]])
        np.testing.assert_allclose(D[k], expected, rtol=1e-12, atol=1e-14)
    assert d.names(list(reacher.joint_names)) == ["motor_1.fv", "motor_2.fv", "motor_1.fc", "motor_2.fc",
                                                  "joint1.off", "joint2.off", "motor_1.Ia", "motor_2.Ia"]
    # the rotor inertia's torque is R^T diag(Ia) R qdd
    Ia = np.array([0.3, 0.7])
    phi = np.concatenate([np.zeros(6), Ia])
    np.testing.assert_allclose(D @ phi, qdd @ (R2.T @ np.diag(Ia) @ R2).T, rtol=1e-12)
    np.testing.assert_allclose(d.rotor_mass_matrix(phi, 2), R2.T @ np.diag(Ia) @ R2)
    # joint side: the plain per-joint columns, and per-joint selection
    j = DriveModel(friction="viscous", transmission=R2, friction_side="joint", joints=(1,))
    np.testing.assert_allclose(j.columns(qd, qdd), qd[:, None, 1:2] * np.array([[0.0], [1.0]]))
    assert parameter_names(reacher, j)[-1] == "joint2.fv"
    assert build_regressor(reacher, np.zeros((2, 2)), qd, qdd, d).shape == (2, 2, 28)


def test_per_joint_friction_keeps_coupled_groups_out():
    """A joint reached by a coupled motor's friction has no per-joint friction; the others get r^2 fv, |r| fc."""
    # 5 joints: motor 1 turns joint 0 (ratio -4), motors 2 and 3 turn joint 1 alone (they add up), motor 4 couples
    # joints 2 and 3, motor 5 turns joint 3 alone (in motor 4's group) and motor 6 couples joints 3 and 4
    R = np.zeros((6, 5))
    R[0, 0], R[1, 1], R[2, 1], R[3, [2, 3]], R[4, 3], R[5, [3, 4]] = -4.0, 2.0, 3.0, 5.0, 6.0, 7.0
    d = DriveModel(friction="both", friction_eps=0.02, offset=True, rotor_inertia=True, transmission=R)
    assert d.coupled_friction_groups(5) == [[2, 3, 4]]
    nd = len(d.names([f"j{k}" for k in range(5)]))
    phi = np.arange(1.0, nd + 1)  # fv_k = k + 1, fc_k = 7 + k (motor k from 0), then offsets, Ia
    fv, fc, folded = d.per_joint_friction(phi, 5)
    np.testing.assert_array_equal(fv, [16 * 1.0, 4 * 2.0 + 9 * 3.0, 0, 0, 0])
    np.testing.assert_array_equal(fc, [4 * 7.0, 2 * 8.0 + 3 * 9.0, 0, 0, 0])
    assert np.flatnonzero(folded).tolist() == [0, 1, 2, 6, 7, 8]  # motors 1-3's fv and fc, nothing else
    # the folded columns are the per-joint columns: D[:, folded] phi = fv qd + fc tanh(qd / eps) off the group
    rng = np.random.default_rng(0)
    qd, qdd = rng.standard_normal((7, 5)), rng.standard_normal((7, 5))
    D = d.columns(qd, qdd)
    np.testing.assert_allclose(D[..., folded] @ phi[folded], fv * qd + fc * np.tanh(qd / 0.02), rtol=1e-12)
    # without a coupled motor nothing is left out; joint-side friction is per joint whatever the transmission
    assert DriveModel(friction="both", transmission=np.diag([2.0, 3.0])).coupled_friction_groups(2) == []
    j = DriveModel(friction="both", transmission=R2, friction_side="joint")
    assert j.coupled_friction_groups(2) == []
    fv, fc, folded = j.per_joint_friction(np.array([1.0, 2.0, 3.0, 4.0]), 2)
    np.testing.assert_array_equal(fv, [1.0, 2.0])
    np.testing.assert_array_equal(fc, [3.0, 4.0])
    assert folded.all()
    # the coupled 2-motor drive: its group is both joints
    c = DriveModel(friction="viscous", transmission=R2)
    assert c.coupled_friction_groups(2) == [[0, 1]]
    assert not c.per_joint_friction(np.array([1.0, 2.0]), 2)[2].any()
    with pytest.raises(ModelError, match="4 coefficients"):
        j.per_joint_friction(np.zeros(3), 2)


def test_drive_model_bad_input():
    with pytest.raises(ModelError, match="friction side"):
        DriveModel(friction_side="gear")
    with pytest.raises(ModelError, match="friction_eps"):
        DriveModel(friction_eps=-1.0)
    with pytest.raises(ModelError, match="moves no joint"):
        DriveModel(rotor_inertia=True, transmission=((1.0, 0.0), (0.0, 0.0)))
    with pytest.raises(ModelError, match="columns"):
        DriveModel(rotor_inertia=True, transmission=R2).columns(np.zeros((1, 3)), np.zeros((1, 3)))
    assert DriveModel.from_dict(DriveModel(friction="both", transmission=R2).to_dict()).transmission == \
        ((2.0, 0.0), (3.0, 3.0))


# ---------------------------------------------------------------------- recovery
def test_lr_recovers_friction_offsets_and_rotor_inertia_exactly(ur5):
    R = np.eye(6) * [10.0, 10.0, 8.0, 5.0, 5.0, 4.0]
    R[5, 4] = 4.0                                                        # a coupled wrist motor
    d = DriveModel(friction="both", offset=True, rotor_inertia=True, transmission=R)
    rng = np.random.default_rng(1)
    phi = np.concatenate([rng.uniform(0.01, 0.1, 6), rng.uniform(0.05, 0.2, 6), rng.uniform(-1, 1, 6),
                          rng.uniform(1e-4, 1e-3, 6)])
    ds = drive_data(ur5, d, phi, 600, seed=2)
    model = LinearRegression(ur5, friction="both", offset=True, rotor_inertia=True, drive=R).fit(ds)
    assert model.drive == d and model.info["rank"] == model.info["structural_rank"]
    names = model.info["parameter_names"]
    base = dict(zip(model.info["base_columns"], model.theta_base))
    truth = dict(zip(names[60:], phi))
    # every drive coefficient that is a base parameter on its own (not mixed with a link's inertia) is exact
    rows = {names[k]: model.base.beta[i] for i, k in enumerate(model.base.base)}
    alone = [n for n in names[60:] if n in base and np.all(np.abs(rows[n]) < 1e-9)]
    assert len(alone) >= 18 and {f"motor_{k}.fv" for k in range(1, 7)} <= set(alone)
    for n in alone:
        assert base[n] == pytest.approx(truth[n], rel=1e-7, abs=1e-10), n
    test = drive_data(ur5, d, phi, 50, seed=3)
    np.testing.assert_allclose(model.predict(test.q, test.qd, test.qdd).tau, test.tau, atol=1e-8)
    np.testing.assert_allclose(model.forward_dynamics(test.q, test.qd, test.u), test.qdd, atol=1e-5)
    table = model.identifiability().set_index("name")
    assert list(table.columns) == ["value", "sigma", "percent_sigma", "unit", "side", "definition"]
    alone_base = [f"base.{n}" for n in alone]                            # named as combinations, here of one term
    assert list(table.loc[alone_base, "definition"]) == alone
    assert table.loc[alone_base, "percent_sigma"].max() < 1e-6           # noise-free: tiny %sigma
    assert set(table.loc[[f"base.motor_{k}.fv" for k in range(1, 7)], "side"]) == {"motor"}


def test_measured_defaults_read_the_drive_record(reacher):
    signs = [1.0, -1.0]
    meta = {"name": "toy", "side": "motor", "joints": list(reacher.joint_names), "position_matrix": R2.tolist(),
            "signs": signs}
    R = R2 * signs                                                       # theta = R_drive S q
    d = DriveModel(friction="both", offset=True, rotor_inertia=True, transmission=R)
    phi = np.array([0.1, 0.05, 0.3, 0.2, 0.4, -0.2, 0.01, 0.002])
    ds = drive_data(reacher, d, phi, 300, seed=4, source="measured", meta_drive=meta)
    model = LinearRegression(reacher).fit(ds)                           # all defaults
    assert model.drive == d
    sim = LinearRegression(reacher).drive_model(drive_data(reacher, d, phi, 5, seed=5))
    assert sim.empty and sim.transmission is None                       # simulated data: the rigid body alone
    test = drive_data(reacher, d, phi, 40, seed=6)
    np.testing.assert_allclose(model.predict(test.q, test.qd, test.qdd).tau, test.tau, atol=1e-8)


def test_consistent_keeps_friction_and_rotor_inertia_nonnegative(reacher):
    d = DriveModel(friction="both", offset=True, rotor_inertia=True, transmission=R2)
    phi = np.array([-0.05, 0.1, 0.2, 0.3, 0.5, -0.4, 0.01, 0.0])         # motor_1.fv < 0: not physical
    ds = drive_data(reacher, d, phi, 300, seed=7)
    opts = {"friction": "both", "offset": True, "rotor_inertia": True, "drive": R2.tolist()}
    ols = LinearRegression(reacher, **opts).fit(ds)
    cons = LinearRegression(reacher, method="consistent", **opts).fit(ds)
    i = ols.info["parameter_names"].index("motor_1.fv")
    assert ols.theta[i] == pytest.approx(-0.05, abs=1e-8)
    nonneg = cons.drive.nonnegative(list(reacher.joint_names))
    assert np.all(cons.drive_parameters[nonneg] >= 0) and cons.theta[i] == pytest.approx(0.0, abs=1e-9)
    assert cons.drive_parameters[5] < 0                                 # offsets are free
    assert cons.info["verified"] and cons.pseudo_inertia_eigenvalues().min() >= 1e-8 * (1 - 1e-3)


# ---------------------------------------------------------------------- prior, bounds, verification
def test_urdf_prior_keeps_masses_near_cad_on_poorly_exciting_data(ur5):
    rng = np.random.default_rng(8)
    n = 150
    q = rng.uniform(-0.3, 0.3, 6) + 0.02 * rng.standard_normal((n, 6))  # small motions around one posture
    qd, qdd = 0.05 * rng.standard_normal((n, 6)), 0.1 * rng.standard_normal((n, 6))
    tau = ur5.inverse_dynamics(q, qd, qdd) + 0.5 * rng.standard_normal((n, 6))
    ds = Dataset.from_trajectories([Trajectory("x", 0.01 * np.arange(n), q, qd, qdd, tau, tau)], ur5)
    cad = ur5.parameters[::10]
    prior = LinearRegression(ur5, method="consistent").fit(ds)           # default: prior "urdf", weight 0.1
    free = LinearRegression(ur5, method="consistent", prior=None).fit(ds)
    masses = prior.inertial[::10]
    assert np.all(np.abs(masses / cad - 1) < 0.25), masses
    assert np.max(np.abs(free.inertial[::10] / cad - 1)) > 0.5             # without the prior they wander


def test_prior_weight_and_bounds_bad_input(reacher):
    with pytest.raises(ModelError, match="prior_weight must be > 0"):
        LinearRegression(reacher, method="consistent", prior_weight=0.0)
    with pytest.raises(ModelError, match="prior_weight must be a finite number"):
        LinearRegression(reacher, method="consistent", prior_weight=-1.0)
    with pytest.raises(ModelError, match=r"exclude the URDF's own parameters: joint2: mass"):
        LinearRegression(reacher, method="consistent", mass_range=[[0.0, 1.0], [0.5, 1.0]])
    with pytest.raises(ModelError, match="total mass"):
        LinearRegression(reacher, method="consistent", total_mass=[1.0, 2.0])
    with pytest.raises(ModelError, match="joint1: centre of mass"):
        LinearRegression(reacher, method="consistent", com_box=[[-0.1, -0.1, -0.1], [0.1, 0.1, 0.1]])
    ds = drive_data(reacher, DriveModel(), np.zeros(0), 100, seed=9)
    with pytest.raises(ModelError, match="bounds make the physically consistent fit infeasible"):
        # the URDF's masses are within [0, 1] kg, but J >= 1 kg m^2 needs masses >= 2 kg (twice the margin)
        LinearRegression(reacher, method="consistent", mass_range=[0.0, 1.0], epsilon=1.0).fit(ds)


def test_bounds_hold_in_the_solution(reacher):
    ds = drive_data(reacher, DriveModel(), np.zeros(0), 100, seed=10)
    cad = reacher.parameters[::10]
    model = LinearRegression(reacher, method="consistent", prior=None, mass_range=[[0.9 * m, 1.1 * m] for m in cad],
                             com_box=[[-2.0, -0.01, -0.01], [2.0, 0.01, 0.01]]).fit(ds)
    m = model.inertial[::10]
    assert np.all((m >= 0.9 * cad * (1 - 1e-6)) & (m <= 1.1 * cad * (1 + 1e-6)))
    np.testing.assert_allclose(model.predict(ds.q, ds.qd, ds.qdd).tau, ds.tau, atol=1e-4)


def test_verification_rejects_a_bad_solution(reacher, monkeypatch):
    ds = drive_data(reacher, DriveModel(), np.zeros(0), 100, seed=11)
    calls = []

    def bad(problem, x, solver, settings):
        calls.append(solver)
        theta = np.array(reacher.parameters)
        theta[10] = -1e-6                                                # body 2: a negative mass
        return "optimal", theta, []

    monkeypatch.setattr(consistent, "_solve_once", bad)
    with pytest.raises(ModelError, match=r"no verified solution.*joint2: pseudo-inertia eigenvalue"):
        LinearRegression(reacher, method="consistent").fit(ds)
    assert len(calls) == len(consistent._RETRIES)                       # every retry was tried

    def inaccurate(problem, x, solver, settings):
        return "optimal_inaccurate", np.array(reacher.parameters), ["Solution may be inaccurate."]

    monkeypatch.setattr(consistent, "_solve_once", inaccurate)
    with pytest.raises(ModelError, match="optimal_inaccurate"):
        LinearRegression(reacher, method="consistent").fit(ds)


# ---------------------------------------------------------------------- identifiability
def test_percent_sigma_of_a_barely_excited_parameter_is_huge():
    rng = np.random.default_rng(12)
    W = rng.standard_normal((400, 3))
    W[:, 2] = W[:, 0] + 1e-7 * rng.standard_normal(400)                  # nearly a copy of column 0
    theta = np.array([1.0, 2.0, 3.0])
    b = W @ theta + 0.01 * rng.standard_normal(400)
    x = np.linalg.lstsq(W, b, rcond=None)[0]
    rss = float(np.sum((W @ x - b) ** 2))
    _, pct = parameter_uncertainty(W, theta, rss, 400)                # %sigma at the true values
    assert pct[1] < 1 and pct[0] > 1e4 and pct[2] > 1e4
    # the formula: sigma^2 = rss / (M - r) diag((W^T W)^-1), on a well-conditioned W
    V = rng.standard_normal((50, 3))
    np.testing.assert_allclose(parameter_uncertainty(V, theta, 2.0, 50)[0],
                               np.sqrt(2.0 / 47 * np.diag(np.linalg.inv(V.T @ V))), rtol=1e-10)
    W[:, 2] = W[:, 0]                                                    # not excited at all: singular
    assert np.all(parameter_uncertainty(W, theta, rss, 400)[1][[0, 2]] > 1e12)
    assert np.isinf(parameter_uncertainty(W[:, :2], np.array([0.0, 1.0]), rss, 400)[1][0])   # a zero value


def test_structural_rank_counts_the_drive_columns(reacher):
    d = DriveModel(friction="both", offset=True)
    assert structural_rank(reacher, d) == 6 + 4 + 2


def test_drive_model_saves_and_loads(reacher, tmp_path):
    from sysid.identifiers.base import load_model

    d = DriveModel(friction="both", offset=True, rotor_inertia=True, transmission=R2)
    phi = np.array([0.1, 0.05, 0.3, 0.2, 0.4, -0.2, 0.01, 0.002])
    ds = drive_data(reacher, d, phi, 200, seed=13)
    opts = {"friction": "both", "offset": True, "rotor_inertia": True, "drive": R2.tolist()}
    for method in ("ols", "consistent"):
        model = LinearRegression(reacher, method=method, mass_range=[0.0, 10.0], **opts).fit(ds)
        again = load_model(model.save(tmp_path / method))
        assert again.drive == model.drive
        np.testing.assert_array_equal(again.predict(ds.q, ds.qd, ds.qdd).tau, model.predict(ds.q, ds.qd, ds.qdd).tau)
        np.testing.assert_allclose(again.mass_matrix(ds.q[:3]) - again.rigid_mass_matrix(ds.q[:3]),
                                   np.broadcast_to(again.rotor_mass_matrix(), (3, 2, 2)), atol=1e-12)
        E = again.energy(ds.q[:3], ds.qd[:3])
        assert E.shape == (3,) and np.all(np.isfinite(E))


def test_drive_record_given_directly(reacher):
    record = {"side": "motor", "joints": list(reacher.joint_names), "position_matrix": R2.tolist()}
    assert LinearRegression(reacher, drive=record).transmission() == pytest.approx(R2)
    assert LinearRegression(reacher, drive="none").transmission() is None
    with pytest.raises(ModelError, match="does not fit"):
        LinearRegression(reacher, drive={**record, "joints": ["joint1", "elbow"]})
    with pytest.raises(ModelError, match="drive must be"):
        LinearRegression(reacher, drive=[[1.0, 2.0, 3.0]])
