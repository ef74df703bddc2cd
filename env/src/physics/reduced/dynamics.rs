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

use nalgebra::{Isometry3, Matrix3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3};

use crate::robot::{RobotModel, JOINTS_PER_LEG, NUM_JOINTS, NUM_LEGS, NUM_LINKS};

/// Generalised velocity dimension: 6 for the platform, 9 joints.
pub const NV: usize = 6 + NUM_JOINTS;
/// A generalised velocity, force or acceleration.
pub type VecV = SVector<f64, NV>;
/// A generalised-coordinate matrix (mass matrix).
pub type MatV = SMatrix<f64, NV, NV>;

/// Mass, first mass moment and rotational inertia of a body about its frame's origin, in
/// that frame: the 10 parameters of a spatial inertia.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpatialInertia {
    /// Mass, kg.
    pub mass_kg: f64,
    /// First moment `m c` (c: centre of mass), kg m.
    pub first_moment_kg_m: Vector3<f64>,
    /// Rotational inertia about the frame origin, kg m^2.
    pub inertia_about_origin_kg_m2: Matrix3<f64>,
}

impl SpatialInertia {
    const ZERO: Self = Self {
        mass_kg: 0.0,
        first_moment_kg_m: Vector3::new(0.0, 0.0, 0.0),
        inertia_about_origin_kg_m2: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// From mass, centre of mass and the rotational inertia about the centre of mass.
    pub fn from_com(mass_kg: f64, com: Vector3<f64>, inertia_about_com: Matrix3<f64>) -> Self {
        let shift = mass_kg * (com.norm_squared() * Matrix3::identity() - com * com.transpose());
        Self {
            mass_kg,
            first_moment_kg_m: mass_kg * com,
            inertia_about_origin_kg_m2: inertia_about_com + shift,
        }
    }

    /// Momentum (angular about the origin, linear) of motion `(w, v)`.
    #[inline]
    fn apply(&self, w: &Vector3<f64>, v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let h = &self.first_moment_kg_m;
        (
            self.inertia_about_origin_kg_m2 * w + h.cross(v),
            self.mass_kg * v - h.cross(w),
        )
    }

    /// Rotational inertia about the centre of mass, kg m^2.
    pub fn inertia_about_com(&self) -> Matrix3<f64> {
        let c = self.first_moment_kg_m / self.mass_kg;
        self.inertia_about_origin_kg_m2
            - self.mass_kg * (c.norm_squared() * Matrix3::identity() - c * c.transpose())
    }

    fn add(&mut self, other: &Self) {
        self.mass_kg += other.mass_kg;
        self.first_moment_kg_m += other.first_moment_kg_m;
        self.inertia_about_origin_kg_m2 += other.inertia_about_origin_kg_m2;
    }
}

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
    placement_rot: [Matrix3<f64>; NUM_JOINTS],
    /// Where a placement rotation is itself a turn about the joint's axis (the hips' mount
    /// angles), that angle: the joint's rotation is then one closed-form turn.
    placement_angle: [Option<f64>; NUM_JOINTS],
    /// Centre of mass of each body in its frame, m.
    com_in_link: [Vector3<f64>; NUM_LINKS],
    /// Principal inertias about the centre of mass along the body axes, kg m^2.
    inertia_diag: [Vector3<f64>; NUM_LINKS],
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

/// `R diag(d) R^T`, computed as a symmetric matrix.
#[inline]
fn rotate_diagonal(r: &Matrix3<f64>, d: &Vector3<f64>) -> Matrix3<f64> {
    let mut out = Matrix3::zeros();
    for i in 0..3 {
        for j in i..3 {
            let v = r[(i, 0)] * d[0] * r[(j, 0)]
                + r[(i, 1)] * d[1] * r[(j, 1)]
                + r[(i, 2)] * d[2] * r[(j, 2)];
            out[(i, j)] = v;
            out[(j, i)] = v;
        }
    }
    out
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

fn axis_rotation(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    // Joint axes are coordinate axes (z or y): closed forms, no Rodrigues.
    let (s, c) = angle.sin_cos();
    if axis.z.abs() > 0.5 {
        let s = s * axis.z.signum();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    } else if axis.y.abs() > 0.5 {
        let s = s * axis.y.signum();
        Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
    } else {
        let s = s * axis.x.signum();
        Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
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

    fn update_kinematics_with(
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

    /// Recursive Newton-Euler: the generalised force that produces acceleration `a` at
    /// velocity `v` (gravity included, external forces excluded). With `a = 0` this is the
    /// bias `h(q, v)`.
    pub fn inverse_dynamics(&self, kin: &Kinematics, v: &VecV, a: &VecV) -> VecV {
        // Gravity enters as an upward acceleration of the base (Featherstone's trick).
        let g_up = kin.world_rot[0].transpose() * Vector3::new(0.0, 0.0, self.gravity_m_per_s2);
        let mut acc_w = [Vector3::zeros(); NUM_LINKS];
        let mut acc_v = [Vector3::zeros(); NUM_LINKS];
        acc_w[0] = Vector3::new(a[3], a[4], a[5]);
        acc_v[0] = Vector3::new(a[0], a[1], a[2]) + g_up;
        let mut f_n = [Vector3::zeros(); NUM_LINKS];
        let mut f_f = [Vector3::zeros(); NUM_LINKS];
        // Velocities from `v` (not the kinematics' own), so the bias can be evaluated at any
        // velocity for the same configuration.
        let mut vel_w = [Vector3::zeros(); NUM_LINKS];
        let mut vel_v = [Vector3::zeros(); NUM_LINKS];
        vel_v[0] = Vector3::new(v[0], v[1], v[2]);
        vel_w[0] = Vector3::new(v[3], v[4], v[5]);
        for link in 0..NUM_LINKS {
            if link > 0 {
                let j = link - 1;
                let parent = parent_of(link);
                let axis = &kin.axis_in_base[j];
                vel_w[link] = vel_w[parent] + axis * v[6 + j];
                vel_v[link] = vel_v[parent] + kin.base_pos[link].cross(axis) * v[6 + j];
            }
            let (w, lv) = (vel_w[link], vel_v[link]);
            if link > 0 {
                let j = link - 1;
                let parent = parent_of(link);
                let axis = &kin.axis_in_base[j];
                let s_lin = kin.base_pos[link].cross(axis);
                let (qd, qdd) = (v[6 + j], a[6 + j]);
                // a_i = a_p + S qdd + V_i x S qd.
                let (sw, sv) = (axis * qd, s_lin * qd);
                acc_w[link] = acc_w[parent] + axis * qdd + w.cross(&sw);
                acc_v[link] = acc_v[parent] + s_lin * qdd + w.cross(&sv) + lv.cross(&sw);
            }
            let inertia = &kin.inertia_in_base[link];
            let (ia_n, ia_f) = inertia.apply(&acc_w[link], &acc_v[link]);
            let (iv_n, iv_f) = inertia.apply(&w, &lv);
            f_n[link] = ia_n + w.cross(&iv_n) + lv.cross(&iv_f);
            f_f[link] = ia_f + w.cross(&iv_f);
        }
        let mut tau = VecV::zeros();
        for link in (1..NUM_LINKS).rev() {
            let j = link - 1;
            let axis = &kin.axis_in_base[j];
            tau[6 + j] = axis.dot(&f_n[link])
                + kin.base_pos[link].cross(axis).dot(&f_f[link])
                + self.armature_kg_m2[j] * a[6 + j];
            let parent = parent_of(link);
            let (n, f) = (f_n[link], f_f[link]);
            f_n[parent] += n;
            f_f[parent] += f;
        }
        tau.fixed_rows_mut::<3>(0).copy_from(&f_f[0]);
        tau.fixed_rows_mut::<3>(3).copy_from(&f_n[0]);
        tau
    }

    /// Composite-rigid-body algorithm: the mass matrix `M(q)` (armature included).
    pub fn mass_matrix(&self, kin: &Kinematics) -> MatV {
        let mut m = MatV::zeros();
        self.mass_matrix_into(kin, &mut m);
        m
    }

    /// [`Self::mass_matrix`] into `m`, whose zero blocks (between legs) must already be zero.
    pub fn mass_matrix_into(&self, kin: &Kinematics, m: &mut MatV) {
        // Composite inertias: a leg's links are consecutive, so accumulate per leg.
        let mut composite = [SpatialInertia::ZERO; NUM_LINKS];
        composite[0] = kin.inertia_in_base[0];
        for leg in 0..NUM_LEGS {
            let shank = 3 + 3 * leg;
            composite[shank] = kin.inertia_in_base[shank];
            for link in (shank - 2..shank).rev() {
                composite[link] = kin.inertia_in_base[link];
                let c = composite[link + 1];
                composite[link].add(&c);
            }
            let c = composite[shank - 2];
            composite[0].add(&c);
        }
        for link in 1..NUM_LINKS {
            let j = link - 1;
            let axis = &kin.axis_in_base[j];
            let s_lin = kin.base_pos[link].cross(axis);
            let (f_n, f_f) = composite[link].apply(axis, &s_lin);
            m[(6 + j, 6 + j)] = axis.dot(&f_n) + s_lin.dot(&f_f) + self.armature_kg_m2[j];
            let mut body = parent_of(link);
            while body > 0 {
                let jb = body - 1;
                let ab = &kin.axis_in_base[jb];
                let value = ab.dot(&f_n) + kin.base_pos[body].cross(ab).dot(&f_f);
                m[(6 + jb, 6 + j)] = value;
                m[(6 + j, 6 + jb)] = value;
                body = parent_of(body);
            }
            for k in 0..3 {
                m[(k, 6 + j)] = f_f[k];
                m[(6 + j, k)] = f_f[k];
                m[(3 + k, 6 + j)] = f_n[k];
                m[(6 + j, 3 + k)] = f_n[k];
            }
        }
        let c0 = &composite[0];
        let hx = c0.first_moment_kg_m.cross_matrix();
        for r in 0..3 {
            m[(r, r)] = c0.mass_kg;
            for c in 0..3 {
                m[(r, 3 + c)] = -hx[(r, c)];
                m[(3 + r, c)] = hx[(r, c)];
                m[(3 + r, 3 + c)] = c0.inertia_about_origin_kg_m2[(r, c)];
            }
        }
    }
}

/// `M` (plus optional extra joint-diagonal terms) factored by its block structure.
#[derive(Clone, Debug)]
pub struct MassFactor {
    /// Inverses of the three 3x3 leg blocks `D_l`.
    leg_inv: [Matrix3<f64>; NUM_LEGS],
    /// Platform-leg coupling blocks `B_l` (6x3).
    coupling: [SMatrix<f64, 6, 3>; NUM_LEGS],
    /// `B_l D_l^-1`.
    coupling_dinv: [SMatrix<f64, 6, 3>; NUM_LEGS],
    /// Lower Cholesky factor `L` of the platform Schur complement `S = L L^T`.
    schur_l: nalgebra::Matrix6<f64>,
    /// Reciprocals of `L`'s diagonal.
    schur_inv_diag: [f64; 6],
}

/// Inverse of a symmetric positive-definite 3x3 matrix (None if it is not).
fn spd3_inverse(d: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let (a, b, c) = (d[(0, 0)], d[(0, 1)], d[(0, 2)]);
    let (e, f, i) = (d[(1, 1)], d[(1, 2)], d[(2, 2)]);
    let c00 = e * i - f * f;
    let c01 = c * f - b * i;
    let c02 = b * f - c * e;
    let det = a * c00 + b * c01 + c * c02;
    // Sylvester's criterion.
    if !(a > 0.0 && a * e - b * b > 0.0 && det > 0.0) {
        return None;
    }
    let c11 = a * i - c * c;
    let c12 = b * c - a * f;
    let c22 = a * e - b * b;
    let inv_det = 1.0 / det;
    Some(Matrix3::new(c00, c01, c02, c01, c11, c12, c02, c12, c22) * inv_det)
}

impl MassFactor {
    /// Factors `m + diag(0, joint_extra)`; None when not positive definite (a broken model
    /// or state).
    pub fn new(m: &MatV, joint_extra: &[f64; NUM_JOINTS]) -> Option<Self> {
        let mut schur = m.fixed_view::<6, 6>(0, 0).into_owned();
        let mut leg_inv = [Matrix3::zeros(); NUM_LEGS];
        let mut coupling = [SMatrix::<f64, 6, 3>::zeros(); NUM_LEGS];
        let mut coupling_dinv = [SMatrix::<f64, 6, 3>::zeros(); NUM_LEGS];
        for leg in 0..NUM_LEGS {
            let o = 6 + 3 * leg;
            let mut d = m.fixed_view::<3, 3>(o, o).into_owned();
            for k in 0..3 {
                d[(k, k)] += joint_extra[3 * leg + k];
            }
            let inv = spd3_inverse(&d)?;
            let b = m.fixed_view::<6, 3>(0, o).into_owned();
            let bd = b * inv;
            schur -= bd * b.transpose();
            leg_inv[leg] = inv;
            coupling[leg] = b;
            coupling_dinv[leg] = bd;
        }
        let mut l = nalgebra::Matrix6::zeros();
        let mut inv_diag = [0.0; 6];
        for j in 0..6 {
            let mut d = schur[(j, j)];
            for k in 0..j {
                d -= l[(j, k)] * l[(j, k)];
            }
            if !(d > 0.0 && d.is_finite()) {
                return None;
            }
            let d = d.sqrt();
            l[(j, j)] = d;
            inv_diag[j] = 1.0 / d;
            for i in j + 1..6 {
                let mut s = schur[(i, j)];
                for k in 0..j {
                    s -= l[(i, k)] * l[(j, k)];
                }
                l[(i, j)] = s * inv_diag[j];
            }
        }
        Some(Self {
            leg_inv,
            coupling,
            coupling_dinv,
            schur_l: l,
            schur_inv_diag: inv_diag,
        })
    }

    /// `L^-1 y` for the Schur factor `S = L L^T` (so `y^T S^-1 z = (L^-1 y) . (L^-1 z)`).
    pub fn schur_forward(&self, y: &SVector<f64, 6>) -> SVector<f64, 6> {
        let mut x = *y;
        for i in 0..6 {
            let mut s = x[i];
            for k in 0..i {
                s -= self.schur_l[(i, k)] * x[k];
            }
            x[i] = s * self.schur_inv_diag[i];
        }
        x
    }

    /// [`Self::schur_forward`] on many vectors in place, interleaved so the substitutions'
    /// dependency chains overlap.
    pub fn schur_forward_many(&self, ys: &mut [SVector<f64, 6>]) {
        for i in 0..6 {
            let inv = self.schur_inv_diag[i];
            for y in ys.iter_mut() {
                let mut s = y[i];
                for k in 0..i {
                    s -= self.schur_l[(i, k)] * y[k];
                }
                y[i] = s * inv;
            }
        }
    }

    fn schur_backward(&self, y: &SVector<f64, 6>) -> SVector<f64, 6> {
        let mut x = *y;
        for i in (0..6).rev() {
            let mut s = x[i];
            for k in i + 1..6 {
                s -= self.schur_l[(k, i)] * x[k];
            }
            x[i] = s * self.schur_inv_diag[i];
        }
        x
    }

    /// Inverse of leg `leg`'s 3x3 joint block `D_l`.
    pub fn leg_inv(&self, leg: usize) -> &Matrix3<f64> {
        &self.leg_inv[leg]
    }

    /// Platform-leg coupling block `B_l` (6x3) of leg `leg`.
    pub fn coupling(&self, leg: usize) -> &SMatrix<f64, 6, 3> {
        &self.coupling[leg]
    }

    /// Solves `S x = y` with the platform Schur complement `S = A - sum B D^-1 B^T`.
    pub fn schur_solve(&self, y: &SVector<f64, 6>) -> SVector<f64, 6> {
        self.schur_backward(&self.schur_forward(y))
    }

    /// Solves `M x = y`.
    pub fn solve(&self, y: &VecV) -> VecV {
        let mut rhs_b = y.fixed_rows::<6>(0).into_owned();
        let mut dinv_y = [Vector3::zeros(); NUM_LEGS];
        for leg in 0..NUM_LEGS {
            let yl = y.fixed_rows::<3>(6 + 3 * leg).into_owned();
            dinv_y[leg] = self.leg_inv[leg] * yl;
            rhs_b -= self.coupling[leg] * dinv_y[leg];
        }
        let xb = self.schur_solve(&rhs_b);
        let mut x = VecV::zeros();
        x.fixed_rows_mut::<6>(0).copy_from(&xb);
        for leg in 0..NUM_LEGS {
            // D^-1 (y_l - B^T x_b) = D^-1 y_l - (B D^-1)^T x_b, D symmetric.
            let xl = dinv_y[leg] - self.coupling_dinv[leg].transpose() * xb;
            x.fixed_rows_mut::<3>(6 + 3 * leg).copy_from(&xl);
        }
        x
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
fn kin_axis(j: usize) -> Vector3<f64> {
    RobotModel::joint_axis_in_child(j % JOINTS_PER_LEG)
}

/// Integrates the platform pose over `dt` with constant body velocity `(v, w)` (the SE(3)
/// exponential, as Pinocchio's `integrate`).
pub fn integrate_base(
    world_from_base: &Isometry3<f64>,
    lin: &Vector3<f64>,
    ang: &Vector3<f64>,
    dt: f64,
) -> Isometry3<f64> {
    let phi = ang * dt;
    let rho = lin * dt;
    let theta2 = phi.norm_squared();
    let theta = theta2.sqrt();
    let phix = phi.cross_matrix();
    // V(phi) = I + (1 - cos)/th^2 [phi] + (th - sin)/th^3 [phi]^2, with series near zero.
    let (b, c) = if theta < 1e-4 {
        (0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0)
    } else {
        (
            (1.0 - theta.cos()) / theta2,
            (theta - theta.sin()) / (theta2 * theta),
        )
    };
    let vmat = Matrix3::identity() + b * phix + c * phix * phix;
    let step = Isometry3::from_parts(
        Translation3::from(vmat * rho),
        UnitQuaternion::from_scaled_axis(phi),
    );
    let mut out = world_from_base * step;
    out.rotation.renormalize_fast();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotConfig;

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
