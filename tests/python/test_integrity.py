"""No silent wrong results, no lost episodes: what a careless user meets (issue 18). Each test
reproduces a finding that failed before its fix."""

from __future__ import annotations

import copy
import pickle
import re
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

import tripod_gym
from tripod_gym import errors
from tripod_gym.datasets import load_episodes, replay

ROOT = Path(__file__).resolve().parents[2]
ZERO = np.zeros(9, np.float32)


def _topic_counts(path: Path) -> dict[str, int]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    return {summary.channels[c].topic: n
            for c, n in summary.statistics.channel_message_counts.items()}


def test_episodes_a_wrapper_truncates_are_recorded(tmp_path: Path) -> None:
    # The finding: record on env.unwrapped under max_episode_steps=7 for 3 episodes; the file
    # held three starts, no end, and load_episodes yielded nothing.
    path = tmp_path / "wrapped.mcap"
    env = gym.make("tripod_gym/Walk-v0", max_episode_steps=7)
    env.unwrapped.start_recording(path)  # type: ignore[attr-defined]
    for seed in range(3):
        env.reset(seed=seed)
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(ZERO)
            done = terminated or truncated
    env.close()
    counts = _topic_counts(path)  # the official reader
    assert counts["/episodes/start"] == 3 and counts["/episodes/end"] == 3
    eps = list(load_episodes(path))
    assert [len(e) for e in eps] == [7, 7, 7]
    assert [e.seed for e in eps] == [0, 1, 2]
    for ep in eps:
        assert ep.truncated_outside_env and ep.truncations[-1] and not ep.truncations[:-1].any()
        assert not ep.terminations.any()
        assert replay(path, ep.episode_id)["matches"]


def test_reset_mid_episode_and_close_keep_the_steps_taken(tmp_path: Path) -> None:
    path = tmp_path / "cut.mcap"
    env = tripod_gym.StandEnv()
    env.start_recording(path)
    env.reset(seed=4)
    for _ in range(5):
        env.step(ZERO)
    env.reset()  # mid-episode: the 5 steps stay in the file
    env.reset()  # at once again: nothing was taken, nothing is recorded
    for _ in range(3):
        env.step(ZERO)
    env.close()  # the open episode ends in the file
    eps = list(load_episodes(path))
    assert [len(e) for e in eps] == [5, 3]
    assert all(e.truncated_outside_env for e in eps)
    assert env.stop_recording() is None, "a second stop (after close) is harmless"


def test_a_second_stop_recording_does_nothing(tmp_path: Path) -> None:
    venv = tripod_gym.TripodVectorEnv(2, task="stand")
    venv.start_recording(tmp_path / "r.mcap")
    venv.reset(seed=0)
    venv.step(np.zeros((2, 9), np.float32))
    first = venv.stop_recording()
    assert first is not None and first["files"] == [str(tmp_path / "r.mcap")]
    assert venv.stop_recording() is None
    assert len(list(load_episodes(tmp_path / "r.mcap"))) == 2


def _shards(path: Path, num_envs: int, steps: int = 30) -> list[Path]:
    venv = tripod_gym.TripodVectorEnv(num_envs, task="stand", task_max_episode_steps=6)
    venv.start_recording(path, shard=True, shard_max_episodes=2, heavy_envs=())
    venv.reset(seed=1)
    for _ in range(steps):
        venv.step(np.zeros((num_envs, 9), np.float32))
    summary = venv.stop_recording()
    assert summary is not None
    return [Path(f) for f in summary["files"]]


def test_a_list_of_recordings_with_other_env_counts_loads(tmp_path: Path) -> None:
    two, three = _shards(tmp_path / "two", 2), _shards(tmp_path / "three", 3)
    each = [len(list(load_episodes(d))) for d in (tmp_path / "two", tmp_path / "three")]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing is incomplete
        eps = list(load_episodes(two + three))
    assert len(eps) == sum(each)
    assert {e.env_index for e in eps} == {0, 1, 2}


def test_incomplete_episodes_are_counted_in_a_warning(tmp_path: Path) -> None:
    files = _shards(tmp_path / "d", 2)
    assert len(files) >= 3
    whole = len(list(load_episodes(tmp_path / "d")))
    with pytest.warns(errors.IncompleteEpisodesWarning, match=r"\d+ episode") as caught:
        partial = list(load_episodes([files[0], *files[2:]]))  # a shard left out
    assert len(partial) < whole
    warning = caught[0].message
    assert isinstance(warning, errors.IncompleteEpisodesWarning) and warning.count >= 1


def test_damaged_files_point_to_recover(tmp_path: Path) -> None:
    venv = tripod_gym.TripodVectorEnv(2, task="stand", task_max_episode_steps=5)
    venv.start_recording(tmp_path / "ok.mcap")
    venv.reset(seed=0)
    for _ in range(12):
        venv.step(np.zeros((2, 9), np.float32))
    venv.close()
    data = (tmp_path / "ok.mcap").read_bytes()
    for name, damaged, hint in [("cut", data[: len(data) // 2], True),
                                ("cut1", data[:-1], True),
                                ("empty", b"", False),
                                ("text", b"Bad magic? no: just text\n", False)]:
        p = tmp_path / f"{name}.mcap"
        p.write_bytes(damaged)
        with pytest.raises(errors.CorruptRecordingError) as info:
            list(load_episodes(p))
        msg = str(info.value)
        assert str(p) in msg and ("tripod recover" in msg) == hint, msg
        assert "Bad magic number" not in msg and "opcode" not in msg, msg
    # What recover keeps of the cut file reads back, and says what it kept.
    cut = tmp_path / "cut.mcap"
    kept = tripod_gym.datasets.recover(cut, tmp_path / "fixed.mcap")
    assert not kept["input_was_complete"]
    list(load_episodes(tmp_path / "fixed.mcap"))


@pytest.mark.parametrize("kwargs, source", [
    ({"task_kind": "stand"}, "task_kind"),
    ({"config": {"task": {"kind": "stand"}}}, "config"),
    ({"task": {"kind": "lift-leg"}}, r"task\['kind'\]"),
])
def test_an_env_id_refuses_another_task(tmp_path: Path, kwargs: dict, source: str) -> None:
    with pytest.raises(errors.ConfigError, match=rf"Walk-v0.*'walk'.*{source}"):
        gym.make("tripod_gym/Walk-v0", **kwargs)
    with pytest.raises(errors.ConfigError, match="Walk-v0"):
        gym.make_vec("tripod_gym/Walk-v0", num_envs=2, vectorization_mode="vector_entry_point",
                     **kwargs)
    # A TOML file that says `kind = "stand"` is refused the same way.
    toml = tmp_path / "stand.toml"
    toml.write_text('[task]\nkind = "stand"\n')
    with pytest.raises(errors.ConfigError, match="config's"):
        gym.make("tripod_gym/Walk-v0", config=str(toml))
    # Asking for the env's own task is fine, and the class, spec and task agree.
    env = gym.make("tripod_gym/Walk-v0", task_kind="walk")
    assert env.unwrapped.task == "walk" and isinstance(env.unwrapped, tripod_gym.WalkEnv)
    assert tripod_gym.TripodEnv(task="stand").task == "stand"


def test_spec_reports_the_step_limit_episodes_end_at() -> None:
    env = gym.make("tripod_gym/Stand-v0")
    assert env.spec is not None and env.spec.max_episode_steps == 1000
    env = gym.make("tripod_gym/Stand-v0", task_max_episode_steps=12)
    assert env.spec is not None and env.spec.max_episode_steps == 12
    env.reset(seed=0)
    steps = 0
    while True:
        steps += 1
        _, _, terminated, truncated, _ = env.step(ZERO)
        if terminated or truncated:
            break
    assert steps == 12 and truncated
    # A wrapper's limit shows in the wrapper's spec; remaking from the spec keeps it.
    env = gym.make("tripod_gym/Stand-v0", max_episode_steps=7)
    assert env.spec is not None and env.spec.max_episode_steps == 7
    assert gym.make(env.spec).spec.max_episode_steps == 7


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copies_say_plainly_what_they_keep(how: str) -> None:
    def dup(x):  # type: ignore[no-untyped-def]
        return copy.deepcopy(x) if how == "deepcopy" else pickle.loads(pickle.dumps(x))

    env = tripod_gym.WalkEnv(task_max_episode_steps=50)
    env.reset(seed=3)
    env.step(ZERO)
    twin = dup(env)
    with pytest.raises(errors.ResetNeeded, match="copy.*keeps.*not its running episode"):
        twin.step(ZERO)
    assert twin.config_toml == env.config_toml
    # After reset the copy is the same env: same seed, same rollout.
    a, b = twin.reset(seed=9)[0], env.reset(seed=9)[0]
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(twin.step(ZERO)[0], env.step(ZERO)[0])
    venv = tripod_gym.TripodVectorEnv(2, task="stand")
    venv.reset(seed=0)
    with pytest.raises(errors.ResetNeeded, match="copy"):
        dup(venv).step(np.zeros((2, 9), np.float32))


def test_heavy_envs_stand_apart_and_joint_time_is_exact(tmp_path: Path) -> None:
    path = tmp_path / "h.mcap"
    venv = tripod_gym.TripodVectorEnv(3, task="stand", task_max_episode_steps=2000)
    venv.start_recording(path, heavy_envs=[0, 1, 2])
    venv.reset(seed=0)
    for _ in range(999):
        venv.step(np.zeros((3, 9), np.float32))
    venv.close()
    origins = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for i in range(3):
            tfs = next(m for _, _, _, m in reader.iter_decoded_messages(topics=[f"/env{i}/transforms"]))
            origin = tfs.transforms[0]
            assert origin.parent_frame_id == "world" and origin.child_frame_id == f"env{i}/world"
            assert all(t.parent_frame_id == f"env{i}/world" for t in tfs.transforms[1:])
            origins[i] = (origin.translation.x, origin.translation.y)
        times = [m.time_secs for _, _, _, m in reader.iter_decoded_messages(topics=["/env0/joint_states"])]
    assert len(set(origins.values())) == 3, origins
    # Derived from the step count (k * dt), not summed step by step (19.9619999...).
    assert times == [k * 0.02 for k in range(1000)]


def test_the_default_walk_budget_is_the_one_the_readme_quotes() -> None:
    from tripod_gym.train import load_hyperparams

    budget = load_hyperparams("ppo", "tripod_gym/Walk-v0")["n_timesteps"]
    readme = (ROOT / "README.md").read_text()
    quoted = re.search(r"main job's ([\d.]+)M steps", readme)
    assert quoted and budget == float(quoted.group(1)) * 1_000_000
    # The main job trains with that default, not a number of its own.
    script = (ROOT / "scripts" / "main.sh").read_text()
    command = re.search(r"^\S*python -m tripod_gym train .*(?:\\\n.*)*", script, re.M)
    assert command and "--timesteps" not in command.group(0), command


def test_evaluate_checks_its_arguments_before_running(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    from tripod_gym.evaluate import evaluate, evaluation_name

    with pytest.raises(errors.TripodIOError, match="not a run folder"):
        evaluate(tmp_path)
    with pytest.raises(errors.ConfigError, match="episodes"):
        evaluate(tmp_path, episodes=0)
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.toml").write_text(tripod_gym.default_config_toml())
    taken = run / evaluation_name(16, 123_456, True)
    taken.write_text("{}")
    with pytest.raises(errors.TripodIOError, match="exists.*--force"):
        evaluate(run)
    assert taken.read_text() == "{}"
    names = {evaluation_name(16, 1, True), evaluation_name(16, 1, False), evaluation_name(2, 1, True),
             evaluation_name(16, 2, True)}
    assert len(names) == 4 and "evaluation.json" not in names
