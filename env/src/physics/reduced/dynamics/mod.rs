//! Floating-base rigid-body dynamics of the tripod tree in generalised coordinates.
//!
//! Coordinates follow Pinocchio's free-flyer convention so the two can be compared term by
//! term: the configuration is the platform pose (world_from_base) and the nine joint angles;
//! the generalised velocity `v` (15) is the platform's linear velocity (of the base frame
//! origin) and angular velocity, both in the base frame, then the joint rates in
//! [`crate::robot::JOINT_NAMES`] order. The equations of motion are eq. 2.15,
//! `M(q) v' + h(q, v) = tau + J^T f`, with `h = C(q, v) v + g(q)`.
//!
//! Algorithms (Featherstone, *Rigid Body Dynamics Algorithms*, 2008): the recursive
//! Newton-Euler algorithm for `h` (and inverse dynamics), the composite-rigid-body algorithm
//! for `M`. `M` is factored by its structure, a 6x6 platform block and three decoupled 3x3
//! leg blocks: a Schur complement onto the platform, so a solve costs ~300 flops. Nothing
//! allocates.

// Index loops over small fixed-size arrays read like the equations they implement.
#![allow(clippy::needless_range_loop)]

use nalgebra::{SMatrix, SVector};

use crate::robot::NUM_JOINTS;

mod crba;
mod factor;
mod integrate;
mod kinematics;
mod model;
mod rnea;
mod spatial;

pub use factor::*;
pub use integrate::*;
pub use kinematics::*;
pub use model::*;

pub use spatial::*;

/// Generalised velocity dimension: 6 for the platform, 9 joints.
pub const NV: usize = 6 + NUM_JOINTS;

/// A generalised velocity, force or acceleration.
pub type VecV = SVector<f64, NV>;

/// A generalised-coordinate matrix (mass matrix).
pub type MatV = SMatrix<f64, NV, NV>;

#[cfg(test)]
mod tests {
    use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

    use super::*;
    use crate::robot::RobotConfig;
    use crate::robot::{RobotModel, NUM_LINKS};

    fn tree() -> TreeModel {
        let model = RobotModel::new(&RobotConfig::default());
        TreeModel::new(
            &model,
            |l| model.link_inertial(l).inertia_diag_kg_m2,
            0.01,
            9.81,
        )
    }

    fn state(seed: u64) -> (Isometry3<f64>, [f64; NUM_JOINTS], VecV) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let pose = Isometry3::from_parts(
            Translation3::new(rng.random_range(-1.0..1.0), 0.3, 0.2),
            UnitQuaternion::from_scaled_axis(Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-3.0..3.0),
            )),
        );
        let q = std::array::from_fn(|_| rng.random_range(-1.5..1.5));
        let v = VecV::from_fn(|_, _| rng.random_range(-2.0..2.0));
        (pose, q, v)
    }

    /// The first implementation, in body coordinates with per-joint spatial transforms: an
    /// independent reference for the base-frame algorithms.
    fn reference_inverse_dynamics(
        t: &TreeModel,
        pose: &Isometry3<f64>,
        q: &[f64; NUM_JOINTS],
        v: &VecV,
        a: &VecV,
    ) -> VecV {
        let mut parent_rot = [Matrix3::identity(); NUM_JOINTS];
        let mut w_b = [Vector3::zeros(); NUM_LINKS];
        let mut v_b = [Vector3::zeros(); NUM_LINKS];
        let mut acc_w = [Vector3::zeros(); NUM_LINKS];
        let mut acc_v = [Vector3::zeros(); NUM_LINKS];
        let r0 = *pose.rotation.to_rotation_matrix().matrix();
        w_b[0] = Vector3::new(v[3], v[4], v[5]);
        v_b[0] = Vector3::new(v[0], v[1], v[2]);
        acc_w[0] = Vector3::new(a[3], a[4], a[5]);
        acc_v[0] = Vector3::new(a[0], a[1], a[2])
            + r0.transpose() * Vector3::new(0.0, 0.0, t.gravity_m_per_s2);
        let mut f_n = [Vector3::zeros(); NUM_LINKS];
        let mut f_f = [Vector3::zeros(); NUM_LINKS];
        for link in 0..NUM_LINKS {
            if link > 0 {
                let j = link - 1;
                let p = parent_of(link);
                let e = *t.joint_placement[j].rotation.to_rotation_matrix().matrix()
                    * axis_rotation(&t.joint_axis[j], q[j]);
                parent_rot[j] = e;
                let r = t.joint_placement[j].translation.vector;
                let et = e.transpose();
                let s = t.joint_axis[j];
                w_b[link] = et * w_b[p] + s * v[6 + j];
                v_b[link] = et * (v_b[p] + w_b[p].cross(&r));
                let sqd = s * v[6 + j];
                acc_w[link] = et * acc_w[p] + s * a[6 + j] + w_b[link].cross(&sqd);
                acc_v[link] = et * (acc_v[p] + acc_w[p].cross(&r)) + v_b[link].cross(&sqd);
            }
            let i = &t.inertia[link];
            let (ia_n, ia_f) = i.apply(&acc_w[link], &acc_v[link]);
            let (iv_n, iv_f) = i.apply(&w_b[link], &v_b[link]);
            f_n[link] = ia_n + w_b[link].cross(&iv_n) + v_b[link].cross(&iv_f);
            f_f[link] = ia_f + w_b[link].cross(&iv_f);
        }
        let mut tau = VecV::zeros();
        for link in (1..NUM_LINKS).rev() {
            let j = link - 1;
            tau[6 + j] = t.joint_axis[j].dot(&f_n[link]) + t.armature_kg_m2[j] * a[6 + j];
            let p = parent_of(link);
            let e = &parent_rot[j];
            let r = t.joint_placement[j].translation.vector;
            let fp = e * f_f[link];
            f_f[p] += fp;
            f_n[p] += e * f_n[link] + r.cross(&fp);
        }
        tau.fixed_rows_mut::<3>(0).copy_from(&f_f[0]);
        tau.fixed_rows_mut::<3>(3).copy_from(&f_n[0]);
        tau
    }

    #[test]
    fn base_frame_algorithms_match_the_body_frame_reference() {
        let t = tree();
        for seed in 0..5 {
            let (pose, q, v) = state(seed);
            let a = VecV::from_fn(|i, _| (i as f64 * 0.7).cos());
            let kin = t.kinematics(&pose, &q, &v);
            let fast = t.inverse_dynamics(&kin, &v, &a);
            let reference = reference_inverse_dynamics(&t, &pose, &q, &v, &a);
            assert!(
                (fast - reference).norm() < 1e-12 * reference.norm(),
                "{fast} vs {reference}"
            );
        }
    }

    #[test]
    fn mass_matrix_matches_inverse_dynamics_columns() {
        // RNEA(q, v, a) - RNEA(q, v, 0) = M a for every a: two independent algorithms.
        let t = tree();
        for seed in 0..5 {
            let (pose, q, v) = state(seed);
            let kin = t.kinematics(&pose, &q, &v);
            let m = t.mass_matrix(&kin);
            let h = t.inverse_dynamics(&kin, &v, &VecV::zeros());
            for c in 0..NV {
                let mut a = VecV::zeros();
                a[c] = 1.0;
                let col = t.inverse_dynamics(&kin, &v, &a) - h;
                let err = (col - m.column(c)).norm();
                assert!(err < 1e-12 * m.norm(), "column {c}: {err}");
            }
            assert!((m - m.transpose()).norm() < 1e-14 * m.norm());
        }
    }

    #[test]
    fn structured_solve_inverts_the_mass_matrix() {
        let t = tree();
        let (pose, q, v) = state(7);
        let kin = t.kinematics(&pose, &q, &v);
        let m = t.mass_matrix(&kin);
        let extra = [0.3; NUM_JOINTS];
        let f = MassFactor::new(&m, &extra).unwrap();
        let mut m2 = m;
        for j in 0..NUM_JOINTS {
            m2[(6 + j, 6 + j)] += extra[j];
        }
        let y = VecV::from_fn(|i, _| (i as f64).sin());
        let x = f.solve(&y);
        assert!((m2 * x - y).norm() < 1e-10 * y.norm());
    }

    #[test]
    fn kinetic_energy_matches_the_bodies() {
        // v^T M v / 2 equals the sum of each body's kinetic energy from its own twist.
        let t = tree();
        let (pose, q, v) = state(3);
        let kin = t.kinematics(&pose, &q, &v);
        let m = t.mass_matrix(&kin);
        let mut ke = 0.0;
        for l in 0..NUM_LINKS {
            // Each body's own twist in its own frame, against its body-frame inertia.
            let rt = kin.base_rot[l].transpose();
            let w = rt * kin.vel_ang[l];
            let lv = rt * (kin.vel_lin[l] + kin.vel_ang[l].cross(&kin.base_pos[l]));
            let (n, f) = t.inertia[l].apply(&w, &lv);
            ke += 0.5 * (w.dot(&n) + lv.dot(&f));
        }
        for j in 0..NUM_JOINTS {
            ke += 0.5 * t.armature_kg_m2[j] * v[6 + j] * v[6 + j];
        }
        let ke_m = 0.5 * v.dot(&(m * v));
        assert!((ke - ke_m).abs() < 1e-12 * ke, "{ke} vs {ke_m}");
    }

    #[test]
    fn point_jacobian_matches_finite_differences() {
        let t = tree();
        let model = RobotModel::new(&RobotConfig::default());
        let (pose, q, v) = state(11);
        let shank_len = model.config().shank_length_m;
        let foot = |pose: &Isometry3<f64>, q: &[f64; NUM_JOINTS]| {
            let k = t.kinematics(pose, q, &VecV::zeros());
            k.world_pos[3] + k.world_rot[3] * Vector3::new(shank_len, 0.0, 0.0)
        };
        let kin = t.kinematics(&pose, &q, &v);
        let p = foot(&pose, &q);
        let jac = point_jacobian(&kin, 3, &p);
        let h = 1e-7;
        let lin = Vector3::new(v[0], v[1], v[2]);
        let ang = Vector3::new(v[3], v[4], v[5]);
        let pose2 = integrate_base(&pose, &lin, &ang, h);
        let q2 = std::array::from_fn(|j| q[j] + h * v[6 + j]);
        let fd = (foot(&pose2, &q2) - p) / h;
        assert!((jac * v - fd).norm() < 1e-5, "{} vs {}", jac * v, fd);
    }
}
