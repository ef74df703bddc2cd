"""``python -m tripod_gym evaluate RUN``: mean return, forward speed and falls per episode of
a trained policy, with the run's config.

The deterministic policy (the default) runs as every other consumer runs it: the run's
``policy.onnx`` (exported first if missing), normalisation included, in Rust
(:mod:`tripod_gym.policies`). The evaluation is ``tripod rollout --policy RUN`` read back,
episode ``k`` from seed ``SEED + k``: the episodes of a rollout, of ``--baselines`` and of
``--ray`` (sharded on a Ray cluster, :mod:`tripod_gym.distributed`) on the same seeds. ``--stochastic`` samples actions from the SB3 model instead (the policy file
holds only the deterministic actor). ``--baselines`` gives the report of
:mod:`tripod_gym.report` instead: the run beside standing still and the scripted gaits."""

from __future__ import annotations

import argparse
import json
import tomllib
from pathlib import Path
from typing import Any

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
        if path is not None and Path(path).is_dir() and not (Path(path) / "manifest.json").is_file():
            raise TripodIOError(f"{path} is a directory that is not a sharded recording: name a "
                                f"file (or, with --ray, a new directory)", path=str(path))


def evaluate(run: Path, episodes: int = 16, n_envs: int = 8, seed: int = 123_456,
             deterministic: bool = True, threads: int | None = None,
             record: Path | None = None, out: Path | None = None,
             force: bool = False, ray: str | None = None, workers: int = 2) -> dict[str, Any]:
    """Runs episodes ``0 .. episodes - 1``, episode ``k`` from seed ``seed + k`` (in
    `n_envs` envs stepped together; the numbers do not depend on it), and returns the
    statistics, also written to `out` (default: ``RUN/`` + :func:`evaluation_name`). With
    `record`, every episode is recorded to that MCAP file (RL data of all envs, env 0 in 3D;
    read it with :func:`tripod_gym.datasets.load_episodes`, open it in Foxglove, replay it
    with ``python -m tripod_gym replay``). With `ray` (``""``: a local cluster; or an
    address), the deterministic evaluation runs sharded on Ray (:mod:`tripod_gym.distributed`,
    `workers` tasks at a time), with the same numbers; `record` then names a directory. An
    existing `out` or `record` is an error unless `force`; everything is checked before
    anything runs."""
    from .config import check_seed
    from .errors import ConfigError

    record = None if record is None else Path(record)
    for name, value in (("episodes", episodes), ("n_envs", n_envs), ("workers", workers)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"{name} = {value!r}: must be an integer >= 1", field=name,
                              value=str(value), reason=">= 1")
    if record is not None and not Path(record).resolve().parent.is_dir():
        from .errors import TripodIOError

        raise TripodIOError(f"{record}: its directory does not exist", path=str(record))
    if ray is not None and not deterministic:
        raise ConfigError("--ray evaluates the deterministic policy (policy.onnx, in Rust); "
                          "--stochastic runs the SB3 model in one process",
                          field="ray", value=ray, reason="deterministic only")
    seed = check_seed(seed)
    out = run / evaluation_name(episodes, seed, deterministic) if out is None else Path(out)
    _check_outputs(run, [out, record], force)
    n_envs = max(1, min(n_envs, episodes))
    if deterministic:
        rows = _deterministic(run, episodes, n_envs, seed, threads, record, ray, workers)
    else:
        rows = _stochastic(run, episodes, n_envs, seed, threads, record)
    returns = [r["return"] for r in rows]
    stats: dict[str, Any] = {
        "episodes": len(rows),
        "mean_return": float(np.mean(returns)),
        "std_return": float(np.std(returns)),
        "mean_length": float(np.mean([r["length"] for r in rows])),
        "mean_forward_velocity_m_per_s": float(np.mean([r["speed"] for r in rows])),
        "falls_per_episode": float(np.mean([r["fell"] for r in rows])),
        "physics_faults": int(sum(r["fault"] for r in rows)),
        "deterministic": deterministic,
        # Inclusive, as --baselines prints them (stochastic: env i's generator from seed + i).
        "seeds": [seed, seed + episodes - 1] if deterministic else None,
        "returns": returns,
    }
    if record is not None:
        stats["recording"] = str(record)
    out.write_text(json.dumps(stats, indent=2))
    stats["written_to"] = str(out)
    return stats


def _export(run: Path) -> None:
    """Exports a run that lacks its policy file (that needs the train extra)."""
    try:
        from .export import export

        export(run)
    except ModuleNotFoundError as e:
        raise ModuleNotFoundError(f"{run} has no policy.onnx yet; exporting it needs the train "
                                  f"extra: pip install 'tripod-gym[train]'", name=e.name) from e


def _row(ret: float, length: int, speed_sum: float, fell: bool, fault: bool) -> dict[str, Any]:
    return {"return": float(ret), "length": int(length), "speed": float(speed_sum / length),
            "fell": bool(fell), "fault": bool(fault)}


def _deterministic(run: Path, episodes: int, n_envs: int, seed: int, threads: int | None,
                   record: Path | None, ray: str | None, workers: int) -> list[dict[str, Any]]:
    """The run's policy file in Rust: the episode-indexed rollout of ``tripod rollout
    --policy RUN`` (locally or on Ray), its episodes read back in episode order."""
    import shutil
    import tempfile
    import warnings

    from .datasets import load_episodes
    from .errors import InternalError
    from .rollout import rollout

    if not (run / "policy.onnx").exists():
        _export(run)
    run = run.resolve()
    heavy = [0] if record is not None else []
    # On Ray the workers write the files, so the scratch space is inside the run folder
    # (which every node must see), not in this machine's temporary directory.
    with tempfile.TemporaryDirectory(dir=run if ray is not None else None,
                                     prefix=".evaluate-") as tmp:
        dest = Path(tmp) / "rollout"
        if ray is not None:
            from .distributed import rollout_on_ray

            args = ["--policy", str(run / "policy.onnx"), "--config", str(run / "config.toml"),
                    "--envs", str(n_envs), "--seed", str(seed),
                    "--heavy-envs", ",".join(str(i) for i in heavy)]
            rollout_on_ray(args, out=dest, episodes=episodes, address=ray or None,
                           workers=workers, worker_threads=threads or 1)
        else:
            rollout(str(run / "policy.onnx"), dest, envs=n_envs, episodes=episodes, seed=seed,
                    threads=threads, config=run / "config.toml", heavy_envs=heavy)
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # every episode is complete here
            eps = sorted(load_episodes(dest), key=lambda e: int(e.seed or 0))
        if [e.seed for e in eps] != list(range(seed, seed + episodes)):
            raise InternalError(f"the rollout recorded seeds {[e.seed for e in eps][:5]}..., "
                                f"not each of {seed}..{seed + episodes - 1} once")
        if record is not None:
            if record.is_dir():
                shutil.rmtree(record)  # a sharded recording; _check_outputs allowed it
            elif record.exists():
                record.unlink()
            if ray is not None:
                shutil.move(str(dest), record)  # the manifest's paths are relative
            else:
                files = sorted(dest.glob("*.mcap"))
                if len(files) != 1:
                    raise InternalError(f"the rollout wrote {len(files)} shards, not one")
                shutil.move(str(files[0]), record)
    return [_row(e.episode_return, len(e), float(e.infos["forward_velocity"][1:].sum()),
                 bool(e.terminations[-1]), bool(e.infos["physics_fault"][-1])) for e in eps]


def _stochastic(run: Path, episodes: int, n_envs: int, seed: int, threads: int | None,
                record: Path | None) -> list[dict[str, Any]]:
    """Actions sampled from the SB3 model (the policy file holds only the deterministic
    actor), in `n_envs` envs whose generators continue from ``seed + i``."""
    try:
        import yaml
        from stable_baselines3.common.vec_env import VecNormalize

        from .sb3 import TripodVecEnv
    except ModuleNotFoundError as e:
        raise ModuleNotFoundError(f"--stochastic samples from the SB3 model: pip install "
                                  f"'tripod-gym[train]'", name=e.name) from e

    raw = TripodVecEnv(n_envs, config=(run / "config.toml").read_text(), num_threads=threads,
                       full_info=True)
    hp = yaml.safe_load((run / "hyperparams.yml").read_text())
    from .train import algo_class, vec_env_wrapper

    env: Any = vec_env_wrapper(hp.get("vec_env_wrapper"))(raw)
    model = algo_class(hp["algo"]).load(run / "model.zip", device="cpu")
    if (run / "vecnormalize.pkl").exists():
        env = VecNormalize.load(str(run / "vecnormalize.pkl"), env)
        env.training = False
        env.norm_reward = False
    if record is not None:
        raw.start_recording(record, policy=f"{run.resolve()} (stochastic)",
                            metadata={"run": str(run.resolve())})
    env.seed(seed)
    obs = env.reset()
    rows: list[dict[str, Any]] = []
    ep_ret = np.zeros(n_envs)
    ep_len = np.zeros(n_envs, int)
    ep_speed = np.zeros(n_envs)
    started = n_envs
    active = np.ones(n_envs, bool)
    while active.any():
        obs, rewards, dones, infos = env.step(model.predict(obs, deterministic=False)[0])
        for i in np.flatnonzero(active):
            ep_ret[i] += rewards[i]
            ep_len[i] += 1
            ep_speed[i] += infos[i]["forward_velocity"]
            if dones[i]:
                rows.append(_row(ep_ret[i], ep_len[i], ep_speed[i],
                                 not infos[i]["TimeLimit.truncated"], infos[i]["physics_fault"]))
                ep_ret[i] = ep_len[i] = ep_speed[i] = 0
                if started < episodes:
                    started += 1
                else:
                    active[i] = False
    if record is not None:
        raw.stop_recording()
    raw.close()
    return rows


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tripod_gym evaluate", description=__doc__)
    p.add_argument("run", type=Path, help="run folder written by `python -m tripod_gym train`")
    p.add_argument("--episodes", type=_args.count, default=16)
    p.add_argument("--n-envs", type=_args.count, default=8)
    p.add_argument("--seed", type=_args.seed, default=123_456)
    p.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    p.add_argument("--threads", type=_args.count, default=None)
    p.add_argument("--record", type=Path, default=None,
                   help="record every episode to this MCAP file (e.g. RUN/rollouts.mcap; with "
                        "--ray, a directory of shards with its manifest)")
    p.add_argument("--out", type=_args.output_file, default=None,
                   help="the statistics' JSON file (default: RUN/evaluation-MODE-Nep-seedS.json)")
    p.add_argument("--force", action="store_true",
                   help="overwrite an existing --out or --record file")
    p.add_argument("--ray", nargs="?", const="", metavar="ADDRESS", default=None,
                   help="evaluate sharded on Ray (tripod-gym[ray]): a local cluster, or join "
                        "ADDRESS; the same numbers as locally (--record then names a directory)")
    p.add_argument("--workers", type=_args.count, default=2,
                   help="with --ray: Ray tasks at a time (default: 2)")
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
                 out=a.out, force=a.force, ray=a.ray, workers=a.workers)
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
        _export(run)
    reports = baselines(str(run), config_toml, a.episodes, a.seed, a.threads)
    for r in reports:
        r["config_overrides"] = overrides
    # Say which robot the table is on: a run's config keeps its training randomisation.
    randomised = tomllib.loads(config_toml).get("randomization", {}).get("enabled", False)
    changed = f", config with {', '.join(a.set)}" if a.set else (
        f", the run's config (randomisation {'on' if randomised else 'off'})")
    print(f"{a.episodes} episodes per policy, seeds {a.seed}..{a.seed + a.episodes - 1}{changed} "
          "(tracking errors: step by step and over 1 s windows; v bias: the mean of the 1 s "
          "speed errors, + too fast; shares of each term's maximum)")
    print(format_table(reports))
    out.write_text(json.dumps(reports, indent=2))
    print(f"  per episode:       {out}")


if __name__ == "__main__":
    main()
