"""stable-baselines3 API: :class:`TripodVecEnv`, an SB3 ``VecEnv`` directly over the native
batch (no DummyVecEnv loop over Python envs).

Requires stable-baselines3 (``pip install tripod-gym[train]``).
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from . import _native
from .datasets import Recordable
from .config import Seeding, build_config, check_count
from .envs import INFO_FIELDS, NUM_JOINTS, as_action, control_dt, control_fps, info_keys, single_spaces
from .render import RenderSettings, View
from .errors import ConfigError, TripodError, step_native

__all__ = ["TripodVecEnv"]


class _SubEnvView:
    """What ``get_attr``/``set_attr``/``env_method`` see of env `index`: the static
    attributes of a single :class:`tripod_gym.TripodEnv` (``render_mode``, ``spec``, spaces,
    ``metadata``, ``task``, ``config``, ``config_toml``, ``reward_terms``), the wrapper
    accessors, plus anything set with ``set_attr``. Per-episode state is in the infos
    (``full_info=True``)."""

    def __init__(self, parent: TripodVecEnv, index: int) -> None:
        self._parent = parent
        self._index = index
        self.render_mode: str | None = parent._render_settings.mode
        self.spec: Any = None
        self.observation_space = parent.observation_space
        self.action_space = parent.action_space
        self.metadata = parent.metadata
        self.task = parent.task
        self.config = parent.config
        self.config_toml = parent.config_toml
        self.reward_terms = list(parent.reward_terms)

    @property
    def unwrapped(self) -> _SubEnvView:
        return self

    def get_wrapper_attr(self, name: str) -> Any:
        return getattr(self, name)

    def set_wrapper_attr(self, name: str, value: Any) -> None:
        setattr(self, name, value)

    def render(self) -> np.ndarray | None:
        return self._parent.get_images()[self._index]

    def close(self) -> None:
        return None


class TripodVecEnv(Recordable, VecEnv):
    """`num_envs` tripods as one stable-baselines3 ``VecEnv``, stepped in one Rust call.

    Same-step autoreset as SB3 expects: when env ``i`` ends, ``obs[i]`` is already the reset
    observation, ``infos[i]["terminal_observation"]`` the terminal one, and
    ``infos[i]["TimeLimit.truncated"]`` tells a time-limit end from a terminal one (PPO and
    SAC bootstrap only the former). ``infos[i]["physics_fault"]`` flags a simulation fault.
    With ``full_info=True`` every step's infos also carry the reward terms and
    diagnostics of :class:`tripod_gym.TripodEnv` (costs ~1% at 64 envs), for example for
    ``VecMonitor(info_keywords=...)``.

    ``seed(s)`` takes effect at the next ``reset`` (env i gets ``s + i``), as in SB3.
    Keywords are those of :class:`tripod_gym.TripodEnv` plus ``num_envs`` and ``num_threads``,
    but for the live view: ``render_mode`` is ``"rgb_array"`` or None (SB3's own
    ``render("human")`` shows frames in a window); with ``"rgb_array"`` (and ``width``,
    ``height``, ``camera_name``) ``get_images()``, and so SB3's ``render()``, draw every env.
    """

    def __init__(
        self,
        num_envs: int = 1,
        task: str | None = None,
        config: Any = None,
        num_threads: int | None = None,
        full_info: bool = False,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
        camera_name: str = "track",
        **kwargs: Any,
    ) -> None:
        # SB3's own render("human") shows get_images() in a window: only frames here.
        self._render_settings = RenderSettings.of(render_mode, width, height, camera_name,
                                                  modes=("rgb_array",))
        check_count(num_envs, "num_envs")
        if num_threads is not None:
            check_count(num_threads, "num_threads")
        self._init_args = dict(num_envs=num_envs, task=task, config=config,
                               num_threads=num_threads, full_info=full_info, **kwargs)
        self._setup(build_config(task, config, **kwargs), int(num_envs), num_threads, full_info)

    def _setup(self, config_toml: str, num_envs: int, num_threads: int | None,
               full_info: bool) -> None:
        self._native = _native.NativeVecEnv(config_toml, num_envs, "same-step", num_threads)
        self.config_toml: str = self._native.config_toml
        self.config: dict[str, Any] = tomllib.loads(self.config_toml)
        self._view = View(self._render_settings, self._native, self.config_toml,
                          control_dt(self.config), [0])
        self.task: str = self.config["task"]["kind"]
        self.reward_terms: list[str] = list(self._native.reward_terms)
        self.full_info = full_info
        self._keys = info_keys(self.reward_terms)
        obs_space, act_space = single_spaces(self._native.observation_dim)
        metadata: dict[str, Any] = {"render_modes": ["rgb_array"],
                                    "render_fps": control_fps(self.config)}
        # The base class reads `render_mode` through get_attr, so the views come first.
        self.observation_space, self.action_space, self.metadata = obs_space, act_space, metadata
        self._views = [_SubEnvView(self, i) for i in range(num_envs)]
        super().__init__(num_envs, obs_space, act_space)
        self.metadata = metadata
        self._actions: NDArray[np.float32] | None = None
        self._seeding = Seeding(num_envs)
        self._is_copy = False
        #: The diagnostics (``INFO_FIELDS``, ``(num_envs, I)``) of the last reset or step,
        #: and of the ended envs' terminal steps (None when none ended), for wrappers such
        #: as :class:`tripod_gym.critic.CriticObs`.
        self.last_info: NDArray[np.float64] = np.zeros((num_envs, len(INFO_FIELDS)))
        self.last_final_info: NDArray[np.float64] | None = None

    # -- core API ---------------------------------------------------------------------------

    def reset(self) -> VecEnvObs:
        if any(self._options):
            raise ConfigError(f"unknown reset options {self._options[0]}: none are supported")
        obs, info = self._seeding.reset(self._native, list(self._seeds),
                                        np.ones(self.num_envs, np.bool_))
        self.last_info, self.last_final_info = info, None
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._is_copy = False
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = as_action(actions, (self.num_envs, NUM_JOINTS))

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise TripodError("step_wait() without step_async()")
        r = step_native(self._native, self._actions, self._is_copy)
        obs, rewards, terminated, truncated, fault = (r.observations, r.rewards, r.terminated,
                                                      r.truncated, r.physics_fault)
        terms, diag, has_final, final_obs, final_diag = (r.reward_terms, r.info, r.has_final,
                                                         r.final_observations, r.final_info)
        self._actions = None
        self.last_info, self.last_final_info = diag, final_diag
        dones = terminated | truncated
        if self.full_info:
            # SB3 convention: an ended env's info describes its terminal step.
            step_diag = diag if final_diag is None else np.where(has_final[:, None], final_diag, diag)
            cols = np.concatenate([terms.astype(np.float64), step_diag], axis=1).tolist()
            infos: list[dict[str, Any]] = [
                dict(zip(self._keys, row + [bool(f)])) for row, f in zip(cols, fault.tolist())
            ]
        else:
            infos = [{} for _ in range(self.num_envs)]
        time_limit = (truncated & ~terminated).tolist()
        for info, flag in zip(infos, time_limit):
            info["TimeLimit.truncated"] = flag  # on every step, as DummyVecEnv does
        for i in np.flatnonzero(dones):
            info = infos[i]
            assert final_obs is not None
            info["terminal_observation"] = final_obs[i].copy()
            info["physics_fault"] = bool(fault[i])
        return obs, rewards, dones, infos

    def close(self) -> None:
        try:
            self._finish_recording()
        finally:
            self._view.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Every env's frame with ``render_mode="rgb_array"`` (see
        :class:`tripod_gym.TripodEnv`; ``render()`` tiles them), else Nones."""
        if self._render_settings.mode is None:
            return [None for _ in range(self.num_envs)]
        return list(self._view.frames(range(self.num_envs)))

    # -- sub-env access ---------------------------------------------------------------------

    def _indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, (int, np.integer)):
            return [int(indices)]
        return [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self._views[i], attr_name) for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i in self._indices(indices):
            setattr(self._views[i], attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        return [getattr(self._views[i], method_name)(*method_args, **method_kwargs)
                for i in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
                       ) -> list[bool]:
        # The sub-envs are native: no gymnasium wrapper sits around them.
        return [False for _ in self._indices(indices)]

    # -- pickling (SubprocVecEnv-style transport, deepcopy) -----------------------------------

    def __getstate__(self) -> dict[str, Any]:
        return {"init_args": self._init_args, "config_toml": self.config_toml, "render": self._render_settings}

    def __setstate__(self, state: dict[str, Any]) -> None:
        a = state["init_args"]
        self._init_args = a
        self._render_settings = state["render"]
        self._setup(state["config_toml"], int(a["num_envs"]), a["num_threads"], a["full_info"])
        self._is_copy = True
