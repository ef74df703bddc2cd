"""The reduced-coordinate physics backend's model and dynamics terms (``tripod_env::physics``).

For checking the simulation against an independent rigid-body library: the kinematic tree
as plain data (:func:`reduced_model`) and, at any state, the mass matrix ``M``, the bias
``h = C(q, v) v + g(q)`` and the forward dynamics ``M^-1 (tau - h)``
(:func:`reduced_dynamics`) of eq. 2.15, ``M(q) v' + h(q, v) = tau``. Coordinates follow
Pinocchio's free-flyer convention: the configuration is the platform position, its
orientation as a quaternion ``(x, y, z, w)`` and the nine joint angles; the velocity ``v``
(15) is the platform's linear and angular velocity in the platform frame, then the joint
rates in :data:`tripod_gym.JOINT_NAMES` order. Every function takes the config keywords of
:class:`tripod_gym.TripodEnv`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _native
from .analysis import _f64
from .config import build_config

__all__ = ["reduced_model", "reduced_dynamics"]


def reduced_model(**config: Any) -> dict[str, Any]:
    """The tree: ``bodies`` (platform first; each with ``name``, ``parent`` (-1 for the
    platform), ``mass_kg``, ``com_m``, ``inertia_about_com_kg_m2`` and, for the nine leg
    links, the joint's ``placement_translation_m``, ``placement_quaternion_xyzw`` in the
    parent and ``axis`` in the child), ``armature_kg_m2`` (9) and ``gravity_m_per_s2``."""
    return _native.reduced_model(build_config(**config))


def reduced_dynamics(
    base_pose: ArrayLike, q: ArrayLike, v: ArrayLike, tau: ArrayLike, **config: Any
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(M, h, qdd)`` at the state ``base_pose`` (7: position, quaternion xyzw), ``q`` (9),
    ``v`` (15) under generalised force ``tau`` (15)."""
    return _native.reduced_dynamics(
        build_config(**config), _f64(base_pose), _f64(q), _f64(v), _f64(tau)
    )
