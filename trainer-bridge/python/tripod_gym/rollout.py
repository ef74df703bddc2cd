"""``python -m tripod_gym rollout``: batch generation of recorded rollouts.

This verb forwards to the ``tripod`` command line in Rust (the same implementation as
``tripod rollout``, run inside the native module): the same flags, policies, metadata and
files. It runs a policy (``--policy``: ``random[:SEED]``, ``zero``, ``shift-and-lift``,
``kick-and-swing``, a policy file ``.onnx`` or a run folder holding ``policy.onnx``, see
:mod:`tripod_gym.policies`) in ``--envs`` envs stepped together until ``--episodes``
episodes have ended, recording every one to MCAP shards in ``--out`` (``rollout-00000.mcap``,
...; split with ``--shard-episodes`` or ``--shard-mb``), then writes ``out/summary.json``.
The episodes other envs are in when the budget is reached are in the files too, cut short
(``episodes_cut_short`` in the summary; ``Episode.truncated_outside_env`` when read back).
A learned policy runs with the env config it was trained with unless ``--config`` names
another (whose contract must match). Ctrl-C or SIGTERM finishes the files properly (summary
and index written) and exits with status 130. ``--help`` lists every flag.

Example::

    python -m tripod_gym rollout --task walk --policy random --envs 64 --episodes 1000 --out data/
    python -c "from tripod_gym.datasets import load_episodes; print(sum(1 for _ in load_episodes('data/')))"
"""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path
from typing import Any

from . import _native

PROG = "python -m tripod_gym"


def run_cli(args: list[str]) -> int:
    """Runs ``tripod ARGS`` in-process (GIL released) and returns its exit status. Ctrl-C
    reaches the Rust loop, which finishes the files; Python's own handler is parked
    meanwhile so no KeyboardInterrupt follows."""
    old = signal.signal(signal.SIGINT, lambda signum, frame: None)
    try:
        return int(_native.cli_main([PROG, *args]))
    finally:
        signal.signal(signal.SIGINT, old)


def rollout(policy: str, out: Path, *, task: str | None = None, envs: int = 64,
            episodes: int = 1000, seed: int = 0, max_episode_steps: int | None = None,
            shard_episodes: int | None = None, shard_mb: int | None = None,
            heavy_envs: list[int] | None = None, threads: int | None = None,
            config: Path | None = None, compression: str = "zstd",
            progress: bool = False) -> dict[str, Any]:
    """Records ``episodes`` complete episodes of ``policy`` to shards in ``out``; returns
    ``out/summary.json``. Raises ``RuntimeError`` with the command's status on failure."""
    args = ["rollout", "--policy", str(policy), "--out", str(out), "--envs", str(envs),
            "--episodes", str(episodes), "--seed", str(seed), "--compression", compression,
            "--heavy-envs", ",".join(str(i) for i in ([0] if heavy_envs is None else heavy_envs))]
    for flag, value in (("--task", task), ("--max-episode-steps", max_episode_steps),
                        ("--shard-episodes", shard_episodes), ("--shard-mb", shard_mb),
                        ("--threads", threads), ("--config", config)):
        if value is not None:
            args += [flag, str(value)]
    if not progress:
        args.append("--quiet")
    code = run_cli(args)
    if code not in (0, 130):
        raise RuntimeError(f"tripod rollout failed with status {code} (its error is on stderr)")
    return dict(json.loads((Path(out) / "summary.json").read_text()))


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    sys.exit(run_cli(["rollout", *argv]))


if __name__ == "__main__":
    main()
