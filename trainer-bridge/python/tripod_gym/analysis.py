"""The thesis's analytic models (``tripod_env::analysis``) as functions of a config.

Every function takes the config keywords of :class:`tripod_gym.TripodEnv` (or ``config=``),
so the models describe exactly the robot the simulation simulates. Frames and signs are the
thesis's (eq. 3.4): a leg's mount frame has x radial, z up; positive hip pitch and knee move
the foot down; torques are what the motors apply (the negative of the thesis's
``tau = J^T f``). Assumptions (table 1.1, A1-A9) are documented in the Rust module
``tripod_env::analysis``; the centre of mass is always the exact one (never A9).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _native
from .config import build_config

__all__ = [
    "leg_forward_kinematics",
    "leg_jacobian",
    "leg_inverse_kinematics",
    "split_normal_forces",
    "stance_statics",
    "motor_feasibility",
    "two_leg_tipping",
    "two_leg_simulate",
]


def _f64(x: ArrayLike) -> NDArray[np.float64]:
    return np.ascontiguousarray(x, dtype=np.float64)


def _joint_angles(q: ArrayLike | None, cfg_toml: str) -> NDArray[np.float64]:
    """`q` (9), or the config's nominal pose on all three legs."""
    if q is not None:
        return _f64(q)
    import tomllib

    return np.tile(tomllib.loads(cfg_toml)["robot"]["nominal_pose_rad"], 3).astype(np.float64)


def leg_forward_kinematics(q: ArrayLike, **config: Any) -> NDArray[np.float64]:
    """Eq. 3.4: foot position (m) in the leg's mount frame for (yaw, pitch, knee) in rad."""
    return _native.leg_forward_kinematics(build_config(**config), _f64(q))


def leg_jacobian(q: ArrayLike, **config: Any) -> NDArray[np.float64]:
    """Eq. 3.6, corrected (the printed column 2 has sin/cos and sign slips): d foot / d q."""
    return _native.leg_jacobian(build_config(**config), _f64(q))


def leg_inverse_kinematics(
    target: ArrayLike, branch: str = "down", check_limits: bool = True, **config: Any
) -> NDArray[np.float64]:
    """Joint angles putting the foot at `target` (mount frame, m); `branch` ``"down"``
    (knee >= 0) or ``"up"``. Raises :class:`~tripod_gym.errors.AnalysisError` when out of
    reach or outside the joint limits."""
    return _native.leg_inverse_kinematics(build_config(**config), _f64(target), branch,
                                          check_limits)


def split_normal_forces(feet_xy: ArrayLike, cop_xy: ArrayLike, load_n: float) -> NDArray[np.float64]:
    """Eq. 3.9 for any support triangle: each foot's share of `load_n` for a centre of
    pressure `cop_xy` (the barycentric coordinates times the load)."""
    return _native.split_normal_forces(_f64(feet_xy), _f64(cop_xy), float(load_n))


def stance_statics(
    q: ArrayLike | None = None,
    base_height_m: float | None = None,
    yaw_rad: float = 0.0,
    external_force_n: ArrayLike | None = None,
    external_point_m: ArrayLike | None = None,
    **config: Any,
) -> dict[str, Any]:
    """Three-leg stance at joint angles `q` (9, default: the nominal pose) with a level
    platform: centre of mass and pressure, foot forces and the joint torques that hold the
    pose (eqs. 3.5, 3.9, 3.81-3.87, with the legs' own weight), under an optional external
    force (fig. 4.7). Arrays in the result are numpy arrays."""
    cfg_toml = build_config(**config)
    q = _joint_angles(q, cfg_toml)
    out = _native.stance_statics(
        cfg_toml, _f64(q), base_height_m, float(yaw_rad),
        None if external_force_n is None else _f64(external_force_n),
        None if external_point_m is None else _f64(external_point_m),
    )
    return {k: (np.asarray(v) if isinstance(v, list) else v) for k, v in out.items()}


def motor_feasibility(
    time_secs: ArrayLike, torque_nm: ArrayLike, speed_rad_per_s: ArrayLike, **config: Any
) -> dict[str, Any]:
    """Margin (N m) of the configured motor (e.g. ``motor_preset="thesis-prototype"``) over a
    torque-speed demand at every instant, the worst instant and the verdict."""
    return _native.motor_feasibility(build_config(**config), _f64(time_secs), _f64(torque_nm),
                                     _f64(speed_rad_per_s))


def two_leg_tipping(
    lifted_leg: int, tilts_rad: ArrayLike, q: ArrayLike | None = None, **config: Any
) -> dict[str, Any]:
    """Two-leg stance with joints held (eqs. 3.15-3.18 at fixed length, rolling feet): the
    pendulum's angle, length and inertia, and the times (s) to tilt by each of `tilts_rad`."""
    cfg_toml = build_config(**config)
    q = _joint_angles(q, cfg_toml)
    return _native.two_leg_tipping(cfg_toml, _f64(q), int(lifted_leg),
                                   [float(t) for t in np.atleast_1d(tilts_rad)])


def two_leg_simulate(
    lifted_leg: int,
    phi0_rad: float,
    phi_dot0: float,
    duration_secs: float,
    dt_secs: float = 1e-4,
    pulse_force_n: float = 0.0,
    pulse_secs: float = 0.0,
    q: ArrayLike | None = None,
    **config: Any,
) -> dict[str, Any]:
    """The two-leg pendulum of :func:`two_leg_tipping` integrated (RK4, step-doubling error
    estimate) from an arbitrary state, with a perpendicular force pulse on the centre of mass
    (fig. 4.9). Returns ``time_secs``, ``phi_rad``, ``phi_dot_rad_per_s`` and
    ``error_estimate_rad``; stops once the robot lies flat (``|phi| > pi/2``)."""
    cfg_toml = build_config(**config)
    q = _joint_angles(q, cfg_toml)
    t, phi, w, err = _native.two_leg_simulate(cfg_toml, _f64(q), int(lifted_leg), float(phi0_rad),
                                              float(phi_dot0), float(duration_secs),
                                              float(dt_secs), float(pulse_force_n),
                                              float(pulse_secs))
    return {"time_secs": t, "phi_rad": phi, "phi_dot_rad_per_s": w, "error_estimate_rad": err}
