"""``python -m tripod_gym bench``: env steps per second of the Rust batch alone and through
each Python API (gymnasium VectorEnv, SB3 VecEnv, and gymnasium's SyncVectorEnv over the
single env for reference), at several env counts, under a workload (``--workload``: small
constant actions, the hold, exploratory random actions, or a scripted walk). Medians of repeated timings; the machine's
load shows in the spread, so compare ratios measured in the same run."""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any, Callable

import numpy as np

from . import _native
from .config import TASKS, build_config


def _rate(step: Callable[[], object], steps: int, num_envs: int) -> float:
    t = time.perf_counter()
    for _ in range(steps):
        step()
    return steps * num_envs / (time.perf_counter() - t)


#: Workloads: what the actions are while timed.
WORKLOADS = {
    "constant": "the same small actions at every step, 0.3 x uniform in [-1, 1] per joint",
    "hold": "zero actions: the standing hold",
    "exploratory": "seeded uniform random actions in [-0.5, 0.5] (targets nominal +- 0.3 "
                   "rad), new at every step (a cycle of 64 batches)",
    "walk": "the shift-and-lift gait's actions, recorded in closed loop over one episode "
            "(1,000 steps) from the timed envs' reset seed and replayed: a walk at each env's "
            "command (the gait's own time not counted)",
}


def walk_actions(config_toml: str, num_envs: int, steps: int = 1000,
                 threads: int | None = None) -> np.ndarray:
    """The shift-and-lift gait's actions ``(steps, num_envs, 9)`` on `num_envs` envs reset
    from seed 0: the gait is open loop but for the command it reads at each cycle, so envs
    reset alike and replaying these batches walk the same walk."""
    from . import policies
    from .vector import TripodVectorEnv

    policy = policies.load("shift-and-lift", config=config_toml, num_envs=num_envs)
    venv = TripodVectorEnv(num_envs, config=config_toml, num_threads=threads)
    try:
        obs, _ = venv.reset(seed=0)
        out = np.empty((steps, num_envs, 9), np.float32)
        for k in range(steps):
            out[k] = policy.act(obs)
            obs, _, terminated, truncated, _ = venv.step(out[k])
            for i in np.flatnonzero(terminated | truncated):
                policy.reset(int(i))
    finally:
        venv.close()
    return out


def workload_actions(workload: str, num_envs: int, config_toml: str | None = None,
                     threads: int | None = None) -> np.ndarray:
    """The action batches of `workload`, ``(cycle, num_envs, 9)`` float32: step k of every
    API takes batch ``k % cycle``. `config_toml` is the env's (the walk records in it)."""
    rng = np.random.default_rng(0)
    if workload == "hold":
        return np.zeros((1, num_envs, 9), np.float32)
    if workload == "constant":
        return (0.3 * rng.uniform(-1, 1, (1, num_envs, 9))).astype(np.float32)
    if workload == "exploratory":
        return rng.uniform(-0.5, 0.5, (64, num_envs, 9)).astype(np.float32)
    if workload == "walk":
        return walk_actions(config_toml or build_config("walk"), num_envs, threads=threads)
    raise ValueError(f"workload {workload!r}: one of {list(WORKLOADS)}")


def _cycled(step: Callable[[np.ndarray], object], batches: np.ndarray) -> Callable[[], object]:
    state = {"k": 0}

    def run() -> object:
        k = state["k"]
        state["k"] = k + 1
        return step(batches[k % len(batches)])

    return run


def bench(task: str, env_counts: list[int], seconds: float, repeats: int,
          threads: int | None, with_sync: bool, workload: str = "constant") -> list[dict[str, Any]]:
    """Times each API `repeats` times, interleaved (Rust, Python vector, SB3, Sync, Rust,
    ...) so that drifts of the machine's speed hit all of them alike; returns medians. Every
    API steps the same action batches (:data:`WORKLOADS`)."""
    import gymnasium as gym

    from .envs import TripodEnv
    from .vector import TripodVectorEnv

    try:
        from .sb3 import TripodVecEnv
    except ImportError:  # SB3 not installed
        TripodVecEnv = None  # type: ignore[assignment,misc]  # noqa: N806

    cfg = build_config(task)
    rows = []
    for n in env_counts:
        # The same actions everywhere, so every API simulates the same thing.
        actions = workload_actions(workload, n, cfg, threads)
        # Size each timing to about `seconds` from a quick probe of the Rust batch.
        probe = _native.bench_batch(cfg, actions, 3, threads)
        steps = max(3, int(seconds * probe / n))
        apis: dict[str, Callable[[], object]] = {}
        vec = TripodVectorEnv(n, task=task, num_threads=threads)
        vec.reset(seed=0)
        apis["gymnasium_vector_env"] = _cycled(vec.step, actions)
        if TripodVecEnv is not None:
            sb3 = TripodVecEnv(n, task=task, num_threads=threads)
            sb3.seed(0)  # the same reset as the others (the walk's recording)
            sb3.reset()
            apis["sb3_vec_env"] = _cycled(sb3.step, actions)
        if with_sync and n <= 64:
            sync = gym.vector.SyncVectorEnv([lambda: TripodEnv(task=task) for _ in range(n)])
            sync.reset(seed=0)
            apis["sync_vector_env"] = _cycled(sync.step, actions)
        for step in apis.values():
            step()  # warm-up
        samples: dict[str, list[float]] = {"rust_batch": [], **{k: [] for k in apis}}
        for _ in range(repeats):
            samples["rust_batch"].append(_native.bench_batch(cfg, actions, steps, threads))
            for name, step in apis.items():
                samples[name].append(_rate(step, steps, n))
        row: dict[str, Any] = {"num_envs": n}
        for name in ("rust_batch", "gymnasium_vector_env", "sb3_vec_env", "sync_vector_env"):
            row[name] = statistics.median(samples[name]) if samples.get(name) else float("nan")
        rows.append(row)
        print(_format_row(row), flush=True)
    return rows


def bench_datasets(envs: int = 64, steps: int = 4000, repeats: int = 5,
                   threads: int | None = None) -> dict[str, float]:
    """Records `steps` vector steps of `envs` envs (walk, episodes of up to 500 steps, small
    random actions) and times :func:`tripod_gym.datasets.load_episodes` over the file: median
    transitions per second into numpy, and the recording's own env steps/s."""
    import tempfile
    from pathlib import Path

    from .datasets import load_episodes
    from .vector import TripodVectorEnv

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        venv = TripodVectorEnv(envs, task="walk", num_threads=threads, task_max_episode_steps=500)
        rng = np.random.default_rng(0)
        venv.start_recording(path)
        venv.reset(seed=0)
        t = time.perf_counter()
        for _ in range(steps):
            venv.step((0.3 * rng.uniform(-1, 1, (envs, 9))).astype(np.float32))
        record_rate = steps * envs / (time.perf_counter() - t)
        venv.stop_recording()
        rates = []
        count = 0
        for _ in range(repeats):
            t = time.perf_counter()
            count = sum(len(ep) for ep in load_episodes(path))
            rates.append(count / (time.perf_counter() - t))
        return {"transitions": count, "file_mb": path.stat().st_size / 1e6,
                "load_transitions_per_sec": statistics.median(rates),
                "recorded_env_steps_per_sec": record_rate}


def bench_render(sizes: list[tuple[int, int]], frames: int = 200, repeats: int = 5) -> list[dict[str, Any]]:
    """Milliseconds per ``render()`` of a walking env (``render_mode="rgb_array"``, the
    tracking camera) at each (width, height), with the env step timed apart: medians over
    `repeats` runs of `frames` frames each."""
    from .envs import TripodEnv

    rows = []
    for width, height in sizes:
        env = TripodEnv(task="walk", render_mode="rgb_array", width=width, height=height)
        rng = np.random.default_rng(0)
        env.reset(seed=0)
        env.render()  # the renderer and its GL context are built at the first frame
        per_frame, per_step = [], []
        for _ in range(repeats):
            render_s = step_s = 0.0
            for _ in range(frames):
                t = time.perf_counter()
                _, _, terminated, truncated, _ = env.step(
                    (0.3 * rng.uniform(-1, 1, 9)).astype(np.float32))
                step_s += time.perf_counter() - t
                if terminated or truncated:
                    env.reset()
                t = time.perf_counter()
                env.render()
                render_s += time.perf_counter() - t
            per_frame.append(1e3 * render_s / frames)
            per_step.append(1e3 * step_s / frames)
        env.close()
        rows.append({"width": width, "height": height,
                     "render_ms": statistics.median(per_frame),
                     "step_ms": statistics.median(per_step)})
    return rows


def _format_row(r: dict[str, Any]) -> str:
    def ratio(k: str) -> str:
        v = r[k]
        return "     n/a" if v != v else f"{v:8,.0f} ({v / r['rust_batch']:5.1%})"

    return (f"{r['num_envs']:>6} | {r['rust_batch']:10,.0f} | {ratio('gymnasium_vector_env'):>17}"
            f" | {ratio('sb3_vec_env'):>17} | {ratio('sync_vector_env'):>17}")


def bench_ray_main(repeats: int) -> None:
    """``bench --ray``: see :func:`tripod_gym.distributed.bench_ray` and
    :func:`tripod_gym.rllib.bench_sampling`."""
    from .distributed import _ray, bench_ray

    r = bench_ray(repeats=repeats)
    print(f"rollout of {r['episodes']} episodes x {r['max_episode_steps']} steps (random, Walk, "
          f"{r['envs']} envs per process or task), env steps/s, median of {repeats}:")
    for key in ("local_1_thread", "local_2_threads", "ray_1_worker", "ray_2_workers"):
        print(f"  {key:<16} {r[key]:10,.0f}  ({r[key] / r['local_1_thread']:.2f}x one thread)")
    print(f"  Ray: cluster start {r['ray_init_secs']:.1f} s, empty task round trip "
          f"{r['empty_task_round_trip_ms']:.2f} ms, {r['overhead_per_unit_secs'] * 1e3:.0f} ms "
          f"per unit beyond its rollout")
    from .rllib import bench_sampling

    ray = _ray()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        for n in (8, 64):
            s = bench_sampling(num_envs=n, steps=max(2048, 32 * n), rounds=repeats)
            print(f"  RLlib sampling, {n} envs: {s['rllib_env_steps_per_sec']:,.0f} env steps/s "
                  f"({s['rllib_us_per_env_step']:.0f} us per env step) against the raw vector "
                  f"env's {s['raw_env_steps_per_sec']:,.0f} ({s['raw_us_per_env_step']:.0f} us)")
    finally:
        ray.shutdown()


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tripod_gym bench", description=__doc__)
    p.add_argument("--task", default="walk", choices=TASKS)
    p.add_argument("--envs", default="1,16,64,256", help="comma-separated env counts")
    p.add_argument("--seconds", type=float, default=1.0, help="target length of one timing")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=None, help="simulation threads (default: all)")
    p.add_argument("--no-sync", action="store_true", help="skip the SyncVectorEnv reference")
    p.add_argument("--workload", default="constant", choices=list(WORKLOADS),
                   help="; ".join(f"{k}: {v}" for k, v in WORKLOADS.items()))
    p.add_argument("--datasets", action="store_true",
                   help="instead: recording speed and load_episodes transitions/s")
    p.add_argument("--render", action="store_true",
                   help="instead: milliseconds per rgb_array frame at 160x120, 320x240 and "
                        "640x480 (needs tripod-gym[render])")
    p.add_argument("--ray", action="store_true",
                   help="instead: rollout env steps/s in one process and on a local Ray cluster "
                        "(1 and 2 workers), Ray's fixed costs, and RLlib's sampling beside the "
                        "raw vector env (needs tripod-gym[ray])")
    a = p.parse_args(argv)
    if a.ray:
        bench_ray_main(a.repeats)
        return
    if a.render:
        print(f"render() of a walking env, tracking camera, median of {a.repeats} x 200 frames")
        for r in bench_render([(160, 120), (320, 240), (640, 480)], repeats=a.repeats):
            print(f"{r['width']:>4}x{r['height']:<4} {r['render_ms']:6.2f} ms per frame "
                  f"(env step {r['step_ms']:.3f} ms)", flush=True)
        return
    if a.datasets:
        r = bench_datasets(repeats=a.repeats, threads=a.threads)
        print(f"recorded {r['transitions']:,} transitions ({r['file_mb']:.1f} MB) at "
              f"{r['recorded_env_steps_per_sec']:,.0f} env steps/s; load_episodes: "
              f"{r['load_transitions_per_sec']:,.0f} transitions/s (median of {a.repeats})")
        return
    counts = [int(x) for x in a.envs.split(",")]
    import os

    print(f"env steps/s, task {a.task}, {a.workload} actions, {a.threads or os.cpu_count()} "
          f"simulation threads, median of {a.repeats} (ratio to the Rust batch)")
    print(f"{'envs':>6} | {'Rust batch':>10} | {'gymnasium Vector':>17} | {'SB3 VecEnv':>17} | "
          f"{'SyncVectorEnv':>17}")
    bench(a.task, counts, a.seconds, a.repeats, a.threads, not a.no_sync, a.workload)


if __name__ == "__main__":
    main()
