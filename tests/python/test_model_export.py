"""The exported URDF and MJCF are the simulated robot: they load in Pinocchio, MuJoCo and
``check_urdf``, and their mass matrix and bias forces at random states are the reduced
backend's to 1e-9 relative."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tripod_gym import _native, physics
from tripod_gym.analysis import leg_forward_kinematics
from tripod_gym.errors import ConfigError
from tripod_gym.model_export import export_model, model_files

pin = pytest.importorskip("pinocchio")
mujoco = pytest.importorskip("mujoco")

PRESETS = ["full", "semi-simple", "simple"]
JOINT_NAMES = list(_native.JOINT_NAMES)
LINKS = ["platform"] + [f"leg_{leg}_{part}" for leg in "abc" for part in ("hip", "thigh", "shank")]


def random_states(seed: int, n: int = 12):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        position = rng.uniform(-1.0, 1.0, 3)
        quat_xyzw = rng.normal(size=4)
        quat_xyzw /= np.linalg.norm(quat_xyzw)
        yield position, quat_xyzw, rng.uniform(-1.5, 1.5, 9), rng.uniform(-2.0, 2.0, 15)


def close(a: np.ndarray, b: np.ndarray, rel: float = 1e-9) -> bool:
    return bool(np.linalg.norm(a - b) <= rel * np.linalg.norm(b))


def pinocchio_from_urdf(path: Path, armature: float) -> "pin.Model":
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    # URDF cannot carry joint armature (the README says so); the reduced backend has it.
    model.armature[6:] = armature
    return model


def mujoco_dynamics(model, data, position, quat_xyzw, q, v):
    """MuJoCo's M and bias in the reduced backend's coordinates. MuJoCo's free joint takes
    the linear velocity in the world frame (ours: in the platform frame), so with
    ``v_mj = J v``, ``J = diag(R, I, I)``: ``M = J^T M_mj J`` and ``h = J^T (bias_mj + M_mj
    J' v)``, where ``J' v = (R (w x v_lin), 0, 0)``."""
    x, y, z, w = quat_xyzw
    rot = pin.Quaternion(w, x, y, z).matrix()
    jac = np.eye(15)
    jac[:3, :3] = rot
    data.qpos[:] = np.concatenate([position, [w, x, y, z], q])
    data.qvel[:] = jac @ v
    mujoco.mj_forward(model, data)
    m_mj = np.zeros((15, 15))
    mujoco.mj_fullM(model, data, m_mj)
    jdot_v = np.zeros(15)
    jdot_v[:3] = rot @ np.cross(v[3:6], v[:3])
    return jac.T @ m_mj @ jac, jac.T @ (data.qfrc_bias + m_mj @ jdot_v)


@pytest.fixture(scope="module", params=PRESETS)
def exported(request, tmp_path_factory):
    preset = request.param
    out = tmp_path_factory.mktemp(f"model-{preset}")
    config = {"robot_mass_preset": preset}
    export_model(out / "urdf", "urdf", **config)
    export_model(out / "mjcf", "mjcf", **config)
    return out, config


def test_the_files_load_everywhere(exported) -> None:
    out, _ = exported
    urdf = out / "urdf" / "tripod.urdf"
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    assert list(model.names)[2:] == JOINT_NAMES
    assert (model.nq, model.nv) == (16, 15)
    assert all(model.existFrame(f"leg_{leg}_foot") for leg in "abc")

    scene = mujoco.MjModel.from_xml_path(str(out / "mjcf" / "scene.xml"))
    assert (scene.nq, scene.nv, scene.nu) == (16, 15, 9)
    assert [scene.joint(j + 1).name for j in range(9)] == JOINT_NAMES
    assert [scene.actuator(a).name for a in range(9)] == JOINT_NAMES

    spec = mujoco.MjSpec.from_file(str(urdf))
    compiled = spec.compile()
    # MuJoCo keeps every link (fusestatic="false"): the world, ten links, three foot frames.
    assert compiled.nbody == 14
    assert compiled.ngeom > 10  # the visuals are kept (discardvisual="false")

    # (the README and the config the model came from travel with it)
    readme = (out / "urdf" / "README.md").read_text()
    assert "armature" in readme and "export-model" in readme
    assert "[robot]" in (out / "mjcf" / "env-config.toml").read_text()


def test_check_urdf_accepts_it(exported) -> None:
    if shutil.which("check_urdf") is None:
        pytest.skip("check_urdf is not installed (Debian: liburdfdom-tools; scripts/setup-python.sh installs it where apt can)")
    out, _ = exported
    run = subprocess.run(["check_urdf", str(out / "urdf" / "tripod.urdf")],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "Successfully Parsed XML" in run.stdout
    assert "root Link: platform has 3 child(ren)" in run.stdout


def test_mass_matrix_and_bias_match_pinocchio_from_the_urdf(exported) -> None:
    out, config = exported
    armature = physics.reduced_model(**config)["armature_kg_m2"][0]
    model = pinocchio_from_urdf(out / "urdf" / "tripod.urdf", armature)
    data = model.createData()
    for position, quat, q, v in random_states(11):
        m, h, _ = physics.reduced_dynamics(np.concatenate([position, quat]), q, v, np.zeros(15), **config)
        q_pin = np.concatenate([position, quat, q])
        m_pin = pin.crba(model, data, q_pin)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
        h_pin = pin.nonLinearEffects(model, data, q_pin, v)
        assert close(m, m_pin) and close(h, h_pin)


def test_mass_matrix_and_bias_match_mujoco_from_mjcf_and_urdf(exported) -> None:
    out, config = exported
    mjcf = mujoco.MjModel.from_xml_path(str(out / "mjcf" / "tripod.xml"))
    spec = mujoco.MjSpec.from_file(str(out / "urdf" / "tripod.urdf"))
    spec.body("platform").add_freejoint()
    armature = physics.reduced_model(**config)["armature_kg_m2"][0]
    for joint in spec.joints:
        if joint.name in JOINT_NAMES:
            joint.armature = armature
    from_urdf = spec.compile()
    for model in (mjcf, from_urdf):
        data = mujoco.MjData(model)
        for position, quat, q, v in random_states(12):
            m, h, _ = physics.reduced_dynamics(np.concatenate([position, quat]), q, v, np.zeros(15), **config)
            m_mj, h_mj = mujoco_dynamics(model, data, position, quat, q, v)
            assert close(m, m_mj), np.abs(m - m_mj).max()
            assert close(h, h_mj), np.abs(h - h_mj).max()


def test_masses_coms_inertias_and_feet_are_the_robots(exported) -> None:
    out, config = exported
    bodies = physics.reduced_model(**config)["bodies"]
    mj = mujoco.MjModel.from_xml_path(str(out / "mjcf" / "tripod.xml"))
    model = pin.buildModelFromUrdf(str(out / "urdf" / "tripod.urdf"), pin.JointModelFreeFlyer())
    total = sum(b["mass_kg"] for b in bodies)
    assert mj.body_subtreemass[1] == pytest.approx(total, rel=1e-12)
    assert pin.computeTotalMass(model) == pytest.approx(total, rel=1e-12)
    for body in bodies:
        b = mj.body(body["name"])
        assert b.mass[0] == pytest.approx(body["mass_kg"], rel=1e-12)
        np.testing.assert_allclose(b.ipos, body["com_m"], atol=1e-12)
        # MuJoCo stores principal moments in a frame of its own (body_iquat).
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, b.iquat)
        rot = rot.reshape(3, 3)
        np.testing.assert_allclose(rot @ np.diag(b.inertia) @ rot.T,
                                   body["inertia_about_com_kg_m2"], atol=1e-12)
        inertia = model.inertias[model.getJointId("root_joint" if body["parent"] < 0 else
                                                  JOINT_NAMES[LINKS.index(body["name"]) - 1])]
        assert inertia.mass == pytest.approx(body["mass_kg"], rel=1e-12)
        np.testing.assert_allclose(inertia.inertia, body["inertia_about_com_kg_m2"], atol=1e-12)

    # Feet: MuJoCo's sites and Pinocchio's frames at a random pose, against eq. 3.4 (the
    # foot in the mount frame) carried to the base by the mount's placement.
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.7, 0.7, 9)
    data = mujoco.MjData(mj)
    data.qpos[:] = np.concatenate([[0, 0, 0, 1, 0, 0, 0], q])
    mujoco.mj_kinematics(mj, data)
    pdata = model.createData()
    pin.framesForwardKinematics(model, pdata, np.concatenate([[0, 0, 0, 0, 0, 0, 1], q]))
    for leg, name in enumerate("abc"):
        hip = bodies[1 + 3 * leg]
        x, y, z, w = hip["placement_quaternion_xyzw"]
        mount = pin.SE3(pin.Quaternion(w, x, y, z).matrix(), hip["placement_translation_m"])
        expected = mount.act(leg_forward_kinematics(q[3 * leg:3 * leg + 3], **config))
        np.testing.assert_allclose(data.site(f"leg_{name}_foot").xpos, expected, atol=1e-12)
        frame = pdata.oMf[model.getFrameId(f"leg_{name}_foot")].translation
        np.testing.assert_allclose(frame, expected, atol=1e-12)


def test_the_scene_stands_on_its_floor_in_the_home_pose(exported) -> None:
    out, _ = exported
    model = mujoco.MjModel.from_xml_path(str(out / "mjcf" / "scene.xml"))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    feet_z = [data.site(f"leg_{leg}_foot").xpos[2] for leg in "abc"]
    radius = model.geom("leg_a_foot").size[0]
    np.testing.assert_allclose(feet_z, radius, atol=1e-9)  # touching, not sinking


def test_bad_format_and_config_are_typed_errors(tmp_path) -> None:
    with pytest.raises(ConfigError, match="urdf, mjcf"):
        model_files("sdf")
    with pytest.raises(ConfigError, match="robot.thigh.mass_kg"):
        model_files("urdf", robot={"thigh": {"mass_kg": -1.0}})


def test_the_cli_verb_writes_the_files(tmp_path) -> None:
    import sys

    run = subprocess.run([sys.executable, "-m", "tripod_gym", "export-model", "--format", "mjcf",
                          "--out", str(tmp_path), "--mass-preset", "simple"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "scene.xml").is_file()
    assert model_files("mjcf", robot_mass_preset="simple")["tripod.xml"] == (tmp_path / "tripod.xml").read_text()
