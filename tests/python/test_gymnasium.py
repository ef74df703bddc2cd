"""gymnasium compliance: env checker, registration, spaces, seeding, config keywords."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tripod_gym


@pytest.mark.parametrize("env_id", list(tripod_gym.ENV_IDS))
def test_gymnasium_check_env(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # Includes step determinism under equal seeds and the check that reset/step do not
        # return the same (reused) array objects.
        check_env(env.unwrapped, skip_render_check=True)
    # Only the unbounded-observation notice is expected (joint velocities, loads and rates
    # have no hard bound; finite fake bounds would make `obs in space` fail).
    unexpected = [w for w in caught if "infinity" not in str(w.message)]
    assert not unexpected, [str(w.message) for w in unexpected]


@pytest.mark.parametrize("env_id", list(tripod_gym.ENV_IDS))
def test_sb3_check_env_no_warnings(env_id: str) -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id).unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(env, warn=True)


def test_reward_terms_sum_to_reward_and_info_keys_stable(rng: np.random.Generator) -> None:
    env = tripod_gym.WalkEnv()
    _, info0 = env.reset(seed=3)
    for _ in range(20):
        _, reward, _, _, info = env.step(rng.uniform(-0.5, 0.5, 9).astype(np.float32))
        assert list(info) == list(info0)
        total = np.float32(0)
        for term in env.reward_terms:
            total = np.float32(total + np.float32(info[f"reward_{term}"]))
        assert total == np.float32(reward)


def test_spaces_follow_config() -> None:
    walk = tripod_gym.WalkEnv()
    stand = tripod_gym.StandEnv()
    layout = tripod_gym._native.observation_layout("walk")
    assert walk.observation_space.shape == (sum(b[2] for b in layout),)
    # Walk adds its leg-odometry estimate and its command to Stand's blocks.
    assert walk.observation_space.shape[0] == stand.observation_space.shape[0] + 6
    assert walk.action_space.shape == (9,) and walk.action_space.dtype == np.float32
    fast = tripod_gym.StandEnv(sim_physics_dt_secs=0.001, sim_control_decimation=10)
    assert fast.metadata["render_fps"] == 100


def test_seeding_contract() -> None:
    a, b = tripod_gym.WalkEnv(), tripod_gym.WalkEnv()
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    np.testing.assert_array_equal(oa, ob)
    actions = np.random.default_rng(0).uniform(-1, 1, (30, 9)).astype(np.float32)
    for act in actions:
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1:4] == rb[1:4]
    # Unseeded envs draw entropy: two fresh envs start from different commands.
    c, d = tripod_gym.WalkEnv(), tripod_gym.WalkEnv()
    c.reset(), d.reset()
    assert c.command != d.command


def test_config_keywords_and_file(tmp_path) -> None:
    env = tripod_gym.StandEnv(
        robot_platform_mass_kg=2.5,
        task={"max_episode_steps": 12},
        motor_preset="thesis-prototype",
        robot_mass_preset="semi-simple",
        task_weights_alive=2.0,
    )
    cfg = env.config
    assert cfg["robot"]["platform"]["mass_kg"] == 2.5
    assert cfg["task"]["max_episode_steps"] == 12
    assert cfg["task"]["weights"]["alive"] == 2.0
    path = tmp_path / "cfg.toml"
    path.write_text('[task]\nkind = "walk"\nmax_episode_steps = 7\n')
    from_file = tripod_gym.TripodEnv(config=str(path), task_max_episode_steps=9)
    assert from_file.task == "walk" and from_file.config["task"]["max_episode_steps"] == 9
    env.reset(seed=0)
    ends = [env.step(np.zeros(9, np.float32))[3] for _ in range(12)]
    assert ends == [False] * 11 + [True]  # truncation exactly at max_episode_steps


def test_every_default_field_is_a_keyword() -> None:
    from tripod_gym.config import _place, leaf_paths

    paths = leaf_paths()
    assert ("sim", "physics_dt_secs") in paths and ("robot", "platform_radius_m") in paths
    names = tripod_gym.field_names()
    assert len(set(names)) == len(names)
    for path in paths:
        placed: dict = {}
        _place("_".join(path), "sentinel", placed)
        node = placed
        for key in path[:-1]:
            assert list(node) == [key], (path, placed)
            node = node[key]
        assert node == {path[-1]: "sentinel"}, (path, placed)
    # And end to end, through the core's validation.
    cfg = tripod_gym.StandEnv(robot_platform_radius_m=0.1, robot_platform_mass_kg=2.0).config
    assert cfg["robot"]["platform_radius_m"] == 0.1 and cfg["robot"]["platform"]["mass_kg"] == 2.0


def test_pickle_round_trip() -> None:
    env = tripod_gym.WalkEnv(task_max_episode_steps=50)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.config_toml == env.config_toml
    o1, _ = env.reset(seed=5)
    o2, _ = clone.reset(seed=5)
    np.testing.assert_array_equal(o1, o2)


def test_make_vec_vector_entry_point() -> None:
    venv = gym.make_vec("tripod_gym/Walk-v0", num_envs=8, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, tripod_gym.TripodVectorEnv)
    obs, info = venv.reset(seed=0)
    assert obs.shape == (8, venv.single_observation_space.shape[0]) and obs.dtype == np.float32
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert venv.observation_space.shape == obs.shape
    obs2, rew, term, trunc, info = venv.step(venv.action_space.sample())
    assert rew.shape == (8,) and term.dtype == np.bool_ and obs2 is not obs
    assert info["_reward_alive"].all()


def test_config_file_is_partial_keywords_and_task_apply_over_it(tmp_path) -> None:
    path = tmp_path / "partial.toml"
    path.write_text("[sim]\ncontrol_decimation = 5\n")
    env = gym.make("tripod_gym/Walk-v0", config=str(path)).unwrapped
    assert env.task == "walk" and env.config["sim"]["control_decimation"] == 5
    cfg = tripod_gym.StandEnv(config=path, motor_preset="thesis-prototype").config
    assert cfg["motor"]["gear_ratio"] == 100.0  # the preset applies under the file
    weird = tmp_path / "lr=3e-4"
    weird.mkdir()
    (weird / "c.toml").write_text("[task]\nmax_episode_steps = 9\n")
    assert tripod_gym.StandEnv(config=str(weird / "c.toml")).config["task"]["max_episode_steps"] == 9
    # numpy values inside section dicts are accepted.
    assert tripod_gym.StandEnv(task={"max_episode_steps": np.int64(7)}).config["task"]["max_episode_steps"] == 7
    venv = gym.make_vec("tripod_gym/Walk-v0", num_envs=2, vectorization_mode="vector_entry_point",
                        task={"max_episode_steps": 11})
    assert venv.unwrapped.task == "walk" and venv.unwrapped.config["task"]["max_episode_steps"] == 11


def test_invalid_seeds_and_counts_raise_value_errors() -> None:
    env = tripod_gym.StandEnv()
    for bad in (-1, 2**64, 1.5, True):
        with pytest.raises(tripod_gym.SeedError):
            env.reset(seed=bad)
    vec = tripod_gym.TripodVectorEnv(2, task="stand")
    for bad in (True, 1.5, "3"):
        with pytest.raises(tripod_gym.SeedError):
            vec.reset(seed=bad)
    with pytest.raises(tripod_gym.SeedError):
        vec.reset(seed=[-1, 2])
    with pytest.raises(tripod_gym.SeedError):
        vec.reset(seed=2**64 - 1)  # env 1 would get 2**64
    for kwargs in ({"num_threads": -1}, {"num_envs": 0}):
        with pytest.raises(tripod_gym.ConfigError):
            tripod_gym.TripodVectorEnv(**{"num_envs": 2, **kwargs})


@pytest.mark.parametrize("mode", ["sync", "vector_entry_point"])
def test_make_vec_max_episode_steps_truncates_in_every_mode(mode: str) -> None:
    # gymnasium's convention (RLlib's env runners rely on it): make_vec(..., max_episode_steps=N)
    # truncates at step N, whatever the vectorisation.
    env = gym.make_vec("tripod_gym/Stand-v0", num_envs=2, vectorization_mode=mode,
                       max_episode_steps=7)
    env.reset(seed=0)
    for step in range(1, 8):
        _, _, terminated, truncated, _ = env.step(np.zeros((2, 9), np.float32))
        assert not terminated.any()
        assert truncated.all() == (step == 7), (step, truncated)
    env.close()
    # A limit above the env's own leaves the env's: both modes end at the config's 5.
    env = gym.make_vec("tripod_gym/Stand-v0", num_envs=1, vectorization_mode=mode,
                       max_episode_steps=50, task_max_episode_steps=5)
    env.reset(seed=0)
    ends = [bool(env.step(np.zeros((1, 9), np.float32))[3][0]) for _ in range(5)]
    assert ends == [False] * 4 + [True]
    env.close()
