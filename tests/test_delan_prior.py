"""DeLaN with the robot's own rigid-body model as a prior (``prior="urdf"``): the network learns a correction.

Every quantity is the sum of the prior's (Pinocchio on the URDF) and the network's; the drive part starts from its
bounded least-squares fit of the prior's residual; the correction is penalized (``prior_weight``); bad options fail
in one line.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_benchmark, random_states
from test_delan_drive import FV, OFF, drive_data

from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import DatasetError, ModelError
from sysid.identifiers import load_model
from sysid.identifiers.delan import DeLaN
from sysid.identifiers.delan.model import DeLaNModel


def _rel(pred, ref):
    return np.sqrt(((pred - ref) ** 2).mean(0)) / ref.std(0)


@pytest.fixture(scope="module")
def prior_fit(reacher):
    """A prior DeLaN (float64, potential on, drive: viscous friction + offsets) briefly trained on drive data."""
    train = drive_data(reacher, 2000, seed=0)
    model = DeLaN(reacher, prior="urdf", friction="viscous", offset=True, rotor_inertia=False, drive="none",
                  potential=True, epochs=5, dtype="float64", seed=0).fit(train)
    return model, drive_data(reacher, 200, seed=1)


def test_every_quantity_is_the_prior_plus_the_network(reacher, prior_fit, rng):
    model, _ = prior_fit
    assert model.config["prior"] == "urdf"
    np.testing.assert_allclose(model.prior.parameters, reacher.parameters, atol=1e-12)
    alone = DeLaNModel(reacher, {**model.config, "prior": None}, model.module)     # the same weights, no prior
    q, qd, qdd = random_states(reacher, 50, rng)
    np.testing.assert_allclose(model.predict(q, qd, qdd).tau,
                               alone.predict(q, qd, qdd).tau + reacher.inverse_dynamics(q, qd, qdd), atol=1e-10)
    np.testing.assert_allclose(model.mass_matrix(q), alone.mass_matrix(q) + reacher.mass_matrix(q), atol=1e-10)
    np.testing.assert_allclose(model.coriolis(q, qd), alone.coriolis(q, qd) + reacher.coriolis(q, qd), atol=1e-10)
    np.testing.assert_allclose(model.gravity(q), alone.gravity(q) + reacher.gravity(q), atol=1e-10)
    np.testing.assert_allclose(model.energy(q, qd), alone.energy(q, qd) + reacher.kinetic_energy(q, qd)
                               + reacher.potential_energy(q), atol=1e-10)
    C = reacher.coriolis_matrix(q, qd)
    np.testing.assert_allclose(model.mass_matrix_dot(q, qd), alone.mass_matrix_dot(q, qd) + C
                               + C.transpose(0, 2, 1), atol=1e-10)


def test_prior_model_is_consistent(reacher, prior_fit, rng):
    """dH/dt matches finite differences of H, the forward model inverts the inverse one, H is positive definite."""
    model, _ = prior_fit
    q, qd, qdd = random_states(reacher, 20, rng)
    h = 1e-6
    fd = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
    np.testing.assert_allclose(model.mass_matrix_dot(q, qd), fd, atol=1e-6)
    u = model.predict(q, qd, qdd).u
    np.testing.assert_allclose(model.forward_dynamics(q, qd, u), qdd, atol=1e-8)
    assert np.linalg.eigvalsh(model.mass_matrix(q)).min() > 0


def test_prior_fit_on_exact_data_stays_at_the_prior(reacher):
    """The URDF is the truth here: the prior DeLaN predicts the held-out torque far better than one without it."""
    train, test = drive_data(reacher, 2000, seed=0), drive_data(reacher, 300, seed=1)
    opts = dict(friction="viscous", offset=True, rotor_inertia=False, drive="none", epochs=10, seed=0)
    with_prior = DeLaN(reacher, prior="urdf", **opts).fit(train)
    without = DeLaN(reacher, **opts).fit(train)
    e_prior = _rel(with_prior.predict(test.q, test.qd, test.qdd).tau, test.tau)
    e_none = _rel(without.predict(test.q, test.qd, test.qdd).tau, test.tau)
    assert np.all(e_prior < 0.05) and np.all(e_prior < 0.5 * e_none), (e_prior, e_none)
    # the drive part started from its least-squares fit of the residual, which is exactly viscous + offsets
    coef = dict(zip(with_prior.drive.names(list(reacher.joint_names)), with_prior.drive_parameters))
    np.testing.assert_allclose([coef["joint1.fv"], coef["joint2.fv"]], FV, rtol=0.05)
    np.testing.assert_allclose([coef["joint1.off"], coef["joint2.off"]], OFF, atol=0.05)


def test_drive_start_is_a_bounded_least_squares_fit(reacher, rng):
    """DriveTerms.start_from recovers known coefficients, and keeps a signed one at >= 0 when the data push it below."""
    model = DeLaN(reacher, prior="urdf", friction="both", offset=True, rotor_inertia=False, drive="none",
                  epochs=1, dtype="float64").build_model()
    drv = model.module.drive
    q, qd, qdd = random_states(reacher, 500, rng)
    names = model.module.drive.drive.names(list(reacher.joint_names))
    phi = np.array([0.8, 0.4, 0.3, 0.2, 0.5, -0.3])          # fv, fv, fc, fc, off, off
    assert [n.split(".")[1] for n in names] == ["fv", "fv", "fc", "fc", "off", "off"]
    tau = drv.drive.columns(qd, qdd) @ phi
    drv.set_scales(qd, qdd, tau.std(0))
    np.testing.assert_allclose(drv.start_from(qd, qdd, tau, tau.std(0)), phi, atol=1e-8)
    np.testing.assert_allclose(drv.parameters_vector(), phi, atol=1e-6)
    bad = phi * np.array([1, -1, 1, 1, 1, 1])                # a negative viscous coefficient is not physical
    got = drv.start_from(qd, qdd, drv.drive.columns(qd, qdd) @ bad, tau.std(0))
    assert 0.0 <= got[1] < 1e-12 and np.all(drv.parameters_vector()[:4] >= 0)


def test_prior_weight_keeps_the_correction_small(reacher):
    """On data the prior does not explain, a larger prior_weight leaves a smaller correction (the network's torque)."""
    rng = np.random.default_rng(3)
    q, qd, qdd = random_states(reacher, 1500, rng)
    tau = reacher.inverse_dynamics(q, qd, qdd) + 0.5 * np.sin(q)                 # an unmodelled posture torque
    train = Dataset.from_trajectories([Trajectory("x", 0.01 * np.arange(1500), q, qd, qdd, tau, tau)], reacher)
    size = {}
    for w in (0.0, 100.0):
        model = DeLaN(reacher, prior="urdf", prior_weight=w, epochs=20, seed=0).fit(train)
        alone = DeLaNModel(reacher, {**model.config, "prior": None}, model.module)
        size[w] = np.sqrt(np.mean(alone.predict(q, qd, qdd).tau ** 2))
    assert size[100.0] < 0.5 * size[0.0], size


def test_auto_prior_weight_picks_the_held_out_best(reacher, monkeypatch):
    """prior_weight="auto" scores each weight on held-out trajectories.

    A free correction where the held-out data need it, the strongest penalty where the torque the correction
    learns is absent from them.
    """
    import sysid.identifiers.delan.identifier as delan_module

    monkeypatch.setattr(delan_module, "AUTO_PRIOR_WEIGHTS", (0.0, 100.0))
    rng = np.random.default_rng(5)
    states = [random_states(reacher, 300, rng) for _ in range(5)]

    def dataset(extra_on):
        trs = []
        for k, (q, qd, qdd) in enumerate(states):
            tau = reacher.inverse_dynamics(q, qd, qdd) + (0.5 * np.sin(q) if extra_on(k) else 0.0)
            trs.append(Trajectory("x", 0.01 * np.arange(300), q, qd, qdd, tau, tau))
        return Dataset.from_trajectories(trs, reacher)

    held = dataset(lambda k: False).split_holdout(delan_module.AUTO_HOLDOUT, 0)[1].trajectory_ids
    chosen = {}
    for name, extra_on in (("everywhere", lambda k: True), ("not held out", lambda k: k not in held)):
        model = DeLaN(reacher, prior="urdf", prior_weight="auto", epochs=20, seed=0).fit(dataset(extra_on))
        auto = model.config["prior_weight_auto"]
        assert auto["weights"] == [0.0, 100.0] and len(auto["scores"]) == 2
        assert max(auto["scores"]) > 3 * min(auto["scores"]), auto
        chosen[name] = model.config["prior_weight"]
    assert chosen == {"everywhere": 0.0, "not held out": 100.0}, chosen


def test_prior_model_saves_and_loads(reacher, prior_fit, tmp_path, rng):
    model, _ = prior_fit
    loaded = load_model(model.save(tmp_path / "m"))
    q, qd, qdd = random_states(reacher, 10, rng)
    assert loaded.prior is not None
    np.testing.assert_allclose(loaded.predict(q, qd, qdd).tau, model.predict(q, qd, qdd).tau, atol=1e-12)


def test_prior_keeps_its_inertias_through_save_and_load(reacher, tmp_path, rng):
    """A robot whose inertias differ from its URDF text (``with_parameters``): the prior is those inertias."""
    cad = reacher.with_parameters(reacher.parameters * 1.2)
    train = drive_data(reacher, 300, seed=0)
    model = DeLaN(cad, prior="urdf", friction="none", offset=False, drive="none", epochs=1, seed=0).fit(train)
    q, qd, qdd = random_states(reacher, 10, rng)
    np.testing.assert_allclose(model.prior.parameters, cad.parameters)
    loaded = load_model(model.save(tmp_path / "m"))
    np.testing.assert_allclose(loaded.prior.parameters, cad.parameters)
    np.testing.assert_allclose(loaded.predict(q, qd, qdd).tau, model.predict(q, qd, qdd).tau, atol=1e-10)


@pytest.mark.parametrize("options, match", [
    ({"prior": "cad"}, "prior must be None or 'urdf'"),
    ({"prior": True}, "prior must be None or 'urdf'"),
    ({"prior": "urdf", "prior_weight": -1.0}, "prior_weight must be a finite number >= 0"),
    ({"prior": "urdf", "prior_weight": float("nan")}, "prior_weight must be a finite number >= 0"),
    ({"prior": "urdf", "prior_weight": True}, "prior_weight must be a finite number >= 0"),
    ({"prior": "urdf", "w_forward": 1.0}, "trains the inverse model only"),
    ({"prior": "urdf", "prior_weight": "best"}, "prior_weight must be a finite number >= 0"),
    ({"prior_weight": "auto"}, "set prior='urdf'"),
])
def test_bad_prior_options_fail_in_one_line(reacher, options, match):
    with pytest.raises(ModelError, match=match) as exc:
        DeLaN(reacher, **options)
    assert "\n" not in str(exc.value)


def test_prior_options_take_numpy_numbers_and_refuse_a_weight_without_a_prior(reacher):
    DeLaN(reacher, prior="urdf", prior_weight=np.float32(1.0))
    DeLaN(reacher, prior="urdf", prior_weight=np.int64(2), inertia_floor=np.float32(1e-6))
    with pytest.raises(ModelError, match="set prior='urdf' or leave it 0") as exc:
        DeLaN(reacher, prior_weight=10.0)
    assert "\n" not in str(exc.value)
    with pytest.raises(ModelError, match="prior must be None or 'urdf'") as exc:
        DeLaN(reacher, prior=np.zeros(60))                  # an array (the linear fits take one): one line
    assert "\n" not in str(exc.value)
    from sysid.identifiers.registry import make_identifier

    with pytest.raises(ModelError, match="prior must be None, 'urdf' or an array"):
        make_identifier("lr", reacher, prior="cad")          # refused when made, not at a consistent fit


def test_prior_needs_a_fully_actuated_robot(cartpole):
    with pytest.raises(ModelError, match="needs a fully actuated robot") as exc:
        DeLaN(cartpole, prior="urdf")
    assert "\n" not in str(exc.value)


def test_dataset_replace_checks_its_fields(reacher):
    data = drive_data(reacher, 50, seed=0)
    new = data.replace(tau=data.tau * 2)
    np.testing.assert_array_equal(new.tau, data.tau * 2)
    np.testing.assert_array_equal(new.q, data.q)
    np.testing.assert_array_equal(data.tau, drive_data(reacher, 50, seed=0).tau)        # the original is untouched
    with pytest.raises(DatasetError, match="shape"):
        data.replace(tau=data.tau[:, :1])
    with pytest.raises(DatasetError, match="unknown dataset field"):
        data.replace(torque=data.tau)
    with pytest.raises(DatasetError):
        data.replace(tau=np.full_like(data.tau, np.nan))
    with pytest.raises(DatasetError, match="not an array of numbers"):
        data.replace(tau=[["a", "b"]] * len(data))


def test_the_benchmarks_wrong_cad_scales_each_body(rng):
    """bench_delan_prior.py's CAD robot: each body's ten parameters times one positive factor, kinematics the same."""
    import sysid

    bench = load_benchmark("bench_delan_prior")
    ur5 = sysid.load_robot("ur5")
    cad, scales = bench.wrong_cad(ur5, 0.3, 0)
    assert scales.shape == (ur5.nbodies,) and np.all(scales > 0) and np.ptp(scales) > 0.1
    np.testing.assert_allclose(cad.parameters, ur5.parameters * np.repeat(scales, 10), rtol=1e-12, atol=1e-12)
    q = random_states(ur5, 5, rng)[0]
    np.testing.assert_allclose(cad.frame_position(q, "tool0"), ur5.frame_position(q, "tool0"))
    assert not np.allclose(cad.gravity(q), ur5.gravity(q))
