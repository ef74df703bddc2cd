"""The critic's privileged observations (tripod_gym.critic): the filtered velocity it appends
is the one Walk's reward scores, across resets; the actor never sees the extra entries, and
the exported policy file takes the measured observation alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from tripod_gym import _native, build_config  # noqa: E402
from tripod_gym.critic import CRITIC_DIM, CriticObs  # noqa: E402
from tripod_gym.sb3 import TripodVecEnv  # noqa: E402


def _offset(task: str, block: str) -> int:
    return next(off for name, off, _, _ in _native.observation_layout(task) if name == block)


def test_the_critic_block_is_the_filter_the_walk_reward_scores() -> None:
    raw = TripodVecEnv(4, config=build_config("walk", task_max_episode_steps=40), full_info=True)
    env = CriticObs(raw)
    d = raw.observation_space.shape[0]
    assert env.observation_space.shape == (d + CRITIC_DIM,)
    task = raw.config["task"]
    w_lin, w_yaw = task["weights"]["lin_vel_tracking"], task["weights"]["yaw_rate_tracking"]
    s_lin, s_yaw = task["lin_vel_sigma_m_per_s"], task["yaw_rate_sigma_rad_per_s"]
    cmd = _offset("walk", "command")
    env.seed(3)
    obs = env.reset()
    assert np.all(obs[:, d:d + 3] == 0.0)
    rng = np.random.default_rng(0)
    ends, moved = 0, 0.0
    for _ in range(100):
        obs, _, dones, infos = env.step(rng.uniform(-1, 1, (4, 9)).astype(np.float32))
        for i, info in enumerate(infos):
            o = info["terminal_observation"] if dones[i] else obs[i]
            assert o.shape == (d + CRITIC_DIM,)
            f, c = o[d:d + 3].astype(np.float64), o[cmd:cmd + 3].astype(np.float64)
            lin = w_lin * math.exp(-((f[0] - c[0]) ** 2 + (f[1] - c[1]) ** 2) / s_lin ** 2)
            yaw = w_yaw * math.exp(-((f[2] - c[2]) ** 2) / s_yaw ** 2)
            assert abs(lin - info["reward_lin_vel_tracking"]) <= 1e-5
            assert abs(yaw - info["reward_yaw_rate_tracking"]) <= 1e-5
            # The instantaneous velocity and height are the step's diagnostics.
            assert np.allclose(o[d + 3:d + 7], [info["forward_velocity"], info["lateral_velocity"],
                                                info["yaw_rate"], info["base_height"]], atol=1e-6)
            moved = max(moved, float(np.abs(f).max()))
            if dones[i]:
                ends += 1
                assert np.all(obs[i, d:d + 3] == 0.0), "a new episode's filter starts at 0"
    assert ends >= 8 and moved > 1e-3, "resets and a moving filter, or the test proves nothing"


def test_the_actor_ignores_the_critic_block_and_the_export_drops_it() -> None:
    ort = pytest.importorskip("onnxruntime")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from tripod_gym.export import actor_spec, build_onnx
    from tripod_gym.symmetry import MirrorPolicy

    config = build_config("walk")
    env = VecNormalize(CriticObs(TripodVecEnv(4, config=config)))
    model = PPO(MirrorPolicy, env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu",
                policy_kwargs=dict(mirror_task="walk", log_std_init=-0.5))
    model.learn(256)  # moves the weights and the statistics off their starting values
    policy = model.policy
    d = policy.actor_obs_dim
    assert policy.critic_obs_dim == CRITIC_DIM
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(64, d + CRITIC_DIM)).astype(np.float32)
    other = obs.copy()
    other[:, d:] = rng.normal(size=(64, CRITIC_DIM)) * 3.0
    import torch

    with torch.no_grad():
        a, _ = model.predict(obs, deterministic=True)
        b, _ = model.predict(other, deterministic=True)
        v = policy.predict_values(torch.as_tensor(obs)).numpy()
        w = policy.predict_values(torch.as_tensor(other)).numpy()
    assert np.array_equal(a, b)
    assert np.abs(v - w).max() > 1e-4, "the critic sees the block"
    # The policy file: the observation alone, as SB3's predict on the normalised full one.
    raw = (rng.normal(size=(64, d + CRITIC_DIM)) * 0.3).astype(np.float32)
    spec = actor_spec(model, env)
    session = ort.InferenceSession(build_onnx(spec, config))
    got = session.run(None, {"observation": np.ascontiguousarray(raw[:, :d])})[0]
    want, _ = model.predict(env.normalize_obs(raw), deterministic=True)
    assert got.shape == (64, 9) and np.abs(got - want).max() <= 1e-5
    assert np.abs(want).max() > 1e-3


def test_a_vec_env_of_single_envs_gets_the_same_blocks() -> None:
    """rl-zoo3 steps TripodEnvs in SB3's DummyVecEnv: the blocks come from their infos there,
    and match the native batch's step for step, across autoresets."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from tripod_gym import TripodEnv

    config = build_config("walk", task_max_episode_steps=30)
    native = CriticObs(TripodVecEnv(3, config=config))
    single = CriticObs(DummyVecEnv([lambda: TripodEnv(config=config) for _ in range(3)]))
    for env in (native, single):
        env.seed(5)
    a, b = native.reset(), single.reset()
    assert np.array_equal(a, b)
    rng = np.random.default_rng(4)
    for _ in range(70):
        action = rng.uniform(-1, 1, (3, 9)).astype(np.float32)
        a, _, done_a, info_a = native.step(action)
        b, _, done_b, info_b = single.step(action)
        assert np.array_equal(done_a, done_b) and np.array_equal(a, b)
        for i in np.flatnonzero(done_a):
            assert np.array_equal(info_a[i]["terminal_observation"], info_b[i]["terminal_observation"])
    assert np.abs(a[:, -7:]).max() > 1e-3


def test_other_envs_wrappers_and_shapes_are_config_errors() -> None:
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from tripod_gym import ConfigError
    from tripod_gym.train import vec_env_wrapper

    with pytest.raises(ConfigError, match="tripod envs"):
        CriticObs(DummyVecEnv([lambda: gym.make("Pendulum-v1")]))
    with pytest.raises(ConfigError, match="not an importable class"):
        vec_env_wrapper("tripod_gym.critic.NoSuchWrapper")
    assert vec_env_wrapper("tripod_gym.critic.CriticObs") is CriticObs
    # A policy whose observation is neither the task's nor the task's and the critic's.
    from tripod_gym.symmetry import MirrorPolicy

    d = TripodVecEnv(1, config=build_config("walk")).observation_space.shape[0]
    space = gym.spaces.Box(-np.inf, np.inf, (d + 3,), np.float32)
    with pytest.raises(ConfigError, match="critic's blocks"):
        MirrorPolicy(space, gym.spaces.Box(-1, 1, (9,), np.float32), lambda _: 1e-3, mirror_task="walk")
