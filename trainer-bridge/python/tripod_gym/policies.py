"""Policies for tripod_gym envs, run in Rust (``tripod-policies``): the same code the
``tripod`` binary and the robot run.

A spec names the policy, as on every command line: ``zero`` (hold the nominal pose),
``random`` / ``random:SEED`` (uniform actions; env ``i`` of a batch draws from stream ``i``),
a scripted gait (``shift-and-lift``, ``kick-and-swing``, see :mod:`tripod_gym.gaits`), or a
learned policy: an ONNX file written by ``python -m tripod_gym export`` or a run folder that
holds one (``RUN/policy.onnx``).

A policy file carries its control contract (task, observation layout, action map, joint
order, control period) and the env config it was trained with. Loading it for another env
raises :class:`~tripod_gym.errors.PolicyMismatchError` naming the field that differs; a
corrupt or truncated file raises :class:`~tripod_gym.errors.PolicyFileError`.

Example::

    from tripod_gym import TripodVectorEnv, policies

    policy = policies.load("runs/main-.../policy.onnx", num_envs=16)
    venv = TripodVectorEnv(16, config=policy.config_toml)
    obs, _ = venv.reset(seed=0)
    for _ in range(500):
        obs, reward, terminated, truncated, info = venv.step(policy.act(obs))
        # (stateless: no reset needed; a gait's policy.reset(i) when env i resets)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _native

__all__ = ["NAMES", "Policy", "load"]

#: The named specs (a policy file or a run folder are the others).
NAMES: list[str] = list(_native.policy_names())


class Policy:
    """A policy for ``num_envs`` envs, made by :func:`load`."""

    def __init__(self, native: _native.NativePolicy) -> None:
        self._native = native

    def act(self, obs: NDArray[Any]) -> NDArray[np.float32]:
        """Actions for observations: ``(num_envs, obs_dim)`` gives ``(num_envs, 9)``; a single
        observation ``(obs_dim,)`` (batch of one) gives ``(9,)``."""
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim == 1:
            return self._native.act(x[None, :])[0]
        return self._native.act(x)

    def reset(self, env: int | None = None) -> None:
        """Env ``env`` (every env without one) started a new episode (the gaits restart their
        plan; the others hold no episode state)."""
        self._native.reset(env)

    @property
    def name(self) -> str:
        """The label recordings carry (``zero``, ``random:0``, a gait, the file's path)."""
        return self._native.name

    @property
    def num_envs(self) -> int:
        return self._native.num_envs

    @property
    def observation_dim(self) -> int:
        return self._native.observation_dim

    @property
    def config_toml(self) -> str:
        """The env config this policy drives (a learned policy's own unless one was given)."""
        return self._native.config_toml

    @property
    def contract(self) -> dict[str, Any]:
        """Task, observation layout, action map, joint names and control period."""
        return self._native.contract

    @property
    def metadata(self) -> dict[str, str] | None:
        """A learned policy's file metadata, else None."""
        m = self._native.metadata
        return None if m is None else dict(m)

    def __repr__(self) -> str:
        return f"Policy({self.name!r}, num_envs={self.num_envs})"


def load(spec: str | Path, *, config: str | None = None, env: Any = None, num_envs: int = 1,
         seed: int = 0) -> Policy:
    """The policy ``spec`` for ``num_envs`` envs of ``config`` (TOML text) or of ``env`` (any
    tripod_gym env: its ``config_toml``); by default a learned policy's own config, else the
    defaults. ``seed`` seeds ``random`` given without one."""
    if config is None and env is not None:
        config = getattr(env, "config_toml", None) or getattr(env.unwrapped, "config_toml")
    return Policy(_native.NativePolicy(str(spec), config, int(num_envs), int(seed)))
