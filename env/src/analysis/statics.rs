//! Three-leg stance statics: centre of pressure, the normal-force split over any support
//! triangle, and the joint torques that hold a pose by virtual work.
//!
//! Assumptions: A1 (rigid links), A2 (point contact directly below each foot centre), A3
//! (flat ground at z = 0), A5 (no slip), A6 (quasi-static: inertial forces neglected), and the
//! thesis's choice for the statically indeterminate horizontal forces: a horizontal
//! external force is shared equally by the three feet (eqs. 3.79-3.80). Never A9: the centre
//! of mass is the exact one of all ten links ([`RobotModel::com_in_base`], eqs. 3.131-3.133).

use nalgebra::{Isometry3, Point3, Vector2, Vector3};

use crate::robot::{RobotModel, JOINTS_PER_LEG, NUM_JOINTS, NUM_LEGS};

/// Why a stance has no static solution.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StaticsError {
    /// The feet are (nearly) collinear: the support triangle has no area.
    #[error("support triangle is degenerate (area {area_m2:.3e} m^2)")]
    DegenerateSupport {
        /// Signed area, m^2.
        area_m2: f64,
    },
    /// The centre of pressure needed for equilibrium lies outside the support triangle, so
    /// a foot would have to pull: the robot tips (eq. 3.9's zero branch).
    #[error(
        "centre of pressure outside the support triangle (foot {foot} would carry {force_n:.3} N)"
    )]
    CopOutside {
        /// The foot whose normal force would be negative.
        foot: usize,
        /// That (negative) force, N.
        force_n: f64,
    },
}

/// Eq. 3.9 for any triangle: the normal forces of feet at `feet_xy` carrying `load_n` whose
/// centre of pressure is `cop_xy`. `1 - d_i/h_i` is the CoP's barycentric coordinate for
/// vertex i, so this is the statically determinate split for every triangle shape (the
/// equilateral eqs. 3.74-3.75 are a special case).
pub fn normal_force_split(
    feet_xy: [Vector2<f64>; NUM_LEGS],
    cop_xy: Vector2<f64>,
    load_n: f64,
) -> Result<[f64; NUM_LEGS], StaticsError> {
    let [a, b, c] = feet_xy;
    let cross = |u: Vector2<f64>, v: Vector2<f64>| u.x * v.y - u.y * v.x;
    let area2 = cross(b - a, c - a);
    if area2.abs() < 1e-12 {
        return Err(StaticsError::DegenerateSupport {
            area_m2: area2 / 2.0,
        });
    }
    let lambda = [
        cross(b - cop_xy, c - cop_xy) / area2,
        cross(c - cop_xy, a - cop_xy) / area2,
        cross(a - cop_xy, b - cop_xy) / area2,
    ];
    let forces = lambda.map(|l| l * load_n);
    if let Some(foot) = (0..NUM_LEGS).find(|&i| forces[i] < 0.0) {
        return Err(StaticsError::CopOutside {
            foot,
            force_n: forces[foot],
        });
    }
    Ok(forces)
}

/// Distance from `cop_xy` to the nearest edge of the support triangle, m; negative outside.
/// The static stability margin.
pub fn support_margin_m(feet_xy: [Vector2<f64>; NUM_LEGS], cop_xy: Vector2<f64>) -> f64 {
    let orient = {
        let [a, b, c] = feet_xy;
        ((b - a).x * (c - a).y - (b - a).y * (c - a).x).signum()
    };
    (0..NUM_LEGS)
        .map(|i| {
            let (p, q) = (feet_xy[i], feet_xy[(i + 1) % NUM_LEGS]);
            let e = q - p;
            orient * (e.x * (cop_xy - p).y - e.y * (cop_xy - p).x) / e.norm()
        })
        .fold(f64::INFINITY, f64::min)
}

/// The result of [`three_leg_stance`].
#[derive(Clone, Debug, PartialEq)]
pub struct StanceStatics {
    /// Whole-robot centre of mass, world frame, m.
    pub com_in_world_m: Vector3<f64>,
    /// Centre of pressure on the ground, m.
    pub cop_xy_m: Vector2<f64>,
    /// Ground contact points (below the foot centres), world xy, m.
    pub feet_xy_m: [Vector2<f64>; NUM_LEGS],
    /// Ground force on each foot, world frame, N.
    pub foot_force_in_world_n: [Vector3<f64>; NUM_LEGS],
    /// Torque each motor applies to hold the pose (joint order of `JOINT_NAMES`), N m.
    pub joint_torque_nm: [f64; NUM_JOINTS],
    /// [`support_margin_m`] of the centre of pressure, m.
    pub support_margin_m: f64,
}

/// Statics of the robot standing on its three feet at joint angles `q` with the platform at
/// `world_from_base`, under gravity `gravity_m_per_s2` and an extra external force
/// `external_force_in_world_n` acting at `external_point_in_world_m` (fig. 4.7's 1 N push,
/// or the inertial force `-m a` of a slow platform motion).
///
/// Vertical forces and moments about the horizontal axes fix the three normal forces; the
/// horizontal part of the external force is shared equally (the thesis's choice, eq.
/// 3.80). Joint torques follow by virtual work on each leg, including the weight of its own
/// links: `tau = -(J_foot^T f_foot + sum_k J_k^T m_k g)` (eq. 3.5 generalised to legs with
/// mass; for massless legs it is eqs. 3.81-3.87 with the motor's sign).
pub fn three_leg_stance(
    model: &RobotModel,
    world_from_base: &Isometry3<f64>,
    q: &[f64; NUM_JOINTS],
    gravity_m_per_s2: f64,
    external_force_in_world_n: Vector3<f64>,
    external_point_in_world_m: Vector3<f64>,
) -> Result<StanceStatics, StaticsError> {
    let cfg = model.config();
    let com = world_from_base * Point3::from(model.com_in_base(q));
    let mass = cfg.total_mass_kg();
    let weight = mass * gravity_m_per_s2;
    let feet: [Vector3<f64>; NUM_LEGS] = std::array::from_fn(|leg| {
        let ql = leg_angles(q, leg);
        (world_from_base * Point3::from(model.foot_pos_in_base(leg, ql))).coords
    });
    let feet_xy = feet.map(|f| f.xy());
    let (f, r) = (external_force_in_world_n, external_point_in_world_m);
    // Force and moment balance about the world origin, contacts at z = 0 (see the docs).
    let load = weight - f.z;
    let moment_x = weight * com.x + r.z * f.x - r.x * f.z; // = sum x_i n_i
    let moment_y = weight * com.y + r.z * f.y - r.y * f.z; // = sum y_i n_i
    if load <= 0.0 {
        return Err(StaticsError::CopOutside {
            foot: 0,
            force_n: load,
        });
    }
    let cop = Vector2::new(moment_x / load, moment_y / load);
    let normals = normal_force_split(feet_xy, cop, load)?;
    let tangential = -Vector3::new(f.x, f.y, 0.0) / NUM_LEGS as f64;
    let forces = normals.map(|n| Vector3::new(0.0, 0.0, n) + tangential);
    let g_world = Vector3::new(0.0, 0.0, -gravity_m_per_s2);
    let mut torque = [0.0; NUM_JOINTS];
    for leg in 0..NUM_LEGS {
        let world_from_mount = world_from_base * model.mount_in_base(leg);
        let to_mount = world_from_mount.rotation.inverse();
        let tau = leg_holding_torque(
            model,
            leg_angles(q, leg),
            to_mount * forces[leg],
            to_mount * g_world,
        );
        torque[JOINTS_PER_LEG * leg..JOINTS_PER_LEG * (leg + 1)].copy_from_slice(&tau);
    }
    Ok(StanceStatics {
        com_in_world_m: com.coords,
        cop_xy_m: cop,
        feet_xy_m: feet_xy,
        foot_force_in_world_n: forces,
        joint_torque_nm: torque,
        support_margin_m: support_margin_m(feet_xy, cop),
    })
}

/// Torques the three motors of one leg apply to hold joint angles `q` against the ground
/// force `foot_force_in_mount` on the foot and gravity `gravity_in_mount` (m/s^2) on the
/// leg's own links, all in the mount frame: `tau = -(J^T f + sum_k J_k^T m_k g)`, with `J_k`
/// the Jacobian of link k's centre of mass (each column `a_j x (c_k - o_j)` for the joints
/// proximal to link k).
pub fn leg_holding_torque(
    model: &RobotModel,
    q: [f64; 3],
    foot_force_in_mount: Vector3<f64>,
    gravity_in_mount: Vector3<f64>,
) -> [f64; 3] {
    let poses = model.leg_link_poses_in_mount(q);
    let axes: [Vector3<f64>; 3] =
        std::array::from_fn(|j| poses[j].rotation * RobotModel::joint_axis_in_child(j));
    let origins: [Vector3<f64>; 3] = std::array::from_fn(|j| poses[j].translation.vector);
    let foot = model.foot_pos_in_mount(q);
    let mut tau = [0.0; 3];
    for j in 0..3 {
        let mut generalized = axes[j]
            .cross(&(foot - origins[j]))
            .dot(&foot_force_in_mount);
        for (k, pose) in poses.iter().enumerate().skip(j) {
            let li = model.link_inertial(1 + k);
            let c = (pose * Point3::from(Vector3::from(li.com_in_link_m))).coords;
            generalized += axes[j]
                .cross(&(c - origins[j]))
                .dot(&(gravity_in_mount * li.mass_kg));
        }
        tau[j] = -generalized;
    }
    tau
}

fn leg_angles(q: &[f64; NUM_JOINTS], leg: usize) -> [f64; 3] {
    [q[3 * leg], q[3 * leg + 1], q[3 * leg + 2]]
}

/// The bang-coast-bang platform motion of eqs. 3.63-3.73 along one horizontal direction:
/// force `k1` for `accel_secs`, none for `coast_secs`, `-k2` for `brake_secs` (durations,
/// the reading under which eqs. 3.70-3.73 hold; the thesis's t1 < t2 < t3 are the switching
/// times `accel`, `accel + coast`, `accel + coast + brake`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BangCoastBang {
    /// Accelerating force, N.
    pub k1_n: f64,
    /// Braking force magnitude, N.
    pub k2_n: f64,
    /// Acceleration phase, s.
    pub accel_secs: f64,
    /// Coast phase, s.
    pub coast_secs: f64,
    /// Braking phase, s.
    pub brake_secs: f64,
    /// Moving mass, kg.
    pub mass_kg: f64,
}

impl BangCoastBang {
    /// A symmetric profile (k1 = k2, accel = brake) that moves `distance_m` in `total_secs`
    /// with a coast fraction `coast_fraction` of the time, ending at rest.
    pub fn symmetric(distance_m: f64, total_secs: f64, coast_fraction: f64, mass_kg: f64) -> Self {
        let ta = total_secs * (1.0 - coast_fraction) / 2.0;
        let tc = total_secs * coast_fraction;
        // distance = (k/m)(ta^2 + ta tc)
        let k = distance_m * mass_kg / (ta * ta + ta * tc);
        Self {
            k1_n: k,
            k2_n: k,
            accel_secs: ta,
            coast_secs: tc,
            brake_secs: ta,
            mass_kg,
        }
    }

    /// Total duration, s.
    pub fn duration_secs(&self) -> f64 {
        self.accel_secs + self.coast_secs + self.brake_secs
    }

    /// Force (eq. 3.63), displacement and velocity from the start (eqs. 3.64-3.73) at `t`.
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let m = self.mass_kg;
        let (t1, t2) = (self.accel_secs, self.accel_secs + self.coast_secs);
        let v1 = self.k1_n / m * t1;
        let d1 = 0.5 * self.k1_n / m * t1 * t1;
        if t < t1 {
            let tt = t.max(0.0);
            (self.k1_n, 0.5 * self.k1_n / m * tt * tt, self.k1_n / m * tt)
        } else if t < t2 {
            (0.0, d1 + v1 * (t - t1), v1)
        } else {
            let tb = (t - t2).min(self.brake_secs);
            let force = if t - t2 < self.brake_secs {
                -self.k2_n
            } else {
                0.0
            };
            (
                force,
                d1 + v1 * self.coast_secs + v1 * tb - 0.5 * self.k2_n / m * tb * tb,
                v1 - self.k2_n / m * tb,
            )
        }
    }
}

/// The pose of a level platform at `height_m`, turned by `yaw_rad` about z.
pub fn level_platform(height_m: f64, yaw_rad: f64) -> Isometry3<f64> {
    Isometry3::new(Vector3::new(0.0, 0.0, height_m), Vector3::z() * yaw_rad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::kinematics::LegGeometry;
    use crate::robot::{MassPreset, RobotConfig};

    fn nominal_q(cfg: &RobotConfig) -> [f64; NUM_JOINTS] {
        std::array::from_fn(|j| cfg.nominal_pose_rad[j % 3])
    }

    #[test]
    fn split_sums_to_the_load_and_matches_the_equilateral_case() {
        // Equilateral triangle, side 1: height h = sqrt(3)/2. CoP on C's altitude at distance
        // d from C: eqs. 3.74-3.75 give n_c = mg (1 - d/h), n_a = n_b = mg d / (2h).
        let h = 3f64.sqrt() / 2.0;
        let feet = [
            Vector2::new(-0.5, h),
            Vector2::new(0.5, h),
            Vector2::new(0.0, 0.0),
        ];
        for d in [0.1, 0.3, 2.0 * h / 3.0, 0.8] {
            let f = normal_force_split(feet, Vector2::new(0.0, d), 10.0).unwrap();
            assert!((f[2] - 10.0 * (1.0 - d / h)).abs() < 1e-12);
            assert!((f[0] - 10.0 * d / (2.0 * h)).abs() < 1e-12 && (f[0] - f[1]).abs() < 1e-12);
            assert!((f.iter().sum::<f64>() - 10.0).abs() < 1e-12);
        }
        assert!(matches!(
            normal_force_split(feet, Vector2::new(0.0, 1.0), 10.0),
            Err(StaticsError::CopOutside { foot: 2, .. })
        ));
        assert!(support_margin_m(feet, Vector2::new(0.0, h / 3.0)) > 0.0);
        assert!(support_margin_m(feet, Vector2::new(0.0, 1.0)) < 0.0);
    }

    #[test]
    fn massless_legs_reduce_to_j_transpose_f_and_virtual_work_balances() {
        let mut cfg = RobotConfig::with_mass_preset(MassPreset::Simple);
        for link in [&mut cfg.hip, &mut cfg.thigh, &mut cfg.shank] {
            link.mass_kg = 0.0;
        }
        let model = RobotModel::new(&cfg);
        let geo = LegGeometry::of(&cfg);
        let q = [0.2, 0.4, 1.1];
        let f = Vector3::new(0.3, -0.2, 5.0);
        let tau = leg_holding_torque(&model, q, f, Vector3::new(0.0, 0.0, -9.81));
        let jt = geo.jacobian(q).transpose() * f;
        for j in 0..3 {
            assert!((tau[j] + jt[j]).abs() < 1e-12, "{tau:?} vs {jt:?}");
        }
        // Virtual work: tau . dq + f . dp = 0 for a small joint motion.
        let dq = [1e-7, -2e-7, 1.5e-7];
        let dp = geo.foot_pos([q[0] + dq[0], q[1] + dq[1], q[2] + dq[2]]) - geo.foot_pos(q);
        let work: f64 = tau.iter().zip(dq).map(|(t, d)| t * d).sum::<f64>() + f.dot(&dp);
        assert!(work.abs() < 1e-12, "{work}");
    }

    #[test]
    fn stance_forces_sum_to_weight_and_yaw_torque_vanishes_on_the_symmetry_axis() {
        for preset in [MassPreset::Full, MassPreset::SemiSimple, MassPreset::Simple] {
            let cfg = RobotConfig::with_mass_preset(preset);
            let model = RobotModel::new(&cfg);
            let q = nominal_q(&cfg);
            let base = level_platform(model.standing_base_height(cfg.nominal_pose_rad), 0.0);
            let s = three_leg_stance(&model, &base, &q, 9.81, Vector3::zeros(), Vector3::zeros())
                .unwrap();
            let w = cfg.total_mass_kg() * 9.81;
            let total: f64 = s.foot_force_in_world_n.iter().map(|f| f.z).sum();
            assert!((total - w).abs() < 1e-9);
            // Symmetric pose: every foot carries a third, and no leg needs hip-yaw torque
            // (section 4.1: tau_1 is zero for the leg aligned with the x axis).
            for leg in 0..3 {
                assert!((s.foot_force_in_world_n[leg].z - w / 3.0).abs() < 1e-9);
                assert!(s.joint_torque_nm[3 * leg].abs() < 1e-9);
                // Positive pitch torque pushes the foot down against the ground.
                assert!(s.joint_torque_nm[3 * leg + 1] > 0.0);
            }
        }
    }

    #[test]
    fn hand_checked_knee_torque_of_the_prototype() {
        // Prototype (6.3 kg), nominal pose (0, pi/6, pi/3): the shank is vertical, so the
        // foot force and the shank's weight both act along lines through the knee:
        // tau_knee = 0. The pitch joint holds the foot force n = 6.3 * 9.81 / 3 = 20.601 N
        // at lever d2 cos 30deg = 0.173205 m, less the weights of the thigh (0.5 kg at
        // 0.0866025 m) and the shank (0.5 kg at 0.173205 m):
        // tau_pitch = 20.601 * 0.173205 - 0.5 * 9.81 * (0.0866025 + 0.173205) = 2.29384 N m.
        let cfg = RobotConfig::default();
        let model = RobotModel::new(&cfg);
        let q = nominal_q(&cfg);
        let base = level_platform(model.standing_base_height(cfg.nominal_pose_rad), 0.0);
        let s =
            three_leg_stance(&model, &base, &q, 9.81, Vector3::zeros(), Vector3::zeros()).unwrap();
        assert!((cfg.total_mass_kg() - 6.3).abs() < 1e-12);
        let expected = 20.601 * 0.173_205_080_756_887_7
            - 0.5 * 9.81 * (0.086_602_540_378_443_9 + 0.173_205_080_756_887_7);
        assert!(
            (s.joint_torque_nm[1] - expected).abs() < 1e-6,
            "{}",
            s.joint_torque_nm[1]
        );
        assert!(s.joint_torque_nm[2].abs() < 1e-9);
    }

    #[test]
    fn bang_coast_bang_ends_at_rest_after_the_distance() {
        let p = BangCoastBang::symmetric(0.05, 2.0, 0.5, 6.3);
        let (_, d, v) = p.at(p.duration_secs());
        assert!((d - 0.05).abs() < 1e-12 && v.abs() < 1e-12);
        let (f, _, _) = p.at(0.1);
        assert!((f - p.k1_n).abs() < 1e-12);
    }
}
