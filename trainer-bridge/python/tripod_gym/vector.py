"""The batched gymnasium API: :class:`TripodVectorEnv`, all envs stepped in one Rust call."""

from __future__ import annotations

import tomllib
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from . import _native
from .datasets import Recordable
from .config import Seeding, build_config, check_count, check_seed, check_task_of
from .envs import NUM_JOINTS, as_action, control_dt, control_fps, info_keys, single_spaces
from .render import LIVE_PORT, RENDER_MODES, RenderSettings, View
from .errors import ConfigError, SeedError, ShapeError, TripodError, step_native

__all__ = ["TripodVectorEnv"]

_MODES = {
    AutoresetMode.NEXT_STEP: "next-step",
    AutoresetMode.SAME_STEP: "same-step",
    AutoresetMode.DISABLED: "disabled",
}


class TripodVectorEnv(Recordable, gym.vector.VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray[Any]]):
    """`num_envs` tripods stepped in parallel by the Rust core (rayon), with the GIL released.

    Equivalent, step for step, to ``gymnasium.vector.SyncVectorEnv`` over
    :class:`tripod_gym.TripodEnv` with the same seeds (a test checks it), at a fraction of the
    cost: no per-env Python work in ``step``. ``reset(seed=s)`` gives env ``i`` seed
    ``s + i``; a list gives one seed per env.

    Autoreset (``autoreset_mode``, declared in ``metadata["autoreset_mode"]``):

    - ``NEXT_STEP`` (default): the step after an episode end resets that env, ignores its
      action and returns its reset observation with reward 0;
    - ``SAME_STEP``: the env is reset inside the ending step; ``info["final_obs"]`` (object
      array) and ``info["final_info"]`` hold the terminal observation and info, with the
      masks ``info["_final_obs"]`` and ``info["_final_info"]``;
    - ``DISABLED``: reset ended envs with ``reset(options={"reset_mask": mask})``.

    Every info key of the single env is present as an array with its ``_<key>`` mask.
    Keywords: ``num_envs``, ``autoreset_mode`` (enum or its name), ``num_threads`` (default:
    all cores; results do not depend on it), ``max_episode_steps`` (``gymnasium.make_vec``'s:
    episodes truncate at that many steps, or at the config's own limit if it is shorter, as
    the sync mode's ``TimeLimit`` does), and every config keyword of
    :class:`tripod_gym.TripodEnv`.
    """

    def __init__(
        self,
        num_envs: int = 1,
        task: str | None = None,
        config: Any = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        num_threads: int | None = None,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
        camera_name: str = "track",
        live_host: str = "127.0.0.1",
        live_port: int = LIVE_PORT,
        max_episode_steps: int | None = None,
        **kwargs: Any,
    ) -> None:
        self._render_settings = RenderSettings.of(render_mode, width, height, camera_name,
                                                  live_host, live_port)
        if isinstance(autoreset_mode, str):
            wanted = autoreset_mode.lower().replace("-", "").replace("_", "")
            match = [m for m in AutoresetMode if m.value.lower() == wanted]
            if not match:
                raise ConfigError(
                    f"unknown autoreset_mode {autoreset_mode!r}: NextStep, SameStep or Disabled",
                    field="autoreset_mode",
                )
            autoreset_mode = match[0]
        check_count(num_envs, "num_envs")
        self._init_args = dict(
            num_envs=int(num_envs), task=task, config=config, autoreset_mode=autoreset_mode,
            num_threads=num_threads, **kwargs,
        )
        self.autoreset_mode = autoreset_mode
        self.render_mode = render_mode
        if num_threads is not None:
            check_count(num_threads, "num_threads")
        config_toml = build_config(task, config, **kwargs)
        if max_episode_steps is not None:
            # gymnasium.make_vec's `max_episode_steps=N` (it passes the spec's or the caller's
            # to a vector entry point): the TimeLimit of the sync mode truncates at N, or
            # earlier where the env's own limit is shorter, and so does this.
            check_count(max_episode_steps, "max_episode_steps")
            own = int(tomllib.loads(config_toml)["task"]["max_episode_steps"])
            if max_episode_steps < own:
                config_toml = build_config(task, config_toml,
                                           task_max_episode_steps=int(max_episode_steps))
        self._setup(config_toml, int(num_envs), num_threads)

    def _setup(self, config_toml: str, num_envs: int, num_threads: int | None) -> None:
        self._native = _native.NativeVecEnv(
            config_toml, num_envs, _MODES[self.autoreset_mode], num_threads
        )
        self.num_envs = num_envs
        self._seeding = Seeding(num_envs)
        self._is_copy = False
        self.config_toml: str = self._native.config_toml
        self.config: dict[str, Any] = tomllib.loads(self.config_toml)
        self.task: str = self.config["task"]["kind"]
        self.reward_terms: list[str] = list(self._native.reward_terms)
        self._keys = info_keys(self.reward_terms)
        self.single_observation_space, self.single_action_space = single_spaces(
            self._native.observation_dim
        )
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {
            "autoreset_mode": self.autoreset_mode,
            "render_modes": list(RENDER_MODES),
            "render_fps": control_fps(self.config),
        }
        # The live view streams the first few envs, side by side.
        self._view = View(self._render_settings, self._native, self.config_toml,
                          control_dt(self.config), list(range(min(num_envs, 4))))

    @property
    def num_threads(self) -> int:
        """Worker threads of the Rust batch."""
        return int(self._native.num_threads)

    def _infos(
        self, terms: NDArray[np.float32], diag: NDArray[np.float64], fault: NDArray[np.bool_],
        mask: NDArray[np.bool_],
    ) -> dict[str, Any]:
        """Per-key arrays exactly as SyncVectorEnv's `_add_info` builds them from the single
        env's infos (float64 for floats, bool for flags, 0 where masked out)."""
        columns: list[NDArray[Any]] = [terms.astype(np.float64)[:, k] for k in range(terms.shape[1])]
        columns += [diag[:, k] for k in range(diag.shape[1])]
        columns.append(fault.copy())
        out: dict[str, Any] = {}
        full = bool(mask.all())
        for key, col in zip(self._keys, columns):
            if not full:
                col = np.where(mask, col, np.zeros((), col.dtype))
            out[key] = np.ascontiguousarray(col)
            out[f"_{key}"] = mask.copy()
        return out

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if options:
            raise ConfigError(f"unknown reset options {sorted(options)}: only reset_mask")
        if mask is not None:
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
                raise ShapeError("options['reset_mask'] must be a numpy bool array")
            if mask.shape != (self.num_envs,):
                raise ShapeError(
                    f"options['reset_mask'] has shape {mask.shape}, expected ({self.num_envs},)"
                )
            if not mask.any():
                raise ShapeError("options['reset_mask'] must have at least one True entry")
        n = self.num_envs
        selected = np.ones(n, np.bool_) if mask is None else mask.copy()
        # Per env: an explicit seed, or None. None continues the env's generator once it has
        # been seeded, and draws fresh entropy before that (as TripodEnv.reset does).
        if seed is None:
            per_env: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            first = check_seed(seed)  # refuses a bool (an int to isinstance) as SeedError
            per_env = [check_seed(first + i, f"seed + {i}") for i in range(n)]
        elif isinstance(seed, (list, tuple, np.ndarray)):
            per_env = list(seed)
            if len(per_env) != n:
                raise ShapeError(f"got {len(per_env)} seeds for {n} envs")
        else:
            raise SeedError(
                f"seed must be an integer, a list of one per env, or None; got {type(seed).__name__}"
            )
        obs, diag = self._seeding.reset(self._native, per_env, selected)
        self._view.after_reset()
        self._is_copy = False
        infos = self._infos(
            np.zeros((n, len(self.reward_terms)), np.float32), diag, np.zeros(n, np.bool_),
            selected,
        )
        return obs, infos

    def step(
        self, actions: Any
    ) -> tuple[
        NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]
    ]:
        acts = as_action(actions, (self.num_envs, NUM_JOINTS))
        r = step_native(self._native, acts, self._is_copy)
        self._view.after_step()
        obs, rewards, terminated, truncated, fault = (r.observations, r.rewards, r.terminated,
                                                      r.truncated, r.physics_fault)
        terms, diag, has_final, final_obs, final_diag = (r.reward_terms, r.info, r.has_final,
                                                         r.final_observations, r.final_info)
        n = self.num_envs
        everyone = np.ones(n, np.bool_)
        if final_obs is None:
            infos = self._infos(terms, diag, fault, everyone)
        else:
            # The ended envs' top-level info is their reset info (terms 0, no fault), as in
            # SyncVectorEnv; their terminal step's info goes to final_info.
            live = ~has_final
            top_terms = np.where(live[:, None], terms, np.float32(0))
            infos = self._infos(top_terms, diag, fault & live, everyone)
            final_objs = np.full(n, None, dtype=object)
            for i in np.flatnonzero(has_final):
                final_objs[i] = final_obs[i].copy()
            assert final_diag is not None
            infos["final_obs"] = final_objs
            infos["_final_obs"] = has_final.copy()
            infos["final_info"] = self._infos(terms, final_diag, fault, has_final)
            infos["_final_info"] = has_final.copy()
        return obs, rewards.astype(np.float64), terminated, truncated, infos

    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """Every env's frame with ``render_mode="rgb_array"`` (see
        :class:`tripod_gym.TripodEnv`); None otherwise (``"human"``'s live view streams envs
        0-3 at every step by itself)."""
        if self.render_mode != "rgb_array":
            return None
        return tuple(self._view.frames(range(self.num_envs)))

    def close_extras(self, **kwargs: Any) -> None:
        try:
            self._finish_recording()
        finally:
            self._view.close()

    def __getstate__(self) -> dict[str, Any]:
        return {"init_args": self._init_args, "config_toml": self.config_toml, "render": self._render_settings}

    def __setstate__(self, state: dict[str, Any]) -> None:
        args = state["init_args"]
        self._init_args = args
        self.autoreset_mode = args["autoreset_mode"]
        self._render_settings = state["render"].for_copy()
        self.render_mode = self._render_settings.mode
        self._setup(state["config_toml"], args["num_envs"], args["num_threads"])
        self._is_copy = True


def make_stand(num_envs: int = 1, **kwargs: Any) -> TripodVectorEnv:
    """Vector entry point of ``tripod_gym/Stand-v0``."""
    return TripodVectorEnv(num_envs=num_envs, task=_task("stand", kwargs), **kwargs)


def make_walk(num_envs: int = 1, **kwargs: Any) -> TripodVectorEnv:
    """Vector entry point of ``tripod_gym/Walk-v0``."""
    return TripodVectorEnv(num_envs=num_envs, task=_task("walk", kwargs), **kwargs)


def make_lift_leg(num_envs: int = 1, **kwargs: Any) -> TripodVectorEnv:
    """Vector entry point of ``tripod_gym/LiftLeg-v0``."""
    return TripodVectorEnv(num_envs=num_envs, task=_task("lift-leg", kwargs), **kwargs)


def _task(kind: str, kwargs: dict[str, Any]) -> Any:
    """The registered task, merged into a `task={...}` section dict if one was given; an
    argument asking for another task is an error."""
    check_task_of(kind, None, kwargs.get("config"), kwargs)
    section = kwargs.pop("task", None)
    return {**section, "kind": kind} if isinstance(section, dict) else kind
