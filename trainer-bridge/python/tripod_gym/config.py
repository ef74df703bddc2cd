"""Building an env config from keyword arguments, a TOML file, or both.

Every field of the core's ``EnvConfig`` is a keyword argument, named by its path with
underscores: ``[sim] physics_dt_secs`` is ``sim_physics_dt_secs``, ``[robot.platform]
mass_kg`` is ``robot_platform_mass_kg``, ``[task.weights] alive`` is ``task_weights_alive``.
Whole sections can also be given as dicts (``task={"max_episode_steps": 500}``), and the
presets as ``robot_mass_preset="semi-simple"`` and ``motor_preset="thesis-prototype"``.
Precedence, lowest first: defaults, presets, the ``config`` file (or TOML string, or dict),
section dicts, single-field keywords. The core validates the result; a bad value raises
:class:`~tripod_gym.errors.ConfigError` naming the field and its allowed range.
"""

from __future__ import annotations

import copy
import os
import tomllib
from functools import lru_cache
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from . import _native
from .errors import ConfigError, TripodIOError

#: Every task's name, from the Rust registry (``tripod_env::TaskKind::ALL``).
TASKS: list[str] = list(_native.task_names())

__all__ = ["build_config", "check_task_of", "default_config", "env_id", "field_names",
           "leaf_paths", "override_config", "parse_set", "SECTIONS"]

#: Top-level sections of the config (each is also a keyword taking a dict).
SECTIONS = (
    "robot",
    "motor",
    "contact",
    "sim",
    "sensors",
    "task",
    "randomization",
)


@lru_cache(maxsize=1)
def _default_tree() -> dict[str, Any]:
    return tomllib.loads(_native.default_config_toml())


def default_config() -> dict[str, Any]:
    """The default config as a nested dict (a fresh copy: changing it changes nothing)."""
    return copy.deepcopy(_default_tree())


def leaf_paths(table: Mapping[str, Any] | None = None) -> list[tuple[str, ...]]:
    """Paths of every leaf of the (default) config tree."""
    table = _default_tree() if table is None else table
    out: list[tuple[str, ...]] = []
    for key, value in table.items():
        if isinstance(value, dict):
            out.extend((key, *p) for p in leaf_paths(value))
        else:
            out.append((key,))
    return out


def field_names() -> list[str]:
    """Every single-field keyword the config accepts (optional fields absent from the
    defaults, like ``task_target_height_m`` or ``task_lift_leg``, are accepted too)."""
    return ["_".join(p) for p in leaf_paths()] + ["robot_mass_preset", "motor_preset"]


def _deep_merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _deep_merge(base[key], value)
        elif isinstance(value, Mapping):
            base[key] = _deep_merge({}, value)
        else:
            base[key] = value
    return base


def _place(flat_name: str, value: Any, into: dict[str, Any]) -> None:
    """Puts `value` at the path that `flat_name` denotes, walking the default tree so that
    names with underscores resolve unambiguously (longest matching sub-table first)."""
    table: Mapping[str, Any] = _default_tree()
    target = into
    rest = flat_name
    while True:
        if rest in table and not isinstance(table[rest], dict):
            target[rest] = value  # an existing leaf wins over a sub-table prefix
            return
        subtables = sorted(
            (k for k, v in table.items() if isinstance(v, dict)), key=len, reverse=True
        )
        for key in subtables:
            if rest.startswith(key + "_"):
                table = table[key]
                target = target.setdefault(key, {})
                rest = rest[len(key) + 1 :]
                break
        else:
            target[rest] = value
            return


def _plain(value: Any) -> Any:
    """numpy scalars and arrays (anywhere in nested dicts and lists) to Python values."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


def _load(config: str | os.PathLike[str] | Mapping[str, Any]) -> dict[str, Any]:
    """A partial config table from a dict, a TOML file path or a TOML string. Files are read
    as written (not expanded to the full config), so keywords and presets still apply over
    them."""
    if isinstance(config, Mapping):
        return _deep_merge({}, _plain(config))
    text = os.fspath(config)
    is_path = isinstance(config, os.PathLike) or (
        "\n" not in text and (os.path.exists(text) or text.endswith(".toml"))
    )
    if not is_path:
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"could not parse config TOML: {e}") from e
    try:
        with open(text, "rb") as f:
            return tomllib.load(f)
    except OSError as e:
        raise TripodIOError(f"could not access {text}: {e}", path=text) from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"could not parse config {text}: {e}", origin=text) from e


def build_config(
    task: str | Mapping[str, Any] | None = None,
    config: str | os.PathLike[str] | Mapping[str, Any] | None = None,
    **kwargs: Any,
) -> str:
    """Returns the canonical TOML of the config made from `config` and the keywords.

    `task` (``stand``, ``walk``, ``lift-leg``) sets ``task.kind`` unless a keyword does; a dict
    there is the ``[task]`` section instead.
    Unknown keywords raise :class:`ConfigError` listing the nearest valid names. A
    ``sim_backend`` keyword picks the engine of every episode: it sets
    ``randomization_rapier_episode_share`` (a training config's sim-to-sim share) to 0 unless
    that is given too.
    """
    if kwargs.get("sim_backend") is not None:
        kwargs.setdefault("randomization_rapier_episode_share", 0.0)
    merged: dict[str, Any] = {}
    if isinstance(task, Mapping):
        # `task={...}` is the [task] section (the keyword doubles as the task's name).
        kwargs = {"task": task, **kwargs}
        task = None
    if config is not None:
        _deep_merge(merged, _load(config))
    if task is not None:
        # The task named by the env class or argument wins over a file's.
        merged.setdefault("task", {})["kind"] = task
    sections = {k: kwargs.pop(k) for k in list(kwargs) if k in SECTIONS or k == "action_bounds"}
    for key, value in sections.items():
        if key == "action_bounds":
            merged[key] = value
        elif not isinstance(value, Mapping):
            raise ConfigError(
                f"`{key}` must be a dict of fields of the [{key}] section, got {type(value).__name__}",
                field=key,
            )
        else:
            _deep_merge(merged.setdefault(key, {}), _plain(value))
    for name, value in kwargs.items():
        section = next((s for s in SECTIONS if name.startswith(s + "_")), None)
        if section is None:
            import difflib

            close = difflib.get_close_matches(name, field_names(), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise ConfigError(
                f"unknown keyword argument `{name}`: config keywords are <section>_<field> "
                f"with section one of {', '.join(SECTIONS)}{hint}",
                field=name,
            )
        if value is None:
            continue
        _place(name, _plain(value), merged)
    return _native.normalize_config(merged)


def parse_set(items: list[str] | None) -> dict[str, Any]:
    """The keywords of repeated ``--set KEY=VALUE`` options (train, evaluate): each value as
    TOML reads it (``1e-3``, ``true``, ``[0.1, 0.2]``), else as text. A malformed item is a
    :class:`ConfigError`."""
    bad = [kv for kv in items or [] if "=" not in kv or not kv.split("=", 1)[0].strip()]
    if bad:
        raise ConfigError(f"--set {bad[0]!r}: expected KEY=VALUE, e.g. --set task_max_episode_steps=500",
                          field="--set")
    out: dict[str, Any] = {}
    for kv in items or []:
        key, text = kv.split("=", 1)
        try:
            out[key.strip()] = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = text
    return out


#: The robot tables a mass preset sets (replaced, not merged, by :func:`override_config`).
_INERTIAL_TABLES = ("platform", "hip", "thigh", "shank")


def override_config(config_toml: str, **kwargs: Any) -> str:
    """A complete config (a run's ``config.toml``) with keywords changed, as
    :func:`build_config` takes them. ``robot_mass_preset`` replaces the config's link
    inertials by the preset's (a complete config spells them out, which would otherwise win
    over the preset)."""
    base = tomllib.loads(config_toml)
    if kwargs.get("robot_mass_preset") is not None:
        for table in _INERTIAL_TABLES:
            base.get("robot", {}).pop(table, None)
    return build_config(None, base, **kwargs)


def env_id(task: str) -> str:
    """The registered gymnasium id of `task` (``lift-leg`` is ``tripod_gym/LiftLeg-v0``)."""
    return "tripod_gym/" + "".join(part.capitalize() for part in task.split("-")) + "-v0"


def check_task_of(kind: str, task: Any, config: Any, kwargs: Mapping[str, Any]) -> None:
    """An env whose id fixes its task (``tripod_gym/Walk-v0`` is ``walk``) refuses arguments
    that ask for another, instead of letting one silently win: the `task` argument (a name,
    or a ``[task]`` dict with ``kind``), a ``task_kind`` keyword, a ``task={...}`` section and
    the `config`'s ``[task] kind``. Raises :class:`ConfigError` naming the argument."""
    asked: list[tuple[str, Any]] = []
    if isinstance(task, Mapping):
        asked.append(("task['kind']", task.get("kind")))
    elif task is not None:
        asked.append(("task", task))
    section = kwargs.get("task")
    if isinstance(section, Mapping):
        asked.append(("task['kind']", section.get("kind")))
    asked.append(("task_kind", kwargs.get("task_kind")))
    if config is not None:
        table = _load(config).get("task", {})
        if isinstance(table, Mapping):
            asked.append(("the config's [task] kind", table.get("kind")))
    for source, value in asked:
        if value is not None and value != kind:
            others = ", ".join(f"{t!r}" for t in TASKS if t != kind)
            raise ConfigError(
                f"{env_id(kind)} is the {kind!r} task, but {source} asks for {value!r}: make the id "
                f"of that task instead (tasks: {others}), or leave the kind out",
                field="task.kind", value=str(value), reason=f"this env is {kind!r}")


SEED_LIMIT = 2**64


def check_seed(seed: Any, what: str = "seed") -> int:
    """`seed` as an int in [0, 2**64), or :class:`SeedError`."""
    from .errors import SeedError

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise SeedError(f"{what} must be an integer, got {type(seed).__name__}")
    if not 0 <= int(seed) < SEED_LIMIT:
        raise SeedError(f"{what} = {seed} outside [0, 2**64)")
    return int(seed)


class Seeding:
    """Per-env seeding, written once for :class:`tripod_gym.TripodEnv`,
    :class:`tripod_gym.vector.TripodVectorEnv` and :class:`tripod_gym.sb3.TripodVecEnv`: an
    explicit seed restarts an env's generator; None continues it once the env was seeded,
    and before that draws fresh entropy from `entropy` (as gymnasium does)."""

    def __init__(self, num_envs: int) -> None:
        self.seeded = np.zeros(num_envs, np.bool_)

    def resolve(self, per_env: list[Any], selected: NDArray[np.bool_],
                entropy: np.random.Generator) -> list[int | None]:
        """The seed each env resets with (None: continue), every explicit one checked."""
        seeds = [None if s is None else check_seed(s, f"seed[{i}]") for i, s in enumerate(per_env)]
        return [int(entropy.integers(0, 2**63 - 1)) if s is None and sel and not done else s
                for s, sel, done in zip(seeds, selected.tolist(), self.seeded.tolist())]

    def reset(self, native: Any, per_env: list[Any], selected: NDArray[np.bool_],
              entropy: np.random.Generator | None = None) -> tuple[Any, Any]:
        """Resets the `selected` envs of a ``NativeVecEnv``; returns its ``(obs, info)``."""
        seeds = self.resolve(per_env, selected, entropy or np.random.default_rng())
        explicit = selected & np.array([s is not None for s in seeds])
        carry_on = selected & ~explicit
        out = None
        if explicit.any():
            out = native.reset(None, [0 if s is None else s for s in seeds], explicit)
        if carry_on.any():
            out = native.reset(None, None, carry_on)
        self.seeded |= selected
        assert out is not None, "at least one env is selected"
        return out


def check_count(value: Any, what: str) -> int:
    """A positive integer count, or :class:`ConfigError`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"invalid config: `{what}` = {value!r}: must be an integer >= 1",
                          field=what)
    return int(value)
