"""The identified model out: URDF + sidecar + parameter table, read back by sysid and by MuJoCo."""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomllib
from conftest import ROOT, random_states, skip_or_fail
from test_cli import assert_clean_error, sysid_cli

import sysid
from sysid.data import generate_excitation
from sysid.errors import ModelError, RobotError, ShapeError
from sysid.identifiers import make_identifier
from sysid.identifiers.export import build_export, export_model, export_paths
from sysid.robot.urdf_export import body_inertial, build_urdf, urdf_joint_dynamics, urdf_parameters

EPS = 0.01  # Coulomb smoothing of the fits [rad/s]


def rigid_body_torque(model, q, qd, qdd):
    """The model's rigid-body torques from its public quantities: H qdd + c + g (no drive terms)."""
    return np.einsum("nij,nj->ni", model.rigid_mass_matrix(q), qdd) + model.coriolis(q, qd) + model.gravity(q)


@pytest.fixture(scope="module")
def fits():
    """lr-consistent with viscous + Coulomb friction on small excitation data of the UR5 and the reacher."""
    out = {}
    for name in ("ur5", "reacher"):
        robot = sysid.load_robot(name)
        data = generate_excitation(robot, count=1, duration=4.0, rate=50.0, seed=3)
        out[name] = (make_identifier("lr-consistent", robot, friction="both", friction_eps=EPS).fit(data), data)
    return out


# ---------------------------------------------------------------------- robot layer
@pytest.mark.parametrize("name, lock", [("reacher", None), ("ur5", None), ("cartpole", None),
                                        ("panda", {"panda_finger_joint1": 0.01, "panda_finger_joint2": 0.03})])
def test_build_urdf_reads_back_as_the_same_robot(name, lock, tmp_path):
    robot = sysid.load_robot(name, lock=lock)
    text = build_urdf(robot, robot.parameters)
    np.testing.assert_allclose(urdf_parameters(robot, text), robot.parameters, rtol=0, atol=1e-12)
    path = tmp_path / f"{name}.urdf"
    path.write_text(text)
    again = sysid.load_robot(path)
    assert again.joint_names == robot.joint_names and again.passive_joints == robot.passive_joints
    q, qd, qdd = random_states(robot, 5, np.random.default_rng(0))
    np.testing.assert_allclose(again.inverse_dynamics(q, qd, qdd), robot.inverse_dynamics(q, qd, qdd),
                               rtol=0, atol=1e-12)
    if lock:  # locked joints became fixed joints at their positions: same kinematics, no <locked> left
        assert "<locked" not in text
        for frame in ("panda_leftfinger", "panda_rightfinger", "panda_hand_tcp"):
            np.testing.assert_allclose(again.frame_position(q, frame), robot.frame_position(q, frame), atol=1e-12)


def test_composite_goes_onto_the_moving_link_and_fixed_children_are_cleared(tmp_path):
    # link1 has no inertial of its own; its rigidly attached child carries a rotated, off-centre inertia
    urdf = """<robot name="two">
      <link name="base"/>
      <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
        <origin xyz="0 0 0.1" rpy="0 0.2 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/>
      </joint>
      <link name="link1"><visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
      <joint name="fix" type="fixed"><parent link="link1"/><child link="tip"/>
        <origin xyz="0.3 0.1 0" rpy="0.1 0 0.4"/></joint>
      <link name="tip"><inertial><origin xyz="0.05 0 0.02" rpy="0.3 0.2 0.1"/><mass value="2"/>
        <inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.03" iyz="0.002" izz="0.04"/></inertial></link>
      <joint name="j2" type="revolute"><parent link="tip"/><child link="link2"/>
        <origin xyz="0.2 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <link name="link2"><inertial><origin xyz="0.1 0 0" rpy="0 0.5 0"/><mass value="1"/>
        <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
    </robot>"""
    path = tmp_path / "two.urdf"
    path.write_text(urdf)
    robot = sysid.load_robot(path)
    text = build_urdf(robot, robot.parameters)
    root = ET.fromstring(text)
    links = {l.get("name"): l for l in root.iter("link")}
    assert links["tip"].find("inertial") is None  # merged into link1's composite
    inertial = links["link1"].find("inertial")
    assert float(inertial.find("mass").get("value")) == pytest.approx(2.0, abs=1e-14)
    assert inertial.find("origin").get("rpy") == "0 0 0"
    assert links["link1"].find("visual") is not None  # everything else kept
    np.testing.assert_allclose(urdf_parameters(robot, text), robot.parameters, atol=1e-14)
    m, c, I = body_inertial(robot.parameters[:10])
    assert m == pytest.approx(2.0) and np.all(np.linalg.eigvalsh(I) > 0)


def test_body_inertials_per_body():
    ur5 = sysid.load_robot("ur5")
    bodies = ur5.body_inertials()
    assert len(bodies) == ur5.nbodies
    for k, (m, c, I) in enumerate(bodies):   # back to the parameters about the joint frame's origin
        h = m * c
        Ibar = I + m * (float(c @ c) * np.eye(3) - np.outer(c, c))
        expect = [m, *h, Ibar[0, 0], Ibar[0, 1], Ibar[1, 1], Ibar[0, 2], Ibar[1, 2], Ibar[2, 2]]
        np.testing.assert_allclose(expect, ur5.parameters[10 * k: 10 * k + 10], rtol=1e-12, atol=1e-14)
    other = ur5.parameters * 2.0
    assert ur5.body_inertials(other)[2][0] == pytest.approx(2.0 * bodies[2][0])
    with pytest.raises(ShapeError, match=r"parameters must have shape \(60,\)"):
        ur5.body_inertials(other[:-1])


def test_joint_dynamics_written_per_joint(reacher, tmp_path):
    path = tmp_path / "r.urdf"
    path.write_text(build_urdf(reacher, reacher.parameters, damping=np.array([0.1, 0.2]),
                               friction=np.array([0.3, 0.4])))
    built = sysid.load_robot(path)
    damping, friction = urdf_joint_dynamics(built)
    np.testing.assert_array_equal(damping, [0.1, 0.2])
    np.testing.assert_array_equal(friction, [0.3, 0.4])
    path.write_text(build_urdf(built, reacher.parameters, damping=None, friction=np.zeros(2)))  # None: kept
    damping, friction = urdf_joint_dynamics(sysid.load_robot(path))
    np.testing.assert_array_equal(damping, [0.1, 0.2])
    np.testing.assert_array_equal(friction, [0.0, 0.0])


def test_build_urdf_refuses_what_a_urdf_cannot_hold(reacher):
    theta = reacher.parameters.copy()
    massless = theta.copy()
    massless[10:20] = 0.0
    with pytest.raises(RobotError, match="joint2.*mass 0 kg.*positive mass"):
        build_urdf(reacher, massless)
    bad = theta.copy()
    bad[4:10] = [-1.0, 0, 0, 0, 0, 0]  # Ixx about the joint < 0: not a body
    with pytest.raises(RobotError, match="link1"):
        build_urdf(reacher, bad)
    with pytest.raises(RobotError, match="joint1"):
        build_urdf(reacher, theta, damping=np.array([-0.1, 0.0]))
    with pytest.raises(ShapeError, match=r"\(20,\)"):
        build_urdf(reacher, theta[:10])
    with pytest.raises(ShapeError, match="NaN"):
        build_urdf(reacher, np.full(20, np.nan))


# ---------------------------------------------------------------------- identifier layer: round trip
@pytest.mark.parametrize("name", ["ur5", "reacher"])
def test_export_round_trip_through_sysid(fits, name, tmp_path):
    model, data = fits[name]
    result = export_model(model, tmp_path / f"{name}_id.urdf", dataset=data)
    assert (result.urdf, result.sidecar, result.parameters) == export_paths(tmp_path / f"{name}_id.urdf")
    robot = sysid.load_robot(result.urdf)
    q, qd, qdd = random_states(robot, 20, np.random.default_rng(1))
    tau_model = rigid_body_torque(model, q, qd, qdd)
    assert np.max(np.abs(robot.inverse_dynamics(q, qd, qdd) - tau_model)) <= 1e-9
    np.testing.assert_allclose(robot.parameters, model.inertial, rtol=0, atol=1e-12)
    # the friction went into <dynamics>; with it the URDF model gives the model's whole torque (up to tanh vs sign)
    damping, coulomb = urdf_joint_dynamics(robot)
    fv = model.theta[10 * robot.nbodies: 10 * robot.nbodies + robot.nv]
    fc = model.theta[10 * robot.nbodies + robot.nv:]
    np.testing.assert_array_equal(damping, fv)
    np.testing.assert_array_equal(coulomb, fc)
    fast = qd + 10 * EPS * np.sign(qd)  # tanh(qd / eps) = sign(qd) to 1e-8 here
    tau_urdf = robot.inverse_dynamics(q, fast, qdd) + damping * fast + coulomb * np.sign(fast)
    np.testing.assert_allclose(tau_urdf, model.predict(q, fast, qdd).tau, rtol=0, atol=1e-7 * (1 + np.abs(fc).max()))

    side = tomllib.loads(result.sidecar.read_text())
    assert side["urdf"] == result.urdf.name and side["model"]["method"] == "consistent"
    assert side["model"]["coulomb_eps"] == EPS and side["model"]["coulomb"] == "tanh(qd / coulomb_eps)"
    assert side["source"]["urdf_hash"] == sysid.robot.urdf_hash(model.robot.urdf_text)
    assert side["urdf_hash"] == sysid.robot.urdf_hash(result.urdf.read_text())
    assert len(side["source"]["dataset_hash"]) == 16
    assert side["fit"]["rank"] == model.info["rank"]
    assert side["urdf_dynamics"]["damping"] == list(fv)

    table = pd.read_csv(result.parameters)
    std, base = table[table.kind == "standard"], table[table.kind == "base"]
    assert len(std) == model.theta.size and len(base) == model.theta_base.size
    np.testing.assert_allclose(std.value, model.theta, rtol=0, atol=0)
    np.testing.assert_allclose(std.exported, std.value, rtol=0, atol=1e-12)
    np.testing.assert_allclose(base.value, model.theta_base, rtol=0, atol=0)
    np.testing.assert_allclose(std.urdf.to_numpy()[: 10 * robot.nbodies], model.robot.parameters, atol=0)
    # the base parameters of the nominal URDF are its projection onto the same basis
    nominal = np.concatenate([model.robot.parameters, np.zeros(model.theta.size - 10 * robot.nbodies)])
    np.testing.assert_allclose(base.urdf, model.base.project(nominal), atol=1e-12)
    np.testing.assert_array_equal(base.sigma_percent, model.info["percent_sigma"])
    assert set(std.stored_in) == {"urdf"}


#: a TX40-like transmission for the UR5: ratios per motor, motor 6 turns joints 5 and 6 (theta_m6 = 32 (q5 + q6))
WRIST = np.diag([32.0, 32.0, 45.0, -48.0, 45.0, 32.0])
WRIST[5, 4] = 32.0


def model_from_files(result, q, qd, qdd):
    """The torque the notice's recipe gives from the exported files alone.

    The URDF's rnea and ``<dynamics>`` (Coulomb ``tanh(qd / eps)``), plus the sidecar's armature, its friction terms
    (motor side) and offsets.
    """
    robot = sysid.load_robot(result.urdf)
    side = tomllib.loads(result.sidecar.read_text())
    damping, coulomb = urdf_joint_dynamics(robot)
    eps, P = side["model"]["coulomb_eps"], side["parameters"]
    R, A = np.array(side["transmission"]["matrix"]), np.array(side["transmission"]["armature"])
    tau = robot.inverse_dynamics(q, qd, qdd) + damping * qd + coulomb * np.tanh(qd / eps) + qdd @ A.T
    theta_dot = qd @ R.T
    for name in side["urdf_dynamics"]["sidecar_friction"]:
        k = int(name.split(".")[0][len("motor_"):]) - 1
        v = theta_dot[:, k]
        tau += P[name] * (v if name.endswith(".fv") else np.tanh(v / (abs(R[k, k]) * eps)))[:, None] * R[k]
    return tau + np.array([P.get(f"{j}.off", 0.0) for j in robot.joint_names])


@pytest.fixture(scope="module")
def wrist_fit(fits):
    """lr-consistent with the full drive model through :data:`WRIST`, on the UR5 data with that drive's torques added.

    Friction, offsets and rotor inertia of every motor, so that each coefficient is clearly non-zero.
    """
    from sysid.robot.regression import DriveModel

    ur5, data = fits["ur5"][0].robot, fits["ur5"][1]
    drive = DriveModel(friction="both", friction_eps=EPS, offset=True, rotor_inertia=True, transmission=WRIST)
    phi = np.concatenate([np.full(6, 1e-3), np.full(6, 0.05), np.linspace(-0.5, 0.5, 6), np.full(6, 1e-4)])
    tau = data.tau + drive.columns(data.qd, data.qdd) @ phi
    data = data.replace(tau=tau, u=tau)
    return make_identifier("lr-consistent", ur5, friction="both", friction_eps=EPS, rotor_inertia=True, offset=True,
                           drive=WRIST.tolist()).fit(data)


def test_a_coupled_motors_friction_keeps_its_whole_group_out_of_the_urdf(wrist_fit, tmp_path):
    """Motor 6 turns joints 5 and 6: they get no URDF friction (motor 5's included), joints 1-4 keep theirs."""
    model = wrist_fit
    ur5, ni = model.robot, 10 * model.robot.nbodies
    phi = dict(zip(model.info["parameter_names"][ni:], model.theta[ni:]))
    assert phi["motor_5.fv"] > 1e-4 and phi["motor_5.fc"] > 1e-2  # so that a 0 in the URDF is the rule, not the fit
    result = export_model(model, tmp_path / "wrist.urdf")
    damping, coulomb = urdf_joint_dynamics(sysid.load_robot(result.urdf))
    r = np.diag(WRIST)
    np.testing.assert_allclose(damping[:4], [r[k] ** 2 * phi[f"motor_{k + 1}.fv"] for k in range(4)], rtol=1e-15)
    np.testing.assert_allclose(coulomb[:4], [abs(r[k]) * phi[f"motor_{k + 1}.fc"] for k in range(4)], rtol=1e-15)
    np.testing.assert_array_equal(damping[4:], 0.0)
    np.testing.assert_array_equal(coulomb[4:], 0.0)

    side = tomllib.loads(result.sidecar.read_text())
    assert side["urdf_dynamics"]["coupled_joints"] == ["wrist_2_joint", "wrist_3_joint"]
    assert side["urdf_dynamics"]["sidecar_friction"] == ["motor_5.fv", "motor_6.fv", "motor_5.fc", "motor_6.fc"]
    assert side["parameters"] == pytest.approx(phi, rel=0, abs=0)
    np.testing.assert_array_equal(side["transmission"]["matrix"], WRIST)
    table = pd.read_csv(result.parameters).set_index("name")
    assert (table.loc[["motor_1.fv", "motor_4.fc"], "stored_in"] == "urdf").all()
    assert (table.loc[["motor_5.fv", "motor_5.fc", "motor_6.fv", "motor_6.fc", "motor_1.Ia"], "stored_in"]
            == "sidecar").all()
    # the files, combined as the notice says, are the model: nothing counted twice, nothing missing
    q, qd, qdd = random_states(ur5, 20, np.random.default_rng(5))
    np.testing.assert_allclose(model_from_files(result, q, qd, qdd), model.predict(q, qd, qdd).tau,
                               rtol=0, atol=1e-10)
    # the URDF's bodies plus the sidecar's armature R^T diag(Ia) R are the model's inertia
    H = sysid.load_robot(result.urdf).mass_matrix(q[:5]) + np.array(side["transmission"]["armature"])
    np.testing.assert_allclose(H, model.mass_matrix(q[:5]), rtol=0, atol=1e-12)


def test_the_report_names_base_parameters_as_the_export_does(wrist_fit):
    """One name, definition, unit, side and URDF value per base parameter in the export and the measured report.

    A combination of a drive term with URDF inertias gets the URDF's part (drive terms count 0), one of drive terms
    alone NaN; motor-side terms say so, with motor units.
    """
    from sysid.diagnostics.measured import parameter_table

    model = wrist_fit
    table = build_export(model).table
    base = table[table["kind"] == "base"].reset_index(drop=True)
    par = parameter_table(model, model.robot)
    ident = model.identifiability()
    assert list(par["name"]) == list(base["name"]) == list(ident["name"])
    assert all(n.startswith("base.") for n in par["name"])
    for column in ("definition", "unit", "side"):
        assert list(par[column]) == list(base[column]) == list(ident[column]), column
    np.testing.assert_array_equal(par["urdf_value"].to_numpy(float), base["urdf"].to_numpy(float))
    assert list(par["urdf_lacks"]) == list(base["urdf_lacks"])
    rows = par.set_index("name")
    names = model.column_names()
    rigid = np.concatenate([model.robot.parameters, np.zeros(len(names) - 10 * model.robot.nbodies)])
    urdf_part = dict(zip(par["name"], model.base.project(rigid)))
    mixed = [n for n in rows.index if n.endswith(".Ia") and rows.loc[n, "definition"] != n[len("base."):]]
    assert mixed                                                          # the UR5's rotors mix with its inertias
    for n in mixed:
        assert rows.loc[n, "urdf_value"] == pytest.approx(urdf_part[n], rel=1e-12, abs=1e-15)
        assert rows.loc[n, "urdf_value"] != 0 and rows.loc[n, "urdf_lacks"] == n[len("base."):]
        assert rows.loc[n, "definition"].startswith(n[len("base."):] + " +")
    alone = [n for n in rows.index if rows.loc[n, "definition"] == n[len("base."):] and rows.loc[n, "side"] != "body"]
    assert alone and rows.loc[alone, "urdf_value"].isna().all()          # nothing of it in the URDF
    units = {n.rsplit(".", 1)[1]: (rows.loc[n, "unit"], rows.loc[n, "side"]) for n in rows.index}
    assert units["Ia"] == ("kg m^2", "motor") and units["fv"] == ("N m s/rad", "motor")
    assert units["fc"] == ("N m", "motor") and units["off"] == ("N m", "joint")
    body = rows[rows["side"] == "body"]
    assert set(body["unit"]) <= {"kg", "kg m", "kg m^2"} and len(body)
    assert body["urdf_value"].notna().all()


def test_the_notice_says_the_urdf_alone_is_not_the_model_and_lists_every_term(wrist_fit, fits):
    model = wrist_fit
    ur5 = model.robot
    notes = build_export(model, "wrist.urdf").notes
    first, text = notes[0], "\n".join(notes)
    assert first.startswith("the URDF alone is not the identified model")
    for what in ("rotor inertia of 6 joints", "coupled friction of wrist_2_joint and wrist_3_joint",
                 "torque offsets of 6 joints", "wrist.sysid.toml", "[transmission].armature to H(q)",
                 "friction and torque offsets to tau"):
        assert what in first, what
    assert "..." not in text
    ni = 10 * ur5.nbodies
    left = [n for n in model.info["parameter_names"][ni:] if n.endswith(".off") or n in
            ("motor_5.fv", "motor_5.fc", "motor_6.fv", "motor_6.fc")]
    assert all(n in text for n in left)  # every friction term and offset the URDF leaves out is named
    A = model.rotor_mass_matrix()  # the armature's size per joint and the coupled off-diagonal entry
    assert all(f"{j} {A[k, k]:.3g}" in text for k, j in enumerate(ur5.joint_names))
    assert f"wrist_2_joint-wrist_3_joint {A[4, 5]:.3g}" in text
    assert "motor_6 turns wrist_2_joint and wrist_3_joint" in text
    # a model whose drive terms all fit in the URDF gets no such line
    plain = build_export(fits["ur5"][0]).notes
    assert not any("not the identified model" in n for n in plain)


def mujoco_mass_matrix_error(model, urdf: Path, q: np.ndarray) -> float:
    """Largest relative difference of MuJoCo's mass matrix of ``urdf`` from the model's ``H(q)`` over ``q``.

    MuJoCo reads a copy without geometry (it cannot resolve ``package://`` meshes; geometry does not enter ``H`` when
    every link has an ``<inertial>``), with no static-body fusing and no inertia balancing.
    """
    try:
        import mujoco
    except ImportError:
        skip_or_fail("mujoco is not installed (pip install -e '.[dev]')")
    root = ET.fromstring(urdf.read_text())
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    ET.SubElement(ET.SubElement(root, "mujoco"), "compiler", fusestatic="false", balanceinertia="false",
                  discardvisual="true")
    ready = urdf.with_name(urdf.stem + "_mujoco.urdf")
    ready.write_text(ET.tostring(root, encoding="unicode"))
    mj = mujoco.MjModel.from_xml_path(str(ready))
    d = mujoco.MjData(mj)
    joints = model.robot.joint_names
    assert mj.nv == len(joints) and np.all(mj.dof_armature == 0)
    qadr = [mj.joint(j).qposadr[0] for j in joints]
    dadr = [mj.joint(j).dofadr[0] for j in joints]
    H = model.rigid_mass_matrix(q)  # MuJoCo's URDF import has no armature (it is in the sidecar)
    worst = 0.0
    for k in range(len(q)):
        d.qpos[:] = 0
        d.qpos[qadr] = q[k]
        mujoco.mj_forward(mj, d)
        full = np.zeros((mj.nv, mj.nv))
        mujoco.mj_fullM(mj, d, full)
        worst = max(worst, np.max(np.abs(full[np.ix_(dadr, dadr)] - H[k])) / np.max(np.abs(H[k])))
    return worst


def test_export_loads_in_mujoco_with_the_same_mass_matrix(fits, tmp_path):
    for name, (model, _) in fits.items():
        result = export_model(model, tmp_path / f"{name}.urdf")
        q = random_states(model.robot, 4, np.random.default_rng(2))[0]
        assert mujoco_mass_matrix_error(model, result.urdf, q) <= 1e-6, name


def test_tx40_fit_on_its_real_log_exports_and_round_trips(tx40_dir, tmp_path):
    """The issue's target: the TX40's consistent fit exports a URDF that sysid and MuJoCo read as the model.

    The consistent fit of the TX40's real log with the measured-data defaults (friction, offsets, rotor inertia through
    the coupled wrist).
    """
    from sysid.data import SignalOptions, import_logs

    folder = tx40_dir
    robot = sysid.load_robot(folder / "tx40_mdh_modified.urdf")
    data = import_logs(robot, positions=[folder / "pos_read_data.csv"], currents=[folder / "curr_data.csv"],
                       drive=ROOT / "robots" / "drives" / "tx40.toml",
                       options=SignalOptions(rate=5000.0, cutoff=100.0, tau_cutoff="same", decimate=10))
    train, test = data.split_spec()
    model = make_identifier("lr-consistent", robot).fit(train)
    result = export_model(model, tmp_path / "tx40.urdf", dataset=train)
    again = sysid.load_robot(result.urdf)
    q, qd, qdd = test.q[::10], test.qd[::10], test.qdd[::10]
    assert np.max(np.abs(again.inverse_dynamics(q, qd, qdd) - rigid_body_torque(model, q, qd, qdd))) <= 1e-9
    assert mujoco_mass_matrix_error(model, result.urdf, q[::50]) <= 1e-6
    side = tomllib.loads(result.sidecar.read_text())
    assert side["model"]["drive"]["rotor_inertia"]
    np.testing.assert_allclose(side["transmission"]["armature"], model.rotor_mass_matrix(), rtol=0, atol=1e-15)
    # motor 6 turns joints 5 and 6: neither keeps friction in the URDF (motor 5's included), joints 1-4 keep theirs
    dyn = side["urdf_dynamics"]
    assert dyn["damping"][4:] == [0.0, 0.0] and dyn["friction"][4:] == [0.0, 0.0]
    assert min(dyn["damping"][:4] + dyn["friction"][:4]) > 0
    assert dyn["coupled_joints"] == ["joint_5", "joint_6"]
    assert dyn["sidecar_friction"] == ["motor_5.fv", "motor_6.fv", "motor_5.fc", "motor_6.fc"]
    assert result.notes[0].startswith("the URDF alone is not the identified model")
    assert all(f"joint_{k}.off" in " ".join(result.notes) for k in range(1, 7)) and "..." not in " ".join(result.notes)
    # the log asks for non-physical bodies: the export says which bodies the constraint holds at its bound
    (bound,) = [n for n in result.notes if "physical-consistency bound" in n]
    assert all(b in bound for b in model.info["bodies_at_bound"]) and "no physical realization" in bound
    assert side["fit"]["bodies_at_bound"] == model.info["bodies_at_bound"]
    # the URDF alone with its friction (Coulomb as the fit smoothed it) is not worse than the CAD URDF on any joint
    # (keeping motor 5's friction without motor 6's made joint 5 worse than no friction at all), and the files
    # combined as the notice says are the model
    rel = lambda tau: np.sqrt(((tau - test.u) ** 2).mean(axis=0)) / test.u.std(axis=0)  # noqa: E731
    damping, coulomb = urdf_joint_dynamics(again)
    alone = rel(again.inverse_dynamics(test.q, test.qd, test.qdd) + damping * test.qd
                + coulomb * np.tanh(test.qd / model.friction_eps))
    cad = rel(robot.inverse_dynamics(test.q, test.qd, test.qdd))
    assert np.all(alone <= cad + 0.01), (alone, cad)
    np.testing.assert_allclose(model_from_files(result, test.q, test.qd, test.qdd),
                               model.predict(test.q, test.qd, test.qdd).tau, rtol=0, atol=1e-9)


# ---------------------------------------------------------------------- bad input
def test_models_without_physical_bodies_are_refused(fits, reacher, tmp_path):
    _, data = fits["reacher"]
    ffnn = make_identifier("ffnn", reacher, epochs=1, seed=0).fit(data)
    with pytest.raises(ModelError, match="no physical parameters") as err:
        export_model(ffnn, tmp_path / "ffnn.urdf")
    assert "\n" not in str(err.value)
    ols = make_identifier("lr", reacher).fit(data)
    try:  # OLS's realization (zeros for the dependent columns) is refused unless it is physical
        build_export(ols)
    except ModelError as exc:
        assert "lr-consistent" in str(exc) and "\n" not in str(exc)
    assert not any(tmp_path.iterdir())


def test_existing_files_are_not_overwritten(fits, tmp_path):
    model, _ = fits["reacher"]
    out = tmp_path / "r.urdf"
    out.write_text("mine")
    with pytest.raises(ModelError, match=r"r\.urdf already exists; pass overwrite=True to replace it"):
        export_model(model, out)
    assert out.read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == ["r.urdf"]
    export_paths(out)[2].write_text("table")  # any of the three outputs blocks the export
    out.unlink()
    with pytest.raises(ModelError, match="parameters.csv"):
        export_model(model, out)
    assert not out.exists()
    result = export_model(model, out, overwrite=True)
    assert result.parameters.read_text().startswith("kind,name,value")
    with pytest.raises(ModelError, match="directory"):
        export_model(model, tmp_path)


def test_a_dangling_symlink_is_an_existing_output(fits, tmp_path):
    """A symlink to nothing at any of the three outputs blocks the export without overwrite (it was replaced)."""
    model, _ = fits["reacher"]
    out = tmp_path / "r.urdf"
    sidecar = export_paths(out)[1]
    sidecar.symlink_to(tmp_path / "nowhere.toml")
    with pytest.raises(ModelError, match=r"sysid\.toml already exists; pass overwrite=True"):
        export_model(model, out)
    assert sidecar.is_symlink() and sorted(p.name for p in tmp_path.iterdir()) == [sidecar.name]


def test_an_input_is_never_an_output(fits, tmp_path):
    """The model's own URDF and the training data are never replaced, even with overwrite.

    A saved model whose robot.urdf was changed afterwards is refused.
    """
    from sysid.identifiers import load_model

    model, data = fits["reacher"]
    saved = model.save(tmp_path / "run" / "models" / "lr-consistent")
    (tmp_path / "run" / "data").mkdir()
    data.save(tmp_path / "run" / "data" / "train.parquet")
    before = (saved / "robot.urdf").read_bytes()
    loaded = load_model(saved)
    with pytest.raises(ModelError, match=r"robot\.urdf is the model's own URDF; an input is never replaced, "
                                         r"even with overwrite=True"):
        export_model(loaded, saved / "robot.urdf", overwrite=True)
    train = tmp_path / "run" / "data" / "train.parquet"
    with pytest.raises(ModelError, match="is the training data"):
        export_model(loaded, train, overwrite=True, dataset=train)
    r = sysid_cli("export", "run/models/lr-consistent", "--urdf", "run/models/lr-consistent/robot.urdf",
                  "--overwrite", cwd=tmp_path)
    assert_clean_error(r, "is the model's own URDF; an input is never replaced, even with --overwrite")
    assert (saved / "robot.urdf").read_bytes() == before
    assert sorted(p.name for p in saved.iterdir()) == sorted(["config.json", "robot.urdf", "parameters.npz"])
    # the URDF the run was identified from (the run's config.json names it) is an input too
    source = tmp_path / "my_reacher.urdf"
    source.write_text(model.robot.urdf_text)
    (tmp_path / "run" / "config.json").write_text(f'{{"urdf": "{source}"}}')
    r = sysid_cli("export", "run/models/lr-consistent", "--urdf", "my_reacher.urdf", "--overwrite", cwd=tmp_path)
    assert_clean_error(r, "is the URDF the run was identified from; an input is never replaced")
    assert source.read_text() == model.robot.urdf_text
    (saved / "robot.urdf").write_bytes(before.replace(b"<robot", b"<!-- edited -->\n<robot", 1))
    with pytest.raises(ModelError, match=r"robot\.urdf was changed after the model was saved"):
        load_model(saved)


# ---------------------------------------------------------------------- CLI
def test_cli_export(fits, tmp_path):
    model, data = fits["reacher"]
    run = tmp_path / "run"
    model.save(run / "models" / "lr-consistent")
    data.save(run / "data" / "train.parquet")
    r = sysid_cli("export", "run/models/lr-consistent", "--urdf", "out/reacher.urdf", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out" / "reacher.urdf"
    assert "wrote" in r.stdout and out.is_file()
    assert "out/reacher.sysid.toml" in r.stdout and "(created the directories out)" in r.stdout
    side = tomllib.loads(export_paths(out)[1].read_text())
    train_bytes = (run / "data" / "train.parquet").read_bytes()
    assert side["source"]["dataset_hash"] == hashlib.sha256(train_bytes).hexdigest()[:16]
    assert side["source"]["urdf"] == str((run / "models" / "lr-consistent" / "robot.urdf").resolve())
    assert Path(side["source"]["urdf"]).is_absolute() and Path(side["source"]["urdf"]).is_file()
    assert side["source"]["urdf_given"] == str(Path("run/models/lr-consistent/robot.urdf"))
    before = out.read_bytes()
    r = sysid_cli("export", "run/models/lr-consistent", "--urdf", "out/reacher.urdf", cwd=tmp_path)
    assert_clean_error(r, "already exist; pass --overwrite to replace them")
    assert "overwrite=True" not in r.stderr
    assert out.read_bytes() == before
    assert_clean_error(sysid_cli("export", "run/nothere", "--urdf", "n.urdf", cwd=tmp_path),
                       "model directory run/nothere does not exist")
    assert not (tmp_path / "n.urdf").exists()
    ffnn = make_identifier("ffnn", model.robot, epochs=1, seed=0).fit(data)
    ffnn.save(run / "models" / "ffnn")
    assert_clean_error(sysid_cli("export", "run/models/ffnn", "--urdf", "f.urdf", cwd=tmp_path),
                       "no physical parameters")
    assert not (tmp_path / "f.urdf").exists()


def test_base_parameters_keep_their_urdf_value_beside_drive_terms(reacher):
    """A base parameter's URDF value is NaN only where it combines a drive term (which a URDF does not have)."""
    from sysid.data import generate_excitation
    from sysid.identifiers import make_identifier
    from sysid.identifiers.export import build_export

    data = generate_excitation(reacher, count=1, duration=4.0, rate=50.0, seed=3)
    model = make_identifier("lr-consistent", reacher, friction="both", rotor_inertia=True, offset=True,
                            drive=(0.5 * np.eye(2)).tolist()).fit(data)
    table = build_export(model).table
    base = table[table["kind"] == "base"]
    rigid = base[~base["definition"].str.contains(r"\.(?:fv|fc|off|Ia)\b", regex=True)]
    assert len(rigid) and rigid["urdf"].notna().all()


def test_the_sidecar_writes_no_negative_zero():
    """A coupling matrix's ``-0.0`` entries (from an inverse) are written ``0.0``; other values keep their sign."""
    import math

    from sysid.identifiers.export import _toml_ready

    out = _toml_ready({"matrix": np.array([[1.0, -0.0], [-2.5, np.float64(-0.0)]]), "none": None, "n": np.int64(3)})
    assert out == {"matrix": [[1.0, 0.0], [-2.5, 0.0]], "n": 3}
    assert all(math.copysign(1.0, v) == 1.0 for v in (out["matrix"][0][1], out["matrix"][1][1]))
    assert type(out["n"]) is int
