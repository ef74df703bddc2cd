"""Privileged observations for the critic only (an asymmetric actor-critic).

Walk's reward scores the velocity and yaw rate low-passed over ``task.tracking_window_secs``
(:mod:`tripod_gym.envs`, "Walk"), a state the policy's observation does not hold: the robot
measures no body velocity, and the observation stays what it measures. A critic that sees
only that observation has to guess the filter's state, and its value errors become noise
in PPO's advantages. :class:`CriticObs` appends what the simulation knows to the
observation, for training only: the filtered velocity and yaw rate the tracking terms score,
the instantaneous ones, and the base height (``CRITIC_BLOCKS``). :class:`MirrorPolicy
<tripod_gym.symmetry.MirrorPolicy>` sees the extra entries in its value function alone (the
actor's inputs there are zeroed), and the exporter drops them, so the policy file, and the
robot, take the measured observation (legged_gym, Isaac Lab's ``critic`` observation group,
walk-these-ways do the same).

The filter is re-run here from the step diagnostics (heading-frame ``forward_velocity``,
``lateral_velocity`` and ``yaw_rate``), with the task's gain ``1 - exp(-dt / tau)``, from 0
at every reset, as ``Walk::advance`` does in Rust.
"""

from __future__ import annotations

import math
import tomllib
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from .envs import INFO_FIELDS, control_dt
from .errors import ConfigError

__all__ = ["CRITIC_BLOCKS", "CRITIC_DIM", "CriticObs"]

#: The critic's extra blocks, after the observation: name, size, unit.
CRITIC_BLOCKS = (
    ("filtered_velocity", 3, "m/s, m/s, rad/s (heading frame: forward, lateral, yaw rate)"),
    ("base_velocity", 3, "m/s, m/s, rad/s (heading frame: forward, lateral, yaw rate)"),
    ("base_height", 1, "m"),
)
#: Entries the critic sees beyond the observation.
CRITIC_DIM = sum(size for _, size, _ in CRITIC_BLOCKS)

_NAMES = [name for name, _ in INFO_FIELDS]
#: The diagnostics the blocks come from: velocity and yaw rate, then height.
_FIELDS = ("forward_velocity", "lateral_velocity", "yaw_rate", "base_height")
_COLUMNS = [_NAMES.index(n) for n in _FIELDS]


def _native_of(venv: VecEnv) -> Any:
    """The :class:`tripod_gym.sb3.TripodVecEnv` under `venv`'s wrappers, or None."""
    from .sb3 import TripodVecEnv

    env: Any = venv
    while not isinstance(env, TripodVecEnv):
        if not hasattr(env, "venv"):
            return None
        env = env.venv
    return env


class CriticObs(VecEnvWrapper):
    """Appends ``CRITIC_BLOCKS`` to the observations (terminal observations included) of a
    :class:`tripod_gym.sb3.TripodVecEnv`, whose diagnostics it reads directly, or of any
    SB3 VecEnv of :class:`tripod_gym.TripodEnv` (rl-zoo3's ``DummyVecEnv``), whose infos
    carry them. rl-zoo3's ``vec_env_wrapper`` (applied under VecNormalize)."""

    def __init__(self, venv: VecEnv) -> None:
        (obs_dim,) = tuple(venv.observation_space.shape or ())
        low = np.full(obs_dim + CRITIC_DIM, -np.inf, np.float32)
        space: gym.spaces.Box[np.float32] = gym.spaces.Box(low, -low, dtype=np.float32)
        super().__init__(venv, observation_space=space)
        self.native = _native_of(venv)
        try:
            config = tomllib.loads(venv.get_attr("config_toml", [0])[0])
        except AttributeError:
            raise ConfigError("CriticObs wraps a VecEnv of tripod envs (TripodVecEnv, or "
                              "TripodEnvs in an SB3 VecEnv)", field="vec_env_wrapper") from None
        tau = float(config["task"]["tracking_window_secs"])
        self.gain = 1.0 - math.exp(-control_dt(config) / tau) if tau > 0 else 1.0
        self.filtered = np.zeros((venv.num_envs, 3))

    @staticmethod
    def _row(info: dict[str, Any]) -> list[float]:
        try:
            return [float(info[n]) for n in _FIELDS]
        except KeyError:
            raise ConfigError(f"CriticObs: an info without {list(_FIELDS)} (not a TripodEnv's)",
                              field="vec_env_wrapper") from None

    def _append(self, obs: NDArray[Any], rows: NDArray[np.float64]) -> NDArray[np.float32]:
        return np.concatenate([obs, self.filtered, rows], axis=1).astype(np.float32)

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        self.filtered[:] = 0.0
        rows = (np.array([self._row(i) for i in self.venv.reset_infos]) if self.native is None
                else self.native.last_info[:, _COLUMNS])
        return self._append(np.asarray(obs), rows)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        ended = np.asarray(dones, bool)
        if self.native is None:
            # SB3's convention: an ended env's info is its terminal step's; its reset's is
            # in reset_infos.
            stepped = np.array([self._row(i) for i in infos])
            now = stepped.copy()
            for i in np.flatnonzero(ended):
                now[i] = self._row(self.venv.reset_infos[i])
        else:
            diag, final = self.native.last_info, self.native.last_final_info
            now = diag[:, _COLUMNS]  # an ended env's is its reset's: the terminal step is final
            stepped = now if final is None else np.where(ended[:, None], final[:, _COLUMNS], now)
        self.filtered += self.gain * (stepped[:, :3] - self.filtered)
        for i in np.flatnonzero(ended):
            term = np.concatenate([self.filtered[i], stepped[i]]).astype(np.float32)
            infos[i]["terminal_observation"] = np.concatenate([infos[i]["terminal_observation"], term])
        self.filtered[ended] = 0.0
        return self._append(np.asarray(obs), now), rewards, dones, infos
