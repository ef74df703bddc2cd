//! Forward kinematics and velocities of every body (Pinocchio's `forwardKinematics`), and
//! point Jacobians.

#![allow(clippy::needless_range_loop)]

use crate::robot::{RobotModel, JOINTS_PER_LEG, NUM_JOINTS, NUM_LINKS};
use nalgebra::{Isometry3, Matrix3, SMatrix, Vector3};

use super::*;

/// Per-body kinematic quantities of one configuration (and velocity).
///
/// The dynamics work in base-frame coordinates (Featherstone's algorithms in a fixed frame
/// that coincides with the platform frame at this instant): spatial velocities are
/// `(angular, linear velocity of the point at the base origin)`, forces `(moment about the
/// base origin, force)`. Then no per-joint spatial transforms are needed: velocities add
/// down the tree and forces add up it.
#[derive(Clone, Debug)]
pub struct Kinematics {
    /// Each body's rotation in the base frame.
    pub base_rot: [Matrix3<f64>; NUM_LINKS],
    /// Each body's origin in the base frame, m.
    pub base_pos: [Vector3<f64>; NUM_LINKS],
    /// Each body's rotation in the world.
    pub world_rot: [Matrix3<f64>; NUM_LINKS],
    /// Each body's origin in the world, m.
    pub world_pos: [Vector3<f64>; NUM_LINKS],
    /// Joint axes in the base frame.
    pub axis_in_base: [Vector3<f64>; NUM_JOINTS],
    /// Each body's angular velocity, base coordinates, rad/s.
    pub vel_ang: [Vector3<f64>; NUM_LINKS],
    /// Velocity of the point of each body at the base origin, base coordinates, m/s.
    pub vel_lin: [Vector3<f64>; NUM_LINKS],
    /// Each body's spatial inertia about the base origin, base coordinates.
    pub inertia_in_base: [SpatialInertia; NUM_LINKS],
}

impl Kinematics {
    /// World position of a point fixed in body `link`.
    pub fn point_in_world(&self, link: usize, point_in_link: &Vector3<f64>) -> Vector3<f64> {
        self.world_pos[link] + self.world_rot[link] * point_in_link
    }

    /// World-frame velocity of a point fixed in body `link`, m/s.
    pub fn point_velocity_in_world(
        &self,
        link: usize,
        point_in_link: &Vector3<f64>,
    ) -> Vector3<f64> {
        let p = self.base_pos[link] + self.base_rot[link] * point_in_link;
        self.world_rot[0] * (self.vel_lin[link] + self.vel_ang[link].cross(&p))
    }
}

impl TreeModel {
    /// Forward kinematics with velocities, and the bodies' inertias in the base frame.
    pub fn kinematics(
        &self,
        world_from_base: &Isometry3<f64>,
        joint_pos_rad: &[f64; NUM_JOINTS],
        v: &VecV,
    ) -> Kinematics {
        let mut k = Kinematics {
            base_rot: [Matrix3::identity(); NUM_LINKS],
            base_pos: [Vector3::zeros(); NUM_LINKS],
            world_rot: [Matrix3::identity(); NUM_LINKS],
            world_pos: [Vector3::zeros(); NUM_LINKS],
            axis_in_base: [Vector3::zeros(); NUM_JOINTS],
            vel_ang: [Vector3::zeros(); NUM_LINKS],
            vel_lin: [Vector3::zeros(); NUM_LINKS],
            inertia_in_base: self.inertia,
        };
        self.update_kinematics(&mut k, world_from_base, joint_pos_rad, v);
        k
    }

    /// [`Self::kinematics`] into an existing value (no copy of the ~4 kB result per step).
    pub fn update_kinematics(
        &self,
        k: &mut Kinematics,
        world_from_base: &Isometry3<f64>,
        joint_pos_rad: &[f64; NUM_JOINTS],
        v: &VecV,
    ) {
        self.update_kinematics_with(k, world_from_base, joint_pos_rad, v, true);
    }

    /// Poses and velocities only: `inertia_in_base` is left stale (for reading the state
    /// at the end of a step, where no dynamics are evaluated).
    pub fn update_pose_kinematics(
        &self,
        k: &mut Kinematics,
        world_from_base: &Isometry3<f64>,
        joint_pos_rad: &[f64; NUM_JOINTS],
        v: &VecV,
    ) {
        self.update_kinematics_with(k, world_from_base, joint_pos_rad, v, false);
    }

    pub(super) fn update_kinematics_with(
        &self,
        k: &mut Kinematics,
        world_from_base: &Isometry3<f64>,
        joint_pos_rad: &[f64; NUM_JOINTS],
        v: &VecV,
        with_inertia: bool,
    ) {
        let r0 = *world_from_base.rotation.to_rotation_matrix().matrix();
        let p0 = world_from_base.translation.vector;
        k.base_rot[0] = Matrix3::identity();
        k.base_pos[0] = Vector3::zeros();
        k.world_rot[0] = r0;
        k.world_pos[0] = p0;
        k.inertia_in_base[0] = self.inertia[0];
        k.vel_lin[0] = Vector3::new(v[0], v[1], v[2]);
        k.vel_ang[0] = Vector3::new(v[3], v[4], v[5]);
        for j in 0..NUM_JOINTS {
            let link = j + 1;
            let parent = parent_of(link);
            let e = match self.placement_angle[j] {
                Some(a) => axis_rotation(&self.joint_axis[j], a + joint_pos_rad[j]),
                None => {
                    self.placement_rot[j] * axis_rotation(&self.joint_axis[j], joint_pos_rad[j])
                }
            };
            let r = self.joint_placement[j].translation.vector;
            let rot = if parent == 0 {
                e
            } else {
                k.base_rot[parent] * e
            };
            let pos = k.base_pos[parent] + k.base_rot[parent] * r;
            let axis = rot * self.joint_axis[j];
            k.base_rot[link] = rot;
            k.base_pos[link] = pos;
            k.world_rot[link] = r0 * rot;
            k.world_pos[link] = p0 + r0 * pos;
            k.axis_in_base[j] = axis;
            // S = (a, p x a): a rotation about the axis through the joint at p.
            let qd = v[6 + j];
            k.vel_ang[link] = k.vel_ang[parent] + axis * qd;
            k.vel_lin[link] = k.vel_lin[parent] + pos.cross(&axis) * qd;
            if !with_inertia {
                continue;
            }
            // Inertia about the base origin: R diag(I) R^T about the centre of mass, shifted.
            let i_com = rotate_diagonal(&rot, &self.inertia_diag[link]);
            let com = pos + rot * self.com_in_link[link];
            k.inertia_in_base[link] =
                SpatialInertia::from_com(self.inertia[link].mass_kg, com, i_com);
        }
    }
}

/// The generalised-force row of a world-frame point velocity: `J` such that the velocity of
/// `point_in_world` fixed to body `link` is `J v` (3 x 15).
pub fn point_jacobian(
    kin: &Kinematics,
    link: usize,
    point_in_world: &Vector3<f64>,
) -> SMatrix<f64, 3, NV> {
    let mut jac = SMatrix::<f64, 3, NV>::zeros();
    let r0 = &kin.world_rot[0];
    let p_in_base = r0.transpose() * (point_in_world - kin.world_pos[0]);
    jac.fixed_view_mut::<3, 3>(0, 0).copy_from(r0);
    jac.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(-r0 * p_in_base.cross_matrix()));
    let mut body = link;
    while body > 0 {
        let j = body - 1;
        // Each joint sits at its child's origin.
        let axis = kin.world_rot[body] * kin_axis(j);
        let col = axis.cross(&(point_in_world - kin.world_pos[body]));
        jac.fixed_view_mut::<3, 1>(0, 6 + j).copy_from(&col);
        body = parent_of(body);
    }
    jac
}

#[inline]
pub(super) fn kin_axis(j: usize) -> Vector3<f64> {
    RobotModel::joint_axis_in_child(j % JOINTS_PER_LEG)
}
