"""Fuzzing the surfaces a careless user meets: random command lines for the verbs and random
byte damage to recordings give a typed error or a correct result, never a traceback, a hang
or a silently different result.

Bounded for CI (200 cases each, a few seconds); ``TRIPOD_FUZZ_CASES=2000 pytest tests/python/test_fuzz.py``
runs a longer campaign (the seeds are fixed, so a failure reproduces)."""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import tripod_gym
from tripod_gym import errors
from tripod_gym.__main__ import main as cli_main
from tripod_gym.datasets import load_episodes

CASES = int(os.environ.get("TRIPOD_FUZZ_CASES", "200"))

#: Values that flags meet from careless users: negatives, zero, floats where ints go, NaN,
#: overflow, empty, words. Counts stay small where valid so that every run is short.
NUMBERS = ["-1", "0", "1", "2", "3", "1.5", "nan", "inf", "1e3", "", "abc",
           "18446744073709551616", "-0"]


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("fuzz")
    good = root / "good.mcap"
    venv = tripod_gym.TripodVectorEnv(2, task="stand", task_max_episode_steps=6)
    venv.start_recording(good)
    venv.reset(seed=0)
    for _ in range(20):
        venv.step(np.zeros((2, 9), np.float32))
    venv.close()
    data = good.read_bytes()
    (root / "cut.mcap").write_bytes(data[: len(data) // 3])
    (root / "text.mcap").write_bytes(b"not a recording\n")
    (root / "bad.onnx").write_bytes(b"\x08\x07garbage")
    (root / "notarun").mkdir()
    (root / "config.toml").write_text("[task]\nkind = 'stand'\nmax_episode_steps = 5\n")
    (root / "bad.toml").write_text("[task\n")
    return {"good": good, "cut": root / "cut.mcap", "text": root / "text.mcap",
            "onnx": root / "bad.onnx", "dir": root / "notarun", "missing": root / "missing.mcap",
            "toml": root / "config.toml", "badtoml": root / "bad.toml", "root": root}


def _argv(rng: random.Random, f: dict[str, Path], case: int) -> list[str]:
    paths = [str(f[k]) for k in ("good", "cut", "text", "onnx", "dir", "missing")]
    def num() -> str:  # mostly valid, so that runs get past parsing
        return rng.choice(["1", "2", "3"]) if rng.random() < 0.6 else rng.choice(NUMBERS)

    def pick(valid: list[str], invalid: list[str]) -> str:
        return rng.choice(valid) if rng.random() < 0.75 else rng.choice(invalid)

    verb = rng.choice(["rollout", "replay", "evaluate", "export", "sim2sim"])
    out = str(f["root"] / f"out{case}")
    if verb == "rollout":
        groups = [["--episodes", pick(["1", "2", "3"], ["0", "-1", "x"])],
                  ["--envs", pick(["1", "2", "3"], ["0", "-2", "nan"])],
                  ["--max-episode-steps", pick(["1", "5", "20"], ["0", "-1"])], ["--quiet"]]
        if rng.random() < 0.85:
            groups.append(["--out", out])
        pool = [["--out", str(f["good"])], ["--policy", pick(
                    ["zero", "random", "shift-and-lift", "kick-and-swing"],
                    ["random:x", "nope", *paths])],
                ["--task", pick(["walk", "stand", "lift-leg"], ["jump", ""])],
                ["--seed", num()], ["--shard-episodes", num()], ["--shard-mb", num()],
                ["--heavy-envs", pick(["0", "", "1,0"], ["9", "a"])],
                ["--threads", pick(["1", "2"], ["0", "-1"])],
                ["--compression", pick(["zstd", "lz4", "none", "zstd:3"], ["zstd:99", "gzip"])],
                ["--config", pick([str(f["toml"])], [str(f["badtoml"]), *paths])],
                ["--bogus-flag"]]
    elif verb == "replay":
        groups = [[pick([str(f["good"])], paths)]]
        pool = [["--episode", num()], ["--out", out], ["--out", str(f["dir"])], ["extra"]]
    elif verb == "evaluate":
        groups = [[rng.choice(paths)]]
        pool = [["--episodes", num()], ["--n-envs", num()], ["--seed", num()],
                ["--threads", num()], ["--record", out], ["--out", out], ["--force"],
                ["--stochastic"]]
    elif verb == "export":
        groups = [[rng.choice(paths)]]
        pool = [["--out", out], ["--out", str(f["dir"])]]
    else:
        groups = [["--episodes", pick(["1"], ["0", "-1", "x"])],
                  ["--max-steps", pick(["5", "10"], ["0", "-1", "nan"])]]
        pool = [["--policy", pick(["zero", "random:3", "shift-and-lift"], ["nope", *paths])],
                ["--task", pick(["stand", "walk"], ["fly"])], ["--seed", num()],
                ["--json", out], ["--json", str(f["dir"])]]
    groups += rng.sample(pool, k=rng.randint(0, len(pool)))
    rng.shuffle(groups)
    return [verb] + [a for g in groups for a in g]


def test_random_command_lines_give_a_clean_status(files: dict[str, Path],
                                                  capfd: pytest.CaptureFixture[str]) -> None:
    rng = random.Random(18)
    statuses: dict[int, int] = {}
    for case in range(CASES):
        argv = _argv(rng, files, case)
        try:
            cli_main(argv)
            status = 0
        except SystemExit as e:
            status = e.code if isinstance(e.code, int) else 1
        except BaseException as e:  # anything else escaped the CLI's error handling
            raise AssertionError(f"python -m tripod_gym {' '.join(argv)}: {e!r}") from e
        out, err = capfd.readouterr()
        where = f"python -m tripod_gym {' '.join(argv)}\n{err[-2000:]}"
        assert status in (0, 1, 2), where
        assert "Traceback" not in err and "panicked" not in err, where
        if status:
            assert "error" in err.lower(), where
        statuses[status] = statuses.get(status, 0) + 1
    # The campaign reaches both the refusals and some successes.
    print("statuses", statuses)
    assert statuses.get(2, 0) > 0 and statuses.get(1, 0) > 0, statuses


def _episodes(path: Path) -> list[tuple[Any, ...]]:
    return [(e.episode_id, e.observations.tobytes(), e.actions.tobytes(), e.rewards.tobytes(),
             e.terminations.tobytes(), e.truncations.tobytes(),
             {k: v.tobytes() for k, v in e.infos.items()}) for e in load_episodes(path)]


def test_random_byte_damage_is_a_typed_error_or_the_same_data(files: dict[str, Path],
                                                              tmp_path: Path) -> None:
    original = _episodes(files["good"])
    data = files["good"].read_bytes()
    rng = random.Random(7)
    outcomes = {"error": 0, "same": 0}
    for case in range(CASES):
        damaged = bytearray(data)
        for _ in range(rng.randint(1, 4)):
            damaged[rng.randrange(len(damaged))] ^= rng.randint(1, 255)
        if rng.random() < 0.3:
            del damaged[rng.randrange(len(damaged)):]
        p = tmp_path / f"d{case}.mcap"
        p.write_bytes(bytes(damaged))
        try:
            got = _episodes(p)
        except errors.TripodError as e:
            assert str(p) in str(e), e
            outcomes["error"] += 1
            continue
        assert got == original, f"case {case}: read without error, but the data differ"
        outcomes["same"] += 1
    print("outcomes", outcomes)
    assert outcomes["error"] > 0
