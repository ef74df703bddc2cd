"""What the envs' ``render_mode`` does.

``"rgb_array"``: frames of the simulated robot, drawn by MuJoCo's renderer from the exported
MJCF (:mod:`tripod_gym.model_export`) with the env's state written into ``qpos`` and
``mj_kinematics`` called. The physics stays tripod-gym's; MuJoCo only draws.

``"human"``: the live view. The envs stream the robot over Foxglove's WebSocket protocol
(``tripod_datasets::live``, the ``foxglove`` crate's server) on the channels a recording
draws it with (``/env0/transforms``, ``/env0/scene``), after every reset and step, and step
no faster than real time (``render_fps``), as gymnasium's human mode does. Open the Foxglove
app, "Open connection", ``ws://localhost:8765``, and add a 3D panel. Foxglove rather than
rerun: the recordings are already Foxglove's schemas, so the live view and a recorded file
look the same in one tool, and the server is in a dependency the project already has.

Headless by default: ``import tripod_gym`` sets ``MUJOCO_GL=egl`` when there is no display and
no ``MUJOCO_GL`` (Mesa's llvmpipe on a machine without a GPU; set ``MUJOCO_GL=osmesa`` where
EGL is missing), as MuJoCo chooses its OpenGL platform when first imported. Multisampling, shadows and reflections are off: a 320x240 frame then costs a few
milliseconds on one CPU core (``python -m tripod_gym bench --render`` measures it).

Cameras: ``track`` (default) looks at the platform from a fixed distance and direction,
following it as it walks; ``fixed`` looks at the origin, where every episode starts, so the
robot moves across the picture; any camera of ``scene.xml`` by name. Needs ``pip install
'tripod-gym[render]'``.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _native
from .config import check_count
from .errors import ConfigError

__all__ = ["CAMERAS", "RENDER_MODES", "MujocoRenderer", "RenderSettings", "View"]

#: Cameras built in (``scene.xml``'s own cameras are also accepted by name).
CAMERAS = ("track", "fixed")
#: The render modes of the gymnasium env APIs.
RENDER_MODES = ("rgb_array", "human")
#: The live view's default port (Foxglove's).
LIVE_PORT = 8765


@dataclasses.dataclass(frozen=True)
class RenderSettings:
    """An env's render arguments, checked at construction. The renderer is built at the
    first ``render()`` and the live view's server at the first reset, so envs that never
    draw never import MuJoCo or open a port."""

    mode: str | None
    width: int = 320
    height: int = 240
    camera_name: str = "track"
    live_host: str = "127.0.0.1"
    live_port: int = LIVE_PORT

    @classmethod
    def of(cls, mode: str | None, width: int = 320, height: int = 240,
           camera_name: str = "track", live_host: str = "127.0.0.1",
           live_port: int = LIVE_PORT, modes: tuple[str, ...] = RENDER_MODES) -> "RenderSettings":
        if mode is not None and mode not in modes:
            raise ConfigError(f"render_mode {mode!r} is not supported: one of {[None, *modes]}")
        check_count(width, "width")
        check_count(height, "height")
        if not isinstance(camera_name, str):
            raise ConfigError(f"camera_name must be a string, got {camera_name!r}")
        if (not isinstance(live_port, (int, np.integer)) or isinstance(live_port, bool)
                or not 0 <= live_port <= 65535):
            raise ConfigError(f"live_port must be a port number in 0..65535, got {live_port!r}")
        return cls(mode, int(width), int(height), camera_name, str(live_host), int(live_port))

    def for_copy(self) -> "RenderSettings":
        """The settings of a copy (pickle, deepcopy): a live view on a free port, as the
        original's holds its own."""
        return dataclasses.replace(self, live_port=0) if self.mode == "human" else self


class View:
    """One env API's rendering: frames on demand, or the live view and its pacing.
    ``envs`` are the envs the live view streams."""

    def __init__(self, settings: RenderSettings, native: Any, config_toml: str,
                 control_dt_secs: float, envs: list[int]) -> None:
        self.settings = settings
        self._native = native
        self._config_toml = config_toml
        self._dt = control_dt_secs
        self._envs = envs
        self._renderer: MujocoRenderer | None = None
        self._live_port: int | None = None
        self._next_step_at = 0.0

    def frames(self, indices: range) -> list[NDArray[np.uint8]]:
        """Frames of envs `indices` (``rgb_array``)."""
        if self._renderer is None:
            s = self.settings
            self._renderer = MujocoRenderer(self._config_toml, width=s.width, height=s.height,
                                            camera_name=s.camera_name)
        return [self._renderer.render(self._native.ground_truth(i)) for i in indices]

    @property
    def live_port(self) -> int | None:
        """The live view's port once it runs (``render_mode="human"``), else None."""
        return self._live_port

    def after_reset(self) -> None:
        if self.settings.mode == "human" and self._live_port is None:
            s = self.settings
            self._live_port = int(self._native.start_live_view(s.live_host, s.live_port,
                                                               self._envs))
            sys.stderr.write(f"tripod-gym live view: in the Foxglove app, Open connection, "
                             f"ws://{s.live_host}:{self._live_port}\n")
        self._next_step_at = time.monotonic() + self._dt

    def after_step(self) -> None:
        """In human mode, waits until the step's simulated time has passed in real time."""
        if self.settings.mode != "human":
            return
        now = time.monotonic()
        if self._next_step_at > now:
            time.sleep(self._next_step_at - now)
        # A slow consumer does not earn a burst of catch-up steps afterwards.
        self._next_step_at = max(self._next_step_at, now) + self._dt

    def close(self) -> None:
        renderer, self._renderer = self._renderer, None
        if renderer is not None:
            renderer.close()
        if self._live_port is not None:
            self._live_port = None
            self._native.stop_live_view()


def _import_mujoco() -> Any:
    try:
        import mujoco  # type: ignore[import-untyped]
    except ModuleNotFoundError as e:
        raise ModuleNotFoundError(
            "MuJoCo (frames, the MuJoCo engine) is not installed: pip install 'tripod-gym[render]'",
            name="mujoco") from e
    _headless_gl(mujoco)
    return mujoco


def _headless_gl(mujoco: Any) -> None:
    """MuJoCo imported before tripod_gym on a machine without a display has chosen GLFW,
    which cannot open a context there: switch its renderer to EGL, or say what to do."""
    if (not sys.platform.startswith("linux") or os.environ.get("DISPLAY")
            or os.environ.get("WAYLAND_DISPLAY")):
        return
    try:
        from mujoco.rendering.classic import gl_context  # type: ignore[import-untyped]
    except ImportError:  # another layout of MuJoCo's modules: leave it alone
        return
    chosen = getattr(gl_context, "GLContext", None)
    if chosen is None or "glfw" not in getattr(chosen, "__module__", ""):
        return
    try:
        from mujoco.egl import GLContext  # type: ignore[import-untyped]

        gl_context.GLContext = GLContext
    except Exception as e:  # noqa: BLE001 (no EGL: any import failure means the same)
        raise ConfigError(
            "MuJoCo was imported before tripod_gym without MUJOCO_GL on a machine with no "
            "display, and EGL is unavailable: set MUJOCO_GL=egl (or osmesa) before starting "
            f"Python ({e})") from e


def scene_model(mujoco: Any, config_toml: str) -> Any:
    """MuJoCo's model of the exported ``scene.xml`` (the robot of ``config_toml`` on a
    floor), compiled in memory."""
    files = _native.model_files(config_toml, "mjcf")
    return mujoco.MjModel.from_xml_string(files["scene.xml"],
                                          {"tripod.xml": files["tripod.xml"].encode()})


class MujocoRenderer:
    """Draws states of the robot of ``config_toml`` (an env's ``config_toml``).

    ``render(ground_truth)`` takes an env's :meth:`tripod_gym.TripodEnv.ground_truth` and
    returns an ``(height, width, 3)`` uint8 frame; ``segment(ground_truth)`` returns the
    geom id of every pixel (-1 for background), for tests and masks."""

    def __init__(self, config_toml: str, *, width: int = 320, height: int = 240,
                 camera_name: str = "track", distance_m: float = 1.3,
                 azimuth_deg: float = 135.0, elevation_deg: float = -25.0) -> None:
        check_count(width, "width")
        check_count(height, "height")
        mujoco = _import_mujoco()
        self._mj = mujoco
        model = scene_model(mujoco, config_toml)
        if camera_name not in CAMERAS and mujoco.mj_name2id(
                model, mujoco.mjtObj.mjOBJ_CAMERA, camera_name) < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise ConfigError(f"render camera {camera_name!r} is not one of {[*CAMERAS, *names]}")
        # The offscreen buffer at the frame size: a larger one costs its clear on every frame.
        model.vis.global_.offwidth = int(width)
        model.vis.global_.offheight = int(height)
        model.vis.quality.offsamples = 0
        self.model = model
        self.data = mujoco.MjData(model)
        self.width, self.height = int(width), int(height)
        self.camera_name = camera_name
        self._renderer = mujoco.Renderer(model, self.height, self.width)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                     mujoco.mjtRndFlag.mjRND_SKYBOX):
            self._renderer.scene.flags[flag] = 0
        self._camera: Any = camera_name
        if camera_name in CAMERAS:
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.distance, cam.azimuth, cam.elevation = distance_m, azimuth_deg, elevation_deg
            self._camera = cam
        self.platform_geoms = [g for g in range(model.ngeom)
                               if model.geom_bodyid[g] == model.body("platform").id]

    def _pose(self, state: dict[str, Any]) -> None:
        qpos = np.concatenate([state["base_pos_in_world_m"], state["base_quat_in_world_wxyz"],
                               state["joint_pos_rad"]])
        self.data.qpos[:] = qpos
        self._mj.mj_kinematics(self.model, self.data)
        if self.camera_name == "track":
            base = state["base_pos_in_world_m"]
            self._camera.lookat[:] = base[0], base[1], 0.5 * base[2]
        elif self.camera_name == "fixed":
            self._camera.lookat[:] = 0.0, 0.0, 0.15

    def render(self, state: dict[str, Any] | None) -> NDArray[np.uint8]:
        """One RGB frame of ``state``; black if there is none (a physics fault)."""
        if state is None:
            return np.zeros((self.height, self.width, 3), np.uint8)
        self._pose(state)
        self._renderer.update_scene(self.data, camera=self._camera)
        return np.asarray(self._renderer.render())

    def segment(self, state: dict[str, Any]) -> NDArray[np.int32]:
        """The geom id drawn at each pixel (``-1``: none) for ``state``."""
        self._pose(state)
        self._renderer.enable_segmentation_rendering()
        try:
            self._renderer.update_scene(self.data, camera=self._camera)
            seg = np.asarray(self._renderer.render())
        finally:
            self._renderer.disable_segmentation_rendering()
        ids = seg[..., 0].astype(np.int32)
        ids[seg[..., 1] != int(self._mj.mjtObj.mjOBJ_GEOM)] = -1
        return ids

    def close(self) -> None:
        renderer, self._renderer = self._renderer, None
        if renderer is not None:
            renderer.close()
