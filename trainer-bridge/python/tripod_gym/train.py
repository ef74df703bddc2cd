"""``python -m tripod_gym train``: train a gait with stable-baselines3 on the native batch.

Hyperparameters come from ``tripod_gym/hyperparams/<algo>.yml`` (rl-zoo3's format, one entry
per env id); command-line flags override the budget, env count and seed, and
``--hyperparams KEY:VALUE`` any entry, as rl-zoo3's does. Everything a run
produces lands in one folder:

- ``config.toml`` (the full env config) and ``hyperparams.yml`` (what was used);
- ``tensorboard/`` (SB3 logs), ``monitor.csv`` (every training episode);
- ``checkpoints/`` (periodic), ``eval/evaluations.npz`` and ``best_model.zip`` (periodic
  deterministic evaluation on separate envs with synced normalisation);
- ``model.zip`` (final policy), ``vecnormalize.pkl`` (observation normalisation),
  ``policy.onnx`` (the exported policy: normalisation, deterministic actor and clipping, with
  its contract; what rollouts, evaluation and the robot run, see ``python -m tripod_gym export``),
  ``learning_curve.png`` and ``summary.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from . import ENV_IDS
from .config import build_config, parse_set
from .errors import ConfigError

ALGOS = ("ppo", "sac")
#: The hyperparameter files' name for :class:`tripod_gym.symmetry.MirrorPolicy` (PPO).
MIRROR_POLICY = "MirrorMlpPolicy"
TASK_IDS = {task: env_id for env_id, task in ENV_IDS.items()}


def load_hyperparams(algo: str, env_id: str) -> dict[str, Any]:
    """The hyperparameter entry of `env_id` in the packaged ``<algo>.yml``."""
    import yaml

    text = resources.files("tripod_gym").joinpath("hyperparams", f"{algo}.yml").read_text()
    table = yaml.safe_load(text)
    if env_id not in table:
        raise KeyError(f"no {algo} hyperparameters for {env_id} (have {sorted(table)})")
    return dict(table[env_id])


def _eval_kwargs(text: Any, key: str = "hyperparams") -> Any:
    """rl-zoo3 stores policy_kwargs and normalize as Python expressions."""
    if not isinstance(text, str):
        return text
    import torch.nn as nn

    try:
        return eval(text, {"__builtins__": {}},  # noqa: S307
                    {"dict": dict, "nn": nn, "True": True, "False": False, "None": None})
    except Exception as e:  # a NameError, SyntaxError, ...: the user's expression
        raise ConfigError(f"{key} {text!r}: not a Python expression of dict, nn, True, False "
                          f"and None ({type(e).__name__}: {e})", field=key) from None


#: The entries rl-zoo3 reads as schedules: a number, or ``lin_<start>`` (falls linearly to 0).
SCHEDULES = ("learning_rate", "clip_range", "clip_range_vf")


def _schedules(hp: dict[str, Any]) -> None:
    """rl-zoo3's ``lin_<start>`` schedules (``learning_rate: lin_3e-4``) as SB3 schedules, in
    place: the value falls linearly from start to 0 over the training budget."""
    from stable_baselines3.common.utils import LinearSchedule

    for key in SCHEDULES:
        value = hp.get(key)
        if isinstance(value, str):
            kind, _, start = value.partition("_")
            try:
                if kind != "lin":
                    raise ValueError(kind)
                hp[key] = LinearSchedule(float(start), 0.0, 1.0)
            except ValueError:
                raise ConfigError(f"{key} {value!r}: a number or lin_<start> (rl-zoo3's linear "
                                  "schedule)", field=key) from None


def algo_class(algo: str) -> Any:
    """The SB3 class of `algo` (one of :data:`ALGOS`)."""
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[algo]


#: Entries of the hyperparameter files that are not the algorithm's keywords (rl-zoo3's).
ZOO_KEYS = ("n_envs", "n_timesteps", "normalize", "policy", "vec_env_wrapper", "env_kwargs",
            "callback")


def callbacks_from(entry: Any) -> list[Any]:
    """rl-zoo3's ``callback`` entry as callbacks: a dotted class name, or a list of them, each
    either a name or a one-entry mapping from the name to its keywords
    (``[{'tripod_gym.exploration.NoiseCeiling': {'final_std': 0.1}}]``)."""
    from stable_baselines3.common.callbacks import BaseCallback

    if entry is None:
        return []
    out = []
    for item in entry if isinstance(entry, list) else [entry]:
        name, kwargs = (next(iter(item.items())) if isinstance(item, dict) and len(item) == 1
                        else (item, {}))
        factory = _import_dotted(name, f"callback {item!r}: not an importable class, or a "
                                 "one-entry mapping from one to its keywords", "callback")
        if not isinstance(kwargs, dict):
            raise ConfigError(f"callback {item!r}: its keywords are not a mapping", field="callback")
        try:
            callback = factory(**kwargs)
        except TypeError as e:
            raise ConfigError(f"callback {item!r}: {e}", field="callback") from None
        if not isinstance(callback, BaseCallback):
            raise ConfigError(f"callback {item!r}: not an SB3 BaseCallback", field="callback")
        out.append(callback)
    return out


def parse_hyperparams(algo: str, items: list[str]) -> dict[str, Any]:
    """``--hyperparams KEY:VALUE ...`` as entries. A value is a Python literal where it is one
    (``0.1``, ``False``, ``None``, ``(8, 'step')``), as rl-zoo3 evaluates it, else its text:
    schedules (``lin_3e-4``) and rl-zoo3's expressions (``dict(net_arch=[64])``) are read
    later. A value replaces the file's whole entry (for env keywords use ``--set``). Unknown
    keys and bad budgets are typed errors here, not a TypeError from the algorithm."""
    import ast
    import inspect

    # Less what train sets itself.
    known = {k for k in inspect.signature(algo_class(algo)).parameters
             if not k.startswith("_")} - {"self", "env", "device", "seed", "verbose", "tensorboard_log"}
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition(":")
        if not sep or key not in known | set(ZOO_KEYS):
            raise ConfigError(f"--hyperparams {item!r}: KEY:VALUE with KEY one of "
                              f"{sorted(known | set(ZOO_KEYS))}", field="hyperparams")
        value: Any = text
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            pass
        if key in ("n_envs", "n_timesteps") and not (
                isinstance(value, (int, float)) and not isinstance(value, bool)
                and value >= 1 and float(value).is_integer()):
            raise ConfigError(f"--hyperparams {item!r}: a whole number >= 1", field=key)
        out[key] = value
    return out


def _import_dotted(name: Any, error: str, field: str) -> Any:
    """The object a dotted name (``module.attr``, as rl-zoo3 writes classes) names, or a
    ConfigError with `error` for `field`."""
    import importlib

    module, _, attr = str(name).rpartition(".")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError):
        raise ConfigError(error, field=field) from None


def vec_env_wrapper(name: Any) -> Any:
    """rl-zoo3's ``vec_env_wrapper`` entry (a dotted class name, e.g.
    ``tripod_gym.critic.CriticObs``) as the class; no entry: a pass-through."""
    if name is None:
        return lambda env: env
    return _import_dotted(name, f"vec_env_wrapper {name!r}: not an importable class",
                          "vec_env_wrapper")


def read_monitor(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Episode returns and lengths from an SB3 monitor file (one JSON header line, then CSV
    with columns r, l, t)."""
    import csv

    if not path.exists():
        return np.zeros(0), np.zeros(0, int)
    with path.open() as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    return (np.array([float(r["r"]) for r in rows]), np.array([int(r["l"]) for r in rows]))


def plot_learning_curve(run: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4))
    ret, lengths = read_monitor(run / "monitor.csv")
    if len(ret):
        steps = np.cumsum(lengths)
        window = max(1, min(50, len(ret) // 10))
        smooth = np.convolve(ret, np.ones(window) / window, mode="valid")
        ax.plot(steps, ret, ".", alpha=0.2, label="training episodes")
        ax.plot(steps[window - 1 :], smooth, label=f"training, mean of {window}")
    ev = run / "eval" / "evaluations.npz"
    if ev.exists():
        data = np.load(ev)
        mean = data["results"].mean(axis=1)
        std = data["results"].std(axis=1)
        ax.errorbar(data["timesteps"], mean, yerr=std, fmt="o-", label="evaluation (deterministic)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("episode return")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    out = run / "learning_curve.png"
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _fixed_set_eval(base: Any) -> Any:
    """SB3's EvalCallback (`base`, imported lazily) made to play the same episodes at every
    evaluation: its env is reseeded first, so every point of the learning curve has the same
    seeds, commands and randomisation and the curve compares policies, not draws (4 episodes
    of commands drawn anew each time varied by +-300 on their own). The first evaluation is
    of the untrained policy, at step 0: where the curve starts."""

    class FixedSetEval(base):  # type: ignore[misc,valid-type]
        def __init__(self, eval_env: Any, *, eval_seed: int, **kwargs: Any) -> None:
            super().__init__(eval_env, **kwargs)
            self.eval_seed = eval_seed

        def _on_training_start(self) -> None:
            super()._on_training_start()
            if self.eval_freq > 0:
                self._on_step()  # n_calls is 0: an evaluation

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.seed(self.eval_seed)
            return bool(super()._on_step())

    return FixedSetEval


def _learner_threads(base: Any, collect: int, learn: int) -> Any:
    """A callback (`base`: SB3's BaseCallback, imported lazily) that gives torch `learn`
    threads for each policy update and `collect` while the rollout is collected. Collecting
    alternates the simulation (every core) with small forward passes, so one torch thread
    there; the update runs alone, and on 2 cores two threads cut PPO's update from 17.5 s to
    10.5 s per 82k steps of Walk (the learner took most of the main job's time)."""
    import torch

    class LearnerThreads(base):  # type: ignore[misc,valid-type]
        def _on_rollout_start(self) -> None:
            torch.set_num_threads(collect)

        def _on_rollout_end(self) -> None:
            torch.set_num_threads(learn)

        def _on_step(self) -> bool:
            return True

    return LearnerThreads()


def _cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def train(args: argparse.Namespace) -> Path:
    import torch
    import yaml
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
    from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

    from .sb3 import TripodVecEnv

    env_id = TASK_IDS[args.task]
    hp = {**load_hyperparams(args.algo, env_id), **parse_hyperparams(args.algo, args.hyperparams)}
    n_envs = int(args.n_envs or hp.pop("n_envs", 8))
    hp.pop("n_envs", None)
    budget = int(args.timesteps if args.timesteps is not None else hp.pop("n_timesteps"))
    hp.pop("n_timesteps", None)
    normalize = _eval_kwargs(hp.pop("normalize", False), "normalize")
    norm_kwargs = normalize if isinstance(normalize, dict) else ({} if normalize else None)
    policy = hp.pop("policy", "MlpPolicy")
    wrapper_name = hp.pop("vec_env_wrapper", None)
    wrapper = vec_env_wrapper(wrapper_name)
    callback_entry = hp.pop("callback", None)
    zoo_callbacks = callbacks_from(callback_entry)
    # rl-zoo3's env_kwargs: config keywords for the env (under --set, which wins).
    env_kwargs = dict(_eval_kwargs(hp.pop("env_kwargs", None), "env_kwargs") or {})
    # What was used, as written (the run's hyperparams.yml): expressions and schedules.
    written = {k: hp[k] for k in ("policy_kwargs", *SCHEDULES) if isinstance(hp.get(k), str)}
    if "policy_kwargs" in hp:
        hp["policy_kwargs"] = _eval_kwargs(hp["policy_kwargs"], "policy_kwargs")
    _schedules(hp)
    if policy == MIRROR_POLICY and args.algo != "ppo":
        raise ConfigError(f"policy {MIRROR_POLICY}: PPO only (the algo is {args.algo})", field="policy")
    cls = algo_class(args.algo)
    aliases = sorted(cls.policy_aliases)
    if policy != MIRROR_POLICY and policy not in aliases:
        raise ConfigError(f"policy {policy!r}: one of {[*aliases, MIRROR_POLICY]}", field="policy")

    # The config is checked before the run folder exists: a bad --set or --config leaves
    # nothing behind.
    parsed = {**env_kwargs, **parse_set(args.set)}
    config_toml = build_config(args.task, args.config, **parsed)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    run = Path(args.out) / f"{args.task}-{args.algo}-{stamp}" if args.run_dir is None else Path(args.run_dir)
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.toml").write_text(config_toml)
    used = {"env_id": env_id, "algo": args.algo, "n_envs": n_envs, "n_timesteps": budget,
            "seed": args.seed, "policy": policy, "normalize": normalize,
            **({"vec_env_wrapper": wrapper_name} if wrapper_name else {}),
            **({"callback": callback_entry} if callback_entry is not None else {}),
            **({"env_kwargs": repr(env_kwargs)} if env_kwargs else {}),
            **{k: written.get(k, repr(v) if k == "policy_kwargs" else v) for k, v in hp.items()}}
    (run / "hyperparams.yml").write_text(yaml.safe_dump(used, sort_keys=False))

    torch.set_num_threads(max(1, args.torch_threads))
    # SB3 builds a torch Normal for every forward pass; its argument checks (a finite mean,
    # a positive std: exp(log_std) always is) took 15% of the rollout's forward at 16 envs.
    torch.distributions.Distribution.set_default_validate_args(False)

    def make(num_envs: int) -> VecEnv:
        return wrapper(TripodVecEnv(num_envs, config=config_toml, num_threads=args.threads))

    train_env: VecEnv = VecMonitor(make(n_envs), filename=str(run / "monitor.csv"))
    eval_env: VecEnv = VecMonitor(make(max(1, min(n_envs, args.eval_episodes))))
    if norm_kwargs is not None:
        train_env = VecNormalize(train_env, gamma=hp.get("gamma", 0.99), **norm_kwargs)
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                **{k: v for k, v in norm_kwargs.items() if k != "norm_reward"})
    train_env.seed(args.seed)

    policy_class: Any = policy
    extra_callbacks = []
    if policy == MIRROR_POLICY:
        from .symmetry import MirrorObsStats, MirrorPolicy, mirror_maps

        policy_class = MirrorPolicy
        hp["policy_kwargs"] = {**hp.get("policy_kwargs", {}), "mirror_task": args.task}
        mirror_maps(args.task, config_toml)  # checks the config's nominal pose
    model = cls(policy_class, train_env, seed=args.seed, device="cpu", verbose=0,
                tensorboard_log=str(run / "tensorboard"), **hp)
    if policy == MIRROR_POLICY:  # the policy's maps: with the critic's blocks where it has them
        extra_callbacks.append(MirrorObsStats(model.policy.maps))
    eval_every = max(1, args.eval_every // n_envs)
    callbacks = [
        CheckpointCallback(save_freq=max(1, args.checkpoint_every // n_envs),
                           save_path=str(run / "checkpoints"), name_prefix="model",
                           save_vecnormalize=True),
        *extra_callbacks,
        *zoo_callbacks,
        # After MirrorObsStats: its step-0 evaluation sees the mirror-symmetrised statistics.
        _fixed_set_eval(EvalCallback)(eval_env, eval_seed=args.seed + 10_000,
                                      n_eval_episodes=args.eval_episodes, eval_freq=eval_every,
                                      log_path=str(run / "eval"), best_model_save_path=str(run),
                                      verbose=0),
    ]
    if args.algo == "ppo":  # SAC updates every few steps, in small batches: one thread
        callbacks.append(_learner_threads(BaseCallback, max(1, args.torch_threads),
                                          max(1, args.learner_threads or _cores())))
    print(f"training {args.algo.upper()} on {env_id}: {budget:,} steps, {n_envs} envs -> {run}",
          flush=True)
    start = time.time()
    model.learn(budget, callback=callbacks, progress_bar=not args.no_progress)
    wall = time.time() - start
    model.save(run / "model.zip")
    vecnorm = train_env if isinstance(train_env, VecNormalize) else None
    if vecnorm is not None:
        vecnorm.save(str(run / "vecnormalize.pkl"))
    from .export import export

    export(run)
    curve = plot_learning_curve(run, f"{args.algo.upper()} on {env_id}")
    summary: dict[str, Any] = {"env_id": env_id, "algo": args.algo, "timesteps": budget,
                               "wall_secs": round(wall, 1),
                               "env_steps_per_sec": round(budget / wall, 1)}
    ev = run / "eval" / "evaluations.npz"
    if ev.exists():
        data = np.load(ev)
        summary["eval_timesteps"] = data["timesteps"].tolist()
        summary["eval_mean_return"] = data["results"].mean(axis=1).round(3).tolist()
    (run / "summary.json").write_text(json.dumps(summary, indent=2))
    print(f"done in {wall:.0f} s ({budget / wall:,.0f} env steps/s)")
    print(f"  policy:        {run / 'model.zip'} (+ vecnormalize.pkl; policy.onnx: normalisation + actor, run in Rust)")
    print(f"  learning curve: {curve}")
    print(f"  tensorboard:   tensorboard --logdir {run / 'tensorboard'}")
    print(f"  evaluate:      python -m tripod_gym evaluate {run}")
    if getattr(args, "record_episodes", 0) > 0:
        from .evaluate import evaluate

        stats = evaluate(run, episodes=args.record_episodes, threads=args.threads,
                         record=run / "rollouts.mcap", out=run / "evaluation.json")
        print(f"  evaluation:    {stats['episodes']} episodes, return {stats['mean_return']:.1f} "
              f"+- {stats['std_return']:.1f}, {stats['mean_forward_velocity_m_per_s']:.3f} m/s, "
              f"{stats['falls_per_episode']:.2f} falls/episode (evaluation.json)")
        print(f"  rollouts:      {run / 'rollouts.mcap'} (Foxglove; tripod_gym.datasets.load_episodes)")
    return run


def _budget(text: str) -> float:
    """A training budget: a number of env steps >= 1 (``1e6`` is accepted). Zero used to
    fall through to the hyperparameter file's default and train for minutes."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value >= 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 env step, got {text}")
    return value


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", choices=sorted(TASK_IDS), default="stand")
    p.add_argument("--algo", choices=ALGOS, default="ppo")
    p.add_argument("--timesteps", type=_budget, default=None,
                   help="training budget in env steps, >= 1 (default: the hyperparameter file's)")
    p.add_argument("--hyperparams", nargs="+", metavar="KEY:VALUE", default=[],
                   help="override hyperparameter file entries, as rl-zoo3's: e.g. "
                        "--hyperparams learning_rate:lin_3e-4 n_epochs:10 (a value replaces "
                        "the whole entry; env config keywords go to --set)")
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", default=None, help="env config TOML file")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="config keyword, e.g. --set task_max_episode_steps=500 (repeatable)")
    p.add_argument("--out", default="runs", help="parent folder of run folders")
    p.add_argument("--run-dir", default=None, help="exact run folder (default: out/<task>-<algo>-<time>)")
    p.add_argument("--eval-every", type=int, default=100_000, help="env steps between evaluations")
    p.add_argument("--eval-episodes", type=int, default=16,
                   help="episodes per evaluation, run side by side: each point of the "
                        "learning curve is their mean (default 16)")
    p.add_argument("--checkpoint-every", type=int, default=100_000)
    p.add_argument("--threads", type=int, default=None, help="simulation threads (default: all cores)")
    p.add_argument("--torch-threads", type=int, default=1,
                   help="torch threads while collecting rollouts (default 1: the simulation "
                        "needs the rest of the cores)")
    p.add_argument("--learner-threads", type=int, default=None,
                   help="torch threads for each PPO update, which runs alone (default: every "
                        "core this process may use)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--record-episodes", type=int, default=0,
                   help="after training, evaluate this many episodes and record them to "
                        "RUN/rollouts.mcap (default: 0, none)")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tripod_gym train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    train(p.parse_args(argv))


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    main()
