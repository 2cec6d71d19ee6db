"""DeLaN's drive part: signed friction, offsets and rotor inertia learned jointly with the network.

Also the forward model and the power balance that account for them, the measured-data defaults, save/load and bad input.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import random_states

from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import ModelError
from sysid.identifiers import load_model
from sysid.identifiers.delan import DeLaN
from sysid.identifiers.delan.drive_net import DriveTerms
from sysid.robot.regression import DriveModel

FV = np.array([0.8, 0.4])          #: viscous friction [N m s/rad] per joint
OFF = np.array([0.5, -0.3])        #: torque offsets [N m]
R2 = np.array([[2.0, 0.0], [3.0, 3.0]])   #: a coupled 2-motor transmission (motor 2 turns with both joints)


def drive_data(robot, n, seed, drive=None, phi=None, source="simulated"):
    """Random states; ``tau`` = the robot's inverse dynamics + viscous friction + offsets (or ``D phi``)."""
    rng = np.random.default_rng(seed)
    q, qd, qdd = random_states(robot, n, rng)
    tau = robot.inverse_dynamics(q, qd, qdd)
    tau = tau + (FV * qd + OFF if drive is None else drive.columns(qd, qdd) @ phi)
    tr = Trajectory("x", 0.01 * np.arange(n), q, qd, qdd, tau, tau)
    return Dataset.from_trajectories([tr], robot, source=source)


@pytest.fixture(scope="module")
def fitted(reacher):
    train = drive_data(reacher, 3000, seed=0)
    model = DeLaN(reacher, friction="viscous", offset=True, rotor_inertia=False, drive="none", epochs=150,
                  dtype="float64", seed=0).fit(train)
    return model, drive_data(reacher, 500, seed=1)


def test_delan_recovers_viscous_friction_and_offsets(reacher, fitted):
    model, test = fitted
    assert model.drive == DriveModel(friction="viscous", offset=True, friction_side="auto")
    names = model.drive.names(list(reacher.joint_names))
    coef = dict(zip(names, model.drive_parameters))
    # friction is not in the Lagrangian's span (linear in qd): the drive part must carry it, with its sign
    np.testing.assert_allclose([coef["joint1.fv"], coef["joint2.fv"]], FV, rtol=0.1)
    # an offset and a constant in g are one term: their sum is what the data determine
    g_off = model.gravity(test.q) + np.array([coef["joint1.off"], coef["joint2.off"]])
    np.testing.assert_allclose(g_off.mean(0), (reacher.gravity(test.q) + OFF).mean(0), atol=0.1)
    rel = np.sqrt(((model.predict(test.q, test.qd, test.qdd).tau - test.tau) ** 2).mean(0)) / test.tau.std(0)
    assert np.all(rel < 0.05), rel
    # the drive torque is what the model adds to the network's tau
    np.testing.assert_allclose(model.drive_torque(test.qd), test.qd * [coef["joint1.fv"], coef["joint2.fv"]]
                               + [coef["joint1.off"], coef["joint2.off"]], rtol=1e-10)


def test_drive_coefficients_keep_their_sign(reacher):
    """softplus: friction and rotor inertia are >= 0 for any raw weights, here pushed far negative."""
    terms = DriveTerms(DriveModel(friction="both", offset=True, rotor_inertia=True, transmission=R2), 2)
    with torch.no_grad():
        for k in ("fv", "fc", "Ia"):
            getattr(terms, f"phi_{k}").fill_(-50.0)
        terms.phi_off.fill_(-50.0)
    phi = terms.parameters_vector()
    names = terms.drive.names(list(reacher.joint_names))
    nonneg = terms.drive.nonnegative(list(reacher.joint_names))
    assert np.all(phi[nonneg] >= 0) and np.all(phi[~nonneg] < 0), dict(zip(names, phi))
    assert torch.linalg.eigvalsh(terms.rotor_mass_matrix()).min() >= 0
    # dissipation >= 0 at any velocity: qd^T tau_friction = v^T (fv v + fc tanh(v / eps))
    qd = torch.randn(100, 2, dtype=torch.float64)
    with torch.no_grad():
        terms.phi_fv.fill_(0.3)
        terms.phi_fc.fill_(-1.0)
        terms.phi_off.zero_()
        power = (qd * terms.velocity_torque(qd)).sum(-1)
    assert power.min() >= 0


def test_drive_part_matches_the_regression_columns(reacher):
    """The torch drive torque is D(qd, qdd) phi of the DriveModel columns linear regression fits."""
    drive = DriveModel(friction="both", friction_eps=0.05, offset=True, rotor_inertia=True, transmission=R2)
    terms = DriveTerms(drive, 2)
    torch.manual_seed(0)
    with torch.no_grad():
        for p in terms.parameters():
            p.normal_()
    rng = np.random.default_rng(0)
    qd, qdd = rng.normal(size=(50, 2)), rng.normal(size=(50, 2))
    with torch.no_grad():
        tau = terms(torch.tensor(qd), torch.tensor(qdd)).numpy()
    np.testing.assert_allclose(tau, drive.columns(qd, qdd) @ terms.parameters_vector(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(terms.rotor_mass_matrix().detach().numpy(),
                               drive.rotor_mass_matrix(terms.parameters_vector(), 2), rtol=1e-12)


def test_measured_defaults_forward_model_energy_and_round_trip(reacher, tmp_path):
    drive = DriveModel(friction="both", offset=True, rotor_inertia=True, transmission=R2)
    phi = np.array([0.05, 0.02, 0.2, 0.1, 0.3, -0.2, 0.01, 0.004])
    ds = drive_data(reacher, 600, seed=2, drive=drive, phi=phi, source="measured")
    ds.meta["drive"] = {"name": "toy", "side": "motor", "joints": list(reacher.joint_names),
                        "position_matrix": R2.tolist()}
    model = DeLaN(reacher, epochs=3, dtype="float64", potential=True).fit(ds)   # drive options: by the data
    assert model.drive == drive
    test = drive_data(reacher, 40, seed=3, drive=drive, phi=phi)
    Hr = model.rotor_mass_matrix()
    np.testing.assert_allclose(Hr, drive.rotor_mass_matrix(model.drive_parameters, 2), rtol=1e-12)
    # the forward model inverts the whole inverse model: H + H_r, friction and offsets included
    u = model.predict(test.q, test.qd, test.qdd).u
    np.testing.assert_allclose(model.forward_dynamics(test.q, test.qd, u), test.qdd, rtol=1e-7, atol=1e-7)
    # tau = (H + H_r) qdd + c + g + friction + offsets, and H includes the rotor inertia
    H = model.mass_matrix(test.q)
    rigid = np.einsum("nij,nj->ni", H, test.qdd) + model.coriolis(test.q, test.qd) + model.gravity(test.q)
    np.testing.assert_allclose(model.predict(test.q, test.qd, test.qdd).tau, rigid + model.drive_torque(test.qd),
                               rtol=1e-9, atol=1e-9)
    # the energy includes the rotor's kinetic energy (and the floor's, eps qd^T qd / 2)
    constant = Hr + np.diag(model.floor_diagonal())
    assert np.all(model.floor_diagonal() == 1e-6)
    plain = model.energy(test.q, test.qd) - 0.5 * np.einsum("ni,ij,nj->n", test.qd, constant, test.qd)
    with torch.no_grad():
        out = model.module.net(*model.states(test.q, test.qd))
        net_energy = (0.5 * (out["a"] ** 2).sum(-1) + out["V"]).numpy()
    np.testing.assert_allclose(plain, net_energy, rtol=1e-10, atol=1e-10)
    path = model.save(tmp_path / "d")
    back = load_model(path)
    assert back.drive == drive
    np.testing.assert_array_equal(back.predict(test.q, test.qd, test.qdd).tau,
                                  model.predict(test.q, test.qd, test.qdd).tau)
    np.testing.assert_array_equal(back.drive_parameters, model.drive_parameters)


def test_power_loss_counts_the_dissipated_power(reacher):
    """With the energy loss on, power = qd^T tau of the whole model: the network's dE/dt plus the drive's."""
    drive = DriveModel(friction="both", offset=True, rotor_inertia=True, transmission=R2)
    ds = drive_data(reacher, 64, seed=4, drive=drive, phi=np.full(8, 0.1), source="measured")
    ident = DeLaN(reacher, drive=R2.tolist(), dtype="float64", w_energy=1.0)
    ident._dataset = ds
    model = ident.build_model()
    b = {k: torch.tensor(getattr(ds, k)) for k in ("q", "qd", "qdd", "u")}
    out = model.module.add_drive(model.module.net(b["q"], b["qd"], b["qdd"], power=True), b["qd"], b["qdd"])
    torch.testing.assert_close(out["power"], (b["qd"] * out["tau"]).sum(-1))


def test_power_balance_diagnostic_counts_the_drive_power(reacher):
    """The power diagnostic's balance dE/dt + qd^T tau_drive = qd^T tau: ~0 for an exact fit with friction."""
    from sysid.diagnostics import power_balance, power_residual_series
    from sysid.identifiers.linear import LinearRegression

    train, test = drive_data(reacher, 400, seed=7), drive_data(reacher, 100, seed=8)
    model = LinearRegression(reacher, method="consistent", friction="viscous", offset=True, prior=None).fit(train)
    series = power_residual_series(model, test, reacher)
    analytic = series[series["method"] == "analytic"]
    expected = (test.qd * (FV * test.qd + OFF)).sum(1)
    np.testing.assert_allclose(analytic["drive_power"], expected, rtol=1e-4, atol=1e-6)
    row = power_balance(model, test, reacher).set_index("method").loc["analytic"]
    assert row["normalized"] < 1e-4, row
    # without the drive power the residual would be the dissipated power itself
    assert np.sqrt(np.mean(expected ** 2)) / row["rms_power"] > 0.1


def test_simulated_data_keep_the_plain_delan(reacher):
    ident = DeLaN(reacher)
    model = ident.build_model()
    assert model.drive is None and model.module.drive is None
    assert ident.drive_model(drive_data(reacher, 5, seed=5)).empty
    assert not any("drive" in n for n, _ in model.module.named_parameters())


def test_drive_bad_input(reacher):
    with pytest.raises(ModelError, match="unknown friction model"):
        DeLaN(reacher, friction="wet")
    with pytest.raises(ModelError, match="offset must be true, false or None"):
        DeLaN(reacher, offset="yes")
    with pytest.raises(ModelError, match=r"drive must be 'auto', 'none' or a \(motors x 2\) matrix"):
        DeLaN(reacher, drive=[[1.0, 0.0, 0.0]])
    with pytest.raises(ModelError, match="drive_joints"):
        DeLaN(reacher, drive_joints=["elbow"])
    with pytest.raises(ModelError, match="DeLaN cannot represent this drive on 'reacher': .*moves no joint"):
        DeLaN(reacher, rotor_inertia=True, drive=[[1.0, 0.0], [0.0, 0.0]])
    bad = {"name": "toy", "side": "motor", "joints": ["joint1", "elbow"], "position_matrix": np.eye(2).tolist()}
    ds = drive_data(reacher, 10, seed=6, source="measured")
    ds.meta["drive"] = bad                                # an "auto" drive record of another robot: at fit time
    with pytest.raises(ModelError, match="DeLaN cannot represent this drive on 'reacher': the drive does not fit"):
        DeLaN(reacher, epochs=1).fit(ds)
