"""MuJoCo as a third physics engine, for sim-to-sim checks (``sim2sim --engines
reduced,rapier,mujoco``).

:class:`MujocoTripodEnv` runs the exported MJCF (:mod:`tripod_gym.model_export`, from each
episode's own config, so randomised masses and friction carry over) in MuJoCo. tripod-gym's
Rust env does everything else (``_native.NativeCoSimEnv``): it turns each action into the
rate-limited position targets the servos track, and scores the state MuJoCo reaches with the
same sensors, observation, task, reward terms and episode ends as any other step. The
episode's actuation latency delays the targets in MuJoCo too.

Two servos (``servo``):

- ``"motor"`` (default): the motor model itself, evaluated in Rust at every physics step
  from MuJoCo's joint state and applied as torque (its implicit viscous part as MuJoCo's
  joint damping, which ``implicitfast`` integrates implicitly, as the reduced backend does).
  What differs from the reduced backend is then the rigid-body and contact engine alone.
- ``"mjcf"``: the exported MJCF's position actuators, the motor's position-servo gains
  mapped to MuJoCo (``kp``, ``kv``, a fixed force range; scaled by the episode's motor
  strength). Linear: without the voltage clamp's speed-dependent torque limit the joints run
  at 2-3x the motor's 4 rad/s no-load speed, so a policy trained on the motor model meets a
  different robot. The electrical energy term is the motor model's power at the end of
  each control step.

MuJoCo's contacts are soft (about 0.6 mm of penetration standing) and have no restitution.
Domain randomisation's pushes reach MuJoCo as the same momentum change of the platform, in
the same control step, from the same generator.
"""

from __future__ import annotations

import tomllib
from collections import deque
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _native
from .config import build_config
from .envs import control_fps, info_keys
from .errors import ConfigError
from .render import _import_mujoco, scene_model

__all__ = ["SERVOS", "MujocoTripodEnv"]

#: What drives the joints in MuJoCo (see the module docs).
SERVOS = ("motor", "mjcf")

LEGS = "abc"
BODIES = ["platform"] + [f"leg_{leg}_{part}" for leg in LEGS for part in ("hip", "thigh", "shank")]


class MujocoTripodEnv:
    """A gymnasium-style env (``reset(seed=)``, ``step(action)``) whose physics is MuJoCo.
    Keywords are those of :class:`tripod_gym.TripodEnv` (position mode only)."""

    def __init__(self, task: str | None = None, config: Any = None, servo: str = "motor",
                 **kwargs: Any) -> None:
        if servo not in SERVOS:
            raise ConfigError(f"servo {servo!r}: one of {list(SERVOS)}")
        self.servo = servo
        self.mujoco = _import_mujoco()
        self.config_toml = build_config(task, config, **kwargs)
        self._native = _native.NativeCoSimEnv(self.config_toml)
        parsed = tomllib.loads(self.config_toml)
        self.task: str = parsed["task"]["kind"]
        self.metadata: dict[str, Any] = {"render_modes": [], "render_fps": control_fps(parsed)}
        self.reward_terms = list(_native.reward_terms(self.task))
        self._keys = info_keys(self.reward_terms)
        self.model: Any = None
        self.data: Any = None

    # -- the MuJoCo side ----------------------------------------------------------------------

    def _build(self, episode_toml: str, strength: float, latency_steps: int) -> None:
        mj = self.mujoco
        model = scene_model(mj, episode_toml)
        if self.servo == "mjcf":
            # The episode's motor strength scales the servo's torque, as in the motor model.
            model.actuator_gainprm[:, 0] *= strength
            model.actuator_biasprm[:, 1:3] *= strength
            model.actuator_forcerange *= strength
        else:
            # Torque actuators: the motor model (in Rust) gives the torque at every physics
            # step, and its friction and back-EMF, so none of the MJCF's own.
            model.actuator_gaintype[:] = mj.mjtGain.mjGAIN_FIXED
            model.actuator_gainprm[:] = 0.0
            model.actuator_gainprm[:, 0] = 1.0
            model.actuator_biastype[:] = mj.mjtBias.mjBIAS_NONE
            model.actuator_biasprm[:] = 0.0
            model.actuator_forcelimited[:] = 0
            model.actuator_ctrllimited[:] = 0
            model.dof_damping[6:] = 0.0
            model.dof_frictionloss[6:] = 0.0
        self._dt = float(model.opt.timestep)
        self.model, self.data = model, mj.MjData(model)
        self._decimation = int(tomllib.loads(episode_toml)["sim"]["control_decimation"])
        self._latency = int(latency_steps)
        self._sites = [model.site(f"leg_{leg}_foot").id for leg in LEGS]
        self._feet = [model.geom(f"leg_{leg}_foot").id for leg in LEGS]
        self._floor = model.geom("floor").id
        self._platform_geoms = {g for g in range(model.ngeom)
                                if model.geom_bodyid[g] == model.body("platform").id}
        self._bodies = [model.body(name).id for name in BODIES]
        self._hips = [model.body(f"leg_{leg}_hip").id for leg in LEGS]

    def _start(self, init: dict[str, Any]) -> None:
        mj, d = self.mujoco, self.data
        mj.mj_resetData(self.model, d)
        d.qpos[:3] = init["base_pos_in_world_m"]
        d.qpos[3:7] = init["base_quat_in_world_wxyz"]
        d.qpos[7:] = init["joint_pos_rad"]
        d.qvel[:] = 0.0
        # MuJoCo's free joint takes the world-frame linear velocity, as the init gives it.
        d.qvel[:3] = init["base_linvel_in_world_m_per_s"]
        d.qvel[6:] = init["joint_vel_rad_per_s"]
        d.ctrl[:] = init["joint_pos_rad"] if self.servo == "mjcf" else 0.0
        mj.mj_forward(self.model, d)
        # Targets reach the servos `latency + 1` physics steps late, as through the env's
        # command queue (which holds latency + 1 commands, the initial pose at first).
        self._queue: deque[NDArray[np.float64]] = deque(
            [np.array(init["joint_pos_rad"], dtype=np.float64)] * (self._latency + 1))

    def _simulate(self, targets: list[float], push_n_s: list[float] | None) -> float | None:
        """One control step, the push (a momentum change of the platform, N s) in its first
        physics step; the electrical energy drawn (J) with the motor servo."""
        mj, m, d = self.mujoco, self.model, self.data
        energy = 0.0
        for k in range(self._decimation):
            # xfrc_applied acts at the body's centre of mass, as the backends' impulse does.
            d.xfrc_applied[self._bodies[0], :3] = (
                np.asarray(push_n_s) / self._dt if (push_n_s is not None and k == 0) else 0.0)
            self._queue.append(np.asarray(targets, dtype=np.float64))
            applied = self._queue.popleft()
            if self.servo == "mjcf":
                d.ctrl[:] = applied
            else:
                torque, damping, power = self._native.motor_drive(
                    applied.tolist(), d.qpos[7:].tolist(), d.qvel[6:].tolist())
                d.ctrl[:] = torque
                m.dof_damping[6:] = damping
                energy += power * self._dt
            mj.mj_step(m, d)
        d.xfrc_applied[self._bodies[0]] = 0.0
        # mj_step leaves positions, velocities of sites and bodies, and contacts as they were
        # before its integration: bring them to the new state before reading it.
        mj.mj_forward(m, d)
        return None if self.servo == "mjcf" else energy

    def _state(self) -> dict[str, Any]:
        mj, m, d = self.mujoco, self.model, self.data
        mj.mj_rnePostConstraint(m, d)  # cfrc_int: the force each leg exerts on the platform
        flat = np.zeros(9)
        mj.mju_quat2Mat(flat, d.qpos[3:7])
        rot = flat.reshape(3, 3)
        normal = rot[:, 2]
        foot_force = np.zeros(3)
        body_contact = False
        wrench = np.zeros(6)
        for c in range(d.ncon):
            con = d.contact[c]
            pair = {int(con.geom1), int(con.geom2)}
            if self._floor not in pair:
                continue
            other = (pair - {self._floor}).pop() if len(pair) > 1 else self._floor
            if other in self._platform_geoms:
                body_contact = True
            elif other in self._feet:
                mj.mj_contactForce(m, d, c, wrench)
                foot_force[self._feet.index(other)] += wrench[0]  # normal, contact frame
        foot_vel = np.zeros((3, 3))
        velocity = np.zeros(6)
        for k, site in enumerate(self._sites):
            mj.mj_objectVelocity(m, d, mj.mjtObj.mjOBJ_SITE, site, velocity, 0)
            foot_vel[k] = velocity[3:]
        # cfrc_int: the force on a body from its parent, world axes; the leg pushes the
        # platform with its opposite (the weight cells' reading, along the platform normal).
        leg_load = [-float(d.cfrc_int[h, 3:] @ normal) for h in self._hips]
        # A hip below the ground is body contact too (the reduced backend's rule).
        body_contact = body_contact or any(d.xpos[h, 2] < 0.0 for h in self._hips)
        return {
            "time_secs": [float(d.time)],
            "base_pos_in_world_m": d.qpos[:3].tolist(),
            "base_quat_in_world_wxyz": d.qpos[3:7].tolist(),
            "base_linvel_in_world_m_per_s": d.qvel[:3].tolist(),
            "base_angvel_in_world_rad_per_s": (rot @ d.qvel[3:6]).tolist(),
            "joint_pos_rad": d.qpos[7:].tolist(),
            "joint_vel_rad_per_s": d.qvel[6:].tolist(),
            "foot_pos_in_world_m": d.site_xpos[self._sites].ravel().tolist(),
            "foot_vel_in_world_m_per_s": foot_vel.ravel().tolist(),
            "foot_normal_force_n": foot_force.tolist(),
            "leg_load_n": leg_load,
            "body_ground_contact": bool(body_contact),
            "link_pos_in_world_m": d.xpos[self._bodies].ravel().tolist(),
            "link_quat_in_world_wxyz": d.xquat[self._bodies].ravel().tolist(),
            "com_in_world_m": d.subtree_com[self._bodies[0]].tolist(),
        }

    # -- the env API --------------------------------------------------------------------------

    def _info(self, terms: Any, fault: bool) -> dict[str, Any]:
        values = ([float(v) for v in terms] + [float(v) for v in self._native.info()]
                  + [bool(fault)])
        return dict(zip(self._keys, values))

    def reset(self, *, seed: int = 0) -> tuple[NDArray[np.float32], dict[str, Any]]:
        obs, episode_toml, strength, latency, init = self._native.reset(int(seed))
        self._build(episode_toml, strength, latency)
        self._start(init)
        return obs, self._info([0.0] * len(self.reward_terms), False)

    def step(self, action: Any) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        targets, push = self._native.begin_step(np.asarray(action, dtype=np.float32).tolist())
        energy = self._simulate(targets, push)
        obs, reward, terms, terminated, truncated, fault = self._native.end_step(
            self._state(), energy)
        return obs, float(reward), terminated, truncated, self._info(terms, fault)

    def close(self) -> None:
        self.model = self.data = None


