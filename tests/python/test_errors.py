"""Bad input gets a clear, specific exception and loses nothing."""

from __future__ import annotations

import numpy as np
import pytest

import tripod_gym
from tripod_gym import errors


def _trace(env, actions):
    return [env.step(a)[0] for a in actions]


@pytest.mark.parametrize(
    "bad, exc",
    [
        (np.zeros(8, np.float32), errors.ActionShapeError),
        (np.zeros((1, 9), np.float32), errors.ActionShapeError),
        (np.array(["a"] * 9), errors.ActionDtypeError),
        (np.full(9, np.nan, np.float32), errors.NonFiniteActionError),
        (np.full(9, np.inf), errors.NonFiniteActionError),
        (np.full(9, 1.5, np.float32), errors.ActionOutOfRangeError),
    ],
)
def test_bad_action_raises_and_changes_nothing(bad, exc) -> None:
    actions = np.random.default_rng(0).uniform(-1, 1, (5, 9)).astype(np.float32)
    ref = tripod_gym.WalkEnv()
    ref.reset(seed=1)
    expected = _trace(ref, actions)
    env = tripod_gym.WalkEnv()
    env.reset(seed=1)
    env.step(actions[0])
    with pytest.raises(exc) as info:
        env.step(bad)
    assert isinstance(info.value, errors.TripodError) and isinstance(info.value, ValueError)
    got = [expected[0]] + _trace(env, actions[1:])
    for a, b in zip(expected, got):
        np.testing.assert_array_equal(a, b)


def test_non_finite_error_names_the_joint() -> None:
    env = tripod_gym.StandEnv()
    env.reset(seed=0)
    action = np.zeros(9, np.float32)
    action[4] = np.nan
    with pytest.raises(errors.NonFiniteActionError) as info:
        env.step(action)
    assert info.value.joint == "leg_b_hip_pitch" and info.value.entry == 4


def test_vector_bad_action_changes_no_env() -> None:
    env = tripod_gym.TripodVectorEnv(3, task="stand")
    obs0, _ = env.reset(seed=0)
    actions = np.zeros((3, 9), np.float32)
    actions[2, 0] = np.nan
    with pytest.raises(errors.NonFiniteActionError) as info:
        env.step(actions)
    assert info.value.env_index == 2
    with pytest.raises(errors.ActionShapeError):
        env.step(np.zeros((2, 9), np.float32))
    ref = tripod_gym.TripodVectorEnv(3, task="stand")
    ref.reset(seed=0)
    good = np.zeros((3, 9), np.float32)
    np.testing.assert_array_equal(env.step(good)[0], ref.step(good)[0])


def test_clip_mode_accepts_out_of_range() -> None:
    env = tripod_gym.StandEnv(action_bounds="clip")
    ref = tripod_gym.StandEnv(action_bounds="clip")
    env.reset(seed=0)
    ref.reset(seed=0)
    big = np.array([3.0, -3.0, 0.5, 1.5, -1.5, 0.0, 9.0, -9.0, 0.25])
    obs, reward, *_ = env.step(big)
    # Clipped into the box: the same step as the clipped action, and the observation's
    # last-action block holds the clipped values.
    obs_ref, reward_ref, *_ = ref.step(np.clip(big, -1.0, 1.0))
    np.testing.assert_array_equal(obs, obs_ref)
    assert reward == reward_ref
    block = next(b for b in tripod_gym._native.observation_layout("stand") if b[0] == "last_action")
    np.testing.assert_array_equal(obs[block[1]:block[1] + block[2]], np.clip(big, -1, 1).astype(np.float32))
    with pytest.raises(errors.NonFiniteActionError):
        env.step(np.full(9, np.nan))


def test_config_errors_name_field_and_range(tmp_path) -> None:
    with pytest.raises(errors.ConfigError) as info:
        tripod_gym.StandEnv(sim_physics_dt_secs=-0.001)
    assert info.value.field == "sim.physics_dt_secs"
    assert "[" in str(info.value)  # the allowed range is in the message
    with pytest.raises(errors.ConfigError, match="sim_physics_dt_secs"):
        tripod_gym.StandEnv(physics_dt_secs=0.001)  # missing section prefix: a hint is given
    with pytest.raises(errors.ConfigError, match="physics_dt"):
        tripod_gym.StandEnv(sim_physics_dt=0.001)
    with pytest.raises(errors.ConfigError, match="mass_preset"):
        tripod_gym.StandEnv(robot_mass_preset="heavy")
    bad = tmp_path / "bad.toml"
    bad.write_text("[sim\n")
    with pytest.raises(errors.ConfigError, match="bad.toml"):
        tripod_gym.StandEnv(config=str(bad))
    with pytest.raises(errors.TripodIOError):
        tripod_gym.StandEnv(config=str(tmp_path / "missing.toml"))
    with pytest.raises(errors.ConfigError):
        tripod_gym.TripodVectorEnv(2, task="stand", autoreset_mode="sometimes")
    with pytest.raises(ValueError):
        tripod_gym.TripodVectorEnv(2, task="stand", num_threads=0)


def test_step_before_reset() -> None:
    env = tripod_gym.StandEnv()
    with pytest.raises(errors.ResetNeeded):
        env.step(np.zeros(9, np.float32))
    vec = tripod_gym.TripodVectorEnv(2, task="stand")
    with pytest.raises(errors.ResetNeeded):
        vec.step(np.zeros((2, 9), np.float32))


def test_physics_fault_is_an_episode_end_not_a_crash() -> None:
    # Ideal torque mode with an absurd torque limit blows the world up (as in the Rust
    # contract test); the env must end the episode with the flag, and keep working after reset.
    env = tripod_gym.StandEnv(motor_mode="torque", motor_torque_limit_nm=1e7)
    env.reset(seed=0)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(np.ones(9, np.float32))
        if terminated:
            break
    assert info["physics_fault"] and terminated and not truncated and reward == 0.0
    assert np.isfinite(obs).all()
    assert env.ground_truth() is None
    env.reset(seed=1)
    assert not env.step(np.zeros(9, np.float32))[4]["physics_fault"]
    # In a batch only the faulting env ends.
    def run(kick_first: bool):
        vec = tripod_gym.TripodVectorEnv(2, task="stand", motor_mode="torque",
                                         motor_torque_limit_nm=1e7)
        vec.reset(seed=0)
        kick = np.zeros((2, 9), np.float32)
        kick[0] = 1.0 if kick_first else 0.0
        faults, others = 0, []
        for _ in range(20):
            obs, rew, term, trunc, info = vec.step(kick)
            assert not info["physics_fault"][1]
            faults += int(info["physics_fault"][0])
            others.append((obs[1], rew[1], term[1], trunc[1]))
        return faults, others

    faults, with_kick = run(True)
    quiet_faults, without = run(False)
    assert faults > 0 and quiet_faults == 0
    for a, b in zip(with_kick, without):  # the neighbour never noticed
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:] == b[1:]


def test_every_error_class_the_docs_name_is_exported() -> None:
    import re
    from pathlib import Path

    import tripod_gym.errors as errors_module

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    named = set(re.findall(r"\b([A-Z][A-Za-z]*(?:Error|Needed))\b", readme)) - {"ValueError", "RuntimeError",
                                                                              "KeyError", "OSError"}
    defined = {n for n, v in vars(errors_module).items()
               if isinstance(v, type) and issubclass(v, errors_module.TripodError)}
    assert named, "the README names error classes"
    assert named <= defined, named - defined
    missing = {n for n in defined if not hasattr(tripod_gym, n)}
    assert not missing, f"tripod_gym does not export {sorted(missing)}"


def _cli(*args: str, cwd: object = None) -> "subprocess.CompletedProcess[str]":
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "tripod_gym", *args], capture_output=True,
                          text=True, timeout=300, cwd=cwd)


@pytest.mark.parametrize("flag", ["--shard-episodes", "--shard-mb"])
def test_zero_shard_limits_are_refused(tmp_path, flag: str) -> None:
    # Zero used to start a new shard at every vector step.
    out = tmp_path / "d"
    r = _cli("rollout", "--policy", "zero", "--envs", "2", "--episodes", "2",
             "--max-episode-steps", "5", "--out", str(out), flag, "0")
    assert r.returncode == 2, r.stderr
    assert flag in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()
    for kw in ({"shard_max_mb": 0}, {"shard_max_episodes": 0}):
        venv = tripod_gym.TripodVectorEnv(2, task="stand")
        with pytest.raises(errors.ConfigError, match="shard_max"):
            venv.start_recording(tmp_path / "s", shard=True, **kw)
        assert not (tmp_path / "s").exists() and not venv.recording


def test_a_zero_training_budget_is_refused_before_training(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    r = _cli("train", "--task", "stand", "--timesteps", "0", "--out", str(tmp_path / "runs"),
             cwd=tmp_path)
    assert r.returncode == 2, r.stderr[-2000:]
    assert "--timesteps" in r.stderr and "must be >= 1" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "runs").exists()


@pytest.mark.parametrize("items, field", [
    (["bogus:1"], "hyperparams"), (["n_epochs"], "hyperparams"), (["seed:3"], "hyperparams"),
    (["learning_rate:cos_1e-3"], "learning_rate"), (["clip_range_vf:lin_x"], "clip_range_vf"),
    (["n_timesteps:0"], "n_timesteps"), (["n_envs:abc"], "n_envs"),
    (["policy_kwargs:dict(activation_fn=ELU)"], "policy_kwargs"), (["policy:Bogus"], "policy"),
    (["callback:tripod_gym.exploration.Nothing"], "callback"),
    (["callback:[{'tripod_gym.exploration.NoiseCeiling':{'final_std':0}}]"], "callback"),
])
def test_bad_hyperparameter_overrides_are_refused_before_training(tmp_path, items, field) -> None:
    """One line on stderr, exit 1, no run folder; with --debug, the ConfigError's traceback."""
    pytest.importorskip("stable_baselines3")
    args = ("train", "--task", "stand", "--timesteps", "64", "--out", str(tmp_path / "runs"),
            "--hyperparams", *items)
    r = _cli(*args, cwd=tmp_path)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1, r.stderr[-2000:]
    assert lines[0].startswith("python -m tripod_gym train: error: ")
    assert not (tmp_path / "runs").exists()
    debug = _cli(args[0], "--debug", *args[1:], cwd=tmp_path)
    assert "tripod_gym.errors.ConfigError" in debug.stderr, debug.stderr[-2000:]
    assert not (tmp_path / "runs").exists()
    if field in ("hyperparams", "n_timesteps", "n_envs"):  # refused while parsing: which field
        from tripod_gym.errors import ConfigError
        from tripod_gym.train import parse_hyperparams

        with pytest.raises(ConfigError) as e:
            parse_hyperparams("ppo", items)
        assert e.value.field == field


def test_a_negative_episode_id_is_a_usage_error(tmp_path) -> None:
    r = _cli("replay", str(tmp_path / "x.mcap"), "--episode", "-1")
    assert r.returncode == 2 and "episode ids are >= 0" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and "OverflowError" not in r.stderr


def test_cli_errors_are_one_line_and_debug_shows_the_traceback(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    runs = tmp_path / "runs"
    r = _cli("train", "--task", "stand", "--set", "foo", "--out", str(runs), cwd=tmp_path)
    assert r.returncode == 1, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [
        "python -m tripod_gym train: error: --set 'foo': expected KEY=VALUE, e.g. --set "
        "task_max_episode_steps=500"]
    assert not runs.exists(), "a refused train leaves no run folder"
    r = _cli("train", "--task", "stand", "--set", "no_such_key=1", "--out", str(runs), cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" not in r.stderr and "no_such_key" in r.stderr
    assert not runs.exists()
    r = _cli("train", "--debug", "--task", "stand", "--set", "foo", "--out", str(runs), cwd=tmp_path)
    assert r.returncode == 1 and "Traceback" in r.stderr and "ConfigError" in r.stderr


def test_os_errors_are_reported_once(tmp_path, tripod_bin) -> None:
    import subprocess

    missing = tmp_path / "missing.toml"
    r = subprocess.run([str(tripod_bin), "rollout", "--config", str(missing), "--envs", "1",
                        "--episodes", "1", "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert r.stderr.count("os error 2") == 1, r.stderr
