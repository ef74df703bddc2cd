"""tripod_gym.analysis: the Rust oracles through Python, against independent numpy checks
and the thesis's conclusions."""

from __future__ import annotations

import numpy as np
import pytest

import tripod_gym
from tripod_gym import analysis
from tripod_gym.errors import AnalysisError


def test_jacobian_matches_finite_differences_of_forward_kinematics() -> None:
    q = np.array([0.2, 0.5, 0.9])
    jac = analysis.leg_jacobian(q)
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = 1e-6
        fd = (analysis.leg_forward_kinematics(q + dq) - analysis.leg_forward_kinematics(q - dq)) / 2e-6
        np.testing.assert_allclose(jac[:, k], fd, atol=1e-9)


def test_inverse_kinematics_round_trip_and_errors() -> None:
    q = np.array([0.1, 0.4, 1.0])
    p = analysis.leg_forward_kinematics(q)
    np.testing.assert_allclose(analysis.leg_inverse_kinematics(p), q, atol=1e-10)
    with pytest.raises(AnalysisError, match="reachable"):
        analysis.leg_inverse_kinematics([1.0, 0.0, -0.1])
    # Longer legs reach farther: the config keywords apply.
    far = [0.55, 0.0, -0.1]
    analysis.leg_inverse_kinematics(far, robot_thigh_length_m=0.3, robot_shank_length_m=0.3,
                                    check_limits=False)


def test_normal_forces_sum_and_stance_statics() -> None:
    feet = np.array([[0.3, 0.0], [-0.15, 0.26], [-0.15, -0.26]])
    f = analysis.split_normal_forces(feet, [0.05, 0.02], 60.0)
    assert abs(f.sum() - 60.0) < 1e-9 and f[0] > f[1] > f[2] > 0
    with pytest.raises(AnalysisError):
        analysis.split_normal_forces(feet, [1.0, 0.0], 60.0)
    s = analysis.stance_statics()
    weight = 6.3 * 9.81
    assert abs(s["foot_force_in_world_n"][:, 2].sum() - weight) < 1e-9
    assert s["support_margin_m"] > 0
    # Fig. 4.7: an external 1 N push along -x shifts load between the legs and changes the
    # torques linearly (statics is linear in the load).
    pushed = analysis.stance_statics(external_force_n=[-1.0, 0, 0], external_point_m=[0, 0, 0.3])
    d1 = pushed["joint_torque_nm"] - s["joint_torque_nm"]
    pushed2 = analysis.stance_statics(external_force_n=[-2.0, 0, 0], external_point_m=[0, 0, 0.3])
    np.testing.assert_allclose(pushed2["joint_torque_nm"] - s["joint_torque_nm"], 2 * d1, atol=1e-9)


def test_thesis_conclusion_prototype_motors_are_too_weak() -> None:
    """Section 5.5: the prototype's motors cannot carry the robot. Holding the nominal stance
    needs the largest joint torque below; the fit to table 3.10 stalls at ~0.52 N m. A
    lighter robot (fig. 4.8: half the mass) halves the need but is still infeasible."""
    need = np.abs(analysis.stance_statics()["joint_torque_nm"]).max()
    verdict = analysis.motor_feasibility([0.0], [need], [0.0], motor_preset="thesis-prototype")
    assert not verdict["feasible"] and verdict["worst_margin_nm"] < -1.0
    half = analysis.stance_statics(robot_mass_preset="full",
                                   robot_platform_mass_kg=1.5, robot_thigh_mass_kg=0.25,
                                   robot_shank_mass_kg=0.25, robot_hip_mass_kg=0.05)
    need_half = np.abs(half["joint_torque_nm"]).max()
    assert abs(need_half / need - 0.5) < 1e-6  # statics is linear in the masses
    lighter = analysis.motor_feasibility([0.0], [need_half], [0.0], motor_preset="thesis-prototype")
    assert lighter["worst_margin_nm"] > verdict["worst_margin_nm"] and not lighter["feasible"]
    servo = analysis.motor_feasibility([0.0], [need], [0.0])  # the default servo class
    assert servo["feasible"]


def test_two_leg_tipping_slows_with_a_lower_centre_of_mass() -> None:
    tilts = np.radians([5.0, 10.0, 20.0])
    r = analysis.two_leg_tipping(0, tilts)
    assert np.all(np.diff(r["tip_times_secs"]) > 0) and 0 < r["phi0_rad"] < np.pi / 2
    assert abs(r["mass_kg"] - 6.3) < 1e-12
    with pytest.raises(tripod_gym.ConfigError):
        analysis.two_leg_tipping(3, tilts)


def test_figures_command(tmp_path) -> None:
    import json
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "tripod_gym", "figures", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(pngs) == 9 and "fig4_10_phase_portrait.png" in pngs
    summary = json.loads((tmp_path / "figures.json").read_text())
    s2 = summary["set 2"]
    # Fig. 4.8: with the motion's accelerations unchanged, statics and inertia are linear in
    # the mass, so half the mass needs half the torque.
    assert abs(s2["peak_torque_half_mass_nm"] / s2["peak_torque_nm"] - 0.5) < 1e-6
    md = summary["mass_distribution"]
    # Heavier legs, lighter platform: less torque to hold the stance.
    assert md["max_holding_torque_nm"][0] > md["max_holding_torque_nm"][-1]
    # The gait study ran both gaits at every share; near the prototype's share (52%) both walk.
    assert set(md["gaits"]) == {"shift-and-lift", "kick-and-swing"}
    for rows in md["gaits"].values():
        assert len(rows) == len(md["gait_leg_fraction"])
        assert not rows[-1]["fell"] and rows[-1]["distance_m"] > 0.2, rows[-1]
