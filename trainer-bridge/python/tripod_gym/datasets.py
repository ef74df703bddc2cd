"""Recorded rollouts as datasets: :func:`load_episodes` reads the MCAP files tripod-gym writes
(``TripodVectorEnv.start_recording``, ``python -m tripod_gym rollout``, the ``tripod``
binary, training's evaluation episodes) with the official ``mcap`` reader and its protobuf
decoder, lazily, one shard at a time; :func:`to_minari` turns them into a Minari dataset.

Layout (format version 1; see the ``tripod-datasets`` crate docs): ``/rl/step`` holds every
env's RL data per vector step as little-endian arrays (read here with ``numpy.frombuffer``),
``/episodes/start`` and ``/episodes/end`` the episode boundaries with seeds and outcomes, and
the metadata record ``tripod_gym.recording`` the sizes and names.

Example::

    from tripod_gym.datasets import load_episodes
    for ep in load_episodes("rollouts/"):
        ep.observations   # (T + 1, obs_dim) float32
        ep.actions        # (T, 9) float32
        ep.rewards, ep.terminations, ep.truncations   # (T,)
        ep.infos["forward_velocity"], ep.infos["reward_alive"]   # (T + 1,): reset, then steps
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _native
from .errors import CorruptRecordingError, RecordingError, RecordingVersionError, TripodIOError

__all__ = ["FORMAT_VERSION", "Episode", "Recordable", "recording_files", "read_info", "load_episodes",
           "to_minari", "replay", "recover"]

FORMAT_VERSION = 1
"""The file layout this reader reads (the writer's ``tripod_gym.recording/format_version``)."""

_STEP, _START, _END = "/rl/step", "/episodes/start", "/episodes/end"


@dataclass
class Episode:
    """One complete recorded episode of T transitions."""

    episode_id: int
    """Unique within the recording."""
    env_index: int
    """The env of the vector it ran in."""
    seed: int | None
    """The reset's seed (None: the env's generator continued; replay still works)."""
    observations: NDArray[np.float32]
    """(T + 1, obs_dim): the reset observation, then the one after each action."""
    actions: NDArray[np.float32]
    """(T, action_dim)."""
    rewards: NDArray[np.float32]
    """(T,)."""
    terminations: NDArray[np.bool_]
    """(T,)."""
    truncations: NDArray[np.bool_]
    """(T,)."""
    infos: dict[str, NDArray[Any]] = field(default_factory=dict)
    """(T + 1,) each, the reset first: the diagnostics (``forward_velocity``, ...), every reward
    term as ``reward_<name>`` (0 at the reset) and ``physics_fault``."""
    path: str = ""
    """The file holding the episode's end."""

    def __len__(self) -> int:
        return int(self.rewards.shape[0])

    @property
    def episode_return(self) -> float:
        """Sum of the rewards."""
        return float(self.rewards.astype(np.float64).sum())


class Recordable:
    """Recording for the vector envs (:class:`tripod_gym.vector.TripodVectorEnv`,
    :class:`tripod_gym.sb3.TripodVecEnv`): once started, every reset and step is written by
    the Rust core inside the same GIL-free call that simulates it."""

    _native: Any

    def start_recording(self, path: str | Path, *, heavy_envs: Iterable[int] = (0,),
                        policy: str = "unknown", compression: str = "zstd",
                        shard: bool = False, shard_max_mb: int | None = None,
                        shard_max_episodes: int | None = None,
                        metadata: dict[str, str] | None = None) -> None:
        """Records to the MCAP file `path` (with `shard`, a directory of
        ``rollout-NNNNN.mcap`` shards split by size or episode count). `heavy_envs`: envs
        with the 3D scene, link transforms, joint states and foot forces (default: env 0).
        `policy`: the policy's identity, kept in the metadata. The file is created now, so a
        bad path fails before any simulation. Episodes in progress when recording starts
        are not recorded; the first reset after it starts them."""
        self._native.start_recording(
            str(path), heavy_envs=[int(i) for i in heavy_envs], policy=policy,
            compression=compression, shard=shard, shard_max_mb=shard_max_mb,
            shard_max_episodes=shard_max_episodes, metadata=metadata)

    @property
    def recording(self) -> bool:
        """Whether a recording is running."""
        return bool(self._native.recording)

    def recording_stats(self) -> dict[str, float] | None:
        """``episodes`` ended, vector ``steps``, ``messages``, ``message_bytes`` and writer
        ``stall_secs`` so far (None when not recording)."""
        s = self._native.recording_stats()
        if s is None:
            return None
        return dict(zip(("episodes", "steps", "messages", "message_bytes", "stall_secs"), s))

    def stop_recording(self) -> dict[str, Any]:
        """Finishes the files (summary and index); returns ``files``, ``messages``,
        ``message_bytes``, ``file_bytes``, ``stall_secs``."""
        files, messages, mbytes, fbytes, stall = self._native.stop_recording()
        return {"files": list(files), "messages": messages, "message_bytes": mbytes,
                "file_bytes": fbytes, "stall_secs": stall}


def recording_files(path: str | Path) -> list[Path]:
    """The ``.mcap`` files of `path`: the file, or a directory's files in name order."""
    p = Path(path)
    if p.is_dir():
        files = sorted(q for q in p.iterdir() if q.suffix == ".mcap")
        if not files:
            raise RecordingError(f"{p}: no .mcap files in this directory", path=str(p))
        return files
    if not p.exists():
        raise TripodIOError(f"{p}: no such file or directory", path=str(p))
    return [p]


def _reader(f: Any, path: Path) -> Any:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    try:
        return make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
    except Exception as e:  # the mcap package raises several unrelated types
        raise CorruptRecordingError(f"{path}: not a readable MCAP file: {e}", path=str(path)) from e


def read_info(path: str | Path) -> dict[str, Any]:
    """The recording's description (its ``tripod_gym.recording`` metadata, with numbers and
    lists parsed) and ``config_toml``. Raises :class:`CorruptRecordingError` for a file that
    is not a tripod-gym recording, :class:`RecordingVersionError` for another version."""
    p = Path(path)
    with open(p, "rb") as f:
        return _info_of(_reader(f, p), p)


def _info_of(reader: Any, p: Path) -> dict[str, Any]:
    meta = {m.name: dict(m.metadata) for m in _guard(p, lambda: list(reader.iter_metadata()))}
    return _parse_info(p, meta)


def _parse_info(p: Path, meta: dict[str, dict[str, str]]) -> dict[str, Any]:
    rec = meta.get("tripod_gym.recording")
    if rec is None:
        raise CorruptRecordingError(
            f"{p}: no `tripod_gym.recording` metadata: not a tripod-gym recording", path=str(p))
    version = rec.get("format_version", "?")
    if version != str(FORMAT_VERSION):
        raise RecordingVersionError(
            f"{p}: format version {version}, this tripod-gym reads version {FORMAT_VERSION}",
            path=str(p), found=version)
    try:
        info: dict[str, Any] = dict(rec)
        for k in ("format_version", "num_envs", "observation_dim", "action_dim"):
            info[k] = int(rec[k])
        info["control_dt_secs"] = float(rec["control_dt_secs"])
        for k in ("reward_terms", "info_fields", "heavy_envs"):
            info[k] = [s for s in rec[k].split(",") if s]
        info["heavy_envs"] = [int(s) for s in info["heavy_envs"]]
        info["config_toml"] = meta["tripod_gym.config"]["toml"]
    except (KeyError, ValueError) as e:
        raise CorruptRecordingError(f"{p}: bad recording metadata: {e!r}", path=str(p)) from e
    return info


def _guard(p: Path, f: Any) -> Any:
    try:
        return f()
    except (RecordingError, TripodIOError):
        raise
    except Exception as e:  # truncation, CRC mismatch, bad records, undecodable messages
        raise CorruptRecordingError(f"{p}: corrupt or truncated MCAP file: {e}", path=str(p)) from e


class _Partial:
    """Rows of an episode gathered so far (possibly over several shards)."""

    def __init__(self, start: Any, obs0: np.ndarray, info0: np.ndarray) -> None:
        self.start = start
        self.obs0, self.info0 = obs0, info0
        self.rows: list[dict[str, np.ndarray]] = []


def _frombuffer(p: Path, data: bytes, dtype: str, shape: tuple[int, ...], what: str) -> np.ndarray:
    arr = np.frombuffer(data, dtype=dtype)
    if arr.size != int(np.prod(shape)):
        raise CorruptRecordingError(
            f"{p}: {what} holds {arr.size} values, expected {shape}", path=str(p))
    return arr.reshape(shape)


def load_episodes(path: str | Path | Iterable[str | Path]) -> Iterator[Episode]:
    """Yields the complete episodes of a recording: a file, a directory of shards (read in
    name order; an episode may span shards), or a list of files. Lazy: one file is read at a
    time and its episodes are yielded before the next is opened. Episodes that did not end in
    the files given (still running when recording stopped, or begun before the first file)
    are left out."""
    if isinstance(path, (str, Path)):
        files = recording_files(path)
    else:
        files = [Path(p) for p in path]
    partial: dict[int, _Partial] = {}
    first: dict[str, Any] | None = None
    for p in files:
        with open(p, "rb") as f:
            reader = _reader(f, p)
            info = _info_of(reader, p)
            if first is None:
                first = info
            elif (info["num_envs"], info["observation_dim"]) != (first["num_envs"], first["observation_dim"]):
                raise CorruptRecordingError(
                    f"{p}: env count or observation size differs from {files[0]}", path=str(p))
            yield from _read_file(p, reader, info, partial)


def _read_file(p: Path, reader: Any, info: dict[str, Any],
               partial: dict[int, _Partial]) -> Iterator[Episode]:
    n, d, a = info["num_envs"], info["observation_dim"], info["action_dim"]
    terms, fields = info["reward_terms"], info["info_fields"]
    k, ni = len(terms), len(fields)
    ends: list[Any] = []
    # Raw bytes of every /rl/step field, joined and decoded once per file: per-message numpy
    # calls would cost more than the data.
    names = ("episode_ids", "transition", "observations", "actions", "rewards", "reward_terms",
             "terminated", "truncated", "physics_fault", "infos")
    raw: dict[str, list[bytes]] = {k: [] for k in names}
    sizes = {"episode_ids": 8 * n, "transition": n, "observations": 4 * n * d,
             "actions": 4 * n * a, "rewards": 4 * n, "reward_terms": 4 * n * k,
             "terminated": n, "truncated": n, "physics_fault": n, "infos": 8 * n * ni}

    def messages() -> Iterator[Any]:
        for schema, channel, message, decoded in reader.iter_decoded_messages(
                topics=[_STEP, _START, _END], log_time_order=False):
            yield channel.topic, schema.name, decoded

    it = messages()
    want = {_STEP: "tripod_gym.VecStep", _START: "tripod_gym.EpisodeStart",
            _END: "tripod_gym.EpisodeEnd"}
    while True:
        try:
            item = next(it)
        except StopIteration:
            break
        except (RecordingError, TripodIOError):
            raise
        except Exception as e:
            raise CorruptRecordingError(f"{p}: corrupt or truncated MCAP file: {e}", path=str(p)) from e
        topic, schema, m = item
        if schema != want[topic]:
            raise CorruptRecordingError(f"{p}: channel {topic} has schema {schema!r}, expected "
                                        f"{want[topic]!r}", path=str(p), schema=schema)
        if topic == _STEP:
            for name in names:
                b = getattr(m, name)
                if len(b) != sizes[name]:
                    raise CorruptRecordingError(
                        f"{p}: /rl/step {m.step}: {name} holds {len(b)} bytes, expected "
                        f"{sizes[name]}", path=str(p))
                raw[name].append(b)
        elif topic == _START:
            partial[m.episode_id] = _Partial(
                m, _frombuffer(p, m.observation, "<f4", (d,), "observation"),
                _frombuffer(p, m.info, "<f8", (ni,), "info"))
        else:
            ends.append(m)

    # Group this file's rows by episode: each episode is a run of consecutive steps in its
    # env's column of the (steps, n, ...) arrays, so it is one strided slice (copied once,
    # when the episode's arrays are assembled), no sort and no gather.
    if raw["transition"]:
        def arr(name: str, dtype: str, *shape: int) -> np.ndarray:
            a_ = np.frombuffer(b"".join(raw[name]), dtype).reshape(-1, n, *shape)
            raw[name] = []
            return a_

        mask = arr("transition", "u1").astype(bool)
        ids = arr("episode_ids", "<u8")
        cat = {"obs": arr("observations", "<f4", d), "act": arr("actions", "<f4", a),
               "rew": arr("rewards", "<f4"), "terms": arr("reward_terms", "<f4", k),
               "term": arr("terminated", "u1"), "trunc": arr("truncated", "u1"),
               "fault": arr("physics_fault", "u1"), "infos": arr("infos", "<f8", ni)}
        for i in range(n):
            rows = np.flatnonzero(mask[:, i])
            if rows.size == 0:
                continue
            eids = ids[rows, i]
            cuts = np.flatnonzero(np.diff(eids)) + 1
            for r0, r1 in zip(np.concatenate([[0], cuts]).tolist(),
                              np.concatenate([cuts, [rows.size]]).tolist()):
                part = partial.get(int(eids[r0]))
                if part is None:
                    continue  # began before the files read
                s0, s1 = int(rows[r0]), int(rows[r1 - 1]) + 1
                if s1 - s0 != r1 - r0:
                    raise CorruptRecordingError(
                        f"{p}: episode {int(eids[r0])} has gaps in its steps", path=str(p))
                part.rows.append({c: v[s0:s1, i] for c, v in cat.items()})

    for e in ends:
        part = partial.pop(e.episode_id, None)
        if part is None:
            continue
        t = sum(int(r["rew"].shape[0]) for r in part.rows)
        if t != e.length:
            raise CorruptRecordingError(
                f"{p}: episode {e.episode_id} has {t} transitions, its end record says {e.length}",
                path=str(p))
        # One allocation per array, filled from the (strided) views of the file's arrays: the
        # episode owns contiguous arrays, and each value is copied once. The per-field info
        # arrays are rows of (fields, T + 1) arrays, so each is contiguous too.
        obs = np.empty((t + 1, d), np.float32)
        obs[0] = part.obs0
        act = np.empty((t, a), np.float32)
        rew = np.empty(t, np.float32)
        flags = np.empty((3, t), np.bool_)
        diag = np.empty((ni, t + 1))
        diag[:, 0] = part.info0
        term_rows = np.zeros((k, t + 1), np.float32)
        at = 0
        for r in part.rows:
            m = int(r["rew"].shape[0])
            obs[1 + at:1 + at + m] = r["obs"]
            act[at:at + m] = r["act"]
            rew[at:at + m] = r["rew"]
            flags[0, at:at + m] = r["term"]
            flags[1, at:at + m] = r["trunc"]
            flags[2, at:at + m] = r["fault"]
            diag[:, 1 + at:1 + at + m] = r["infos"].T
            term_rows[:, 1 + at:1 + at + m] = r["terms"].T
            at += m
        infos: dict[str, NDArray[Any]] = {name: diag[j] for j, name in enumerate(fields)}
        for j, name in enumerate(terms):
            infos[f"reward_{name}"] = term_rows[j]
        infos["physics_fault"] = np.concatenate([[False], flags[2]])
        s = part.start
        yield Episode(
            episode_id=int(e.episode_id), env_index=int(e.env_index),
            seed=int(s.seed) if s.has_seed else None, observations=obs, actions=act,
            rewards=rew, terminations=flags[0], truncations=flags[1], infos=infos, path=str(p))


def to_minari(episodes: Iterable[Episode] | str | Path, dataset_id: str, *,
              author: str | None = None, description: str | None = None,
              data_path: str | Path | None = None) -> Any:
    """Writes `episodes` (or the recording at a path) as the Minari dataset `dataset_id`
    (``namespace/name-v0``) and returns it; Minari's episode ``k`` is the ``k``-th episode
    given (for a path: in the order they ended). Needs the ``minari`` extra (with h5py).
    `data_path`: Minari's root folder (default: ``$MINARI_DATASETS_PATH`` or
    ``~/.minari/datasets``)."""
    import os

    import gymnasium as gym
    try:
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError as e:  # an optional extra
        raise ImportError("to_minari needs Minari: pip install 'minari[hdf5]'") from e
    if data_path is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(data_path)
    source = load_episodes(episodes) if isinstance(episodes, (str, Path)) else episodes
    buffers = []
    obs_dim = None
    for ep in source:
        obs_dim = ep.observations.shape[1]
        # Minari numbers episodes 0, 1, ... in the order given (the order they ended here).
        buffers.append(EpisodeBuffer(
            id=len(buffers), seed=ep.seed, observations=ep.observations,
            actions=ep.actions, rewards=ep.rewards, terminations=ep.terminations,
            truncations=ep.truncations, infos=dict(ep.infos)))
    if not buffers or obs_dim is None:
        raise RecordingError("to_minari: no complete episodes to write")
    obs_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
    act_space = gym.spaces.Box(-1.0, 1.0, (buffers[0].actions.shape[1],), np.float32)
    return minari.create_dataset_from_buffers(
        dataset_id, buffers, observation_space=obs_space, action_space=act_space,
        algorithm_name="tripod-gym rollout", author=author or "tripod-gym",
        description=description or "tripod-gym rollouts recorded to MCAP", data_format="hdf5")


def replay(path: str | Path, episode_id: int, out: str | Path | None = None) -> dict[str, Any]:
    """Re-simulates episode `episode_id` from its logged generator state, config and actions
    and compares every number bit for bit. Returns ``{"episode_id", "steps", "matches",
    "mismatch"}``; with `out`, also records the replay there (for side-by-side viewing)."""
    return dict(_native.replay_episode(str(path), int(episode_id), None if out is None else str(out)))


def recover(path: str | Path, out: str | Path) -> dict[str, Any]:
    """Rebuilds a file whose writer was killed: every complete chunk is kept, the summary and
    index are written anew. Returns what was kept."""
    return dict(_native.recover(str(path), str(out)))
