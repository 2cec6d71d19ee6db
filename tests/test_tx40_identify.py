"""The Stäubli TX40's real log identified with the drive model (benchmarks/bench_tx40.py's pipeline).

Held-out accuracy, plausible consistent masses, verified pseudo-inertias. The bounds are looser than the benchmark's
targets (which the benchmark prints), so that the check is stable yet fails if the drive model breaks: the rigid body
alone scores 0.7-1.0 per joint, and without the wrist coupling joint 5 scores about 3.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_benchmark

#: per-joint held-out rel RMSE bounds of this test (the benchmark's targets are [0.25, 0.30, 0.25, 0.20, 0.80, 0.50]).
BOUND = np.array([0.30, 0.35, 0.35, 0.25, 0.90, 0.60])


def _bench():
    return load_benchmark("bench_tx40")


@pytest.mark.slow
@pytest.mark.parametrize("cutoff, decimate", [(100.0, 10), (None, 1)], ids=["cutoff100-decimate10", "defaults"])
def test_tx40_drive_model_fit(tx40_dir, cutoff, decimate):
    bench = _bench()
    r = bench.run(tx40_dir, cutoff=cutoff, decimate=decimate)
    nominal = r["rel"]["URDF nominal"]
    for name in ("lr", "lr-consistent"):
        rel = r["rel"][name]
        assert np.all(rel <= BOUND), (name, rel)
        assert np.all(rel[:4] < 0.5 * nominal[:4]), (name, rel, nominal)  # half the rigid-body URDF's error or less
        assert r[name].info["rank"] == 58                              # FIGAROH's count of base parameters
    if cutoff == 100.0:                                                # the benchmark's targets hold here
        for name in ("lr", "lr-consistent"):
            assert np.all(r["rel"][name] <= bench.TARGET_REL), (name, r["rel"][name])
    cons = r["lr-consistent"]
    ratio = cons.inertial[::10] / r["cad_masses"]
    assert np.all((ratio >= 0.5) & (ratio <= 2.0)), ratio               # within a factor 2 of CAD
    assert cons.info["verified"] and cons.pseudo_inertia_eigenvalues().min() >= cons.config["epsilon"] * (1 - 1e-3)
    # the log asks for non-physical bodies (the README's statement): the unconstrained fit has no physical
    # realization and the constraint holds the wrist's bodies at its bound; a drive model that explained the log
    # would end away from it (then update the README's TX40 paragraph)
    assert {"joint_3", "joint_4", "joint_5"} <= set(cons.info["bodies_at_bound"])
    assert cons.info["least_squares_margin"] < -1e-3
    nonneg = cons.drive.nonnegative(list(cons.robot.joint_names))
    assert np.all(cons.drive_parameters[nonneg] >= 0)
    assert cons.drive.transmission[5][4] == 32.0                        # the coupled wrist came from the drive file


def test_tx40_networks_reference_rows(tx40_dir):
    """bench_tx40_networks.py's reference rows: the URDF + least-squares drive fit, and the test part's coverage.

    The drive columns fitted to the URDF's residual cannot do worse on the training part than no drive at all
    (least squares over all joints stacked) and, on this log, do much better; a part's coverage of itself is 0.
    """
    from sysid.identifiers.registry import make_identifier

    bench = load_benchmark("bench_tx40_networks")
    robot, train, test = bench.load(tx40_dir, 100.0, 10)
    drive = make_identifier("lr", robot).fit(train).drive
    tau_test, tau_train = bench.urdf_plus_drive(robot, drive, train, test)
    assert tau_test.shape == test.tau.shape and tau_train.shape == train.tau.shape
    rigid = robot.inverse_dynamics(train.q, train.qd, train.qdd)
    assert np.sum((train.tau - tau_train) ** 2) < 0.2 * np.sum((train.tau - rigid) ** 2)
    assert np.all(bench.rel_rmse(tau_test, test.tau)[:4] < 0.3)
    moving = np.abs(test.qd).max(axis=1) > 0.02
    d = bench.coverage(train, test)
    assert d.shape == (moving.sum(),) and np.all(d >= 0)
    np.testing.assert_array_equal(bench.coverage(train, train), 0.0)


def test_tx40_base_definitions_carry_no_rounding_terms(tx40_dir):
    """The measured log's base parameters are written without the pivoted QR's 1e-12 rounding as terms.

    Each joint's torque offset is alone in its column, so its definition is the offset itself and the URDF (which has
    no offsets) gives it no value: NaN.
    """
    import re

    import sysid
    from sysid.data import SignalOptions, import_logs
    from sysid.diagnostics.measured import parameter_table
    from sysid.identifiers import make_identifier

    robot = sysid.load_robot(tx40_dir / "tx40_mdh_modified.urdf")
    log = import_logs(robot, positions=[tx40_dir / "pos_read_data.csv"], currents=[tx40_dir / "curr_data.csv"],
                      drive="tx40", options=SignalOptions(rate=5000))
    train, _ = log.split_spec("auto")
    model = make_identifier("lr", robot).fit(train)
    table = parameter_table(model, robot).set_index("name")
    offsets = [n for n in table.index if n.endswith(".off")]
    assert len(offsets) == robot.nv
    for n in offsets:
        assert table.loc[n, "definition"] == n[len("base."):], table.loc[n, "definition"]
    assert table.loc[offsets, "urdf_value"].isna().all()
    coefficients = [abs(float(c)) for d in table["definition"] for c in re.findall(r" ([+-][0-9.e+-]+) ", d + " ")]
    assert coefficients and min(coefficients) > 1e-9
