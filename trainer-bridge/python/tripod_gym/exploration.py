"""Exploration noise schedules for PPO's Gaussian policy, as rl-zoo3 callbacks (the
hyperparameter files' ``callback`` entry).

Why: PPO learns the mean action under its own exploration noise, and the deterministic
policy that is evaluated, exported and deployed drops that noise. For Walk the difference
can be a speed bias: one run (std 0.30-0.38 at the end) walked +0.002 m/s off the command
with its noise and +0.015 m/s without it, over the same 16 held-out episodes (README
"Learned gaits"). Narrowing the noise towards the end of training lets the mean action
settle where the noise-free policy runs. Measured, not in the main job's hyperparameters.
"""

from __future__ import annotations

import math
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from .errors import ConfigError

__all__ = ["NoiseCeiling"]


class NoiseCeiling(BaseCallback):  # type: ignore[misc]
    """Caps the policy's state-independent action std (SB3's ``log_std``, per action) by a
    ceiling that falls linearly with training progress, from the largest std at the start of
    training to `final_std` at the end of the budget. Below the ceiling the std stays learned.
    Applied before each rollout, so each rollout and its update share one distribution."""

    def __init__(self, final_std: float, verbose: int = 0) -> None:
        super().__init__(verbose)
        if not (isinstance(final_std, (int, float)) and math.isfinite(final_std) and final_std > 0):
            raise ConfigError(f"NoiseCeiling final_std {final_std!r}: a number > 0",
                              field="callback")
        self.final_std = float(final_std)
        self.start_std = math.nan

    def _log_std(self) -> Any:
        log_std = getattr(self.model.policy, "log_std", None)
        if log_std is None:
            raise ConfigError("NoiseCeiling: the policy has no state-independent log_std "
                              "(PPO's Gaussian policy without use_sde)", field="callback")
        return log_std

    def ceiling(self, progress: float) -> float:
        """The std ceiling at `progress` (0 to 1) of the budget."""
        p = min(max(progress, 0.0), 1.0)
        return self.start_std + (self.final_std - self.start_std) * p

    def _on_training_start(self) -> None:
        if getattr(self.model, "use_sde", False):
            raise ConfigError("NoiseCeiling: gSDE's log_std is the std of its noise weights, not "
                              "of the action; use it without use_sde", field="callback")
        self.start_std = max(self.final_std, float(self._log_std().detach().max().exp()))

    def _on_rollout_start(self) -> None:
        total = max(1, int(self.model._total_timesteps))
        cap = self.ceiling(self.model.num_timesteps / total)
        log_std = self._log_std()
        log_std.data.clamp_(max=math.log(cap))
        self.logger.record("train/noise_ceiling_std", cap)

    def _on_step(self) -> bool:
        return True
