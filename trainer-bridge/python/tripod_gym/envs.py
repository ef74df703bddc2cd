"""The single-env gymnasium API: :class:`TripodEnv` and its per-task classes."""

from __future__ import annotations

import dataclasses
import tomllib
from typing import Any, ClassVar, SupportsFloat

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from . import _native
from .config import Seeding, build_config, check_seed, check_task_of
from .datasets import Recordable
from .errors import ActionDtypeError, ActionShapeError, ConfigError, step_native
from .render import LIVE_PORT, RENDER_MODES, RenderSettings, View

__all__ = ["TripodEnv", "StandEnv", "WalkEnv", "LiftLegEnv", "as_action", "info_keys"]

NUM_JOINTS = len(_native.JOINT_NAMES)
INFO_FIELDS: list[tuple[str, str]] = list(_native.INFO_FIELDS)


def as_action(action: Any, shape: tuple[int, ...]) -> NDArray[np.float32]:
    """Converts an action to a C-contiguous float32 array of `shape`, or raises
    :class:`ActionDtypeError` / :class:`ActionShapeError`. Real dtypes (float64, ints) are
    converted; anything else is refused rather than guessed at."""
    arr = np.asarray(action)
    if arr.dtype.kind not in "fiu":
        raise ActionDtypeError(
            f"action has dtype {arr.dtype}, expected a real number type (float32 is native)"
        )
    if arr.shape != shape:
        raise ActionShapeError(f"action has shape {arr.shape}, expected {shape}")
    return np.ascontiguousarray(arr, dtype=np.float32)


def info_keys(reward_terms: list[str]) -> list[str]:
    """The keys of every step's and reset's `info`, in order."""
    return [f"reward_{t}" for t in reward_terms] + [n for n, _ in INFO_FIELDS] + ["physics_fault"]


def single_spaces(
    observation_dim: int,
) -> tuple[gym.spaces.Box[np.float32], gym.spaces.Box[np.float32]]:
    """One env's observation and action spaces (float32; see TripodEnv's docs)."""
    observation: gym.spaces.Box[np.float32] = gym.spaces.Box(
        -np.inf, np.inf, (observation_dim,), np.float32)
    action: gym.spaces.Box[np.float32] = gym.spaces.Box(-1.0, 1.0, (NUM_JOINTS,), np.float32)
    return observation, action


def control_dt(config: dict[str, Any]) -> float:
    """The control period of a (parsed) config, s."""
    sim = config["sim"]
    return float(sim["physics_dt_secs"] * sim["control_decimation"])


def control_fps(config: dict[str, Any]) -> int:
    """Control steps per second of a (parsed) config: the ``render_fps`` of every API."""
    return round(1.0 / control_dt(config))


def _markdown_observation_table(task: str) -> str:
    rows = ["| index | name | unit |", "|---|---|---|"]
    for name, offset, size, unit in _native.observation_layout(task):
        idx = f"{offset}" if size == 1 else f"{offset}-{offset + size - 1}"
        rows.append(f"| {idx} | {name} | {unit} |")
    return "\n".join(rows)


class TripodEnv(Recordable, gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    r"""The tripod: a ten-link, triradially symmetric three-legged robot (NTNU master thesis,
    2019), simulated in its 15 generalised coordinates (the default ``sim_backend="reduced"``)
    or in rapier3d (``sim_backend="rapier"``), with DC motor models on every joint.

    ## Description
    A 3 kg platform disc carries three 3-DOF "insect" legs at 0, 120 and 240 degrees: hip
    yaw (theta1), hip pitch (theta2) and knee (theta3), with the sign conventions of thesis
    eq. 3.4 (positive pitch and knee point down), ending in passive spherical feet. The task
    (``stand``, ``walk`` or ``lift-leg``) is chosen by the class or ``task`` argument.

    ## Action space
    ``Box(-1, 1, (9,), float32)``: one entry per joint, leg-major (``leg_a_hip_yaw``,
    ``leg_a_hip_pitch``, ``leg_a_knee``, ``leg_b_...``; leg a at 0 deg, b at 120, c at 240). In the default position mode, entry
    ``a_j`` commands the angle ``nominal_j + a_j * motor.position_action_scale_rad``
    (default 0.5 rad), tracked by the motor's PD-to-voltage loop at physics rate; in voltage
    mode it is ``a_j * supply_voltage_v``; in torque mode ``a_j * torque_limit_nm``. Actions
    outside [-1, 1] raise ``ActionOutOfRangeError`` unless ``action_bounds="clip"``; NaN or
    inf always raise ``NonFiniteActionError`` (nothing is simulated).

    ## Observation space
    ``Box(-inf, inf, (n,), float32)``, built only from what the real robot measures
    (encoders, IMU, weight cells, foot contacts), estimates made from those readings alone,
    the last action and the task command; privileged state (true height, velocity) is in
    ``info`` only. Walk's ``leg_odometry_velocity`` is the platform velocity and yaw rate
    from leg odometry (each foot in contact taken as planted, the legs' kinematics and the
    gyro, weighted by the feet's normal forces, levelled with the gravity reading), low-passed
    as the tracking terms' filter, on the nominal robot model; the robot runtime computes the
    same from its readings:

    {observation_table}

    ## Rewards
    Each term is reported in ``info["reward_<term>"]``; summed in float32 in
    the order below they give the reward exactly. ``h`` is the platform
    height, ``n_z`` the world-z component of the platform normal, ``a``/``a'`` this and the
    previous action, ``P_j`` motor j's electrical power, ``dt`` the physics step. The
    terms are float32 and the reward is their float32 sum in this order:

    | term | formula | default weight | tasks |
    |---|---|---|---|
    | alive | ``w_alive`` while not terminated | 1.0 | all |
    | height | ``-w_height (h - h*)^2`` | 50 1/m^2 | stand, walk |
    | upright | ``-w_upright (1 - n_z)`` | 1.0 | all |
    | lin_vel_tracking | ``w_lin exp(-abs(v̄_xy - c_xy)^2 / sigma_v^2)``, heading frame, ``v̄`` low-passed (below) | 2.0 | walk |
    | yaw_rate_tracking | ``w_yaw exp(-(w̄_z - c_yaw)^2 / sigma_w^2)``, ``w̄`` low-passed | 1.0 | walk |
    | air_time | ``-w_air sum max(t_min - t_air, 0)`` over the feet touching down | 20 1/s | walk |
    | foot_slip | ``-w_slip sum abs(v_foot_xy)`` over the feet in contact (horizontal speed) | 1.0 s/m | walk |
    | foot_clearance | ``w_clear min(z_foot - r_foot, h_lift) / h_lift`` (lifted foot) | 2.0 | lift-leg |
    | support | ``w_support (support feet in contact) / 2`` | 0.5 | lift-leg |
    | ctrl | ``-w_ctrl mean(a^2)`` | 0.02 | all |
    | action_rate | ``-w_rate mean((a - a')^2)`` | 0.2 | all |
    | energy | ``-w_energy sum_j max(P_j, 0) dt`` over the control step | 0.005 1/J | all |

    This task's terms: {reward_terms}.

    Walk's tracking compares the command with the velocity and yaw rate low-passed over
    ``task.tracking_window_secs`` (default 0.5 s, a first-order filter; 0 compares the
    instantaneous values): a statically walking tripod surges and turns within each step, so
    the speed it can hold is the one over a gait cycle. The tolerances are half the command
    ranges (``sigma_v`` 0.1 m/s, ``sigma_w`` 0.15 rad/s). ``air_time`` charges each touchdown
    by how much the step fell short of ``task.min_air_time_secs`` (default 0.2 s): without it
    PPO learns a shuffle of 8-10 hops per foot per second. The command is drawn per episode,
    each part uniform in its range (``task.command_*_m_per_s``, ``task.command_yaw_rate_rad_per_s``);
    ``task.command_turn_in_place_share`` of the episodes then zero the forward and lateral
    commands (turning on the spot) and ``task.command_standing_share`` zero all three (both
    default 0).

    ## Starting state
    The nominal pose (``robot.nominal_pose_rad``) plus uniform joint noise of
    ``+-task.reset_joint_noise_rad`` (default 0.02 rad), platform level, the lowest foot on the
    ground, at rest. With domain randomisation on, link masses, friction, restitution, motor
    strength, latency, sensor noise and pushes are sampled per episode from the env's seed.

    ## Episode end
    - Termination: platform tilt above ``task.max_tilt_rad`` (default 0.7 rad), platform or
      leg-link ground contact, a joint held more than ``task.max_tracking_error_rad`` off its
      target for more than ``task.max_tracking_error_steps`` control steps (the robot
      runtime's safety stop; default off: training Walk with 0.6 rad and 10 steps was
      measured worse, 5 of 16 episodes stopped),
      or a physics fault (``info["physics_fault"]`` is True; the
      world is rebuilt at the next reset, the process and other envs are unaffected).
    - Truncation: ``task.max_episode_steps`` control steps (default 1000 = 20 s at 50 Hz);
      the env truncates itself, so it is registered without a ``TimeLimit`` wrapper.

    ## Info
    Every ``step`` and ``reset`` returns the same keys: ``reward_<term>`` (float),
    ``base_x``, ``base_y``, ``base_height`` (m), ``forward_velocity``, ``lateral_velocity``
    (m/s, heading frame), ``yaw_rate`` (rad/s), ``tilt`` (rad), ``electrical_power`` (W),
    and ``physics_fault`` (bool).

    ## Arguments
    ``gymnasium.make("tripod_gym/Walk-v0", **kwargs)`` passes keywords here:

    - ``config``: a TOML file path, a TOML string or a nested dict, over the defaults;
    - every config field as ``<section>_<field>`` (``sim_physics_dt_secs=0.001``,
      ``robot_platform_mass_kg=2.5``, ``task_max_episode_steps=500``, presets
      ``robot_mass_preset="semi-simple"`` and ``motor_preset="thesis-prototype"``), or whole
      sections as dicts (``task={{...}}``); see :mod:`tripod_gym.config` and the field docs
      in ``tripod_gym.default_config_toml()``;
    - ``action_bounds``: ``"error"`` (default) or ``"clip"``;
    - ``render_mode`` (see :mod:`tripod_gym.render`): ``None`` (default);
      ``"rgb_array"``: ``render()`` returns an ``(height, width, 3)`` uint8 frame drawn by
      MuJoCo from the exported model (needs ``tripod-gym[render]``, imported at the first
      ``render()``) at ``metadata["render_fps"]`` (the control rate), so gymnasium's
      ``RecordVideo`` works; ``width`` (default 320) and ``height`` (240) in pixels, and
      ``camera_name``: ``"track"`` (default; follows the platform), ``"fixed"`` (looks at
      the origin, where episodes start) or a camera of the exported ``scene.xml``;
      ``"human"``: the live view, the robot streamed to the Foxglove app over a WebSocket
      on ``live_host:live_port`` (default ``127.0.0.1:8765``; port 0 takes a free one, see
      ``live_view_port``) from the first reset, stepping no faster than real time.

    Seeding: ``reset(seed=s)`` restarts the env's generator (ChaCha8) from ``s``; a later
    ``reset()`` continues it. Same seed and actions give bit-identical rollouts.

    Copies: ``pickle`` and ``copy.deepcopy`` keep the env's arguments and config, not its
    running episode, recording or generator; call ``reset()`` on a copy before stepping it
    (a step before that raises ``ResetNeeded`` saying so).

    Recording: ``env.start_recording("run.mcap")`` writes every later reset and step to MCAP
    (Foxglove's 3D scene, joint states, the RL data; read back by
    :func:`tripod_gym.datasets.load_episodes`, replayed by ``python -m tripod_gym replay``)
    until ``env.stop_recording()``; see :class:`tripod_gym.datasets.Recordable`.

    ## Version history
    - v0: initial release (tripod-gym 0.1). Before any release the default physics engine
      became the reduced-coordinate backend; ``sim_backend="rapier"`` gives the first one.
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 50}
    #: Task of this class (``None``: taken from the ``task`` argument or the config).
    task_kind: ClassVar[str | None] = None

    def __init__(
        self,
        task: str | dict[str, Any] | None = None,
        config: Any = None,
        render_mode: str | None = None,
        width: int = 320,
        height: int = 240,
        camera_name: str = "track",
        live_host: str = "127.0.0.1",
        live_port: int = LIVE_PORT,
        **kwargs: Any,
    ) -> None:
        self._render_settings = RenderSettings.of(render_mode, width, height, camera_name,
                                                  live_host, live_port)
        self.render_mode = render_mode
        self._init_args = {"task": task, "config": config, **kwargs}
        if self.task_kind:
            # The class fixes the task: an argument asking for another is an error.
            check_task_of(self.task_kind, task, config, kwargs)
            task = {**task, "kind": self.task_kind} if isinstance(task, dict) else self.task_kind
        toml_text = build_config(task, config, **kwargs)
        self._setup(toml_text)

    def _setup(self, config_toml: str) -> None:
        # The single env is the core's vector env with one world and no autoreset: one path
        # through the bindings, the recorder and replay for both.
        self._native = _native.NativeVecEnv(config_toml, 1, "disabled", 1)
        self.config_toml: str = self._native.config_toml
        self.config: dict[str, Any] = tomllib.loads(self.config_toml)
        self.task: str = self.config["task"]["kind"]
        self.reward_terms: list[str] = list(self._native.reward_terms)
        self._info_keys = info_keys(self.reward_terms)
        self.observation_space, self.action_space = single_spaces(self._native.observation_dim)
        self.metadata = {**type(self).metadata, "render_fps": control_fps(self.config)}
        self._seeding = Seeding(1)
        self._is_copy = False
        self._view = View(self._render_settings, self._native, self.config_toml,
                          control_dt(self.config), [0])

    def _info(self, terms: Any, diag: Any, fault: bool) -> dict[str, Any]:
        values = [float(v) for v in terms] + [float(v) for v in diag] + [bool(fault)]
        return dict(zip(self._info_keys, values))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        # Check everything before any state changes (a refused reset changes nothing).
        if options:
            raise ConfigError(f"unknown reset options {sorted(options)}: none are supported")
        if seed is not None:
            seed = check_seed(seed)
        super().reset(seed=seed)
        self._is_copy = False
        # Never seeded: draw from gymnasium's entropy-seeded generator, as gymnasium does.
        obs, diag = self._seeding.reset(self._native, [seed], np.ones(1, np.bool_), self.np_random)
        self._view.after_reset()
        return obs[0], self._info([0.0] * len(self.reward_terms), diag[0], False)

    def render(self) -> NDArray[np.uint8] | None:  # type: ignore[override]
        """The current frame with ``render_mode="rgb_array"``; None otherwise (the live
        view of ``"human"`` draws at every step by itself)."""
        if self.render_mode != "rgb_array":
            return None
        return self._view.frames(range(1))[0]

    @property
    def live_view_port(self) -> int | None:
        """The live view's port once it runs (``render_mode="human"``), else None."""
        return self._view.live_port

    def step(
        self, action: Any
    ) -> tuple[NDArray[np.float32], SupportsFloat, bool, bool, dict[str, Any]]:
        act = as_action(action, (NUM_JOINTS,))
        r = step_native(self._native, act.reshape(1, NUM_JOINTS), self._is_copy)
        self._view.after_step()
        return (r.observations[0], float(r.rewards[0]), bool(r.terminated[0]), bool(r.truncated[0]),
                self._info(r.reward_terms[0], r.info[0], bool(r.physics_fault[0])))

    # gymnasium.make sets `spec` from the registry, which says no step limit (the env truncates
    # itself, so no TimeLimit wrapper). The spec reports the limit the episodes do end at.
    @property  # type: ignore[override]
    def spec(self) -> gym.envs.registration.EnvSpec | None:
        spec: gym.envs.registration.EnvSpec | None = self.__dict__.get("_spec")
        if spec is None:
            return None
        return dataclasses.replace(
            spec, max_episode_steps=int(self.config["task"]["max_episode_steps"]))

    @spec.setter
    def spec(self, value: gym.envs.registration.EnvSpec | None) -> None:
        self.__dict__["_spec"] = value

    def ground_truth(self) -> dict[str, Any] | None:
        """The simulated state (platform pose, joint angles and velocities), or None after a
        physics fault. Privileged: for logging and tests, not for policies."""
        return self._native.ground_truth(0)

    @property
    def command(self) -> tuple[float, float, float]:
        """This episode's walk command: forward (m/s), lateral (m/s), yaw rate (rad/s)."""
        c = self._native.command(0)
        return (c[0], c[1], c[2])

    def close(self) -> None:
        try:
            self._finish_recording()
        finally:
            self._view.close()
            super().close()

    # Pickling (SubprocVecEnv, deepcopy): the config travels, the episode does not (COPIES_KEEP);
    # stepping a copy before reset() says so.
    def __getstate__(self) -> dict[str, Any]:
        return {"config_toml": self.config_toml, "init_args": self._init_args, "render": self._render_settings}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._render_settings = state["render"].for_copy()
        self.render_mode = self._render_settings.mode
        self._init_args = state["init_args"]
        self._np_random = None
        self._np_random_seed = None
        self._setup(state["config_toml"])
        self._is_copy = True


def _task_class(name: str, task: str, doc_title: str) -> type[TripodEnv]:
    doc = (TripodEnv.__doc__ or "").replace(
        "{observation_table}", _markdown_observation_table(task).replace("\n", "\n    ")
    ).replace("{reward_terms}", ", ".join(_native.reward_terms(task))).replace("{{", "{").replace("}}", "}")
    cls = type(name, (TripodEnv,), {"task_kind": task, "__doc__": f"{doc_title}\n\n    " + doc})
    cls.__module__ = __name__
    return cls


StandEnv = _task_class("StandEnv", "stand", "Stand-v0: hold the standing height, level.")
WalkEnv = _task_class(
    "WalkEnv", "walk", "Walk-v0: track a commanded planar velocity and yaw rate."
)
LiftLegEnv = _task_class(
    "LiftLegEnv", "lift-leg", "LiftLeg-v0: lift one foot, balance on the other two."
)
