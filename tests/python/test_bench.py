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
