"""``python -m tripod_gym bench``: env steps per second of the Rust batch alone and through
each Python API (gymnasium VectorEnv, SB3 VecEnv, and gymnasium's SyncVectorEnv over the
single env for reference), at several env counts. Medians of repeated timings; the machine's
load shows in the spread, so compare ratios measured in the same run."""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any, Callable

import numpy as np

from . import _native
from .config import build_config


def _median_rate(step: Callable[[], None], steps: int, num_envs: int, repeats: int) -> float:
    step()  # warm-up (first step allocates)
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(steps):
            step()
        rates.append(steps * num_envs / (time.perf_counter() - t))
    return statistics.median(rates)


def bench(task: str, env_counts: list[int], seconds: float, repeats: int,
          threads: int | None, with_sync: bool) -> list[dict[str, Any]]:
    import gymnasium as gym

    from .envs import TripodEnv
    from .vector import TripodVectorEnv

    cfg = build_config(task)
    rows = []
    for n in env_counts:
        # Size each timing to about `seconds` from a quick probe of the Rust batch.
        probe = _native.bench_batch(cfg, n, 3, threads)
        steps = max(3, int(seconds * probe / n))
        rust = statistics.median(_native.bench_batch(cfg, n, steps, threads) for _ in range(repeats))
        row: dict[str, Any] = {"num_envs": n, "rust_batch": rust}
        rng = np.random.default_rng(0)
        actions = (0.3 * rng.uniform(-1, 1, (n, 9))).astype(np.float32)

        vec = TripodVectorEnv(n, task=task, num_threads=threads)
        vec.reset(seed=0)
        row["gymnasium_vector_env"] = _median_rate(lambda: vec.step(actions), steps, n, repeats)
        try:
            from .sb3 import TripodVecEnv

            sb3 = TripodVecEnv(n, task=task, num_threads=threads)
            sb3.reset()
            row["sb3_vec_env"] = _median_rate(lambda: sb3.step(actions), steps, n, repeats)
        except ImportError:
            row["sb3_vec_env"] = float("nan")
        if with_sync and n <= 64:
            sync = gym.vector.SyncVectorEnv([lambda: TripodEnv(task=task) for _ in range(n)])
            sync.reset(seed=0)
            row["sync_vector_env"] = _median_rate(lambda: sync.step(actions), max(3, steps // 2), n,
                                                  repeats)
        else:
            row["sync_vector_env"] = float("nan")
        rows.append(row)
        print(_format_row(row), flush=True)
    return rows


def _format_row(r: dict[str, Any]) -> str:
    def ratio(k: str) -> str:
        v = r[k]
        return "     n/a" if v != v else f"{v:8,.0f} ({v / r['rust_batch']:5.1%})"

    return (f"{r['num_envs']:>6} | {r['rust_batch']:10,.0f} | {ratio('gymnasium_vector_env'):>17}"
            f" | {ratio('sb3_vec_env'):>17} | {ratio('sync_vector_env'):>17}")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tripod_gym bench", description=__doc__)
    p.add_argument("--task", default="walk", choices=["stand", "walk", "lift-leg"])
    p.add_argument("--envs", default="1,16,64,256", help="comma-separated env counts")
    p.add_argument("--seconds", type=float, default=1.0, help="target length of one timing")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--threads", type=int, default=None, help="simulation threads (default: all)")
    p.add_argument("--no-sync", action="store_true", help="skip the SyncVectorEnv reference")
    a = p.parse_args(argv)
    counts = [int(x) for x in a.envs.split(",")]
    import os

    print(f"env steps/s, task {a.task}, {a.threads or os.cpu_count()} simulation threads, "
          f"median of {a.repeats} (ratio to the Rust batch)")
    print(f"{'envs':>6} | {'Rust batch':>10} | {'gymnasium Vector':>17} | {'SB3 VecEnv':>17} | "
          f"{'SyncVectorEnv':>17}")
    bench(a.task, counts, a.seconds, a.repeats, a.threads, not a.no_sync)


if __name__ == "__main__":
    main()
