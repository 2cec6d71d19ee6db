"""Diagnostics against the exact model.

Exact ≈ 0, a perturbed physical model clearly wrong, a model without structure gets "not available" rows, broken or
unphysical models are caught (and nothing raises).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

import sysid
from sysid import diagnostics as D
from sysid.data.dataset import Dataset, Trajectory
from sysid.identifiers import ExactModel, Model, Prediction


# ---------------------------------------------------------------------------------------------- data
def sines_dataset(robot, n_traj=2, duration=0.6, rate=200.0, seed=0):
    """Smooth random trajectories q = Σ A sin(ω t + φ) with analytic q̇, q̈; τ = ID, u = lstsq(B u = τ)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration * rate)) + 1) / rate
    trajs = []
    for _ in range(n_traj):
        A = rng.uniform(0.2, 0.7, (3, robot.nv))
        w = rng.uniform(1.0, 4.0, (3, robot.nv))
        p = rng.uniform(0, 2 * np.pi, (3, robot.nv))
        arg = w[None] * t[:, None, None] + p[None]
        theta = (A * np.sin(arg)).sum(1)
        qd = (A * w * np.cos(arg)).sum(1)
        qdd = (-A * w ** 2 * np.sin(arg)).sum(1)
        if robot.nq == robot.nv:
            q = theta
        else:  # continuous joints: q = neutral ⊕ theta
            import pinocchio as pin
            q = np.array([pin.integrate(robot.model, robot.neutral(), th) for th in theta])
        tau = robot.inverse_dynamics(q, qd, qdd)
        u = np.linalg.lstsq(robot.actuation, tau.T, rcond=None)[0].T
        trajs.append(Trajectory("sines", t, q, qd, qdd, tau, u))
    return Dataset.from_trajectories(trajs, robot, rate=rate, generator="test-sines", seed=seed)


def driven_dataset(robot, n_traj=2, duration=1.0, rate=100.0, substeps=10, seed=0):
    """Integrate the exact forward dynamics (RK4, zero-order-hold inputs) under a random smooth force.

    So τ = B u exactly and the recorded states are what a rollout should reproduce. nq == nv robots only.
    """
    assert robot.nq == robot.nv
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration * rate)) + 1) / rate
    B = robot.actuation
    trajs = []
    for _ in range(n_traj):
        a = rng.uniform(-3.0, 3.0, (3, robot.nu))
        w = rng.uniform(1.0, 5.0, (3, robot.nu))
        u = (a * np.sin(w * t[:, None, None])).sum(1)
        q = np.empty((len(t), robot.nq))
        qd = np.empty((len(t), robot.nv))
        q[0] = rng.uniform(-0.3, 0.3, robot.nq)
        qd[0] = rng.uniform(-0.5, 0.5, robot.nv)

        def f(x, v, tau):
            return robot.forward_dynamics(x[None], v[None], tau[None])[0]

        for k in range(len(t) - 1):
            h = (t[k + 1] - t[k]) / substeps
            x, v, tau = q[k].copy(), qd[k].copy(), B @ u[k]
            for _ in range(substeps):
                k1x, k1v = v, f(x, v, tau)
                k2x, k2v = v + h / 2 * k1v, f(x + h / 2 * k1x, v + h / 2 * k1v, tau)
                k3x, k3v = v + h / 2 * k2v, f(x + h / 2 * k2x, v + h / 2 * k2v, tau)
                k4x, k4v = v + h * k3v, f(x + h * k3x, v + h * k3v, tau)
                x = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
                v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            q[k + 1], qd[k + 1] = x, v
        tau = u @ B.T
        qdd = robot.forward_dynamics(q, qd, tau)
        trajs.append(Trajectory("driven", t, q, qd, qdd, tau, u))
    return Dataset.from_trajectories(trajs, robot, rate=rate, generator="test-driven", seed=seed)


# ---------------------------------------------------------------------------------------------- test doubles
class PredictOnly(Model):
    """A model with nothing but predict, like a feed-forward net (here: a fixed linear map of the state)."""

    type_name = "test-predict-only"

    def predict(self, q, qd, qdd):
        n = np.asarray(q).shape[0]
        return Prediction(u=np.full((n, self.robot.nu), 0.5))

    def _save(self, directory):
        pass

    @classmethod
    def _load(cls, robot, config, directory):
        return cls(robot, config)


class Unphysical(ExactModel):
    """Exact except for an indefinite inertia, a doubled Coriolis term and its matrix, and a runaway."""

    type_name = "test-unphysical"

    def mass_matrix(self, q):
        H = self.robot.mass_matrix(q)
        H[:, 0, 0] *= -1.0
        return H

    def coriolis(self, q, qd):
        return 2.0 * self.robot.coriolis(q, qd)

    def coriolis_matrix(self, q, qd):
        return 2.0 * self.robot.coriolis_matrix(q, qd)

    def forward_dynamics(self, q, qd, u):
        return 1e3 * np.asarray(qd) + 1e3  # grows without bound: a runaway


def perturbed(robot, seed=1, scale=0.3):
    rng = np.random.default_rng(seed)
    theta = robot.parameters * (1.0 + scale * rng.uniform(0.0, 1.0, robot.parameters.size))
    return ExactModel(robot.with_parameters(theta), {"label": "perturbed"})


@pytest.fixture(scope="module")
def reacher_case():
    robot = sysid.load_robot("reacher")
    return robot, sines_dataset(robot)


@pytest.fixture(scope="module")
def cartpole_case():
    robot = sysid.load_robot("cartpole")
    return robot, driven_dataset(robot)


def _rows(frame, model, **where):
    g = frame[frame["model"] == model]
    for k, v in where.items():
        g = g[g[k] == v]
    assert len(g), f"no rows for {model} {where}"
    return g


# ---------------------------------------------------------------------------------------------- torque
@pytest.mark.parametrize("case", ["reacher_case", "cartpole_case"])
def test_torque_error_exact_is_zero_perturbed_is_not(case, request):
    robot, ds = request.getfixturevalue(case)
    exact = D.torque_error(ExactModel(robot, {"label": "exact"}), ds, robot)
    assert set(exact["status"]) == {"ok"}
    assert set(exact["quantity"]) == {"u", "tau"}
    assert (exact["mse"] < 1e-20).all()
    assert len(_rows(exact, "exact", quantity="u")) == robot.nu + 1
    assert len(_rows(exact, "exact", quantity="tau")) == robot.nv + 1
    wrong = D.torque_error(perturbed(robot), ds, robot)
    u_all = _rows(wrong, "perturbed", quantity="u", joint="all").iloc[0]
    assert u_all["nmse"] > 1e-3 and u_all["mse"] > 1e-3
    # the paper's metric: the sum over joints per sample, averaged
    assert u_all["mse_sum"] == pytest.approx(robot.nu * u_all["mse"])


def test_torque_error_per_joint_values(reacher_case):
    robot, ds = reacher_case
    m = PredictOnly(robot, {"label": "const"})
    t = D.torque_error(m, ds, robot)
    err = 0.5 - ds.u
    row = _rows(t, "const", quantity="u", joint=robot.actuated_joints[1]).iloc[0]
    assert row["mse"] == pytest.approx(np.mean(err[:, 1] ** 2))
    assert row["nmse"] == pytest.approx(np.mean(err[:, 1] ** 2) / np.var(ds.u[:, 1]))
    tau = _rows(t, "const", quantity="tau")
    assert set(tau["status"]) == {"not available"} and tau["mse"].isna().all()


# ---------------------------------------------------------------------------------------------- split
def test_split_and_mass_matrix_error(reacher_case):
    robot, ds = reacher_case
    ex = ExactModel(robot, {"label": "exact"})
    s = D.force_split_error(ex, ds, robot)
    assert set(s["term"]) == {"inertial", "coriolis", "gravity"} and (s["mse"] < 1e-20).all()
    assert D.mass_matrix_error(ex, ds, robot)["frob_rel_mean"].iloc[0] < 1e-12
    p = perturbed(robot)
    sp = D.force_split_error(p, ds, robot)
    assert (_rows(sp, "perturbed", joint="all")["nmse"] > 1e-4).all()
    fr = D.mass_matrix_error(p, ds, robot).iloc[0]
    assert 1e-3 < fr["frob_rel_mean"] <= fr["frob_rel_max"] < 1.0


# ---------------------------------------------------------------------------------------------- definiteness
def test_definiteness(reacher_case):
    robot, ds = reacher_case
    d = D.definiteness(ExactModel(robot, {"label": "exact"}), ds, robot, n_limits=200)
    assert list(d["where"]) == ["data", "limits"]
    assert (d["lambda_min"] > 0).all() and (d["violations"] == 0).all() and (d["cond_max"] >= 1).all()
    bad = D.definiteness(Unphysical(robot, {"label": "bad"}), ds, robot, n_limits=50)
    assert (bad["violations"] == bad["n"]).all() and (bad["lambda_min"] < 0).all()
    assert np.isinf(bad["cond_max"]).all()


def test_sample_positions_cap_infinite_limits():
    robot = sysid.load_robot("reacher")
    robot.position_limits = (np.array([-np.inf, -1.0]), np.array([np.inf, 1.0]))
    q = D.sample_positions(robot, 500, seed=0)
    assert np.all(np.isfinite(q)) and np.all(np.abs(q[:, 0]) <= np.pi) and np.all(np.abs(q[:, 1]) <= 1.0)


# ---------------------------------------------------------------------------------------------- energy
def test_power_balance(reacher_case):
    robot, ds = reacher_case
    ex = D.power_balance(ExactModel(robot, {"label": "exact"}), ds, robot).set_index("method")
    assert list(ex.index) == ["analytic", "energy-fd"] and set(ex["status"]) == {"ok"}
    assert ex.loc["analytic", "normalized"] < 1e-6  # exact at each sample
    assert ex.loc["energy-fd", "normalized"] < 1e-3  # finite differences in time at 200 Hz
    wrong = D.power_balance(perturbed(robot), ds, robot)
    assert (wrong["normalized"] > 1e-2).all()

    class HG(PredictOnly):  # H and g but no energy: the analytic path
        provides = frozenset({"mass_matrix", "gravity"})

        def mass_matrix(self, q):
            return self.robot.mass_matrix(q)

        def gravity(self, q):
            return self.robot.gravity(q)

    an = D.power_balance(HG(robot, {"label": "hg"}), ds, robot)
    assert list(an["method"]) == ["analytic"] and an["normalized"].iloc[0] < 1e-6


def test_free_energy_drift(cartpole_case):
    robot, ds = cartpole_case
    d = D.free_energy_drift(ExactModel(robot, {"label": "exact"}), ds, robot, n_states=3, duration=0.5, dt=2e-3)
    assert len(d) == 3 and set(d["status"]) == {"ok"}
    assert (d["drift_max_rel"] < 1e-6).all() and (d["scale"] > 0).all()


# ---------------------------------------------------------------------------------------------- structure
def test_skew_symmetry(reacher_case):
    robot, ds = reacher_case
    s = D.skew_symmetry(ExactModel(robot, {"label": "exact"}), ds, robot).set_index("check")
    assert s.loc["skew", "residual"] < 1e-6 and s.loc["skew", "residual_max"] < 1e-5
    assert s.loc["energy-identity", "residual"] < 1e-6
    bad = D.skew_symmetry(Unphysical(robot, {"label": "bad"}), ds, robot).set_index("check")
    assert bad.loc["skew", "residual"] > 0.1 and bad.loc["energy-identity", "residual"] > 0.1


# ---------------------------------------------------------------------------------------------- rollouts
def test_rollout_exact_reproduces_data(cartpole_case):
    robot, ds = cartpole_case
    series, summary = D.rollouts(ExactModel(robot, {"label": "exact"}), ds, robot, threshold=0.1)
    assert set(series["status"]) == {"ok"} and series["error"].max() < 1e-6
    assert series["t"].max() == pytest.approx(1.0)
    assert np.isinf(summary["time_to_threshold"]).all() and not summary["exceeded"].any()
    _, sp = D.rollouts(perturbed(robot), ds, robot, threshold=0.01)
    assert sp["exceeded"].all() and np.isfinite(sp["time_to_threshold"]).all() and (sp["final_error"] > 0.01).all()


def test_rollout_runaway_is_stopped_and_recorded(cartpole_case):
    robot, ds = cartpole_case
    series, summary = D.rollouts(Unphysical(robot, {"label": "bad"}), ds, robot, max_state=1e6)
    assert set(series["status"]) == {"diverged"} and series["error"].isna().any()
    assert summary["exceeded"].all() and np.isfinite(summary["time_to_threshold"]).all()


# ---------------------------------------------------------------------------------------------- not available
def test_predict_only_model_gets_not_available_rows(cartpole_case):
    robot, ds = cartpole_case
    m = PredictOnly(robot, {"label": "ff"})
    tables = D.run_all([m], ds, robot, n_limits=20, reference=False)
    assert set(tables) == set(D.TABLES)
    for name, frame in tables.items():
        if name == "torque":
            assert set(_rows(frame, "ff", quantity="u")["status"]) == {"ok"}
            frame = frame[frame["quantity"] == "tau"]
        # with the model's own reason where it raised one ("... has no mass matrix")
        assert all(st == "not available" or st.startswith("not available: model 'ff' (") for st in frame["status"]), \
            (name, set(frame["status"]))
        values = frame.select_dtypes("number").drop(columns=[c for c in ("n", "traj", "start", "sample", "duration",
                                                                         "threshold", "horizon") if c in frame])
        assert values.isna().all().all(), name


# ---------------------------------------------------------------------------------------------- run_all + summary
def test_run_all_and_summary(cartpole_case):
    robot, ds = cartpole_case
    train = driven_dataset(robot, n_traj=1, seed=5)
    models = [PredictOnly(robot, {"label": "ff"}), perturbed(robot), ExactModel(robot, {"label": "exact"})]
    tables = D.run_all(models, ds, robot, train=train, n_limits=50, drift_duration=0.2, drift_dt=2e-3)
    assert list(tables) == list(D.TABLES)
    assert all(isinstance(t, pd.DataFrame) and "model" in t and "status" in t for t in tables.values())
    assert set(tables["torque"]["split"]) == {"train", "test"}
    assert D.REFERENCE_LABEL in set(tables["rollout"]["model"])
    assert D.REFERENCE_LABEL in set(tables["structure"]["model"])
    s = D.summary_table(tables)
    assert list(s["model"]) == ["exact", "perturbed", "ff"] and list(s["rank"]) == [1, 2, 3]
    ff = s.set_index("model").loc["ff"]
    for col in ("tau_mse", "lambda_min", "pd_violations", "power_residual", "rollout_time_to_threshold",
                "skew_residual", "energy_identity"):
        assert ff[col] == "n/a", col
    ex = s.set_index("model").loc["exact"]
    assert ex["pd_violations"] == 0 and ex["rollout_time_to_threshold"] == np.inf and ex["skew_residual"] < 1e-6


def test_continuous_joints_robot():
    robot = sysid.load_robot("double_pendulum_continuous")
    assert robot.nq != robot.nv
    ds = sines_dataset(robot, n_traj=1, duration=0.3, rate=100.0)
    tables = D.run_all([ExactModel(robot, {"label": "exact"})], ds, robot, n_limits=50, reference=False,
                       drift_duration=0.1, drift_dt=2e-3)
    for name in ("torque", "split", "definiteness", "power", "energy_drift", "structure", "rollout_summary"):
        assert set(tables[name]["status"]) == {"ok"}, name
    assert (tables["definiteness"]["violations"] == 0).all()
    assert tables["structure"]["residual"].max() < 1e-6
    assert tables["rollout"]["error"].iloc[0] == pytest.approx(0.0, abs=1e-12)


def test_broken_model_is_reported_not_raised(reacher_case):
    robot, ds = reacher_case

    class Broken(ExactModel):
        def mass_matrix(self, q):
            raise RuntimeError("boom")

    t = D.force_split_error(Broken(robot, {"label": "broken"}), ds, robot)
    assert t[t["term"] == "inertial"]["status"].str.startswith("failed: RuntimeError").all()
    assert (t[t["term"] == "gravity"]["status"] == "ok").all()


def test_rollout_batches_trajectories_of_different_lengths(cartpole_case):
    robot, ds = cartpole_case
    short = driven_dataset(robot, n_traj=1, duration=0.4, seed=7)
    both = Dataset.concat([ds, short])
    series, summary = D.rollouts(ExactModel(robot, {"label": "exact"}), both, robot)
    assert set(series["status"]) == {"ok"} and series["error"].max() < 1e-6
    assert list(summary["horizon"].round(6)) == [1.0, 1.0, 0.4]
    assert len(series) == len(both)


# ---------------------------------------------------------------------------------------------- inputs
def test_run_all_refuses_a_model_or_data_of_another_robot(reacher_case, cartpole_case, tmp_path):
    """A model of another robot (joint count, actuation or URDF) or data of another robot: one line, no numbers."""
    from sysid.errors import DatasetError, ModelError

    robot, ds = reacher_case
    cart, cart_ds = cartpole_case
    other_urdf = tmp_path / "reacher_heavy.urdf"
    other_urdf.write_text(robot.urdf_text.replace('value="0.0764525993883792"', 'value="0.5"', 1))
    heavy = sysid.load_robot(other_urdf)
    assert (heavy.nq, heavy.nv, heavy.nu) == (robot.nq, robot.nv, robot.nu)
    acrobot, pendulum = (sysid.load_robot("double_pendulum", passive=[j]) for j in ("joint1", "joint2"))
    cases = [([ExactModel(cart, {"label": "cart"})], ds, robot, "fitted for robot 'cartpole'"),
             ([ExactModel(heavy, {"label": "heavy"})], ds, robot, "another URDF"),
             ([ExactModel(acrobot, {"label": "acro"})], sines_dataset(pendulum, n_traj=1, duration=0.1), pendulum,
              "drives joints")]
    for models, data, r, message in cases:
        with pytest.raises(ModelError, match=message) as info:
            D.run_all(models, data, r, n_limits=10)
        assert "\n" not in str(info.value)
    with pytest.raises(DatasetError, match="dataset is for robot 'cartpole'"):
        D.run_all([ExactModel(robot, {"label": "exact"})], cart_ds, robot, n_limits=10)
    with pytest.raises(DatasetError):
        D.run_all([ExactModel(robot, {"label": "exact"})], ds, robot, train=cart_ds, n_limits=10)


def test_declared_quantities_match_what_models_do(reacher_case):
    """``provides`` is the whole truth: declared quantities answer, the others raise NotAvailable."""
    from sysid.errors import NotAvailable
    from sysid.identifiers import QUANTITIES, make_identifier

    robot, ds = reacher_case
    q, qd, u = ds.q[:5], ds.qd[:5], ds.u[:5]
    calls = {"tau": lambda m: m.predict(q, qd, ds.qdd[:5]).tau, "mass_matrix": lambda m: m.mass_matrix(q),
             "coriolis": lambda m: m.coriolis(q, qd), "coriolis_matrix": lambda m: m.coriolis_matrix(q, qd),
             "gravity": lambda m: m.gravity(q), "forward_dynamics": lambda m: m.forward_dynamics(q, qd, u),
             "energy": lambda m: m.energy(q, qd)}
    assert set(calls) == set(QUANTITIES)
    models = [ExactModel(robot, {"label": "exact"}), PredictOnly(robot, {"label": "ff"})]
    models += [make_identifier(n, robot).fit(ds) for n in ("lr", "lr-consistent")]
    for m in models:
        for quantity, fn in calls.items():
            if m.has(quantity):
                assert fn(m) is not None, (m.name, quantity)
            elif quantity != "tau":
                with pytest.raises(NotAvailable):
                    fn(m)
        if m.has("mass_matrix"):  # dH/dt comes with H: the base class's finite differences
            Hd = m.mass_matrix_dot(q, qd)
            eps = 1e-6
            fd = (m.mass_matrix(q + eps * qd) - m.mass_matrix(q - eps * qd)) / (2 * eps)
            np.testing.assert_allclose(Hd, fd, rtol=1e-5, atol=1e-8)
        else:
            with pytest.raises(NotAvailable):
                m.mass_matrix_dot(q, qd)
    assert models[0].has("coriolis_matrix") and models[3].has("coriolis_matrix")
    assert not models[2].has("coriolis_matrix")


def test_importing_the_diagnostics_does_not_import_torch():
    import subprocess
    import sys

    code = "import sysid.diagnostics, sys; assert 'torch' not in sys.modules, sorted(sys.modules)"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_not_available_says_the_models_reason():
    """A model that raises NotAvailable gives its first line in the status; a missing quantity says only that."""
    from sysid.diagnostics._common import call, unavailable
    from sysid.errors import NotAvailable

    def mass_matrix():
        raise NotAvailable("model 'lr' (LinearModel) has no mass matrix (not the structural dependencies)\nmore")

    status = call(mass_matrix)[1]
    assert status == "not available: model 'lr' (LinearModel) has no mass matrix (not the structural dependencies)"
    assert call(None) == (None, "not available") and unavailable("not available") and unavailable(status)
    assert not unavailable("failed: ValueError: not available") and not unavailable("ok")
