"""tripod-gym: the three-legged tripod robot of the NTNU thesis (2019) as fast, vectorised,
deterministic gymnasium and stable-baselines3 environments, simulated in Rust.

``import tripod_gym`` registers ``tripod_gym/Stand-v0``, ``tripod_gym/Walk-v0`` and
``tripod_gym/LiftLeg-v0`` for ``gymnasium.make`` (a :class:`TripodEnv`) and
``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` (a native
:class:`TripodVectorEnv`). The SB3 ``VecEnv`` is :class:`tripod_gym.sb3.TripodVecEnv`.
"""

from __future__ import annotations

import os as _os
import sys as _sys

import gymnasium as gym

# MuJoCo (the renderer, tripod_gym.render) picks its OpenGL platform when first imported:
# headless on Linux, that must be EGL, so say so before anything imports it. An explicit MUJOCO_GL or
# a display wins.
if _sys.platform.startswith("linux") and not (
        _os.environ.get("MUJOCO_GL") or _os.environ.get("DISPLAY")
        or _os.environ.get("WAYLAND_DISPLAY")):
    _os.environ["MUJOCO_GL"] = "egl"

from . import _native
from .config import TASKS, build_config, default_config, env_id, field_names
from . import envs, vector
from .envs import LiftLegEnv, StandEnv, TripodEnv, WalkEnv
from . import errors as _errors
from .errors import *  # noqa: F403 (every error class, listed in errors.__all__)
from . import policies
from .vector import TripodVectorEnv

__version__: str = _native.__version__



def _camel(task: str) -> str:
    return "".join(part.capitalize() for part in task.split("-"))


#: Registered ids and their task, derived from the Rust task list (``lift-leg`` is
#: ``tripod_gym/LiftLeg-v0``, made by ``LiftLegEnv`` and ``make_lift_leg``).
ENV_IDS = {env_id(task): task for task in TASKS}

_CLASSES = {task: f"{_camel(task)}Env" for task in TASKS}
_VECTOR = {task: "make_" + task.replace("-", "_") for task in TASKS}


def default_config_toml() -> str:
    """The full default config, every field, as TOML."""
    return str(_native.default_config_toml())


def register_envs() -> None:
    """Registers the env ids with gymnasium (done on import; idempotent)."""
    for env_id, task in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        # A task with a named class and vector entry point uses them; any other task of the
        # Rust registry gets the generic ones, so a new task needs no Python change.
        named = hasattr(envs, _CLASSES[task]) and hasattr(vector, _VECTOR[task])
        gym.register(
            id=env_id,
            entry_point=f"tripod_gym.envs:{_CLASSES[task] if named else 'TripodEnv'}",
            vector_entry_point=f"tripod_gym.vector:{_VECTOR[task] if named else 'TripodVectorEnv'}",
            kwargs={} if named else {"task": task},
            # The env truncates itself at task.max_episode_steps, so no TimeLimit wrapper (the
            # env's `spec.max_episode_steps` reports its limit); gymnasium.make(...,
            # max_episode_steps=N) still adds one, and recordings keep the episodes it cuts.
            max_episode_steps=None,
            disable_env_checker=False,
        )


register_envs()

__all__ = [
    "ENV_IDS",
    "TripodEnv",
    "StandEnv",
    "WalkEnv",
    "LiftLegEnv",
    "TripodVectorEnv",
    "build_config",
    "default_config",
    "default_config_toml",
    "field_names",
    "register_envs",
    "policies",
    *_errors.__all__,
]
