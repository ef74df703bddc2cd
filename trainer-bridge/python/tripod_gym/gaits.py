"""Scripted gaits (``tripod_env::gait``): the thesis's motions as controllers that stand in
for a policy, the baseline a learned gait has to beat.

:class:`ShiftAndLift` moves the platform part of the way towards the support line of two
stance legs, then swings the third leg forward (repositioning type A of the thesis's
fig. 3.10), one leg after the other (a, b, c, a, c, b). Open loop, in position mode.
Measured with the defaults on the default robot: about 0.48 m in 10 s (planned 0.041 m/s)
with ~0.09 m of sideways drift and no falls, on both physics engines (they agree within
1.3%).

Example::

    from tripod_gym import TripodEnv
    from tripod_gym.gaits import ShiftAndLift

    env = TripodEnv(task="walk")
    gait = ShiftAndLift(env.config_toml)
    obs, info = env.reset(seed=0)
    gait.reset()
    for _ in range(500):
        obs, reward, terminated, truncated, info = env.step(gait.act())
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _native

__all__ = ["GAITS", "ShiftAndLift", "make_gait"]


class ShiftAndLift:
    """The shift-and-lift walking gait for envs of `config_toml` (one instance per env).
    Keyword arguments override its parameters: ``step_length_m`` (0.06), ``lift_height_m``
    (0.03), ``shift_fraction`` (0.5), ``shift_secs`` (0.3), ``swing_secs`` (0.16),
    ``lower_m`` (0.03), ``settle_secs`` (0.5), ``heading_rad`` (0)."""

    def __init__(self, config_toml: str, **params: Any) -> None:
        gait_toml = "\n".join(f"{k} = {float(v)!r}" for k, v in params.items()) or None
        self._native = _native.NativeShiftAndLift(config_toml, gait_toml)

    def reset(self) -> None:
        """Restart the plan (call whenever the env resets)."""
        self._native.reset()

    def act(self, obs: Any = None) -> NDArray[np.float32]:
        """The next action; `obs` is accepted (the gait is open loop) so the gait can stand
        in for a policy ``obs -> action``."""
        return self._native.act()

    @property
    def planned_speed_m_per_s(self) -> float:
        """Planned walking speed once under way, m/s."""
        return float(self._native.planned_speed_m_per_s)


GAITS = {"shift-and-lift": ShiftAndLift}
"""The scripted gaits by the name the command lines take (``--policy shift-and-lift``)."""


def make_gait(name: str, config_toml: str, **params: Any) -> ShiftAndLift:
    """A scripted gait by name."""
    try:
        return GAITS[name](config_toml, **params)
    except KeyError:
        raise ValueError(f"unknown gait {name!r}: one of {sorted(GAITS)}") from None
