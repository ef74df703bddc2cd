"""The native vector env against gymnasium's own SyncVectorEnv over the single env, step for
step, in every autoreset mode, on a seeded run with early terminations and truncations."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import tripod_gym
from conftest import EARLY_END

NUM_ENVS = 4
STEPS = 80


def _pair(mode: AutoresetMode):
    native = tripod_gym.TripodVectorEnv(
        NUM_ENVS, task="walk", autoreset_mode=mode, num_threads=2, **EARLY_END
    )
    sync = SyncVectorEnv(
        [lambda: tripod_gym.WalkEnv(**EARLY_END) for _ in range(NUM_ENVS)], autoreset_mode=mode
    )
    return native, sync


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP,
                                  AutoresetMode.DISABLED])
def test_matches_sync_vector_env(mode: AutoresetMode) -> None:
    native, sync = _pair(mode)
    assert native.metadata["autoreset_mode"] == mode
    rng = np.random.default_rng(99)
    on, info_n = native.reset(seed=11)
    os_, info_s = sync.reset(seed=11)
    np.testing.assert_array_equal(on, os_)
    assert data_equivalence(info_n, info_s)
    ends = terminations = 0
    for t in range(STEPS):
        actions = rng.uniform(-1, 1, (NUM_ENVS, 9)).astype(np.float32)
        rn = native.step(actions)
        rs = sync.step(actions)
        for k, (a, b) in enumerate(zip(rn, rs)):
            assert data_equivalence(a, b, exact=True), f"step {t}, output {k}"
        done = rn[2] | rn[3]
        ends += int(done.sum())
        terminations += int(rn[2].sum())
        if mode == AutoresetMode.DISABLED and done.any():
            on, info_n = native.reset(options={"reset_mask": done.copy()})
            os_, info_s = sync.reset(options={"reset_mask": done.copy()})
            np.testing.assert_array_equal(on, os_)
            assert data_equivalence(info_n, info_s)
    # The run must actually have exercised both kinds of episode end.
    assert terminations > 0 and ends > terminations


def test_disabled_mode_refuses_to_step_an_ended_env() -> None:
    native = tripod_gym.TripodVectorEnv(2, task="stand", autoreset_mode="Disabled",
                                        task_max_episode_steps=2)
    native.reset(seed=0)
    zeros = np.zeros((2, 9), np.float32)
    native.step(zeros)
    _, _, _, trunc, _ = native.step(zeros)
    assert trunc.all()
    with pytest.raises(tripod_gym.ResetNeeded):
        native.step(zeros)
    native.reset(options={"reset_mask": np.array([True, True])})
    native.step(zeros)


def test_thread_count_does_not_change_results() -> None:
    out = []
    for threads in (1, 2):
        env = tripod_gym.TripodVectorEnv(6, task="walk", num_threads=threads, **EARLY_END)
        obs, _ = env.reset(seed=5)
        rng = np.random.default_rng(0)
        trace = [obs]
        for _ in range(40):
            o, r, te, tr, _ = env.step(rng.uniform(-1, 1, (6, 9)).astype(np.float32))
            trace += [o, r, te, tr]
        out.append(trace)
    for a, b in zip(*out):
        np.testing.assert_array_equal(a, b)


def test_seed_lists_with_none_match_sync_vector_env() -> None:
    """`None` entries continue that env's generator, as in SyncVectorEnv."""
    native, sync = _pair(AutoresetMode.NEXT_STEP)
    native.reset(seed=0)
    sync.reset(seed=0)
    actions = np.random.default_rng(1).uniform(-1, 1, (NUM_ENVS, 9)).astype(np.float32)
    native.step(actions)
    sync.step(actions)
    seeds = [5, None, 7, None]
    on, info_n = native.reset(seed=seeds)
    os_, info_s = sync.reset(seed=seeds)
    np.testing.assert_array_equal(on, os_)
    assert data_equivalence(info_n, info_s)
    for _ in range(5):
        a = native.step(actions)
        b = sync.step(actions)
        for x, y in zip(a, b):
            assert data_equivalence(x, y, exact=True)
