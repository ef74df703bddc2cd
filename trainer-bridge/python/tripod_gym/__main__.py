"""Command line: ``python -m tripod_gym {train,evaluate,bench,figures,sim2sim,rollout,replay} ...``
(``--help`` on each)."""

from __future__ import annotations

import sys

COMMANDS = {
    "train": "train a gait (stable-baselines3 PPO or SAC) into a run folder",
    "evaluate": "mean return, forward speed and falls of a trained run",
    "bench": "env steps/s of the Rust batch and of each Python API",
    "figures": "the thesis's figs. 4.1-4.10 and a mass-distribution study from the models",
    "sim2sim": "a policy on both physics backends from the same seeds: how far they differ",
    "rollout": "record a policy's episodes in many envs to MCAP shards (a dataset)",
    "replay": "re-simulate a recorded episode and check it bit for bit",
}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        print("usage: python -m tripod_gym {train,evaluate,bench,figures,sim2sim,rollout,replay} [--help]\n")
        for name, what in COMMANDS.items():
            print(f"  {name:<9} {what}")
        sys.exit(0 if argv and argv[0] in ("-h", "--help") else 2)
    cmd, rest = argv[0], argv[1:]
    if cmd == "train":
        from .train import main as run
    elif cmd == "evaluate":
        from .evaluate import main as run
    elif cmd == "figures":
        from .figures import main as run
    elif cmd == "sim2sim":
        from .sim2sim import main as run
    elif cmd == "rollout":
        from .rollout import main as run
    elif cmd == "replay":
        from .replay import main as run
    else:
        from .bench import main as run
    run(rest)


if __name__ == "__main__":
    main()
