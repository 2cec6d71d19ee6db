"""The report on measured data, and the simulated report's rollout reference.

On measured data the URDF's nominal model is a baseline row, the errors are against the measured torque, every physical
check is asked of the identified models themselves, and what needs a true model is said; and the simulated report's
rollout table shows the exact reference's own time to threshold.
"""

from __future__ import annotations

import html

import numpy as np
import pandas as pd
import pytest

import sysid
from sysid import diagnostics as D
from sysid.data.dataset import Dataset, Trajectory
from sysid.data.excitation import generate_excitation
from sysid.diagnostics.measured import NOMINAL_LABEL, NOT_CHECKABLE, run_measured
from sysid.experiments.identify import report_from_run_dir, run_diagnostics
from sysid.experiments.run_dir import RunDir
from sysid.identifiers import ExactModel
from sysid.identifiers.registry import make_identifier
from sysid.report import REPORT_NAME, TABLES_DIR, build_report


def as_measured(ds: Dataset) -> Dataset:
    return Dataset(ds.frame, {**ds.meta, "source": "measured"})


@pytest.fixture(scope="module")
def measured_case():
    """A short reacher excitation saved as measured, its torque perturbed by friction the URDF does not have.

    It is split first 70 % / last 30 %, fitted by lr and lr-consistent (the measured-data defaults: friction, offsets).
    """
    robot = sysid.load_robot("reacher")
    ds = generate_excitation(robot, count=1, duration=6.0, rate=100.0, seed=1)
    frame = ds.frame.copy()
    qd = ds.qd
    fric = 0.3 * qd + 0.2 * np.tanh(qd / 0.05)
    for j in range(robot.nv):
        frame[f"tau_{j}"] = frame[f"tau_{j}"] + fric[:, j]
        frame[f"u_{j}"] = frame[f"u_{j}"] + fric[:, j]
    ds = as_measured(Dataset(frame, ds.meta))
    train, test = ds.split_tail(0.3)
    models = [make_identifier(n, robot).fit(train) for n in ("lr", "lr-consistent")]
    return robot, train, test, models


def test_frame_columns_are_the_ones_perturbed(measured_case):
    robot, train, test, models = measured_case
    assert {f"tau_{j}" for j in range(robot.nv)} <= set(test.frame.columns)
    assert test.measured and train.measured


def test_run_all_refuses_measured_data(measured_case):
    """The exact-model diagnostics on a measured log would score the URDF as the truth: refused, pointing onward."""
    robot, train, test, models = measured_case
    with pytest.raises(sysid.SysidError, match="measured: there is no exact model.*run_measured") as exc:
        D.run_all(models, test, robot, train=train, n_limits=20)
    assert "\n" not in str(exc.value)


def test_run_measured_tables(measured_case):
    robot, train, test, models = measured_case
    t = run_measured(models, test, robot, train=train, n_limits=200)
    assert set(t) == set(D.measured.MEASURED_TABLES)
    jr = t["joint_rmse"]
    nominal = jr[(jr["model"] == NOMINAL_LABEL) & (jr["split"] == "test")].set_index("joint")
    lr = jr[(jr["model"] == "lr") & (jr["split"] == "test")].set_index("joint")
    # rel RMSE is RMSE / std of the measured input, computed here independently
    pred = ExactModel(robot, {"label": "n"}).predict(test.q, test.qd, test.qdd).u
    rel = np.sqrt(((pred - test.u) ** 2).mean(0)) / test.u.std(0)
    np.testing.assert_allclose(nominal.loc[list(robot.actuated_joints), "rel_rmse"], rel, rtol=1e-10)
    joints = list(robot.actuated_joints)
    assert (lr.loc[joints, "rel_rmse"] < 0.01).all()  # the fit has the friction (its own smoothing eps)
    assert (nominal.loc[joints, "rel_rmse"] > 10 * lr.loc[joints, "rel_rmse"]).all()  # the URDF lacks it
    # definiteness of the identified models only, at positions within the limits, never of the nominal
    d = t["definiteness"]
    assert set(d["model"]) == {"lr", "lr-consistent"} and set(d["where"]) == {"limits"}
    assert (d["n"] == 200).all() and (d["violations"] == 0).all()
    # parameters with %sigma beside the URDF's values of the same base combinations
    par = t["parameters"]
    assert set(par["model"]) == {"lr", "lr-consistent"}
    rigid = par[par["side"] == "body"]
    assert len(rigid) and np.allclose(rigid["value"], rigid["urdf_value"], rtol=1e-3, atol=1e-4)
    fv = par[par["name"].str.endswith(".fv")]                              # the URDF declares no friction: 0
    assert len(fv) and (fv["urdf_value"] == 0).all() and (fv["value"] > 0.25).all()
    assert set(fv["unit"]) == {"N m s/rad"} and set(fv["side"]) == {"joint"}
    assert np.isfinite(par["percent_sigma"]).any()
    # the power balance of each model itself: its own friction taken out of the input power, the fit balances;
    # the nominal, without friction, leaves the friction's power as residual
    p = t["power"][t["power"]["method"] == "analytic"].set_index("model")
    assert p.loc["lr", "normalized"] < 1e-2 and p.loc[NOMINAL_LABEL, "normalized"] > 10 * p.loc["lr", "normalized"]
    assert "split" not in t and "rollout" not in t and "mass_matrix" not in t


def test_measured_report(measured_case, tmp_path):
    robot, train, test, models = measured_case
    tables = run_diagnostics(models, test, robot, train=train, options={"n_limits": 100})
    s = tables["summary"].set_index("model")
    assert NOMINAL_LABEL in s.index and {"rel_rmse_joint1", "rel_rmse_joint2"} <= set(s.columns)
    assert s.loc[NOMINAL_LABEL, "pd_violations"] == "n/a"  # nothing counted against the CAD model
    assert list(tables["summary"]["model"])[-1] == NOMINAL_LABEL  # the fits beat the baseline
    path = build_report(tmp_path, models, test, robot, tables, {"robot": robot.name}, train=train)
    text = path.read_text(encoding="utf-8")
    assert NOMINAL_LABEL in text and "rel RMSE" in text
    assert "What cannot be checked without a true model" in text
    assert all(html.escape(line) in text for line in NOT_CHECKABLE)
    from sysid.report.figures import make_measured_figures

    figs = make_measured_figures([ExactModel(robot, {"label": NOMINAL_LABEL}), *models], test, robot, tables)
    legend = [t.get_text() for t in figs["torques"].axes[0].get_legend().get_texts()]
    assert legend[0] == "measured" and NOMINAL_LABEL in legend and "truth" not in legend
    assert text.count("<img") == 5 and "fig-residuals" in text and "fig-spectra" in text
    assert "fig-split" not in text and "fig-rollouts" not in text
    assert {f.stem for f in (tmp_path / TABLES_DIR).glob("*.csv")} == set(tables)
    d = pd.read_csv(tmp_path / TABLES_DIR / "definiteness.csv")
    assert NOMINAL_LABEL not in set(d["model"])


def test_measured_report_from_run_dir(measured_case, tmp_path):
    """A finished measured run gets the measured report again; run_all's rollout options are ignored."""
    robot, train, test, models = measured_case
    run = tmp_path / "run"
    with RunDir(run).writer() as w:
        w.save_dataset("train", train)
        w.save_dataset("test", test)
        w.save_model("lr", models[0])
        w.save_config({"robot": robot.name, "models": ["lr"], "diagnostics": {"n_limits": 50, "substeps": 4}})
    path = report_from_run_dir(run)
    assert path == run / REPORT_NAME and NOMINAL_LABEL in path.read_text(encoding="utf-8")
    summary = pd.read_csv(run / TABLES_DIR / "summary.csv")
    assert set(summary["model"]) == {"lr", NOMINAL_LABEL}


def test_rollout_table_shows_the_references_own_time(tmp_path):
    """Beside each model's time to threshold, the exact reference's own time on the same trajectory."""
    robot = sysid.load_robot("reacher")
    ds = generate_excitation(robot, count=2, duration=2.0, rate=50.0, seed=3)
    pert = ExactModel(robot.with_parameters(robot.parameters * 1.3), {"label": "perturbed"})
    tables = D.run_all([pert], ds, robot, n_limits=20, drift_duration=0.1, drift_dt=5e-3, threshold=0.01)
    rs = tables["rollout_summary"]
    ref = rs[rs["model"] == D.REFERENCE_LABEL].set_index("traj")["time_to_threshold"]
    mine = rs[rs["model"] == "perturbed"].set_index("traj")
    assert len(mine) == 2
    np.testing.assert_array_equal(mine["reference_time_to_threshold"].to_numpy(), ref.loc[mine.index].to_numpy())
    s = D.summary_table(tables).set_index("model")
    assert s.loc["perturbed", "reference_rollout_time"] == float(np.median(ref))
    path = build_report(tmp_path, [pert], ds, robot, tables, {"robot": robot.name})
    text = path.read_text(encoding="utf-8")
    assert "reference_rollout_time" in text and "reference_time_to_threshold" in text


def test_simulated_report_says_what_was_subsampled(tmp_path):
    robot = sysid.load_robot("reacher")
    ds = generate_excitation(robot, count=2, duration=2.0, rate=50.0, seed=3)
    m = ExactModel(robot, {"label": "exact"})
    tables = D.run_all([m], ds, robot, n_limits=20, max_samples=50, power_samples=60, drift_duration=0.1,
                       drift_dt=5e-3, rollout_horizon=0.5)
    assert int(tables["power"]["n"].max()) == 60
    assert tables["rollout_summary"]["horizon"].max() == pytest.approx(0.5)
    path = build_report(tmp_path, [m], ds, robot, tables, {"robot": robot.name})
    text = path.read_text(encoding="utf-8")
    assert f"computed on 50 of {len(ds)} samples" in text and f"computed on 60 of {len(ds)} samples" in text


def test_measured_report_says_what_was_subsampled(measured_case, tmp_path):
    robot, train, test, models = measured_case
    tables = run_diagnostics(models, test, robot, options={"n_limits": 30, "max_samples": 40, "power_samples": 50})
    text = build_report(tmp_path, models, test, robot, tables, {"robot": robot.name}).read_text(encoding="utf-8")
    assert f"computed on 40 of {len(test)} samples" in text and f"computed on 50 of {len(test)} samples" in text


def test_the_nominal_row_has_the_friction_the_urdf_declares(tmp_path):
    """A URDF's ``<dynamics damping friction>`` enter the nominal baseline (``rnea`` leaves them out), nothing else."""
    from pathlib import Path

    from sysid.diagnostics.measured import nominal_model

    text = (Path(sysid.__file__).resolve().parent.parent / "robots" / "reacher.urdf").read_text()
    damping, friction = (0.3, 0.5), (0.2, 0.1)
    for k, (d, f) in enumerate(zip(damping, friction)):
        head = f'<joint name="joint{k + 1}" type="revolute">'
        text = text.replace(head, f'{head}\n    <dynamics damping="{d}" friction="{f}"/>')
    (tmp_path / "reacher_friction.urdf").write_text(text)
    robot = sysid.load_robot(tmp_path / "reacher_friction.urdf")
    ds = generate_excitation(robot, count=1, duration=4.0, rate=100.0, seed=2)
    fric = np.asarray(damping) * ds.qd + np.asarray(friction) * np.sign(ds.qd)
    nominal = nominal_model(robot)
    np.testing.assert_allclose(nominal.drive_torque(ds.qd), fric, rtol=1e-12)
    np.testing.assert_allclose(nominal.predict(ds.q, ds.qd, ds.qdd).tau, ds.tau + fric, rtol=1e-9, atol=1e-9)
    # the forward model is its inverse: the friction taken out of the input
    np.testing.assert_allclose(nominal.forward_dynamics(ds.q, ds.qd, ds.u + fric), ds.qdd, rtol=1e-6, atol=1e-6)
    # the exact reference of simulated data stays rnea alone
    np.testing.assert_allclose(ExactModel(robot, {}).predict(ds.q, ds.qd, ds.qdd).tau, ds.tau, rtol=1e-12)
    # measured with that friction: the nominal row explains it, and its power balance takes the friction out
    frame = ds.frame.copy()
    for j in range(robot.nv):
        frame[f"tau_{j}"] = frame[f"tau_{j}"] + fric[:, j]
        frame[f"u_{j}"] = frame[f"u_{j}"] + fric[:, j]
    measured = as_measured(Dataset(frame, ds.meta))
    t = run_measured([], measured, robot, n_limits=50)
    jr = t["joint_rmse"].set_index("joint")
    assert (jr.loc[list(robot.joint_names), "rel_rmse"] < 1e-6).all()
    p = t["power"][t["power"]["method"] == "analytic"].set_index("model")
    assert p.loc[NOMINAL_LABEL, "normalized"] < 1e-6


def test_measured_figures_show_what_was_computed(measured_case):
    """The measured figures draw only what was computed, and the spectra only the band the import kept.

    The energy figure has no free-rollout drift bar on measured data (none is computed) and keeps it on simulated
    tables; the residual spectra end at 3 times the cutoff the import recorded (else at Nyquist) and mark it.
    """
    from sysid.report.figures import SPECTRUM_CUTOFFS, energy_figure, recorded_cutoff, residual_spectrum_figure

    robot, train, test, models = measured_case
    tables = run_measured(models, test, robot, n_limits=20)

    def legend(fig):
        return [t.get_text() for t in fig.axes[1].get_legend().get_texts()]

    assert "energy_drift" not in tables
    assert legend(energy_figure(tables)) == ["power residual / RMS(q̇ᵀτ)"]
    drift = pd.DataFrame({"model": ["lr"], "drift_max_rel": [1e-3], "status": ["ok"]})
    assert "free-rollout drift (max, rel.)" in legend(energy_figure({**tables, "energy_drift": drift}))

    nyquist = 0.5 / float(np.median(np.diff(test.t)))
    assert recorded_cutoff(test) is None
    assert residual_spectrum_figure(models, test, robot).axes[0].get_xlim()[1] == pytest.approx(nyquist)
    tid = int(test.trajectory_ids[0])
    meta = {**test.meta, "info": {str(tid): {"signals": {"cutoff_hz": 5.0, "tau_cutoff_hz": 6.0}}}}
    filtered = Dataset(test.frame, meta)
    assert recorded_cutoff(filtered, tid) == 6.0 == recorded_cutoff(filtered)   # the larger of the two
    ax = residual_spectrum_figure(models, filtered, robot).axes[0]
    assert ax.get_xlim()[1] == pytest.approx(SPECTRUM_CUTOFFS * 6.0) and SPECTRUM_CUTOFFS * 6.0 < nyquist
    assert max(float(np.max(line.get_xdata())) for line in ax.get_lines()) <= SPECTRUM_CUTOFFS * 6.0 + 1e-9
    assert "import cutoff 6 Hz" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_a_degenerate_cad_prior_is_named(tmp_path, tx40_dir):
    """A URDF body with a zero principal moment, and an H(q) that is singular, are said; a valid URDF says nothing."""
    from pathlib import Path

    from sysid.diagnostics.measured import nominal_inertia, nominal_notes

    reacher = sysid.load_robot("reacher")
    ds = generate_excitation(reacher, count=1, duration=2.0, rate=50.0, seed=0)
    table = nominal_inertia(reacher, ds, n_limits=50)
    assert list(table["item"]) == [*reacher.joint_names, "H(q)"] and not table["degenerate"].any()
    assert nominal_notes(table) == []
    text = (Path(sysid.__file__).resolve().parent.parent / "robots" / "reacher.urdf").read_text()
    text = text.replace('<inertia ixx="1e-05" ixy="0" ixz="0" iyy="0.21180418577981652"',
                        '<inertia ixx="0" ixy="0" ixz="0" iyy="0.21180418577981652"')
    (tmp_path / "flat.urdf").write_text(text)
    flat = sysid.load_robot(tmp_path / "flat.urdf")
    table = nominal_inertia(flat, ds, n_limits=50).set_index("item")
    assert table.loc["joint2", "degenerate"] and not table.loc["joint1", "degenerate"]
    assert table.loc["joint2", "moment_min"] == pytest.approx(0.0, abs=1e-15)
    assert table.loc["joint2", "moment_max"] == pytest.approx(0.21180418577981652)
    assert not table.loc["H(q)", "degenerate"]                       # izz keeps the arm's H definite
    (note,) = nominal_notes(table.reset_index())
    assert "the body joint2 moves principal moments 0 / 0.212 / 0.212 kg m^2" in note and "H(q)" not in note
    # the TX40's CAD URDF: its last body has no inertia at all, and H(q) is singular everywhere
    tx40 = sysid.load_robot(tx40_dir / "tx40_mdh_modified.urdf")
    q = np.zeros((3, tx40.nq))
    table = nominal_inertia(tx40, Dataset.from_trajectories(
        [Trajectory("rest", np.arange(3) * 0.01, q, q, q, q, q)], tx40), n_limits=100)
    (note,) = nominal_notes(table)
    assert "the body joint_6 moves principal moments 0 / 0 / 0" in note and "lambda_min 0 " in note


def test_a_model_worse_than_a_constant_on_a_joint_is_noted():
    """A held-out rel RMSE > 1 on a joint: one sentence naming the model and the joint; the URDF's row only above 2."""
    from sysid.diagnostics.measured import constant_notes

    rows = [("lr", "test", "j1", 0.2), ("lr", "test", "j5", 2.98), ("lr", "test", "mean", 1.5),
            ("lr", "train", "j5", 3.0), (NOMINAL_LABEL, "test", "j5", 1.4), ("lr-consistent", "test", "j5", 0.9)]
    table = pd.DataFrame([{"model": m, "split": s, "joint": j, "rel_rmse": r} for m, s, j, r in rows])
    notes = constant_notes(table)
    assert notes == ["lr does worse than a constant on j5 (2.98): held-out RMSE above the measured torque's std, so "
                     "it does not explain these joints (their drive terms, a coupling, the signals' alignment, or "
                     "another robot's URDF?)"]
    assert constant_notes(table[table["model"] != "lr"]) == [] and constant_notes(None) == []
    # the baseline only when its error is several constants' (a gear ratio 10x off gave 5.56): the drive or the URDF
    scaled = table.assign(rel_rmse=np.where(table["model"] == NOMINAL_LABEL, 5.56, table["rel_rmse"]))
    (nominal,) = constant_notes(scaled[scaled["model"] != "lr"])
    assert nominal.startswith("the URDF's nominal model does more than 2 times worse than a constant on j5 (5.56)")
    assert "drive's ratios and torque constants" in nominal


def test_single_diagnostics_refuse_what_run_all_refuses(measured_case):
    """The exact-model errors on measured data, NaN-edited data and another robot's data: one line each, as run_all."""
    robot, train, test, models = measured_case
    lr = models[0]
    for fn in (D.mass_matrix_error, D.force_split_error):
        with pytest.raises(sysid.SysidError, match=f"measured: there is no exact model for {fn.__name__}"):
            fn(lr, test, robot)
    holed = Dataset(test.frame.copy(), test.meta)
    holed.frame.loc[holed.frame.index[100], "u_0"] = np.nan
    with pytest.raises(sysid.SysidError, match=r"u_0.*the diagnostics"):
        run_measured([lr], holed, robot)
    with pytest.raises(sysid.SysidError, match="u_0"):
        D.torque_error(lr, holed, robot)
    ur5 = sysid.load_robot("ur5")
    with pytest.raises(sysid.SysidError):
        D.torque_error(lr, test, ur5)
    assert len(D.torque_error(lr, test, robot)) and len(D.power_residual_series(lr, test, robot))
