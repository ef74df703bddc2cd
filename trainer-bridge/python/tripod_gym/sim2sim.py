"""``python -m tripod_gym sim2sim``: one policy on both physics backends, same seeds, and how
far the two runs drift apart: the standard check before a gait goes to hardware.

Each episode resets a ``reduced`` and a ``rapier`` env from the same seed (same command,
same reset noise, same domain randomisation) and runs the policy closed loop on each env's
own observations. Reported per episode and as medians: returns and lengths on each engine,
the platform's position difference at the end and its RMS over the episode, each engine's
horizontal displacement, and when the platforms first drift 1 cm apart.

Policies: any spec of :mod:`tripod_gym.policies`, run in Rust: a run folder or policy file
(learned, with the config it was trained with), ``zero`` (hold the nominal pose),
``random[:SEED]`` (seeded uniform actions, identical on both engines; without a seed, each
episode's) or a scripted gait (``shift-and-lift``, ``kick-and-swing``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from . import _args
from .envs import TripodEnv
from .config import TASKS
from .policies import Policy, load


def compare(policy: str | Path, task: str | None = None, episodes: int = 4, seed: int = 0,
            max_steps: int | None = None, **config: Any) -> dict[str, Any]:
    """Runs `episodes` episodes of `policy` on both backends; returns the report. The task
    defaults to a learned policy's own, else walk."""
    probe = load(policy)
    if "config" not in config:
        config["config"] = probe.config_toml  # a learned policy's own, else the defaults
    if task is None and probe.metadata is None:
        task = "walk"
    envs = {b: TripodEnv(task=task, sim_backend=b, **config) for b in ("reduced", "rapier")}
    dt = 1.0 / float(envs["reduced"].metadata["render_fps"])
    rows = []
    for ep in range(episodes):
        ep_seed = seed + ep
        acts: dict[str, Policy] = {b: load(policy, env=envs[b], seed=ep_seed) for b in envs}
        traj: dict[str, list[np.ndarray]] = {b: [] for b in envs}
        out: dict[str, dict[str, Any]] = {}
        for b, env in envs.items():
            obs, info = env.reset(seed=ep_seed)
            ret, steps, fell = 0.0, 0, False
            while True:
                obs, reward, terminated, truncated, info = env.step(acts[b].act(obs))
                ret += float(reward)
                steps += 1
                traj[b].append(np.array([info["base_x"], info["base_y"], info["base_height"]]))
                if terminated or truncated or (max_steps is not None and steps >= max_steps):
                    fell = bool(terminated)
                    break
            out[b] = {"return": ret, "steps": steps, "terminated": fell}
        n = min(len(traj["reduced"]), len(traj["rapier"]))
        a, c = np.array(traj["reduced"][:n]), np.array(traj["rapier"][:n])
        gap = np.linalg.norm(a - c, axis=1)
        apart = np.nonzero(gap > 0.01)[0]
        rows.append({
            "seed": ep_seed,
            "reduced": out["reduced"],
            "rapier": out["rapier"],
            "return_difference": out["reduced"]["return"] - out["rapier"]["return"],
            "final_position_difference_m": float(gap[-1]),
            "rms_position_difference_m": float(np.sqrt(np.mean(gap ** 2))),
            "first_1cm_apart_s": float(apart[0] * dt) if len(apart) else None,
            "reduced_displacement_m": float(np.linalg.norm(a[-1, :2] - a[0, :2])),
            "rapier_displacement_m": float(np.linalg.norm(c[-1, :2] - c[0, :2])),
        })
    for env in envs.values():
        env.close()
    med = lambda key: float(np.median([r[key] for r in rows]))  # noqa: E731
    return {
        "policy": str(policy),
        "task": envs["reduced"].task,
        "episodes": rows,
        "median_abs_return_difference": float(np.median([abs(r["return_difference"]) for r in rows])),
        "median_final_position_difference_m": med("final_position_difference_m"),
        "median_rms_position_difference_m": med("rms_position_difference_m"),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m tripod_gym sim2sim", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default="zero", help="a run folder, a policy file (.onnx), 'zero', 'random[:SEED]' or a scripted gait ('shift-and-lift', 'kick-and-swing') (default: zero)")
    ap.add_argument("--task", default=None, choices=TASKS, help="default: a learned policy's own, else walk")
    ap.add_argument("--episodes", type=_args.count, default=4)
    ap.add_argument("--seed", type=_args.seed, default=0)
    ap.add_argument("--max-steps", type=_args.count, default=None, help="cut episodes at this many control steps")
    ap.add_argument("--json", type=_args.output_file, default=None, help="also write the report here")
    args = ap.parse_args(argv)
    report = compare(args.policy, args.task, args.episodes, args.seed, args.max_steps)
    print(f"sim-to-sim, policy {report['policy']}, task {report['task']}: reduced vs rapier")
    print(f"{'seed':>5} {'return R':>9} {'return r':>9} {'steps R/r':>10} {'final gap':>10} {'rms gap':>8} {'1 cm at':>8}")
    for r in report["episodes"]:
        apart = "-" if r["first_1cm_apart_s"] is None else f"{r['first_1cm_apart_s']:.2f} s"
        print(f"{r['seed']:>5} {r['reduced']['return']:>9.2f} {r['rapier']['return']:>9.2f} "
              f"{r['reduced']['steps']:>4}/{r['rapier']['steps']:<5} "
              f"{r['final_position_difference_m']:>8.3f} m {r['rms_position_difference_m']:>6.3f} m {apart:>8}")
    print(f"median |return difference| {report['median_abs_return_difference']:.3f}, "
          f"median final position difference {report['median_final_position_difference_m']:.3f} m")
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
