"""``python -m tripod_gym replay FILE --episode K``: re-simulates a recorded episode from its
logged generator state, config and actions and reports whether every observation, reward,
reward term, diagnostic and flag matches bit for bit (the determinism contract). With
``--out``, the replay is recorded as a new MCAP (3D channels on) for side-by-side viewing in
Foxglove. Exit status 0 when it matches, 2 when it does not."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .datasets import replay


def _episode_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 0 <= value < 2**64:
        raise argparse.ArgumentTypeError(f"episode ids are >= 0, got {value}")
    return value


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tripod_gym replay", description=__doc__)
    p.add_argument("path", type=Path, help="a recording: file or directory of shards")
    p.add_argument("--episode", type=_episode_id, required=True, help="episode id (>= 0)")
    p.add_argument("--out", type=Path, default=None, help="also record the replay here")
    a = p.parse_args(argv)
    r = replay(a.path, a.episode, a.out)
    if r["matches"]:
        print(f"episode {r['episode_id']}: {r['steps']} steps replayed, bit-identical")
    else:
        m = r["mismatch"]
        print(f"episode {r['episode_id']}: MISMATCH at step {m['step']} in {m['field']}"
              f"[{m['element']}]: recorded {m['recorded']!r}, replayed {m['replayed']!r}")
    if a.out is not None:
        print(f"replay recorded to {a.out}")
    sys.exit(0 if r["matches"] else 2)


if __name__ == "__main__":
    main()
