"""The scripted gait from Python: it walks in the gymnasium env, stands in for a policy in
the rollout and sim2sim commands, and refuses bad parameters."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tripod_gym import TripodEnv
from tripod_gym.datasets import load_episodes
from tripod_gym.errors import ConfigError
from tripod_gym.gaits import ShiftAndLift, make_gait


def test_shift_and_lift_walks_forward_in_the_gymnasium_env() -> None:
    env = TripodEnv(task="walk", task_max_episode_steps=10_000)
    gait = ShiftAndLift(env.config_toml)
    obs, info = env.reset(seed=3)
    gait.reset()
    for _ in range(250):  # 5 s at 50 Hz
        obs, reward, terminated, truncated, info = env.step(gait.act(obs))
        assert not terminated
    planned = gait.planned_speed_m_per_s * 4.5  # after the 0.5 s of lowering
    assert info["base_x"] > 0.5 * planned, info["base_x"]


def test_gait_parameters_are_checked() -> None:
    cfg = TripodEnv(task="walk").config_toml
    with pytest.raises(ConfigError, match="shift_fraction"):
        ShiftAndLift(cfg, shift_fraction=2.0)
    with pytest.raises(ConfigError):
        ShiftAndLift(cfg, no_such_parameter=1.0)
    with pytest.raises(ConfigError, match="motor.mode"):
        ShiftAndLift(TripodEnv(task="walk", motor_mode="torque").config_toml)
    with pytest.raises(ValueError, match="unknown gait"):
        make_gait("moonwalk", cfg)
    slower = ShiftAndLift(cfg, step_length_m=0.03)
    assert slower.planned_speed_m_per_s == pytest.approx(ShiftAndLift(cfg).planned_speed_m_per_s / 2)


def test_gait_as_a_policy_in_rollout_and_sim2sim(tmp_path: Path) -> None:
    out = tmp_path / "gait"
    r = subprocess.run([sys.executable, "-m", "tripod_gym", "rollout", "--policy", "shift-and-lift",
                        "--envs", "2", "--episodes", "4", "--max-episode-steps", "150", "--out",
                        str(out), "--no-progress"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    eps = list(load_episodes(out))
    assert len(eps) >= 4
    # Every episode, the autoreset ones included, starts its gait over and walks.
    for ep in eps:
        assert len(ep) == 150 and not ep.terminations.any()
        assert ep.infos["base_x"][-1] > 0.05
    np.testing.assert_array_equal(eps[0].actions, eps[-1].actions)
    s = subprocess.run([sys.executable, "-m", "tripod_gym", "sim2sim", "--policy", "shift-and-lift",
                        "--episodes", "1", "--max-steps", "250", "--json", str(tmp_path / "s.json")],
                       capture_output=True, text=True, timeout=300)
    assert s.returncode == 0, s.stdout + s.stderr
