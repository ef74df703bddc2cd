"""The tripod's mirror symmetry, and a PPO policy that has it by construction.

Reflecting the world in the platform's x-z plane (``y -> -y``) maps the robot onto itself:
leg a (at 0 deg) onto itself, legs b (120 deg) and c (240 deg) onto each other, each hip yaw
onto its negative (pitch and knee keep their sign). On the observation that is a signed
permutation ``M_s``: joint blocks permute legs ``[a, c, b]`` and negate the hip yaws;
gravity in the base frame negates ``y``; the angular velocity, a pseudovector, negates ``x``
and ``z``; leg loads and contacts permute; the command's lateral velocity and yaw rate
negate; LiftLeg's one-hot permutes. On the action it is ``M_a``, the joint blocks' map.
The simulation is symmetric to rounding: actions ``M_a a_t`` from the mirrored command
give observations ``M_s o_t`` (within 1e-4 over 150 random steps,
``tests/python/test_symmetry.py``).

A policy trained without it is not: the main job's plain-MLP walk turned right at the
commanded rate and left at a third of it. :class:`MirrorPolicy` is PPO's Gaussian MLP policy
made equivariant by averaging over the group (arXiv 2403.12856; no change to PPO):
``pi(s) = (f(s) + M_a f(M_s s)) / 2`` and ``V(s) = (v(s) + v(M_s s)) / 2``. The maps act on
the normalised observation, which commutes with ``M_s`` when VecNormalize's statistics are
mirror-symmetric; :class:`MirrorObsStats` makes them so after every rollout. The exported
policy file holds both branches (:mod:`tripod_gym.export`), so every consumer runs the
symmetric policy. The triradial (C3) rotations are not used: they turn a forward command
into a diagonal one, outside the commands Walk samples.

With gSDE (``use_sde``; measured for Walk, not its default) the noise is ``theta^T l`` for weights ``theta``
drawn every ``sde_sample_freq`` steps and ``l`` the latent of the observation's own branch;
the mean stays the symmetric average, and the noise is explored, not deployed.
"""

from __future__ import annotations

import tomllib
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _native
from .errors import ConfigError

__all__ = ["MirrorMaps", "MirrorObsStats", "MirrorPolicy", "mirror_maps"]

#: Legs in mirrored order (a stays, b and c swap) and the sign of each joint of a leg.
_LEG_ORDER = (0, 2, 1)
_JOINT_SIGN = (-1.0, 1.0, 1.0)
#: Per-entry signs of the 3-vector blocks (x, y, z), and the command (forward, lateral, yaw).
_VECTOR_SIGNS = {
    "imu_gravity_in_base": (1.0, -1.0, 1.0),
    "imu_angvel_in_base": (-1.0, 1.0, -1.0),
    "command": (1.0, -1.0, -1.0),
    "filtered_velocity": (1.0, -1.0, -1.0),
    "base_velocity": (1.0, -1.0, -1.0),
    "leg_odometry_velocity": (1.0, -1.0, -1.0),
}
#: Per-entry signs of the other blocks that reflecting y leaves in place.
_SCALAR_BLOCKS = {"base_height": (1.0,)}
_JOINT_BLOCKS = ("joint_pos_from_nominal", "joint_vel", "last_action")
_LEG_BLOCKS = ("leg_load", "foot_contact", "lift_leg_one_hot")
#: Rows from which the mirror policy runs both branches as one batch without autograd.
_BATCHED_ROWS = 8


class MirrorMaps:
    """The mirror as signed permutations: ``mirrored[i] = sign[i] * x[index[i]]``."""

    def __init__(self, obs_index: NDArray[np.int64], obs_sign: NDArray[np.float64],
                 act_index: NDArray[np.int64], act_sign: NDArray[np.float64]) -> None:
        self.obs_index, self.obs_sign = obs_index, obs_sign
        self.act_index, self.act_sign = act_index, act_sign

    @staticmethod
    def _matrix(index: NDArray[np.int64], sign: NDArray[np.float64]) -> NDArray[np.float64]:
        m = np.zeros((index.size, index.size))
        m[np.arange(index.size), index] = sign
        return m

    def obs_matrix(self) -> NDArray[np.float64]:
        """``M_s`` as a matrix: ``mirrored = M_s @ obs``."""
        return self._matrix(self.obs_index, self.obs_sign)

    def act_matrix(self) -> NDArray[np.float64]:
        """``M_a`` as a matrix."""
        return self._matrix(self.act_index, self.act_sign)

    def mirror_obs(self, obs: NDArray[Any]) -> NDArray[Any]:
        """Mirrors observations (last axis)."""
        return obs[..., self.obs_index] * self.obs_sign.astype(obs.dtype)

    def mirror_action(self, action: NDArray[Any]) -> NDArray[Any]:
        """Mirrors actions (last axis)."""
        return action[..., self.act_index] * self.act_sign.astype(action.dtype)


def _joint_map(offset: int) -> tuple[list[int], list[float]]:
    index = [offset + 3 * leg + j for leg in _LEG_ORDER for j in range(3)]
    return index, [s for _ in _LEG_ORDER for s in _JOINT_SIGN]


def mirror_maps(task: str, config_toml: str | None = None, critic_obs: bool = False) -> MirrorMaps:
    """The mirror maps of `task`'s observation and action, derived from its observation
    layout (a block this module does not know is an error, so that a new block gets its map
    decided); with `critic_obs`, of the observation followed by the critic's blocks
    (:mod:`tripod_gym.critic`). With `config_toml`, checks that the nominal hip yaw is 0
    (joint blocks are offsets from it, and only a zero offset mirrors to its negative)."""
    if config_toml is not None:
        nominal = tomllib.loads(config_toml)["robot"]["nominal_pose_rad"]
        if nominal[0] != 0.0:
            raise ConfigError(f"robot.nominal_pose_rad[0] = {nominal[0]}: the mirror-symmetric "
                              f"policy needs a nominal hip yaw of 0", field="robot.nominal_pose_rad")
    index: list[int] = []
    sign: list[float] = []
    blocks = [(name, offset, size) for name, offset, size, _unit in _native.observation_layout(task)]
    if critic_obs:
        from .critic import CRITIC_BLOCKS

        offset = sum(size for _, _, size in blocks)
        for name, size, _unit in CRITIC_BLOCKS:
            blocks.append((name, offset, size))
            offset += size
    for name, offset, size in blocks:
        if name in _JOINT_BLOCKS and size == 9:
            i, s = _joint_map(offset)
        elif name in _LEG_BLOCKS and size == 3:
            i, s = [offset + leg for leg in _LEG_ORDER], [1.0] * 3
        elif name in _VECTOR_SIGNS and size == 3:
            i, s = [offset + k for k in range(3)], list(_VECTOR_SIGNS[name])
        elif name in _SCALAR_BLOCKS and size == len(_SCALAR_BLOCKS[name]):
            i, s = [offset + k for k in range(size)], list(_SCALAR_BLOCKS[name])
        else:
            raise ConfigError(f"observation block {name!r} ({size} entries): no mirror map known",
                              field="observation_layout")
        index += i
        sign += s
    act_index, act_sign = _joint_map(0)
    return MirrorMaps(np.array(index), np.array(sign), np.array(act_index), np.array(act_sign))


def symmetrise_stats(maps: MirrorMaps, mean: NDArray[np.float64], var: NDArray[np.float64]) -> None:
    """Makes running observation statistics mirror-symmetric in place (the mean of each pair
    and sign, the variance of each pair), so that normalising commutes with ``M_s``."""
    mean[:] = 0.5 * (mean + maps.obs_sign * mean[maps.obs_index])
    var[:] = 0.5 * (var + var[maps.obs_index])


try:  # The policy classes need torch and SB3 (the train extra); the maps need neither.
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.policies import ActorCriticPolicy
    from torch import nn

    def _one_batch(x: torch.Tensor) -> bool:
        """Whether the mirror policy runs both branches of `x` as one batch (see
        ``_MirrorExtractor._both``)."""
        return not torch.is_grad_enabled() and x.shape[0] >= _BATCHED_ROWS

    class _MirrorExtractor(nn.Module):
        """SB3's MLP extractor run on the observation and its mirror: the actor's latent is
        both branches side by side, the critic's their mean."""

        obs_index: torch.Tensor
        obs_sign: torch.Tensor

        actor_mask: torch.Tensor

        def __init__(self, inner: Any, maps: MirrorMaps, actor_dim: int) -> None:
            super().__init__()
            self.inner: Any = inner
            self.latent_dim_pi = inner.latent_dim_pi
            self.latent_dim_vf = inner.latent_dim_vf
            self.register_buffer("obs_index", torch.as_tensor(maps.obs_index, dtype=torch.long))
            self.register_buffer("obs_sign", torch.as_tensor(maps.obs_sign, dtype=torch.float32))
            # The critic's blocks (after the first actor_dim entries) reach the actor as zeros.
            mask = (torch.arange(maps.obs_index.size) < actor_dim).to(torch.float32)
            self.register_buffer("actor_mask", mask)

        @property
        def policy_net(self) -> nn.Module:
            net: nn.Module = self.inner.policy_net
            return net

        @property
        def value_net(self) -> nn.Module:
            net: nn.Module = self.inner.value_net
            return net

        def _mirror(self, features: torch.Tensor) -> torch.Tensor:
            return features[:, self.obs_index] * self.obs_sign

        def _both(self, net: Any, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            """`net` on the observation and on its mirror. Without autograd (collecting a
            rollout, evaluating, predicting) as one batch of twice the rows: at the rollout's
            16 rows a pass costs mostly its layer calls (the policy's forward pass fell from
            1.009 to 0.899 ms, medians). From 8 rows on, torch's CPU products give each row the value it
            has alone, so training collects what it did with two passes (asserted at 8, 16
            and 1024 rows, tests/python/test_symmetry.py); at fewer (a truncated episode's
            bootstrap value is one row) they round differently, so two passes there. With
            autograd as two passes too: one product over both would add the gradients in
            another order."""
            if not _one_batch(features):
                return net(features), net(self._mirror(features))
            own, mirrored = net(torch.cat([features, self._mirror(features)])).chunk(2)
            return own, mirrored

        def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            return self.forward_actor(features), self.forward_critic(features)

        def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
            return torch.cat(self._both(self.inner.forward_actor, features * self.actor_mask), dim=-1)

        def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
            own, mirrored = self._both(self.inner.forward_critic, features)
            return 0.5 * (own + mirrored)

    class _MirrorHead(nn.Module):
        """The action layer on both branches: ``(W l + b + M_a (W l' + b)) / 2``."""

        act_index: torch.Tensor
        act_sign: torch.Tensor

        def __init__(self, linear: Any, maps: MirrorMaps) -> None:
            super().__init__()
            self.linear: nn.Linear = linear
            self.register_buffer("act_index", torch.as_tensor(maps.act_index, dtype=torch.long))
            self.register_buffer("act_sign", torch.as_tensor(maps.act_sign, dtype=torch.float32))

        def forward(self, latent: torch.Tensor) -> torch.Tensor:
            if not _one_batch(latent):
                own_latent, mirrored_latent = latent.chunk(2, dim=-1)
                own, mirrored = self.linear(own_latent), self.linear(mirrored_latent)
            else:  # the branches as rows (n, 2, width): one product
                both = self.linear(latent.reshape(latent.shape[0], 2, -1))
                own, mirrored = both[:, 0], both[:, 1]
            return 0.5 * (own + mirrored[:, self.act_index] * self.act_sign)

    class MirrorPolicy(ActorCriticPolicy):
        """PPO's ``MlpPolicy`` with a mirror-equivariant mean action and a mirror-invariant
        value (see the module docs). Keyword ``mirror_task``: the task whose observation
        layout the maps come from (``python -m tripod_gym train`` passes it; hyperparameter
        files name the policy ``MirrorMlpPolicy``)."""

        def __init__(self, observation_space: Any, *args: Any, mirror_task: str = "walk",
                     **kwargs: Any) -> None:
            self.mirror_task = mirror_task
            self.actor_obs_dim = sum(size for _, _, size, _ in _native.observation_layout(mirror_task))
            self.critic_obs_dim = int(observation_space.shape[0]) - self.actor_obs_dim
            from .critic import CRITIC_DIM

            if self.critic_obs_dim not in (0, CRITIC_DIM):
                raise ConfigError(
                    f"observation of {observation_space.shape[0]} entries: {mirror_task}'s has "
                    f"{self.actor_obs_dim}, with the critic's blocks {self.actor_obs_dim + CRITIC_DIM}",
                    field="policy")
            self.maps = mirror_maps(mirror_task, critic_obs=self.critic_obs_dim > 0)
            super().__init__(observation_space, *args, **kwargs)

        def _build_mlp_extractor(self) -> None:
            super()._build_mlp_extractor()
            self.mlp_extractor = _MirrorExtractor(self.mlp_extractor, self.maps,  # type: ignore[assignment]
                                                  self.actor_obs_dim)

        def _build(self, lr_schedule: Any) -> None:
            super()._build(lr_schedule)
            # The same Linear, wrapped: the optimizer already holds its parameters.
            self.action_net = _MirrorHead(self.action_net, self.maps)

        def _get_constructor_parameters(self) -> dict[str, Any]:
            return {**super()._get_constructor_parameters(), "mirror_task": self.mirror_task}

        def _get_action_dist_from_latent(self, latent_pi: torch.Tensor) -> Any:
            from stable_baselines3.common.distributions import StateDependentNoiseDistribution

            if not isinstance(self.action_dist, StateDependentNoiseDistribution):
                return super()._get_action_dist_from_latent(latent_pi)
            # gSDE's noise is a function of one latent of the inner MLP's width: the
            # observation's own branch. The mean stays the mirror-equivariant average.
            own = latent_pi[:, : self.mlp_extractor.latent_dim_pi]
            return self.action_dist.proba_distribution(self.action_net(latent_pi), self.log_std, own)

    class MirrorObsStats(BaseCallback):
        """Keeps VecNormalize's observation statistics mirror-symmetric (after every
        rollout), so that the policy's mirror of the normalised observation is the
        normalised mirror."""

        def __init__(self, maps: MirrorMaps) -> None:
            super().__init__()
            self.maps = maps

        def _symmetrise(self) -> None:
            vecnorm = self.model.get_vec_normalize_env()
            if vecnorm is not None and vecnorm.norm_obs:
                rms: Any = vecnorm.obs_rms  # (one RunningMeanStd: a Box observation)
                symmetrise_stats(self.maps, rms.mean, rms.var)

        def _on_training_start(self) -> None:
            self._symmetrise()

        def _on_rollout_end(self) -> None:
            self._symmetrise()

        def _on_step(self) -> bool:
            return True

except ImportError:  # pragma: no cover - without the train extra
    pass
