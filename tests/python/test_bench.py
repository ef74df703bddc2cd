"""``python -m tripod_gym bench``'s workloads: every API steps the same action batches."""

from __future__ import annotations

import numpy as np
import pytest

from tripod_gym import _native
from tripod_gym.bench import bench, workload_actions
from tripod_gym.config import build_config


def test_workloads_are_what_they_say() -> None:
    hold = workload_actions("hold", 4)
    assert hold.shape == (1, 4, 9) and not hold.any()
    explore = workload_actions("exploratory", 4)
    assert explore.shape == (64, 4, 9) and explore.dtype == np.float32
    assert np.abs(explore).max() <= 0.5 and not np.array_equal(explore[0], explore[1])
    np.testing.assert_array_equal(explore, workload_actions("exploratory", 4))  # seeded
    with pytest.raises(ValueError, match="exploratory"):
        workload_actions("wild", 4)


def test_the_rust_batch_and_the_apis_time_the_exploratory_workload() -> None:
    rows = bench("walk", [2], seconds=0.01, repeats=1, threads=1, with_sync=True,
                 workload="exploratory")
    assert rows[0]["rust_batch"] > 0 and rows[0]["gymnasium_vector_env"] > 0
    assert rows[0]["sync_vector_env"] > 0
    # The Rust batch takes the cycle of batches (a wrong shape is a typed error).
    cfg = build_config("walk")
    assert _native.bench_batch(cfg, workload_actions("exploratory", 2), 5, 1) > 0
    with pytest.raises(TypeError):
        _native.bench_batch(cfg, np.zeros((2, 9), np.float32), 5, 1)


def test_the_walk_workload_replays_a_walk() -> None:
    """The recorded gait, replayed open loop from the same reset, walks as the gait does in
    closed loop: feet leave the ground and the body moves forward."""
    from tripod_gym.vector import TripodVectorEnv

    cfg = build_config("walk", task_command_forward_m_per_s=[0.1, 0.1])
    walk = workload_actions("walk", 3, cfg)
    assert walk.shape == (1000, 3, 9) and walk.dtype == np.float32
    assert not np.array_equal(walk[100], walk[110])
    venv = TripodVectorEnv(3, config=cfg, num_threads=1)
    venv.reset(seed=0)
    x0 = None
    lifted = np.zeros(3, bool)
    contact = dict((n, o) for n, o, _, _ in _native.observation_layout("walk"))["foot_contact"]
    for k in range(250):
        obs, _, terminated, _, info = venv.step(walk[k])
        x0 = info["base_x"].copy() if x0 is None else x0
        lifted |= (obs[:, contact:contact + 3] < 0.5).any(axis=1)
        assert not terminated.any()
    assert lifted.all()
    assert (info["base_x"] - x0 > 0.1).all()  # 5 s of walking (the gait walks ~0.03-0.07 m/s)
    # The closed-loop gait from the same reset is where the replay is, bit for bit.
    from tripod_gym import policies

    gait = policies.load("shift-and-lift", config=cfg, num_envs=3)
    closed = TripodVectorEnv(3, config=cfg, num_threads=1)
    obs, _ = closed.reset(seed=0)
    for _ in range(250):
        obs, _, _, _, closed_info = closed.step(gait.act(obs))
    np.testing.assert_array_equal(closed_info["base_x"], info["base_x"])
