"""Shared fixtures of the Python suite (runs against the installed tripod_gym)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import tripod_gym  # noqa: F401  (registers the env ids)

#: Settings that end episodes early on random actions: a short time limit (truncations) and
#: a strict tilt limit (terminations), so autoreset paths are exercised within ~100 steps.
EARLY_END = dict(task_max_episode_steps=25, task_max_tilt_rad=0.1)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def tripod_bin() -> Path:
    """The `tripod` binary of the cargo profile in TRIPOD_PROFILE (default release), built
    here: cargo rebuilds it if the sources changed since (a binary left from an older tree
    would test old code) and returns at once when the Rust tests have just built it."""
    root = Path(__file__).resolve().parents[2]
    profile = os.environ.get("TRIPOD_PROFILE", "release")
    subprocess.run(["cargo", "build", "--profile", profile, "-q", "--bin", "tripod"], cwd=root,
                   check=True)
    return root / "target" / profile / "tripod"
