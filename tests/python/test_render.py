"""``render_mode="rgb_array"`` on every env API: frames that show the robot and follow it,
gymnasium's ``RecordVideo``, and SB3's ``make_vec_env`` (which asks for ``rgb_array``)."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import tripod_gym  # noqa: F401  (registers the ids)
from tripod_gym import TripodEnv
from tripod_gym.errors import ConfigError
from tripod_gym.gaits import ShiftAndLift
from tripod_gym.render import MujocoRenderer

mujoco = pytest.importorskip("mujoco")


def platform_centroid(env: TripodEnv, camera_name: str) -> np.ndarray:
    """Pixel centroid (row, column) of the platform in the env's frame, from the renderer's
    segmentation (the geom drawn at each pixel) with the env's camera."""
    renderer = MujocoRenderer(env.config_toml, camera_name=camera_name)
    seg = renderer.segment(env.ground_truth())
    renderer.close()
    mask = np.isin(seg, renderer.platform_geoms)
    assert mask.sum() > 100, "the platform is not in the picture"
    return np.argwhere(mask).mean(axis=0)


def walk(env: TripodEnv, steps: int) -> None:
    gait = ShiftAndLift(env.config_toml, follow_command=False)
    obs, _ = env.reset(seed=1)
    gait.reset()
    for _ in range(steps):
        obs, _, terminated, truncated, _ = env.step(gait.act(obs))
        assert not (terminated or truncated)


def test_frames_show_the_robot_and_change_as_it_moves() -> None:
    env = TripodEnv(task="walk", render_mode="rgb_array", width=160, height=120)
    assert env.metadata["render_fps"] == 50
    assert env.render_mode == "rgb_array"
    env.reset(seed=0)
    first = env.render()
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8
    # The robot is drawn: its links are orange (the "leg" material).
    orange = (first[..., 0] > 120) & (first[..., 2] < 90)
    assert orange.sum() > 50
    walk(env, 100)
    assert np.abs(env.render().astype(int) - first.astype(int)).mean() > 1.0
    env.close()


def test_the_fixed_camera_sees_the_robot_walk_away_and_the_tracking_one_follows() -> None:
    fixed = TripodEnv(task="walk", render_mode="rgb_array", camera_name="fixed")
    track = TripodEnv(task="walk", render_mode="rgb_array")
    for env in (fixed, track):
        env.reset(seed=1)
    start_fixed, start_track = platform_centroid(fixed, "fixed"), platform_centroid(track, "track")
    first = fixed.render()
    for env in (fixed, track):
        walk(env, 250)  # 5 s: the gait covers about 0.25 m
    moved = np.linalg.norm(platform_centroid(fixed, "fixed") - start_fixed)
    followed = np.linalg.norm(platform_centroid(track, "track") - start_track)
    # (and the env's own frames differ where the robot went)
    assert np.abs(fixed.render().astype(int) - first.astype(int)).mean() > 1.0
    travelled = np.hypot(*fixed.ground_truth()["base_pos_in_world_m"][:2])
    assert travelled > 0.1
    assert moved > 15.0, moved  # pixels, in a 320x240 frame
    assert followed < moved / 3, (followed, moved)


def test_record_video_writes_a_walk_episode(tmp_path) -> None:
    pytest.importorskip("moviepy")
    env = gym.wrappers.RecordVideo(
        gym.make("tripod_gym/Walk-v0", render_mode="rgb_array", task_max_episode_steps=60),
        str(tmp_path / "videos"), episode_trigger=lambda episode: True, disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample() * 0.3)
        done = terminated or truncated
    env.close()
    videos = sorted((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1
    from moviepy import VideoFileClip

    with VideoFileClip(str(videos[0])) as clip:
        assert clip.fps == 50
        assert clip.size == [320, 240]
        frames = [f for f in clip.iter_frames()]
    assert abs(len(frames) - 61) <= 2  # the reset frame and one per step
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 0.5


def test_sb3_make_vec_env_works_and_renders() -> None:
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env("tripod_gym/Walk-v0", n_envs=4)
    obs = venv.reset()
    assert obs.shape[0] == 4
    venv.step(np.zeros((4, 9), np.float32))
    assert venv.render_mode == "rgb_array"
    tiled = venv.render()
    assert tiled.shape == (2 * 240, 2 * 320, 3)
    venv.close()


def test_vector_envs_render_every_env() -> None:
    from tripod_gym import TripodVectorEnv
    from tripod_gym.sb3 import TripodVecEnv

    vector = TripodVectorEnv(num_envs=2, task="walk", render_mode="rgb_array", width=64, height=48)
    vector.reset(seed=0)
    frames = vector.render()
    assert len(frames) == 2 and frames[0].shape == (48, 64, 3)
    vector.close()
    sb3 = TripodVecEnv(num_envs=3, task="stand", render_mode="rgb_array", width=64, height=48)
    sb3.reset()
    images = sb3.get_images()
    assert len(images) == 3 and all(i.shape == (48, 64, 3) for i in images)
    assert sb3.get_attr("render_mode") == ["rgb_array"] * 3
    sb3.close()


def test_bad_render_arguments_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="render_mode 'human3d'"):
        TripodEnv(render_mode="human3d")
    with pytest.raises(ConfigError, match="width"):
        TripodEnv(render_mode="rgb_array", width=0)
    env = TripodEnv(render_mode="rgb_array", camera_name="overhead")
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="overhead"):
        env.render()
    assert TripodEnv().render() is None


def test_copies_keep_the_render_settings() -> None:
    env = TripodEnv(task="walk", render_mode="rgb_array", width=64, height=48)
    copy = pickle.loads(pickle.dumps(env))
    copy.reset(seed=0)
    assert copy.render_mode == "rgb_array" and copy.render().shape == (48, 64, 3)


def test_the_live_view_streams_frame_transforms_to_a_websocket_client() -> None:
    import base64
    import json
    import struct

    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    from websockets.sync.client import connect

    env = TripodEnv(task="walk", render_mode="human", live_port=0)
    assert env.render_mode == "human" and env.live_view_port is None
    env.reset(seed=0)
    port = env.live_view_port
    assert port
    with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                 max_size=None) as ws:
        assert json.loads(ws.recv(timeout=10))["op"] == "serverInfo"
        advertised = json.loads(ws.recv(timeout=10))
        assert advertised["op"] == "advertise"
        topics = {c["topic"]: c for c in advertised["channels"]}
        assert {"/env0/transforms", "/env0/scene"} <= set(topics)
        channel = topics["/env0/transforms"]
        assert channel["schemaName"] == "foxglove.FrameTransforms"
        ws.send(json.dumps({"op": "subscribe",
                            "subscriptions": [{"id": 7, "channelId": channel["id"]}]}))
        # Decode with the schema the server advertised (a protobuf FileDescriptorSet).
        pool = descriptor_pool.DescriptorPool()
        for f in descriptor_pb2.FileDescriptorSet.FromString(
                base64.b64decode(channel["schema"])).file:
            pool.Add(f)
        message = message_factory.GetMessageClass(
            pool.FindMessageTypeByName("foxglove.FrameTransforms"))
        decoded = None
        for _ in range(100):  # 2 s of steps, paced to real time
            env.step(np.zeros(9, np.float32))
            try:
                data = ws.recv(timeout=0.01)
            except TimeoutError:
                continue
            opcode, subscription, _ = struct.unpack_from("<BIQ", data, 0)
            assert (opcode, subscription) == (1, 7)  # message data on our subscription
            decoded = message.FromString(data[13:])
            break
        assert decoded is not None, "no message arrived"
        frames = {t.child_frame_id: t for t in decoded.transforms}
        assert "env0/platform" in frames and "env0/leg_c_shank" in frames
        height = frames["env0/platform"].translation.z
        assert abs(height - env.ground_truth()["base_pos_in_world_m"][2]) < 0.02
    env.close()
    assert env.live_view_port is None


def test_human_mode_steps_in_real_time() -> None:
    import time

    env = TripodEnv(task="stand", render_mode="human", live_port=0)
    env.reset(seed=0)
    start = time.monotonic()
    for _ in range(25):
        env.step(np.zeros(9, np.float32))
    assert time.monotonic() - start >= 0.45  # 25 control steps of 20 ms
    env.close()


def test_a_copy_of_a_live_env_takes_a_free_port() -> None:
    import socket

    with socket.socket() as s:  # a port that was free a moment ago, as a fixed one
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = TripodEnv(task="stand", render_mode="human", live_port=port)
    env.reset(seed=0)
    assert env.live_view_port == port
    copy = pickle.loads(pickle.dumps(env))
    copy.reset(seed=0)  # its own server: no clash with the original's port
    assert copy.live_view_port and copy.live_view_port != port
    copy.close()
    env.close()
