"""The reduced-coordinate backend's dynamics against Pinocchio, an independent rigid-body
library, on a model built from the same config (issue: reduced-coordinate backend)."""

from __future__ import annotations

import numpy as np
import pytest

from tripod_gym import physics
from tripod_gym.errors import ShapeError

pin = pytest.importorskip("pinocchio")


def pinocchio_model(**config: object) -> "pin.Model":
    """The tripod in Pinocchio from :func:`tripod_gym.physics.reduced_model`'s plain data."""
    desc = physics.reduced_model(**config)
    model = pin.Model()
    joint_of: dict[int, int] = {}
    for index, body in enumerate(desc["bodies"]):
        inertia = pin.Inertia(body["mass_kg"], body["com_m"], body["inertia_about_com_kg_m2"])
        if body["parent"] < 0:
            jid = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "platform")
        else:
            x, y, z, w = body["placement_quaternion_xyzw"]
            placement = pin.SE3(pin.Quaternion(w, x, y, z).matrix(), body["placement_translation_m"])
            joint = pin.JointModelRevoluteUnaligned(np.asarray(body["axis"], dtype=float))
            jid = model.addJoint(joint_of[body["parent"]], joint, placement, body["name"])
        model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
        joint_of[index] = jid
    model.armature[6:] = desc["armature_kg_m2"]
    model.gravity = pin.Motion(np.array([0.0, 0.0, -desc["gravity_m_per_s2"], 0.0, 0.0, 0.0]))
    return model


@pytest.mark.parametrize("preset", ["full", "semi-simple", "simple"])
def test_mass_matrix_bias_and_forward_dynamics_match_pinocchio(preset: str) -> None:
    # 1e-9 relative (the acceptance bound): both are exact algorithms in double precision;
    # what remains is rounding, ~1e-15 of the norms.
    config = {"robot_mass_preset": preset}
    model = pinocchio_model(**config)
    data = model.createData()
    rng = np.random.default_rng(7)
    for _ in range(20):
        position = rng.uniform(-1.0, 1.0, 3)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        q = rng.uniform(-1.5, 1.5, 9)
        v = rng.uniform(-2.0, 2.0, 15)
        tau = rng.uniform(-5.0, 5.0, 15)
        pose = np.concatenate([position, quat])
        m, h, qdd = physics.reduced_dynamics(pose, q, v, tau, **config)

        q_pin = np.concatenate([position, quat, q])  # free flyer: xyz, quaternion xyzw
        m_pin = pin.crba(model, data, q_pin)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T  # crba fills the upper triangle
        h_pin = pin.nonLinearEffects(model, data, q_pin, v)
        qdd_pin = pin.aba(model, data, q_pin, v, tau)

        assert np.linalg.norm(m - m_pin) <= 1e-9 * np.linalg.norm(m_pin)
        assert np.linalg.norm(h - h_pin) <= 1e-9 * np.linalg.norm(h_pin)
        assert np.linalg.norm(qdd - qdd_pin) <= 1e-9 * np.linalg.norm(qdd_pin)


def test_bad_state_shapes_are_shape_errors() -> None:
    with pytest.raises(ShapeError, match="base_pose"):
        physics.reduced_dynamics(np.zeros(6), np.zeros(9), np.zeros(15), np.zeros(15))


def test_sim2sim_command_reports_both_backends(tmp_path, capsys) -> None:
    from tripod_gym.sim2sim import main

    out = tmp_path / "report.json"
    main(["--policy", "zero", "--task", "stand", "--episodes", "2", "--max-steps", "50",
          "--json", str(out)])
    import json

    report = json.loads(out.read_text())
    assert report["engines"] == ["reduced", "rapier"] and len(report["episodes"]) == 2
    for row in report["episodes"]:
        assert row["reduced"]["steps"] == row["rapier"]["steps"] == 50
        # Standing still on both engines: the platforms stay within 1 cm of each other.
        assert row["vs"]["rapier"]["final_position_difference_m"] < 0.01
    assert "reduced vs rapier" in capsys.readouterr().out
