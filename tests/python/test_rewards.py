"""Walk's reward as the env computes it: tracking of the low-passed velocity and yaw rate, and
the cost of short steps, recomputed here from the env's own diagnostics."""

from __future__ import annotations

import math
import tomllib

import numpy as np

from tripod_gym import TripodEnv, build_config, _native


def test_walk_tracks_the_velocity_low_passed_over_its_window() -> None:
    config = build_config("walk")
    task = tomllib.loads(config)["task"]
    sim = tomllib.loads(config)["sim"]
    dt = sim["physics_dt_secs"] * sim["control_decimation"]
    gain = 1.0 - math.exp(-dt / task["tracking_window_secs"])
    env = TripodEnv(config=config)
    obs, _ = env.reset(seed=8)
    off = {n: o for n, o, _, _ in _native.observation_layout("walk")}["command"]
    c = obs[off:off + 3].astype(np.float64)
    filtered = np.zeros(3)
    rng = np.random.default_rng(2)
    instant_differs = False
    w = task["weights"]
    for _ in range(120):
        _, _, term, _, info = env.step(np.clip(rng.normal(0, 0.3, 9), -1, 1).astype(np.float32))
        v = np.array([info["forward_velocity"], info["lateral_velocity"], info["yaw_rate"]])
        filtered += gain * (v - filtered)
        lin = w["lin_vel_tracking"] * math.exp(-((filtered[0] - c[0]) ** 2 + (filtered[1] - c[1]) ** 2)
                                               / task["lin_vel_sigma_m_per_s"] ** 2)
        yaw = w["yaw_rate_tracking"] * math.exp(-(filtered[2] - c[2]) ** 2
                                                / task["yaw_rate_sigma_rad_per_s"] ** 2)
        # (The info velocities are f64 of the same state; the terms are reported in f32.)
        assert abs(info["reward_lin_vel_tracking"] - lin) <= 1e-5 * w["lin_vel_tracking"]
        assert abs(info["reward_yaw_rate_tracking"] - yaw) <= 1e-5 * w["yaw_rate_tracking"]
        instant = w["yaw_rate_tracking"] * math.exp(-(v[2] - c[2]) ** 2 / task["yaw_rate_sigma_rad_per_s"] ** 2)
        instant_differs |= abs(instant - yaw) > 1e-3
        assert not term
    assert instant_differs, "the filter made no difference: the test would not see it missing"


def test_short_steps_cost_and_standing_does_not() -> None:
    config = build_config("walk")
    weight = tomllib.loads(config)["task"]["weights"]["air_time"]
    env = TripodEnv(config=config)
    env.reset(seed=1)
    # Standing: no touchdowns, no cost.
    for _ in range(50):
        *_, info = env.step(np.zeros(9, np.float32))
        assert info["reward_air_time"] == 0.0
    # Kicking every leg up and down at 12.5 Hz (two control steps up, two down): hops, each
    # charged by how much it fell short of the minimum air time.
    costs = []
    for k in range(100):
        a = np.tile([0.0, -1.0, -1.0] if (k // 2) % 2 == 0 else [0.0, 0.4, 0.4], 3).astype(np.float32)
        *_, term, _, info = env.step(a)
        costs.append(info["reward_air_time"])
        if term:
            break
    costs = np.array(costs)
    assert (costs < 0).any() and (costs <= 0).all()
    # At most three feet, each at most the whole minimum air time short.
    assert costs.min() >= -3 * weight * 0.2 - 1e-6


def test_a_joint_held_off_its_target_ends_the_episode_as_the_runtime_would() -> None:
    """task.max_tracking_error_rad: the robot runtime's safety stop, trained with."""
    def run(limit: float) -> int:
        env = TripodEnv(config=build_config("walk", task_max_tracking_error_rad=limit,
                                            task_max_tracking_error_steps=3))
        env.reset(seed=0)
        # Every knee to the end of its action range and held: the stance cannot follow.
        action = np.tile([0.0, 0.0, 1.0], 3).astype(np.float32)
        for k in range(1, 60):
            _, _, term, trunc, info = env.step(action)
            if term:
                return k
        return 0
    assert run(0.0) == 0
    # More than 3 consecutive steps over the limit: the 4th step at the earliest.
    stopped_at = run(0.05)
    assert stopped_at >= 4
    # The target is 0.5 rad (the action scale) from the pose: a 0.6 rad limit never trips.
    assert run(0.6) == 0
