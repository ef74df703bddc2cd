"""Scripted gaits (``tripod_policies::gait``): the thesis's motions as controllers that stand in
for a policy, the baseline a learned gait has to beat.

Both move one leg at a time (a, b, c, then a, c, b), plan every foot target by closed-form
inverse kinematics, and run open loop in position mode; with ``follow_command`` (the
default) they read the walk task's velocity command from the observation at each cycle's
start and step to track it, up to ``max_step_length_m`` (0.08 m) and ``max_turn_step_rad``
(0.3 rad) per cycle. Every swing is classified as one of the thesis's repositioning types
A-D (fig. 3.10; see ``tripod_policies::gait``): straight ahead is A, C, B; backwards D, B, C;
turning left B, B, B.

:class:`ShiftAndLift` moves the platform half way towards the two stance legs' support line,
then swings the third leg in 0.16 s (repositioning before a fall). :class:`KickAndSwing`
shifts less (0.3 of the way) and makes up for it with a kick: the swing leg extends for
0.12 s, rolling the robot towards the support line at the angular velocity the two-leg
pendulum (``tripod_gym.analysis``) says brings it back to its stance angle after the 0.25 s
swing.

Measured on the default robot with a fixed step, 10 s, seeds 0-2 (``tests/tests/gaits.rs``):

============== ============ ============= ========== ========= ======
gait           reduced (m)  rapier (m)    sideways   peak tilt falls
============== ============ ============= ========== ========= ======
shift-and-lift 0.53         0.52          0.09 m     0.14 rad  0
kick-and-swing 0.32         0.35          0.05 m     0.09 rad  0
============== ============ ============= ========== ========= ======

Example::

    from tripod_gym import TripodEnv
    from tripod_gym.gaits import KickAndSwing

    env = TripodEnv(task="walk")
    gait = KickAndSwing(env.config_toml)
    obs, info = env.reset(seed=0)
    gait.reset()
    for _ in range(500):
        obs, reward, terminated, truncated, info = env.step(gait.act(obs))
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _native
from .errors import ConfigError

__all__ = ["GAITS", "KickAndSwing", "ScriptedGait", "ShiftAndLift", "gait_trial", "make_gait"]


def _toml_value(name: str, v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string is a JSON string
    if isinstance(v, (int, float, np.integer, np.floating)):
        return repr(float(v))
    raise ConfigError(f"gait parameter {name} = {v!r}: expected a number, a bool or a string")


class ScriptedGait:
    """A scripted gait for envs of `config_toml` (one instance per env). Keyword arguments
    override its parameters (``GaitConfig`` fields: ``step_length_m``, ``heading_rad``,
    ``turn_step_rad``, ``follow_command``, ``max_step_length_m``, ``max_turn_step_rad``,
    ``lift_height_m``, ``shift_fraction``, ``shift_secs``, ``kick_secs``, ``swing_secs``,
    ``lower_m``, ``settle_secs``) over the gait's defaults."""

    kind = "shift-and-lift"

    def __init__(self, config_toml: str, **params: Any) -> None:
        gait_toml = "\n".join(f"{k} = {_toml_value(k, v)}" for k, v in params.items()) or None
        self._native = _native.NativeGait(config_toml, self.kind, gait_toml)

    def reset(self) -> None:
        """Restart the plan (call whenever the env resets)."""
        self._native.reset()

    def act(self, obs: Any = None) -> NDArray[np.float32]:
        """The next action. `obs`, the env's observation, gives the walk command (without it,
        the configured step); the gait does not otherwise read it (open loop)."""
        if obs is None:
            return self._native.act(None)
        return self._native.act(np.ascontiguousarray(obs, dtype=np.float32).reshape(-1))

    @property
    def config_toml(self) -> str:
        """Every parameter, as TOML."""
        return self._native.config_toml

    @property
    def planned_speed_m_per_s(self) -> float:
        """Planned walking speed once under way with the configured step, m/s."""
        return float(self._native.planned_speed_m_per_s)

    @property
    def state(self) -> tuple[int, str]:
        """``(leg, phase)``: the leg that swings next (or now), and ``lower``, ``shift``,
        ``kick`` or ``swing``."""
        return self._native.state

    @property
    def repositioning_counts(self) -> dict[str, int]:
        """Swings since the reset by repositioning type (``A``-``D``)."""
        return dict(self._native.repositioning_counts)

    @property
    def planned_kick_rates_rad_per_s(self) -> list[float] | None:
        """Each leg's planned angular velocity about the support line at lift-off (rad/s,
        negative: towards it), or None without a kick."""
        return self._native.planned_kick_rates_rad_per_s


class ShiftAndLift(ScriptedGait):
    """Shift the platform towards the support line, then lift and swing (defaults:
    ``shift_fraction`` 0.5, ``shift_secs`` 0.3, ``swing_secs`` 0.16, ``step_length_m``
    0.06, no kick)."""

    kind = "shift-and-lift"


class KickAndSwing(ScriptedGait):
    """Kick off with the swing leg, swing it during the two-leg stance's rise and fall
    (defaults: ``shift_fraction`` 0.3, ``shift_secs`` 0.25, ``kick_secs`` 0.12,
    ``swing_secs`` 0.25, ``step_length_m`` 0.08)."""

    kind = "kick-and-swing"


GAITS: dict[str, type[ScriptedGait]] = {"shift-and-lift": ShiftAndLift, "kick-and-swing": KickAndSwing}
"""The scripted gaits by the name the command lines take (``--policy kick-and-swing``)."""


def make_gait(name: str, config_toml: str, **params: Any) -> ScriptedGait:
    """A scripted gait by name."""
    try:
        cls = GAITS[name]
    except KeyError:
        raise ValueError(f"unknown gait {name!r}: one of {sorted(GAITS)}") from None
    return cls(config_toml, **params)


def gait_trial(name: str, seconds: float = 10.0, seed: int = 0, backend: str = "reduced",
               gait: dict[str, Any] | None = None, **config: Any) -> dict[str, Any]:
    """Runs gait `name` for `seconds` in a walk env built from `config` (``TripodEnv``
    keyword arguments, e.g. ``robot_platform_mass_kg=2.0``) with a fixed step (no command
    following unless `gait` says so), and reports how it went: ``distance_m`` (horizontal
    displacement), ``forward_m``, ``speed_m_per_s``, ``planned_speed_m_per_s``,
    ``max_tilt_rad``, ``fell`` (the episode terminated: tilt limit or body on the ground) and
    ``seconds`` simulated."""
    from .envs import TripodEnv

    env = TripodEnv(task="walk", sim_backend=backend, task_max_episode_steps=10**9, **config)
    g = make_gait(name, env.config_toml, **{"follow_command": False, **(gait or {})})
    obs, info = env.reset(seed=seed)
    g.reset()
    dt = 1.0 / float(env.metadata["render_fps"])
    steps = int(round(seconds / dt))
    max_tilt, fell, t = 0.0, False, 0.0
    for k in range(steps):
        obs, reward, terminated, truncated, info = env.step(g.act(obs))
        max_tilt = max(max_tilt, float(info["tilt"]))
        t = (k + 1) * dt
        if terminated or truncated:
            fell = bool(terminated)
            break
    x, y = float(info["base_x"]), float(info["base_y"])
    return {"gait": name, "distance_m": float(np.hypot(x, y)), "forward_m": x,
            "speed_m_per_s": float(np.hypot(x, y)) / t if t > 0 else 0.0,
            "planned_speed_m_per_s": g.planned_speed_m_per_s, "max_tilt_rad": max_tilt,
            "fell": fell, "seconds": t}
