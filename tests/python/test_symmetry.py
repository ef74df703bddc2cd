"""The tripod's mirror symmetry (tripod_gym.symmetry): the simulation is mirror-symmetric
under the maps to rounding, so a mirror-equivariant policy loses nothing."""

from __future__ import annotations

import numpy as np
import pytest

import tripod_gym  # noqa: F401  (registers the envs)
from tripod_gym import ConfigError, TripodEnv, build_config
from tripod_gym.symmetry import mirror_maps, symmetrise_stats

#: Every noise source off, so that one seed gives a mirror-symmetric start.
QUIET = dict(task_reset_joint_noise_rad=0.0, sensors_encoder_resolution_rad=0.0,
             sensors_joint_pos_noise_std_rad=0.0, sensors_joint_vel_noise_std_rad_per_s=0.0,
             sensors_imu_gravity_noise_std=0.0, sensors_imu_angvel_noise_std_rad_per_s=0.0,
             sensors_leg_load_noise_std_n=0.0)


def _pair(task: str) -> tuple[TripodEnv, TripodEnv]:
    if task == "walk":
        c, m = [0.12, 0.03, 0.2], [0.12, -0.03, -0.2]
        fixed = lambda v: dict(task_command_forward_m_per_s=[v[0]] * 2,  # noqa: E731
                               task_command_lateral_m_per_s=[v[1]] * 2,
                               task_command_yaw_rate_rad_per_s=[v[2]] * 2)
        return (TripodEnv(config=build_config("walk", **QUIET, **fixed(c))),
                TripodEnv(config=build_config("walk", **QUIET, **fixed(m))))
    # LiftLeg: lifting leg b mirrors to lifting leg c.
    return (TripodEnv(config=build_config(task, **QUIET, task_lift_leg=1)),
            TripodEnv(config=build_config(task, **QUIET, task_lift_leg=2)))


@pytest.mark.parametrize("task", ["walk", "lift-leg"])
def test_mirrored_actions_give_mirrored_observations(task: str) -> None:
    maps = mirror_maps(task)
    env, mirror = _pair(task)
    obs, _ = env.reset(seed=4)
    obs_m, _ = mirror.reset(seed=4)
    # To rounding: the stance solve's rounding is not itself mirror-symmetric (a leg-a hip
    # yaw of 1e-20 rad on both sides).
    close = lambda a, b: np.abs(a - b).max() <= 1e-5 * max(1.0, np.abs(b).max())  # noqa: E731
    assert close(maps.mirror_obs(obs), obs_m)
    worst = 0.0
    rng = np.random.default_rng(1)
    moved = 0.0
    for _ in range(150):
        action = np.clip(rng.normal(0, 0.4, 9), -1, 1).astype(np.float32)
        obs, reward, term, trunc, info = env.step(action)
        obs_m, reward_m, term_m, trunc_m, info_m = mirror.step(maps.mirror_action(action))
        worst = max(worst, float(np.abs(maps.mirror_obs(obs) - obs_m).max()))
        assert close(maps.mirror_obs(obs), obs_m), worst
        assert abs(reward - reward_m) <= 1e-5 and (term, trunc) == (term_m, trunc_m)
        assert abs(info["base_y"] + info_m["base_y"]) <= 1e-7
        assert abs(info["yaw_rate"] + info_m["yaw_rate"]) <= 1e-5
        moved = max(moved, abs(info["base_y"]))
        if term:
            break
    # The maps are not the identity on what happened (a sign error would show).
    assert moved > 1e-4 and np.abs(maps.mirror_obs(obs) - obs).max() > 1e-2
    print(f"{task}: largest mirror mismatch {worst:.2e}")


def test_the_maps_are_involutions_and_know_every_block() -> None:
    for task in tripod_gym.config.TASKS:
        maps = mirror_maps(task)
        x = np.arange(maps.obs_index.size, dtype=np.float64) + 1.0
        assert np.array_equal(maps.mirror_obs(maps.mirror_obs(x)), x)
        m = maps.obs_matrix()
        assert np.array_equal(m @ m, np.eye(x.size)) and np.array_equal(m @ x, maps.mirror_obs(x))
        a = np.arange(9.0) + 1.0
        assert np.array_equal(maps.mirror_action(maps.mirror_action(a)), a)
    # Symmetrised statistics commute with the mirror.
    maps = mirror_maps("walk")
    rng = np.random.default_rng(0)
    mean, var = rng.normal(size=maps.obs_index.size), rng.uniform(0.5, 2, maps.obs_index.size)
    symmetrise_stats(maps, mean, var)
    x = rng.normal(size=(5, mean.size))
    norm = lambda o: (o - mean) / np.sqrt(var)  # noqa: E731
    assert np.allclose(norm(maps.mirror_obs(x)), maps.mirror_obs(norm(x)), atol=1e-12)
    with pytest.raises(ConfigError, match="nominal hip yaw"):
        mirror_maps("walk", build_config("walk", robot_nominal_pose_rad=[0.1, 0.5, 1.0]))


def test_the_critic_blocks_mirror_with_the_observation() -> None:
    """The critic's privileged blocks (tripod_gym.critic) under the extended maps."""
    pytest.importorskip("stable_baselines3")
    from tripod_gym.critic import CriticObs
    from tripod_gym.sb3 import TripodVecEnv

    maps = mirror_maps("walk", critic_obs=True)
    x = np.arange(maps.obs_index.size, dtype=np.float64) + 1.0
    assert np.array_equal(maps.mirror_obs(maps.mirror_obs(x)), x)
    env, mirror = (CriticObs(TripodVecEnv(1, config=e.config_toml)) for e in _pair("walk"))
    env.seed(4)
    mirror.seed(4)
    obs, obs_m = env.reset(), mirror.reset()
    rng = np.random.default_rng(2)
    d = maps.obs_index.size
    for _ in range(60):
        action = np.clip(rng.normal(0, 0.4, (1, 9)), -1, 1).astype(np.float32)
        obs, *_ = env.step(action)
        obs_m, *_ = mirror.step(maps.mirror_action(action))
        assert np.abs(maps.mirror_obs(obs) - obs_m).max() <= 1e-5 * max(1.0, np.abs(obs_m).max())
    # The critic's lateral velocity and yaw rate moved, so their signs were tested.
    assert np.abs(obs[0, d - 7:][[1, 2, 4, 5]]).max() > 1e-3


def test_the_mirror_policy_explores_with_gsde() -> None:
    """With gSDE (``use_sde``, measured for Walk, not its default) the mirror policy's noise reads
    one branch's latent, the mean stays mirror-equivariant, the noise is a function of the
    state held between redraws, and a PPO update runs."""
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO
    from tripod_gym.sb3 import TripodVecEnv
    from tripod_gym.symmetry import MirrorPolicy

    env = TripodVecEnv(2, config=build_config("walk", task_max_episode_steps=50))
    model = PPO(MirrorPolicy, env, use_sde=True, sde_sample_freq=4, n_steps=32, batch_size=32,
                n_epochs=1, seed=0, device="cpu",
                policy_kwargs=dict(mirror_task="walk", log_std_init=-2.0, net_arch=[16]))
    model.learn(64)
    policy = model.policy
    maps = policy.maps
    obs = torch.as_tensor(np.random.default_rng(1).normal(size=(64, maps.obs_index.size)),
                          dtype=torch.float32)
    with torch.no_grad():
        mean = policy.get_distribution(obs).mode().numpy()
        mean_m = policy.get_distribution(torch.as_tensor(maps.mirror_obs(obs.numpy()))).mode().numpy()
        assert np.abs(maps.mirror_action(mean) - mean_m).max() <= 1e-5
        policy.reset_noise(len(obs))
        a = policy.get_distribution(obs).sample().numpy()
        again = policy.get_distribution(obs).sample().numpy()
        _, log_prob, _ = policy.evaluate_actions(obs, torch.as_tensor(a))
    # gSDE: the same state and weights give the same noise; it is not zero.
    assert np.array_equal(a, again)
    assert np.abs(a - mean).max() > 1e-4
    assert torch.isfinite(log_prob).all()


def test_the_mirror_policy_batches_its_branches_without_autograd() -> None:
    """Without autograd (collecting a rollout, evaluating) the mirror policy runs the
    observation and its mirror as one batch from 8 rows on (fewer run as two passes); at the
    rows training uses (16 envs on one torch thread, 1024-row minibatches, a truncated
    episode's one-row bootstrap) it gives the two passes' values, means and
    log-probabilities to the last bit, so the speed-up leaves training runs as they were."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    import torch
    from tripod_gym.critic import CRITIC_DIM
    from tripod_gym.symmetry import MirrorPolicy

    dim = mirror_maps("walk").obs_index.size + CRITIC_DIM
    torch.manual_seed(0)
    policy = MirrorPolicy(gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32),
                          gym.spaces.Box(-1, 1, (9,), np.float32), lambda _: 1e-3,
                          mirror_task="walk", log_std_init=-1.5,
                          net_arch=dict(pi=[256, 256], vf=[128, 128]))
    threads = torch.get_num_threads()
    rng = np.random.default_rng(3)
    try:
        for rows, n_threads in ((8, 1), (8, 2), (16, 1), (1024, threads), (1, 1)):
            torch.set_num_threads(n_threads)
            obs = torch.as_tensor(rng.normal(size=(rows, dim)), dtype=torch.float32)
            act = torch.as_tensor(rng.normal(0, 0.3, (rows, 9)), dtype=torch.float32)
            with torch.no_grad():
                batched = policy.evaluate_actions(obs, act)[:2], policy.get_distribution(obs).mode()
            value, log_prob, _ = policy.evaluate_actions(obs, act)
            assert torch.is_grad_enabled() and log_prob.requires_grad
            mean = policy.get_distribution(obs).mode()
            for fast, slow in zip([*batched[0], batched[1]], [value, log_prob, mean]):
                assert torch.equal(fast, slow.detach()), rows
    finally:
        torch.set_num_threads(threads)
