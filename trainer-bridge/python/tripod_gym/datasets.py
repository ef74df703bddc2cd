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
    """Recording for the envs (:class:`tripod_gym.TripodEnv`,
    :class:`tripod_gym.vector.TripodVectorEnv`, :class:`tripod_gym.sb3.TripodVecEnv`): once
    started, every reset and step is written by the Rust core inside the same GIL-free call
    that simulates it. A single env's file is that of a vector of one env (index 0) without
    autoreset. ``close()`` finishes a recording still running."""

    _native: Any

    def start_recording(self, path: str | Path, *, heavy_envs: Iterable[int] = (0,),
                        policy: str = "unknown", compression: str = "zstd",
                        shard: bool = False, shard_max_mb: int | None = None,
                        shard_max_episodes: int | None = None,
                        metadata: dict[str, str] | None = None) -> None:
        """Records to the MCAP file `path` (with `shard`, a directory of
        ``rollout-NNNNN.mcap`` shards split by size or episode count). `heavy_envs`: envs
        with the 3D scene, link transforms, joint states and foot forces (default: env 0).
        `policy`: the policy's identity, kept in the metadata. After ``gymnasium.make``, call
        it on ``env.unwrapped`` (gymnasium's wrappers do not forward it), and limit episodes
        with ``task_max_episode_steps``: a ``max_episode_steps`` wrapper truncates outside
        the env, so the recording never sees those episodes end (they are left out of the
        dataset). `compression`: ``zstd`` (level -1, the fastest to read back),
        ``zstd:LEVEL``, ``lz4`` or ``none``. The file is created now, so a bad path fails
        before any simulation. Episodes in progress when recording starts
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

    def _finish_recording(self) -> None:
        """`close()` finishes a running recording, so its file is complete (a failure to
        finish it, such as a full disk, is raised: the data is not complete)."""
        if getattr(self, "_native", None) is not None and self.recording:
            self.stop_recording()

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

    try:
        # Messages are decoded per channel in `_read_file` (and /rl/step mostly not at all).
        return make_reader(f, validate_crcs=True)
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


# /rl/step's byte fields (tripod_gym.VecStep): field number -> array name.
_STEP_BYTES = {7: "episode_ids", 8: "transition", 9: "actions", 10: "observations",
               11: "rewards", 12: "reward_terms", 13: "terminated", 14: "truncated",
               15: "physics_fault", 16: "infos"}


def _step_layout(n: int, d: int, a: int, k: int, ni: int) -> dict[str, tuple[str, tuple[int, ...]]]:
    return {"episode_ids": ("<u8", (n,)), "transition": ("u1", (n,)),
            "actions": ("<f4", (n, a)), "observations": ("<f4", (n, d)),
            "rewards": ("<f4", (n,)), "reward_terms": ("<f4", (n, k)),
            "terminated": ("u1", (n,)), "truncated": ("u1", (n,)),
            "physics_fault": ("u1", (n,)), "infos": ("<f8", (n, ni))}


def _nbytes(dtype: str, shape: tuple[int, ...]) -> int:
    return np.dtype(dtype).itemsize * int(np.prod(shape))


def _varint(b: bytes, i: int) -> tuple[int, int]:
    v = shift = 0
    while True:
        if i >= len(b) or shift > 63:
            raise ValueError("truncated varint")
        c = b[i]
        v |= (c & 0x7F) << shift
        i += 1
        if c < 0x80:
            return v, i
        shift += 7


def _wire_fields(b: bytes) -> list[tuple[int, int, int, int]] | None:
    """(field number, wire type, payload start, payload end) of every field of a protobuf
    message, or None where it does not parse."""
    out, i = [], 0
    try:
        while i < len(b):
            tag, i = _varint(b, i)
            field, wt = tag >> 3, tag & 7
            if field == 0:
                return None  # not a valid field number
            if wt == 0:
                j = i
                _, i = _varint(b, i)
            elif wt == 2:
                ln, j = _varint(b, i)
                i = j + ln
            elif wt in (1, 5):
                j, i = i, i + (8 if wt == 1 else 4)
            else:
                return None
            if i > len(b):
                return None
            out.append((field, wt, j, i))
    except ValueError:
        return None
    return out


def _steps_fast(raw: list[bytes], layout: dict[str, tuple[str, tuple[int, ...]]]) -> Any:
    """The /rl/step messages' arrays by name, shaped (steps, N, ...): fields of one numpy
    record array, read without the protobuf decoder: every message has the same fields of the
    same sizes, so after the varint `step` (field 1, first) every message is the same bytes
    layout. The layout is read off the first message and checked against every message (tags,
    lengths and the constant scalars must be byte-identical); each message is then one copy
    into a (steps, bytes) matrix viewed through a structured dtype. Returns None where a message
    does not fit (the decoder path then reports what is wrong). This is the loader's hot
    path: the protobuf decoder, its per-field bytes objects and their joining cost about as
    much as reading the file."""
    fields = _wire_fields(raw[0])
    if not fields:
        return None
    head = fields[0][3] if fields[0][:2] == (1, 0) else 0
    if any(f == 1 for f, *_ in fields[1 if head else 0:]):
        return None
    tail = len(raw[0]) - head
    names, formats, offsets = [], [], []
    varying = np.zeros(tail, bool)
    seen = set()
    for f, wt, j, e in fields[1 if head else 0:]:
        if wt == 2:
            varying[j - head:e - head] = True
        name = _STEP_BYTES.get(f)
        if name is None:
            continue
        dtype, shape = layout[name]
        if wt != 2 or name in seen or e - j != _nbytes(dtype, shape):
            return None
        seen.add(name)
        names.append(name)
        formats.append((dtype, shape))
        offsets.append(j - head)
    for name, (dtype, shape) in layout.items():
        if name not in seen and _nbytes(dtype, shape) != 0:
            return None  # a missing array that is not empty
    mat = np.empty((len(raw), tail), np.uint8)
    for r, b in enumerate(raw):
        h = len(b) - tail
        # The head is only the step's field: tag 0x08 and a varint of 1-10 bytes, continuation
        # bits on all but its last.
        if h < 0 or h == 1 or h > 11 or (
                h and (b[0] != 0x08 or b[h - 1] >= 0x80 or any(c < 0x80 for c in b[1:h - 1]))):
            return None
        mat[r] = np.frombuffer(b, np.uint8, tail, h)
    const = np.flatnonzero(~varying)
    if const.size and not (mat[:, const] == mat[0, const]).all():
        return None
    rec_dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": tail})
    rec = mat.view(rec_dtype)[:, 0]
    return {name: rec[name] if name in seen else np.zeros((len(raw), *shape), dtype)
            for name, (dtype, shape) in layout.items()}


def _steps_decoded(p: Path, raw: list[bytes], decode: Any,
                   layout: dict[str, tuple[str, tuple[int, ...]]]) -> dict[str, np.ndarray]:
    """The same arrays through the protobuf decoder, checking every array's size."""
    parts: dict[str, list[bytes]] = {name: [] for name in layout}
    sizes = {name: _nbytes(t, s) for name, (t, s) in layout.items()}
    for b in raw:
        m = _guard(p, lambda: decode(b))
        for name in layout:
            v = getattr(m, name)
            if len(v) != sizes[name]:
                raise CorruptRecordingError(
                    f"{p}: /rl/step {m.step}: {name} holds {len(v)} bytes, expected "
                    f"{sizes[name]}", path=str(p))
            parts[name].append(v)
    return {name: np.frombuffer(b"".join(parts[name]), t).reshape(-1, *s)
            for name, (t, s) in layout.items()}


def _read_file(p: Path, reader: Any, info: dict[str, Any],
               partial: dict[int, _Partial]) -> Iterator[Episode]:
    n, d, a = info["num_envs"], info["observation_dim"], info["action_dim"]
    terms, fields = info["reward_terms"], info["info_fields"]
    k, ni = len(terms), len(fields)
    layout = _step_layout(n, d, a, k, ni)
    ends: list[Any] = []
    raw: list[bytes] = []
    step_decoder: Any = None
    from mcap_protobuf.decoder import DecoderFactory
    factory = DecoderFactory()
    decoders: dict[int, Any] = {}

    def messages() -> Iterator[Any]:
        for schema, channel, message in reader.iter_messages(
                topics=[_STEP, _START, _END], log_time_order=False):
            yield channel, schema, message.data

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
        channel, schema, data = item
        topic = channel.topic
        if schema is None or schema.name != want[topic]:
            name = None if schema is None else schema.name
            raise CorruptRecordingError(f"{p}: channel {topic} has schema {name!r}, expected "
                                        f"{want[topic]!r}", path=str(p), schema=name)
        decode = decoders.get(schema.id)
        if decode is None:
            decode = _guard(p, lambda: factory.decoder_for(channel.message_encoding, schema))
            if decode is None:
                raise CorruptRecordingError(
                    f"{p}: channel {topic} has message encoding {channel.message_encoding!r}, "
                    "expected 'protobuf'", path=str(p), schema=schema.name)
            decoders[schema.id] = decode
        if topic == _STEP:
            step_decoder = decode
            raw.append(data)
        elif topic == _START:
            m = _guard(p, lambda: decode(data))
            partial[m.episode_id] = _Partial(
                m, _frombuffer(p, m.observation, "<f4", (d,), "observation"),
                _frombuffer(p, m.info, "<f8", (ni,), "info"))
        else:
            ends.append(_guard(p, lambda: decode(data)))

    # Group this file's rows by episode: each episode is a run of consecutive steps in its
    # env's column of the (steps, n, ...) arrays, so it is one strided slice (copied once,
    # when the episode's arrays are assembled), no sort and no gather.
    if raw:
        steps = _steps_fast(raw, layout)
        if steps is None:
            steps = _steps_decoded(p, raw, step_decoder, layout)
        raw.clear()
        mask = steps["transition"].astype(bool)
        ids = steps["episode_ids"]
        per_row = [(c, v) for c, v in steps.items() if c not in ("transition", "episode_ids")]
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
                part.rows.append({c: v[s0:s1, i] for c, v in per_row})

    for end in ends:
        part = partial.pop(end.episode_id, None)
        if part is None:
            continue
        t = sum(int(r["rewards"].shape[0]) for r in part.rows)
        if t != end.length:
            raise CorruptRecordingError(
                f"{p}: episode {end.episode_id} has {t} transitions, its end record says {end.length}",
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
            m = int(r["rewards"].shape[0])
            obs[1 + at:1 + at + m] = r["observations"]
            act[at:at + m] = r["actions"]
            rew[at:at + m] = r["rewards"]
            flags[0, at:at + m] = r["terminated"]
            flags[1, at:at + m] = r["truncated"]
            flags[2, at:at + m] = r["physics_fault"]
            diag[:, 1 + at:1 + at + m] = r["infos"].T
            term_rows[:, 1 + at:1 + at + m] = r["reward_terms"].T
            at += m
        infos: dict[str, NDArray[Any]] = {name: diag[j] for j, name in enumerate(fields)}
        for j, name in enumerate(terms):
            infos[f"reward_{name}"] = term_rows[j]
        infos["physics_fault"] = np.concatenate([[False], flags[2]])
        s = part.start
        yield Episode(
            episode_id=int(end.episode_id), env_index=int(end.env_index),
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
        import minari  # type: ignore[import-untyped]
        from minari.data_collector import EpisodeBuffer  # type: ignore[import-untyped]
    except ImportError as e:  # an optional extra
        raise ImportError("to_minari needs Minari: pip install 'minari[hdf5]'") from e
    if data_path is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(data_path)
    source = load_episodes(episodes) if isinstance(episodes, (str, Path)) else episodes
    buffers: list[Any] = []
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
