"""``python -m tripod_gym evaluate RUN``: mean return, forward speed and falls per episode of
a trained policy, on fresh seeds, with the run's config.

The deterministic policy (the default) runs as every other consumer runs it: the run's
``policy.onnx`` (exported first if missing), normalisation included, in Rust
(:mod:`tripod_gym.policies`), so its returns equal ``tripod rollout --policy RUN``'s on the
same seeds. ``--stochastic`` samples actions from the SB3 model instead (the policy file
holds only the deterministic actor). ``--baselines`` gives the report of
:mod:`tripod_gym.report` instead: the run beside standing still and the scripted gaits."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import _args


def evaluation_name(episodes: int, seed: int, deterministic: bool) -> str:
    """The file an evaluation writes into its run folder by default: its own name per
    evaluation, so that none overwrites another (the main job's is ``evaluation.json``)."""
    mode = "deterministic" if deterministic else "stochastic"
    return f"evaluation-{mode}-{episodes}ep-seed{seed}.json"


def _check_outputs(run: Path, paths: list[Path | None], force: bool) -> None:
    """Refuses a folder that is not a run, and existing output files unless `force` (nothing
    is overwritten unasked)."""
    from .errors import TripodIOError

    if not (run / "config.toml").is_file():
        raise TripodIOError(f"{run}: not a run folder (no config.toml; `python -m tripod_gym "
                            f"train` makes one)", path=str(run))
    for path in paths:
        if path is not None and Path(path).exists() and not force:
            raise TripodIOError(f"{path} exists: pass --force to overwrite it, or name another "
                                f"file", path=str(path))


def evaluate(run: Path, episodes: int = 16, n_envs: int = 8, seed: int = 123_456,
             deterministic: bool = True, threads: int | None = None,
             record: Path | None = None, out: Path | None = None,
             force: bool = False) -> dict[str, Any]:
    """Runs `episodes` full episodes and returns the statistics, also written to `out`
    (default: ``RUN/`` + :func:`evaluation_name`). With `record`, every episode is recorded
    to that MCAP file (RL data of all envs, env 0 in 3D; read it with
    :func:`tripod_gym.datasets.load_episodes`, open it in Foxglove, replay it with
    ``python -m tripod_gym replay``). An existing `out` or `record` is an error unless
    `force`; everything is checked before anything runs."""
    from .config import check_seed
    from .errors import ConfigError
    from .sb3 import TripodVecEnv

    for name, value in (("episodes", episodes), ("n_envs", n_envs)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"{name} = {value!r}: must be an integer >= 1", field=name,
                              value=str(value), reason=">= 1")
    seed = check_seed(seed)
    out = run / evaluation_name(episodes, seed, deterministic) if out is None else Path(out)
    _check_outputs(run, [out, record], force)
    config_toml = (run / "config.toml").read_text()
    n_envs = max(1, min(n_envs, episodes))
    raw = TripodVecEnv(n_envs, config=config_toml, num_threads=threads, full_info=True)
    env: Any = raw
    act: Callable[[np.ndarray], np.ndarray]
    if deterministic:
        from .export import export
        from .policies import load

        if not (run / "policy.onnx").exists():
            export(run)
        policy = load(run, config=config_toml, num_envs=n_envs)
        act = policy.act
    else:
        import yaml
        from stable_baselines3 import PPO, SAC
        from stable_baselines3.common.base_class import BaseAlgorithm
        from stable_baselines3.common.vec_env import VecNormalize

        hp = yaml.safe_load((run / "hyperparams.yml").read_text())
        algos: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
        model = algos[hp["algo"]].load(run / "model.zip", device="cpu")
        if (run / "vecnormalize.pkl").exists():
            env = VecNormalize.load(str(run / "vecnormalize.pkl"), raw)
            env.training = False
            env.norm_reward = False
        act = lambda obs: model.predict(obs, deterministic=False)[0]  # noqa: E731
    if record is not None:
        raw.start_recording(record, policy=f"{run.resolve()} ({'deterministic' if deterministic else 'stochastic'})",
                            metadata={"run": str(run.resolve())})
    env.seed(seed)
    obs = env.reset()
    returns: list[float] = []
    lengths: list[int] = []
    falls: list[int] = []
    speeds: list[float] = []
    faults = 0
    ep_ret = np.zeros(n_envs)
    ep_len = np.zeros(n_envs, int)
    ep_speed = np.zeros(n_envs)
    started = n_envs
    active = np.ones(n_envs, bool)
    while active.any():
        obs, rewards, dones, infos = env.step(act(obs))
        for i in range(n_envs):
            if not active[i]:
                continue
            ep_ret[i] += rewards[i]
            ep_len[i] += 1
            info = infos[i]
            ep_speed[i] += info["forward_velocity"]
            if dones[i]:
                returns.append(float(ep_ret[i]))
                lengths.append(int(ep_len[i]))
                speeds.append(float(ep_speed[i] / ep_len[i]))
                falls.append(int(not info["TimeLimit.truncated"]))
                faults += int(info["physics_fault"])
                ep_ret[i] = ep_len[i] = ep_speed[i] = 0
                if started < episodes:
                    started += 1
                else:
                    active[i] = False
    stats: dict[str, Any] = {
        "episodes": len(returns),
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "mean_length": float(np.mean(lengths)),
        "mean_forward_velocity_m_per_s": float(np.mean(speeds)),
        "falls_per_episode": float(np.mean(falls)),
        "physics_faults": faults,
        "deterministic": deterministic,
    }
    if record is not None:
        summary = raw.stop_recording()
        assert summary is not None, "recording since the start"
        stats["recording"] = summary["files"][0]
    out.write_text(json.dumps(stats, indent=2))
    stats["written_to"] = str(out)
    return stats


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tripod_gym evaluate", description=__doc__)
    p.add_argument("run", type=Path, help="run folder written by `python -m tripod_gym train`")
    p.add_argument("--episodes", type=_args.count, default=16)
    p.add_argument("--n-envs", type=_args.count, default=8)
    p.add_argument("--seed", type=_args.seed, default=123_456)
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    p.add_argument("--threads", type=_args.count, default=None)
    p.add_argument("--record", type=_args.output_file, default=None,
                   help="record every episode to this MCAP file (e.g. RUN/rollouts.mcap)")
    p.add_argument("--out", type=_args.output_file, default=None,
                   help="the statistics' JSON file (default: RUN/evaluation-MODE-Nep-seedS.json)")
    p.add_argument("--force", action="store_true",
                   help="overwrite an existing --out or --record file")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="with --baselines: evaluate under a changed config, e.g. --set "
                        "sim_backend=rapier, --set randomization_enabled=true (domain "
                        "randomisation and pushes), --set robot_mass_preset=simple (repeatable)")
    p.add_argument("--baselines", action="store_true",
                   help="instead: the per-episode report (tracking errors, reward shares, falls, "
                        "energy per metre) of the run, the zero policy and the scripted gaits on "
                        "seeds SEED..SEED+EPISODES-1 (written to RUN/baselines-Nep-seedS.json)")
    a = p.parse_args(argv)
    if a.set and not a.baselines:
        p.error("--set needs --baselines (the plain evaluation uses the run's own config)")
    if a.baselines:
        baselines_main(a)
        return
    s = evaluate(a.run, a.episodes, a.n_envs, a.seed, not a.stochastic, a.threads, a.record,
                 out=a.out, force=a.force)
    print(f"{s['episodes']} episodes ({'deterministic' if s['deterministic'] else 'stochastic'})")
    print(f"  mean return:       {s['mean_return']:.2f} +- {s['std_return']:.2f}")
    print(f"  mean length:       {s['mean_length']:.1f} steps")
    print(f"  forward velocity:  {s['mean_forward_velocity_m_per_s']:.3f} m/s")
    print(f"  falls per episode: {s['falls_per_episode']:.2f}")
    print(f"  physics faults:    {s['physics_faults']}")
    if "recording" in s:
        print(f"  recorded to:       {s['recording']}")
    print(f"  statistics:        {s['written_to']}")


def baselines_main(a: argparse.Namespace) -> None:
    """``evaluate RUN --baselines``: see :mod:`tripod_gym.report`."""
    from .config import override_config, parse_set
    from .export import export
    from .report import baselines, format_table

    run: Path = a.run
    overrides = parse_set(a.set)
    # Each changed config gets its own file (nothing overwrites another evaluation).
    tag = "".join(f"-{k}={v}" for k, v in overrides.items()).replace("/", "_").replace(" ", "")
    out = a.out or run / f"baselines-{a.episodes}ep-seed{a.seed}{tag}.json"
    _check_outputs(run, [out], a.force)
    config_toml = (run / "config.toml").read_text()
    if overrides:
        config_toml = override_config(config_toml, **overrides)
    if not (run / "policy.onnx").exists():
        export(run)
    reports = baselines(str(run), config_toml, a.episodes, a.seed, a.threads)
    for r in reports:
        r["config_overrides"] = overrides
    changed = f", config with {', '.join(a.set)}" if a.set else ""
    print(f"{a.episodes} episodes per policy, seeds {a.seed}..{a.seed + a.episodes - 1}{changed} "
          f"(tracking errors: step by step and over 1 s windows; shares of each term's maximum)")
    print(format_table(reports))
    out.write_text(json.dumps(reports, indent=2))
    print(f"  per episode:       {out}")


if __name__ == "__main__":
    main()
