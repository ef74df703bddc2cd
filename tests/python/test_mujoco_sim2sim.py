"""MuJoCo as the third sim-to-sim engine: the exported MJCF, simulated by MuJoCo with the
motor's servo gains on its actuators, scored by the same Rust code as every step."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tripod_gym.errors import ConfigError
from tripod_gym.sim2sim import compare

mujoco = pytest.importorskip("mujoco")
GOLDEN_POLICY = Path(__file__).resolve().parents[2] / "tests" / "golden" / "policy-v1.onnx"


def test_a_zero_policy_stands_on_all_three_engines_at_the_same_height() -> None:
    report = compare("zero", "stand", episodes=2, seed=5, max_steps=150,
                     engines=("reduced", "rapier", "mujoco"))
    for row in report["episodes"]:
        heights = [row[e]["final_height_m"] for e in report["engines"]]
        assert all(not row[e]["terminated"] for e in report["engines"])
        assert max(heights) - min(heights) < 0.005, heights
        # Standing still scores alike (the same reward code on each engine's state).
        assert abs(row["vs"]["mujoco"]["return_difference"]) < 0.02 * abs(row["reduced"]["return"])


def test_the_mujoco_engine_scores_with_the_env_s_reward_terms() -> None:
    from tripod_gym.mujoco_engine import MujocoTripodEnv

    env = MujocoTripodEnv(task="walk")
    obs, info = env.reset(seed=3)
    assert obs.shape == (env_obs_dim("walk"),) and obs.dtype == np.float32
    rng = np.random.default_rng(0)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-0.3, 0.3, 9))
        terms = [info[f"reward_{t}"] for t in env.reward_terms]
        assert reward == pytest.approx(float(np.sum(np.float32(terms), dtype=np.float32)), abs=1e-5)
        assert not info["physics_fault"]
    assert 0.2 < info["base_height"] < 0.35
    with pytest.raises(ConfigError, match="position mode"):
        torque = MujocoTripodEnv(task="walk", motor_mode="torque")
        torque.reset(seed=0)
        torque.step(np.zeros(9))


def env_obs_dim(task: str) -> int:
    from tripod_gym import TripodEnv

    return int(TripodEnv(task=task).observation_space.shape[0])


def test_sim2sim_flags_a_learned_policy_s_falls_and_reports_its_return_difference(tmp_path) -> None:
    out = tmp_path / "report.json"
    run = subprocess.run([sys.executable, "-m", "tripod_gym", "sim2sim", "--policy",
                          str(GOLDEN_POLICY), "--engines", "reduced,mujoco", "--episodes", "1",
                          "--max-steps", "100", "--json", str(out)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "reduced vs mujoco" in run.stdout and "falls: reduced" in run.stdout
    report = json.loads(out.read_text())
    row = report["episodes"][0]
    assert isinstance(row["mujoco"]["terminated"], bool)
    assert np.isfinite(row["vs"]["mujoco"]["return_difference"])
    assert row["vs"]["mujoco"]["return_difference"] == pytest.approx(
        row["reduced"]["return"] - row["mujoco"]["return"])
    with pytest.raises(ConfigError, match="each once"):
        compare("zero", engines=("reduced", "reduced"))


def test_a_fall_on_mujoco_is_flagged() -> None:
    # A tilt limit of 0.02 rad makes random actions "fall" within a few steps on any engine:
    # the episode must end terminated, and the report must count it.
    report = compare("random:1", "walk", episodes=2, max_steps=200,
                     engines=("reduced", "mujoco"), task_max_tilt_rad=0.02)
    for row in report["episodes"]:
        assert row["mujoco"]["terminated"] and row["mujoco"]["steps"] < 200
    assert report["summary"]["mujoco"]["falls"] == 2
