"""Exploration noise schedules for PPO's Gaussian policy, as rl-zoo3 callbacks (the
hyperparameter files' ``callback`` entry).

Why: PPO learns the mean action under its own exploration noise, and the deterministic
policy that is evaluated, exported and deployed drops that noise. For Walk the difference
can be a speed bias: one run (std 0.30-0.38 at the end) walked +0.002 m/s off the command
with its noise and +0.015 m/s without it, over the same 16 held-out episodes (README
"Learned gaits"). Narrowing the noise towards the end of training lets the mean action
settle where the noise-free policy runs (`NoiseCeiling`). `NoiseFloor` keeps the noise from
narrowing below a given std. Both measured, neither in the main job's hyperparameters.
"""

from __future__ import annotations

import math
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from .errors import ConfigError

__all__ = ["NoiseCeiling", "NoiseFloor"]


def _positive_std(owner: str, name: str, value: Any) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{owner} {name} {value!r}: a number > 0", field="callback")
    return float(value)


def _action_log_std(owner: str, model: Any) -> Any:
    """The policy's state-independent action log-std, or a typed error where it has none."""
    if getattr(model, "use_sde", False):
        raise ConfigError(f"{owner}: gSDE's log_std is the std of its noise weights, not of the "
                          "action; use it without use_sde", field="callback")
    log_std = getattr(model.policy, "log_std", None)
    if log_std is None:
        raise ConfigError(f"{owner}: the policy has no state-independent log_std (PPO's "
                          "Gaussian policy without use_sde)", field="callback")
    return log_std


class NoiseCeiling(BaseCallback):  # type: ignore[misc]
    """Caps the policy's state-independent action std (SB3's ``log_std``, per action) by a
    ceiling that falls linearly with training progress, from the largest std at the start of
    training to `final_std` at the end of the budget. Below the ceiling the std stays learned.
    Applied before each rollout, so each rollout and its update share one distribution."""

    def __init__(self, final_std: float, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.final_std = _positive_std("NoiseCeiling", "final_std", final_std)
        self.start_std = math.nan

    def ceiling(self, progress: float) -> float:
        """The std ceiling at `progress` (0 to 1) of the budget."""
        p = min(max(progress, 0.0), 1.0)
        return self.start_std + (self.final_std - self.start_std) * p

    def _on_training_start(self) -> None:
        log_std = _action_log_std("NoiseCeiling", self.model)
        self.start_std = max(self.final_std, float(log_std.detach().max().exp()))

    def _on_rollout_start(self) -> None:
        total = max(1, int(self.model._total_timesteps))
        cap = self.ceiling(self.model.num_timesteps / total)
        _action_log_std("NoiseCeiling", self.model).data.clamp_(max=math.log(cap))
        self.logger.record("train/noise_ceiling_std", cap)

    def _on_step(self) -> bool:
        return True


class NoiseFloor(BaseCallback):  # type: ignore[misc]
    """Holds the policy's state-independent action std (SB3's ``log_std``, per action) at or
    above `min_std`; above it the std stays learned. Applied before each rollout, as
    `NoiseCeiling`, so each rollout and its update share one distribution (an initial std
    below the floor is raised at the first rollout).

    Why it was tried: PPO narrows Walk's noise as it learns (std 0.22 at the start, 0.13 after
    2M steps), and seed 0's policy trained so fell under pushes, where runs whose std ended at
    0.16-0.20 did not. Held at 0.2 it fell as often (5 of 48 randomised episodes): the falls
    came from the rocking gait it learned, not from the noise (README "A level body")."""

    def __init__(self, min_std: float, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.min_std = _positive_std("NoiseFloor", "min_std", min_std)

    def _on_training_start(self) -> None:
        _action_log_std("NoiseFloor", self.model)

    def _on_rollout_start(self) -> None:
        log_std = _action_log_std("NoiseFloor", self.model)
        log_std.data.clamp_(min=math.log(self.min_std))
        self.logger.record("train/noise_floor_std", self.min_std)

    def _on_step(self) -> bool:
        return True
