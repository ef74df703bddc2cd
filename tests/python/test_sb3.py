"""stable-baselines3 integration: TripodVecEnv semantics, wrappers, subprocesses, pickling."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.evaluation import evaluate_policy  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import (  # noqa: E402
    DummyVecEnv,
    SubprocVecEnv,
    VecMonitor,
    VecNormalize,
)

import tripod_gym  # noqa: E402
from conftest import EARLY_END  # noqa: E402
from tripod_gym.sb3 import TripodVecEnv  # noqa: E402


def test_matches_dummy_vec_env_step_for_step() -> None:
    """Same seeds and actions: identical obs, rewards, dones, terminal observations and
    TimeLimit.truncated flags as SB3's own DummyVecEnv over the single env."""
    native = TripodVecEnv(3, task="walk", **EARLY_END)
    dummy = DummyVecEnv([lambda: tripod_gym.WalkEnv(**EARLY_END) for _ in range(3)])
    native.seed(21)
    dummy.seed(21)
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(3)
    truncs = terms = 0
    for _ in range(70):
        actions = rng.uniform(-1, 1, (3, 9)).astype(np.float32)
        on, rn, dn, infos_n = native.step(actions)
        od, rd, dd, infos_d = dummy.step(actions)
        np.testing.assert_array_equal(on, od)
        np.testing.assert_array_equal(rn, rd)
        np.testing.assert_array_equal(dn, dd)
        for i_n, i_d in zip(infos_n, infos_d):  # every step, not only at episode ends
            assert i_n["TimeLimit.truncated"] == i_d["TimeLimit.truncated"]
        for i in np.flatnonzero(dn):
            np.testing.assert_array_equal(
                infos_n[i]["terminal_observation"], infos_d[i]["terminal_observation"]
            )
            assert infos_n[i]["TimeLimit.truncated"] == infos_d[i]["TimeLimit.truncated"]
            truncs += infos_n[i]["TimeLimit.truncated"]
            terms += not infos_n[i]["TimeLimit.truncated"]
    assert truncs > 0 and terms > 0


def test_vec_env_methods() -> None:
    env = TripodVecEnv(4, task="stand")
    assert env.get_attr("render_mode") == [None] * 4
    assert env.get_attr("task", indices=[1, 2]) == ["stand", "stand"]
    env.set_attr("note", "x", indices=2)
    assert env.get_attr("note", indices=[2]) == ["x"]
    with pytest.raises(AttributeError):
        env.get_attr("note", indices=[0])
    assert env.env_method("get_wrapper_attr", "task", indices=0) == ["stand"]
    assert env.env_is_wrapped(Monitor) == [False] * 4
    assert env.seed(5) == [5, 6, 7, 8]
    a = env.reset()
    env.seed(5)
    np.testing.assert_array_equal(env.reset(), a)
    env.set_options({"unknown": 1})
    with pytest.raises(tripod_gym.TripodError):
        env.reset()
    full = TripodVecEnv(2, task="stand", full_info=True)
    full.reset()
    _, rew, _, infos = full.step(np.zeros((2, 9), np.float32))
    total = np.float32(0)
    for t in full.reward_terms:
        total = np.float32(total + np.float32(infos[0][f"reward_{t}"]))
    assert total == rew[0]


def test_wrappers_and_evaluate_policy() -> None:
    venv = VecNormalize(VecMonitor(TripodVecEnv(4, task="stand", task_max_episode_steps=20)))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0,
                device="cpu")
    model.learn(64)
    venv.training = False
    returns, lengths = evaluate_policy(model, venv, n_eval_episodes=4, warn=False,
                                       return_episode_rewards=True)
    # VecMonitor reports the env's own (unnormalised) returns of whole 20-step episodes: at
    # most the alive bonus per step (every other term is a penalty), and well above the
    # return of an episode that fell at once.
    assert lengths == [20] * 4
    assert all(15.0 < r <= 20.0 for r in returns), returns


@pytest.mark.parametrize("start_method", ["fork", "forkserver"])
def test_subproc_vec_env(start_method: str) -> None:
    # Exercise the native module in the parent first: a forked child must not inherit a dead
    # worker pool or lock.
    parent = TripodVecEnv(2, task="stand")
    parent.reset()
    parent.step(np.zeros((2, 9), np.float32))
    fns = [lambda: tripod_gym.StandEnv(task_max_episode_steps=10) for _ in range(2)]
    sub = SubprocVecEnv(fns, start_method=start_method)
    try:
        sub.seed(0)
        obs = sub.reset()
        for _ in range(12):
            obs, rew, done, infos = sub.step(np.zeros((2, 9), np.float32))
        assert obs.shape == (2, parent.observation_space.shape[0]) and done.shape == (2,)
        assert sub.get_attr("task") == ["stand", "stand"]
    finally:
        sub.close()


def test_native_vec_env_works_in_forked_child() -> None:
    import multiprocessing as mp

    env = tripod_gym.TripodVectorEnv(4, task="stand", num_threads=2)
    env.reset(seed=0)
    expected = env.step(np.zeros((4, 9), np.float32))[0]
    env.reset(seed=0)

    def child(q):  # the rayon pool of the parent does not exist in the child
        q.put(env.step(np.zeros((4, 9), np.float32))[0])

    ctx = mp.get_context("fork")
    q = ctx.Queue()
    p = ctx.Process(target=child, args=(q,))
    p.start()
    got = q.get(timeout=60)
    p.join(timeout=60)
    assert p.exitcode == 0
    np.testing.assert_array_equal(got, expected)


def test_pickling_envs() -> None:
    for env in (TripodVecEnv(2, task="walk"), tripod_gym.TripodVectorEnv(2, task="walk"),
                tripod_gym.LiftLegEnv()):
        clone = pickle.loads(pickle.dumps(env))
        assert clone.config_toml == env.config_toml
        # The clone is a working env that behaves as the original from the same seed.
        n = getattr(env, "num_envs", None)
        act = np.full((n, 9) if n else 9, 0.2, np.float32)
        if isinstance(env, TripodVecEnv):
            env.seed(3)
            clone.seed(3)
            np.testing.assert_array_equal(env.reset(), clone.reset())
            a, b = env.step(act), clone.step(act)
        else:
            np.testing.assert_array_equal(env.reset(seed=3)[0], clone.reset(seed=3)[0])
            a, b = env.step(act), clone.step(act)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
