//! The kinematic tree: bodies, joints and inertias (Pinocchio's `Model`).

use crate::robot::{RobotModel, JOINTS_PER_LEG, NUM_JOINTS, NUM_LINKS};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

use super::*;

/// The tripod as a kinematic tree: what the dynamics need from the robot model.
#[derive(Clone, Debug)]
pub struct TreeModel {
    /// Each body's inertia in its own frame (platform, then hip, thigh, shank of each leg).
    pub inertia: [SpatialInertia; NUM_LINKS],
    /// Fixed placement of each joint frame in its parent body's frame (the child's frame at
    /// zero angle), per joint.
    pub joint_placement: [Isometry3<f64>; NUM_JOINTS],
    /// Joint axis in the child frame (unit), per joint.
    pub joint_axis: [Vector3<f64>; NUM_JOINTS],
    /// `joint_placement` rotations as matrices.
    pub(super) placement_rot: [Matrix3<f64>; NUM_JOINTS],
    /// Where a placement rotation is itself a turn about the joint's axis (the hips' mount
    /// angles), that angle: the joint's rotation is then one closed-form turn.
    pub(super) placement_angle: [Option<f64>; NUM_JOINTS],
    /// Centre of mass of each body in its frame, m.
    pub(super) com_in_link: [Vector3<f64>; NUM_LINKS],
    /// Principal inertias about the centre of mass along the body axes, kg m^2.
    pub(super) inertia_diag: [Vector3<f64>; NUM_LINKS],
    /// Reflected rotor inertia added on each joint's diagonal of `M`, kg m^2.
    pub armature_kg_m2: [f64; NUM_JOINTS],
    /// Gravitational acceleration (along -z), m/s^2.
    pub gravity_m_per_s2: f64,
}

impl TreeModel {
    /// The tree of `model`, with the given per-link principal inertias (kg m^2, see
    /// [`crate::physics::PhysicsParams::simulated_inertia_diag_kg_m2`]), armature and gravity.
    pub fn new(
        model: &RobotModel,
        inertia_diag_kg_m2: impl Fn(usize) -> [f64; 3],
        armature_kg_m2: f64,
        gravity_m_per_s2: f64,
    ) -> Self {
        let cfg = model.config();
        let com_in_link =
            std::array::from_fn(|l| Vector3::from(model.link_inertial(l).com_in_link_m));
        let inertia_diag = std::array::from_fn(|l| Vector3::from(inertia_diag_kg_m2(l)));
        let inertia = std::array::from_fn(|link| {
            let li = model.link_inertial(link);
            let d = inertia_diag_kg_m2(link);
            SpatialInertia::from_com(
                li.mass_kg,
                Vector3::from(li.com_in_link_m),
                Matrix3::from_diagonal(&Vector3::from(d)),
            )
        });
        let joint_placement = std::array::from_fn(|j| {
            let (leg, k) = (j / JOINTS_PER_LEG, j % JOINTS_PER_LEG);
            match k {
                0 => model.mount_in_base(leg),
                1 => Isometry3::from_parts(
                    Translation3::new(cfg.hip_length_m, 0.0, 0.0),
                    UnitQuaternion::identity(),
                ),
                _ => Isometry3::from_parts(
                    Translation3::new(cfg.thigh_length_m, 0.0, 0.0),
                    UnitQuaternion::identity(),
                ),
            }
        });
        let placement_rot =
            joint_placement.map(|p: Isometry3<f64>| *p.rotation.to_rotation_matrix().matrix());
        let joint_axis: [Vector3<f64>; NUM_JOINTS] =
            std::array::from_fn(|j| RobotModel::joint_axis_in_child(j % JOINTS_PER_LEG));
        let placement_angle = std::array::from_fn(|j| {
            let rot = joint_placement[j].rotation;
            let angle = rot.angle();
            if angle == 0.0 {
                return Some(0.0);
            }
            let axis = rot.axis()?;
            let along = axis.dot(&joint_axis[j]);
            (along.abs() > 1.0 - 1e-12).then(|| angle * along.signum())
        });
        Self {
            inertia,
            joint_placement,
            placement_rot,
            com_in_link,
            inertia_diag,
            joint_axis,
            placement_angle,
            armature_kg_m2: [armature_kg_m2; NUM_JOINTS],
            gravity_m_per_s2,
        }
    }
}

/// Parent body of link `link` (> 0).
#[inline]
pub fn parent_of(link: usize) -> usize {
    if (link - 1).is_multiple_of(JOINTS_PER_LEG) {
        0
    } else {
        link - 1
    }
}
