"""``python -m tripod_gym rollout``: batch generation of recorded rollouts.

Runs a policy in ``--envs`` envs stepped together until ``--episodes`` episodes have ended,
recording every one to MCAP shards in ``--out`` (``rollout-00000.mcap``, ...; split with
``--shard-episodes`` or ``--shard-mb``). Policies: a run folder of ``python -m tripod_gym
train`` (its ``policy.npz``, run in numpy, with the run's config), ``random`` (seeded uniform
actions), ``zero`` (hold the nominal pose) or a scripted gait (``shift-and-lift``, ``kick-and-swing``). A progress bar shows episodes, env steps/s and
MB written; a summary ends the run. Ctrl-C or SIGTERM finishes the files properly (summary
and index written) and exits with status 130.

Example::

    python -m tripod_gym rollout --task walk --policy random --envs 64 --episodes 1000 --out data/
    python -c "from tripod_gym.datasets import load_episodes; print(sum(1 for _ in load_episodes('data/')))"
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .gaits import GAITS, ScriptedGait, make_gait
from .sim2sim import npz_policy
from .vector import TripodVectorEnv


def run_config(policy: str) -> str | None:
    """The config of a run folder's policy (None for ``random``, ``zero`` and the gaits)."""
    run = Path(policy)
    return (run / "config.toml").read_text() if run.is_dir() else None


def make_policy(policy: str, venv: TripodVectorEnv,
                seed: int) -> tuple[Callable[[np.ndarray], np.ndarray], list[ScriptedGait] | None]:
    """The batched policy for `venv`, and, for a scripted gait, the gaits (one per env, to
    restart whenever their env resets)."""
    n = venv.num_envs
    run = Path(policy)
    if run.is_dir():
        return npz_policy(run / "policy.npz"), None
    if policy == "random":
        rng = np.random.default_rng(seed)
        return (lambda obs: rng.uniform(-1, 1, (n, 9)).astype(np.float32)), None
    if policy == "zero":
        return (lambda obs: np.zeros((n, 9), np.float32)), None
    if policy in GAITS:
        gaits = [make_gait(policy, venv.config_toml) for _ in range(n)]
        return (lambda obs: np.stack([g.act(o) for g, o in zip(gaits, obs)])), gaits
    raise SystemExit(f"--policy {policy!r}: a run folder, 'random', 'zero' or one of {sorted(GAITS)}")


def rollout(task: str | None, policy: str, envs: int, episodes: int, out: Path, *, seed: int = 0,
            max_episode_steps: int | None = None, shard_episodes: int | None = None,
            shard_mb: int | None = None, heavy_envs: list[int] | None = None,
            threads: int | None = None, progress: bool = True,
            config: str | None = None) -> dict[str, Any]:
    """Records `episodes` complete episodes; returns the summary (also ``out/summary.json``)."""
    config = config or run_config(policy)
    if task is None and config is None:
        task = "walk"
    kwargs: dict[str, Any] = {}
    if max_episode_steps is not None:
        kwargs["task_max_episode_steps"] = max_episode_steps
    venv = TripodVectorEnv(envs, task=task, config=config, num_threads=threads, **kwargs)
    act, gaits = make_policy(policy, venv, seed)
    stop: dict[str, int | None] = {"signal": None}

    def on_signal(signum: int, frame: Any) -> None:
        stop["signal"] = signum

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    venv.start_recording(out, shard=True, shard_max_mb=shard_mb, shard_max_episodes=shard_episodes,
                         heavy_envs=[0] if heavy_envs is None else heavy_envs,
                         policy=str(Path(policy).resolve()) if Path(policy).is_dir() else f"{policy}(seed={seed})")
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=episodes, unit="ep", dynamic_ncols=True)
    t0 = time.perf_counter()
    steps = 0
    try:
        obs, _ = venv.reset(seed=seed)
        pending = np.zeros(envs, bool)
        done_eps = 0
        while done_eps < episodes and stop["signal"] is None:
            obs, _, term, trunc, _ = venv.step(act(obs))
            steps += 1
            if gaits is not None:
                # Next-step autoreset: an env that ended now resets in the next step, so its
                # gait starts over after that one.
                for i in np.flatnonzero(pending):
                    gaits[i].reset()
                pending = term | trunc
            if steps % 16 == 0 or bar is None:
                s = venv.recording_stats() or {}
                now = int(s.get("episodes", 0))
                if bar is not None:
                    bar.update(min(now, episodes) - bar.n)
                    secs = time.perf_counter() - t0
                    bar.set_postfix_str(f"{steps * envs / secs:,.0f} steps/s, {s.get('message_bytes', 0) / 1e6:.1f} MB")
                done_eps = now
    finally:
        summary = venv.stop_recording()
        if bar is not None:
            bar.close()
        for signum, handler in old.items():
            signal.signal(signum, handler)
    secs = time.perf_counter() - t0
    result = {
        "episodes": done_eps, "env_steps": steps * envs, "wall_secs": round(secs, 2),
        "env_steps_per_sec": round(steps * envs / secs, 1), "files": summary["files"],
        "file_bytes": summary["file_bytes"], "message_bytes": summary["message_bytes"],
        "writer_stall_secs": round(summary["stall_secs"], 3),
        "interrupted": stop["signal"] is not None,
    }
    (out / "summary.json").write_text(json.dumps(result, indent=2))
    return result


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tripod_gym rollout", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", choices=["stand", "walk", "lift-leg"], default=None,
                   help="default: the run's task for a run folder, else walk")
    p.add_argument("--policy", default="random",
                   help="a run folder, 'random', 'zero' or a scripted gait ('shift-and-lift', 'kick-and-swing')")
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--out", type=Path, required=True, help="output directory of MCAP shards")
    p.add_argument("--seed", type=int, default=0, help="env i starts from seed + i")
    p.add_argument("--max-episode-steps", type=int, default=None)
    p.add_argument("--shard-episodes", type=int, default=None, help="new shard after N episodes")
    p.add_argument("--shard-mb", type=int, default=None, help="new shard after N MB of messages")
    p.add_argument("--heavy-envs", default="0",
                   help="comma-separated envs with the 3D/joint channels ('' for none)")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--config", default=None, help="env config TOML file")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    heavy = [int(s) for s in a.heavy_envs.split(",") if s.strip()]
    config = Path(a.config).read_text() if a.config else None
    r = rollout(a.task, a.policy, a.envs, a.episodes, a.out, seed=a.seed,
                max_episode_steps=a.max_episode_steps, shard_episodes=a.shard_episodes,
                shard_mb=a.shard_mb, heavy_envs=heavy, threads=a.threads,
                progress=not a.no_progress, config=config)
    print(f"{r['episodes']} episodes, {r['env_steps']:,} env steps in {r['wall_secs']:.1f} s "
          f"({r['env_steps_per_sec']:,.0f} env steps/s); {len(r['files'])} files, "
          f"{r['file_bytes'] / 1e6:.1f} MB on disk, writer stalls {r['writer_stall_secs']:.2f} s")
    for f in r["files"]:
        print(f"  {f}")
    if r["interrupted"]:
        print(f"interrupted: the files above are complete and readable; {r['episodes']} of "
              f"{a.episodes} episodes recorded", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
