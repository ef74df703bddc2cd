"""``python -m tripod_gym sim2sim``: one policy on several physics engines, same seeds, and
how far the runs drift apart: the standard check before a gait goes to hardware.

Engines (``--engines``, default ``reduced,rapier``): the two backends, and ``mujoco``, the
exported MJCF simulated by MuJoCo (:mod:`tripod_gym.mujoco_engine`; needs
``tripod-gym[render]``), its joints driven by the motor model at every physics step
(``--servo motor``, default) or by the MJCF's position actuators, the motor's servo gains
mapped to MuJoCo (``--servo mjcf``). Each episode
resets every engine from the same seed (same command, same reset noise, same domain
randomisation, pushes included) and runs the policy closed loop on each engine's own
observations.
Reported per episode, for each engine: return, length, whether it fell (terminated before
the time limit) and its horizontal displacement; against the first engine: the return
difference, the platform's position difference at the end and its RMS over the episode, and
when the platforms first drift 1 cm apart. Then medians and falls per engine.

Policies: any spec of :mod:`tripod_gym.policies`, run in Rust: a run folder or policy file
(learned, with the config it was trained with), ``zero`` (hold the nominal pose),
``random[:SEED]`` (seeded uniform actions, identical on every engine; without a seed, each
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
from .mujoco_engine import SERVOS, MujocoTripodEnv
from .policies import Policy, load

#: The engines ``--engines`` takes.
ENGINES = ("reduced", "rapier", "mujoco")


def _make(engine: str, task: str | None, servo: str, **config: Any) -> Any:
    if engine == "mujoco":
        return MujocoTripodEnv(task=task, servo=servo, **config)
    return TripodEnv(task=task, sim_backend=engine, **config)


def compare(policy: str | Path, task: str | None = None, episodes: int = 4, seed: int = 0,
            max_steps: int | None = None, engines: tuple[str, ...] = ("reduced", "rapier"),
            servo: str = "motor", **config: Any) -> dict[str, Any]:
    """Runs `episodes` episodes of `policy` on each of `engines`; returns the report. The
    task defaults to a learned policy's own, else walk; `servo` is MuJoCo's
    (:data:`tripod_gym.mujoco_engine.SERVOS`)."""
    unknown = [e for e in engines if e not in ENGINES]
    if unknown or len(engines) < 2 or len(set(engines)) != len(engines):
        from .errors import ConfigError

        raise ConfigError(f"engines {list(engines)}: two or more of {list(ENGINES)}, each once")
    probe = load(policy)
    if "config" not in config:
        config["config"] = probe.config_toml  # a learned policy's own, else the defaults
    if task is None and probe.metadata is None:
        task = "walk"
    envs = {e: _make(e, task, servo, **config) for e in engines}
    ref = engines[0]
    dt = 1.0 / float(envs[ref].metadata["render_fps"])
    rows = []
    for ep in range(episodes):
        ep_seed = seed + ep
        acts: dict[str, Policy] = {e: load(policy, env=envs[e], seed=ep_seed) for e in envs}
        traj: dict[str, np.ndarray] = {}
        row: dict[str, Any] = {"seed": ep_seed}
        for e, env in envs.items():
            obs, info = env.reset(seed=ep_seed)
            ret, steps, fell, path = 0.0, 0, False, []
            while True:
                obs, reward, terminated, truncated, info = env.step(acts[e].act(obs))
                ret += float(reward)
                steps += 1
                path.append([info["base_x"], info["base_y"], info["base_height"]])
                if terminated or truncated or (max_steps is not None and steps >= max_steps):
                    fell = bool(terminated)
                    break
            traj[e] = np.array(path)
            row[e] = {"return": ret, "steps": steps, "terminated": fell,
                      "physics_fault": bool(info["physics_fault"]),
                      "displacement_m": float(np.linalg.norm(traj[e][-1, :2] - traj[e][0, :2])),
                      "final_height_m": float(traj[e][-1, 2])}
        row["vs"] = {}
        for e in engines[1:]:
            n = min(len(traj[ref]), len(traj[e]))
            gap = np.linalg.norm(traj[ref][:n] - traj[e][:n], axis=1)
            apart = np.nonzero(gap > 0.01)[0]
            row["vs"][e] = {
                "return_difference": row[ref]["return"] - row[e]["return"],
                "final_position_difference_m": float(gap[-1]),
                "rms_position_difference_m": float(np.sqrt(np.mean(gap ** 2))),
                "first_1cm_apart_s": float(apart[0] * dt) if len(apart) else None,
            }
        rows.append(row)
    for env in envs.values():
        env.close()
    summary = {
        e: {"falls": sum(r[e]["terminated"] for r in rows),
            "median_return": float(np.median([r[e]["return"] for r in rows]))}
        for e in engines
    }
    for e in engines[1:]:
        vs = [r["vs"][e] for r in rows]
        summary[e].update({
            "median_abs_return_difference": float(np.median([abs(v["return_difference"]) for v in vs])),
            "median_final_position_difference_m": float(np.median([v["final_position_difference_m"] for v in vs])),
            "median_rms_position_difference_m": float(np.median([v["rms_position_difference_m"] for v in vs])),
        })
    return {"policy": str(policy), "task": envs[ref].task, "engines": list(engines),
            "mujoco_servo": servo if "mujoco" in engines else None,
            "reference": ref, "episodes": rows, "summary": summary}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m tripod_gym sim2sim", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default="zero", help="a run folder, a policy file (.onnx), 'zero', 'random[:SEED]' or a scripted gait ('shift-and-lift', 'kick-and-swing') (default: zero)")
    ap.add_argument("--task", default=None, choices=TASKS, help="default: a learned policy's own, else walk")
    ap.add_argument("--engines", default="reduced,rapier",
                    help=f"comma-separated, the first the reference: {', '.join(ENGINES)} (default: reduced,rapier; mujoco needs tripod-gym[render])")
    ap.add_argument("--servo", default="motor", choices=list(SERVOS),
                    help="MuJoCo's servo: the motor model at every physics step (default), or the MJCF's linear position actuators")
    ap.add_argument("--episodes", type=_args.count, default=4)
    ap.add_argument("--seed", type=_args.seed, default=0)
    ap.add_argument("--max-steps", type=_args.count, default=None, help="cut episodes at this many control steps")
    ap.add_argument("--json", type=_args.output_file, default=None, help="also write the report here")
    args = ap.parse_args(argv)
    engines = tuple(e.strip() for e in args.engines.split(",") if e.strip())
    report = compare(args.policy, args.task, args.episodes, args.seed, args.max_steps, engines,
                     args.servo)
    ref = report["reference"]
    print(f"sim-to-sim, policy {report['policy']}, task {report['task']}: {' vs '.join(engines)}")
    for e in engines[1:]:
        print(f"\n{ref} vs {e}")
        print(f"{'seed':>5} {'return ' + ref[:3]:>11} {'return ' + e[:3]:>11} {'steps':>9} "
              f"{'final gap':>10} {'rms gap':>8} {'1 cm at':>8}  falls")
        for r in report["episodes"]:
            v = r["vs"][e]
            apart = "-" if v["first_1cm_apart_s"] is None else f"{v['first_1cm_apart_s']:.2f} s"
            fell = ",".join(x for x in (ref, e) if r[x]["terminated"]) or "-"
            print(f"{r['seed']:>5} {r[ref]['return']:>11.2f} {r[e]['return']:>11.2f} "
                  f"{r[ref]['steps']:>4}/{r[e]['steps']:<4} "
                  f"{v['final_position_difference_m']:>8.3f} m {v['rms_position_difference_m']:>6.3f} m "
                  f"{apart:>8}  {fell}")
        s = report["summary"][e]
        print(f"median |return difference| {s['median_abs_return_difference']:.3f}, median final "
              f"position difference {s['median_final_position_difference_m']:.3f} m")
    print("\nfalls: " + ", ".join(f"{e} {report['summary'][e]['falls']}/{len(report['episodes'])}"
                                  for e in engines))
    for e in engines:
        if report["summary"][e]["falls"]:
            print(f"WARNING: the policy fell on {e} in {report['summary'][e]['falls']} episode(s)")
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
