//! Leg kinematics in the leg's mount frame (x radial, z up, origin on the hip-yaw axis at
//! the platform rim). Assumptions: A1 (rigid links), A2 (the foot is the sphere's centre).

use nalgebra::{Matrix3, Vector3};

use crate::robot::{JointLimits, RobotConfig};

/// Link lengths of one leg, m: hip `d1` (yaw to pitch axis), thigh `d2`, shank `d3`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegGeometry {
    /// Hip link, yaw axis to pitch axis, m.
    pub d1: f64,
    /// Thigh, pitch axis to knee, m.
    pub d2: f64,
    /// Shank, knee to foot centre, m.
    pub d3: f64,
}

impl LegGeometry {
    /// The geometry of a robot config.
    pub fn of(cfg: &RobotConfig) -> Self {
        Self {
            d1: cfg.hip_length_m,
            d2: cfg.thigh_length_m,
            d3: cfg.shank_length_m,
        }
    }

    /// Eq. 3.4: foot position in the mount frame for joint angles `q` (yaw, pitch, knee).
    pub fn foot_pos(&self, q: [f64; 3]) -> Vector3<f64> {
        let reach = self.d1 + self.d2 * q[1].cos() + self.d3 * (q[1] + q[2]).cos();
        Vector3::new(
            reach * q[0].cos(),
            reach * q[0].sin(),
            -(self.d2 * q[1].sin() + self.d3 * (q[1] + q[2]).sin()),
        )
    }

    /// The foot Jacobian `d foot_pos / d q` (eq. 3.6, re-derived from eq. 3.4). The printed
    /// matrix's second column has `cos` for `sin` and a flipped `d3` sign in its first two
    /// rows; with `R = d1 + d2 c2 + d3 c23`, `S = d2 s2 + d3 s23`, `C = d2 c2 + d3 c23`:
    ///
    /// ```text
    /// [ -s1 R   -c1 S   -c1 d3 s23 ]
    /// [  c1 R   -s1 S   -s1 d3 s23 ]
    /// [  0      -C      -d3 c23    ]
    /// ```
    pub fn jacobian(&self, q: [f64; 3]) -> Matrix3<f64> {
        let (s1, c1) = q[0].sin_cos();
        let (s2, c2) = q[1].sin_cos();
        let (s23, c23) = (q[1] + q[2]).sin_cos();
        let r = self.d1 + self.d2 * c2 + self.d3 * c23;
        let s = self.d2 * s2 + self.d3 * s23;
        let c = self.d2 * c2 + self.d3 * c23;
        Matrix3::new(
            -s1 * r,
            -c1 * s,
            -c1 * self.d3 * s23,
            c1 * r,
            -s1 * s,
            -s1 * self.d3 * s23,
            0.0,
            -c,
            -self.d3 * c23,
        )
    }

    /// Closed-form inverse kinematics: the joint angles that put the foot at `target` (mount
    /// frame) on the given knee branch, checked against `limits` when given.
    pub fn inverse(
        &self,
        target: Vector3<f64>,
        branch: KneeBranch,
        limits: Option<&JointLimits>,
    ) -> Result<[f64; 3], IkError> {
        let horizontal = target.x.hypot(target.y);
        if horizontal < 1e-12 {
            return Err(IkError::Singular);
        }
        let yaw = target.y.atan2(target.x);
        let rho = horizontal - self.d1; // radial distance of the foot from the pitch axis
        let depth = -target.z;
        let dist2 = rho * rho + depth * depth;
        let cos_knee = (dist2 - self.d2 * self.d2 - self.d3 * self.d3) / (2.0 * self.d2 * self.d3);
        if !(-1.0..=1.0).contains(&cos_knee) {
            return Err(IkError::OutOfReach {
                distance_m: dist2.sqrt(),
                min_m: (self.d2 - self.d3).abs(),
                max_m: self.d2 + self.d3,
            });
        }
        let knee = match branch {
            KneeBranch::Down => cos_knee.acos(),
            KneeBranch::Up => -cos_knee.acos(),
        };
        let pitch = depth.atan2(rho) - (self.d3 * knee.sin()).atan2(self.d2 + self.d3 * knee.cos());
        let q = [yaw, pitch, knee];
        if let Some(lim) = limits {
            for (j, value) in q.iter().enumerate() {
                let [lo, hi] = lim.of_joint(j);
                if *value < lo - 1e-12 || *value > hi + 1e-12 {
                    return Err(IkError::JointLimit {
                        joint: j,
                        value_rad: *value,
                        low_rad: lo,
                        high_rad: hi,
                    });
                }
            }
        }
        Ok(q)
    }

    /// A straight-line foot path from `start` to `end` (mount frame) over `duration_secs`,
    /// with a minimum-jerk time law (zero velocity and acceleration at both ends), sampled
    /// every `dt_secs` and solved by inverse kinematics on one knee branch (section 3.2.2
    /// solves the same problem with its own parametrisation, eqs. 3.29-3.46). Fails at the
    /// first sample that is unreachable or outside `limits`.
    pub fn straight_line(
        &self,
        start: Vector3<f64>,
        end: Vector3<f64>,
        duration_secs: f64,
        dt_secs: f64,
        branch: KneeBranch,
        limits: Option<&JointLimits>,
    ) -> Result<Vec<TrajectoryPoint>, TrajectoryError> {
        let n = (duration_secs / dt_secs).ceil().max(1.0) as usize;
        (0..=n)
            .map(|k| {
                let t = (k as f64 * dt_secs).min(duration_secs);
                let tau = t / duration_secs;
                let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
                let p = start + (end - start) * s;
                self.inverse(p, branch, limits)
                    .map(|q| TrajectoryPoint {
                        time_secs: t,
                        foot_pos_m: p,
                        joint_pos_rad: q,
                    })
                    .map_err(|source| TrajectoryError {
                        time_secs: t,
                        source,
                    })
            })
            .collect()
    }
}

/// Which of the two knee solutions: `Down` has a positive knee angle (the shank folds
/// downward, as in the nominal pose), `Up` a negative one.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KneeBranch {
    /// Knee angle >= 0.
    Down,
    /// Knee angle <= 0.
    Up,
}

/// Why inverse kinematics has no solution.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The target is farther from (or nearer to) the pitch axis than the leg reaches.
    #[error("target at {distance_m:.4} m from the pitch axis, reachable {min_m:.4}..{max_m:.4} m")]
    OutOfReach {
        /// Distance from the pitch axis, m.
        distance_m: f64,
        /// Smallest reachable distance, m.
        min_m: f64,
        /// Largest reachable distance, m.
        max_m: f64,
    },
    /// The target lies on the yaw axis, where the yaw angle is undefined.
    #[error("target on the hip-yaw axis: yaw is undefined")]
    Singular,
    /// The solution violates a joint limit.
    #[error("joint {joint} would be at {value_rad:.4} rad, outside [{low_rad:.4}, {high_rad:.4}]")]
    JointLimit {
        /// Joint within the leg (0 yaw, 1 pitch, 2 knee).
        joint: usize,
        /// The angle the solution needs, rad.
        value_rad: f64,
        /// Lower limit, rad.
        low_rad: f64,
        /// Upper limit, rad.
        high_rad: f64,
    },
}

/// A straight-line path failed at `time_secs`.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("at t = {time_secs:.4} s: {source}")]
pub struct TrajectoryError {
    /// Time of the first bad sample, s.
    pub time_secs: f64,
    /// Why.
    #[source]
    pub source: IkError,
}

/// One sample of a foot path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrajectoryPoint {
    /// Time from the start, s.
    pub time_secs: f64,
    /// Foot position, mount frame, m.
    pub foot_pos_m: Vector3<f64>,
    /// Joint angles (yaw, pitch, knee), rad.
    pub joint_pos_rad: [f64; 3],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotModel;

    fn leg() -> LegGeometry {
        LegGeometry::of(&RobotConfig::default())
    }

    #[test]
    fn matches_the_robot_model_and_hand_values() {
        let g = leg();
        let model = RobotModel::new(&RobotConfig::default());
        for q in [[0.0, 0.5, 1.0], [0.3, -0.2, 0.7], [-0.7, 1.2, -0.4]] {
            assert!((g.foot_pos(q) - model.foot_pos_in_mount(q)).norm() < 1e-15);
        }
        // Nominal pose (0, pi/6, pi/3) with d = (0.04, 0.2, 0.2): the shank is vertical, so
        // reach = 0.04 + 0.2 cos 30deg = 0.21321 m and depth = 0.2 sin 30deg + 0.2 = 0.3 m.
        let p = g.foot_pos([
            0.0,
            std::f64::consts::FRAC_PI_6,
            std::f64::consts::FRAC_PI_3,
        ]);
        assert!((p.x - 0.213_205_080_756_887_7).abs() < 1e-12 && (p.z + 0.3).abs() < 1e-12);
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let g = leg();
        for q in [
            [0.0, 0.5, 1.0],
            [0.3, -0.2, 0.7],
            [-0.7, 1.2, -0.4],
            [0.1, 0.0, 0.0],
        ] {
            let j = g.jacobian(q);
            for k in 0..3 {
                let h = 1e-6;
                let (mut qp, mut qm) = (q, q);
                qp[k] += h;
                qm[k] -= h;
                let fd = (g.foot_pos(qp) - g.foot_pos(qm)) / (2.0 * h);
                // Central differences err by O(h^2 |f'''|) ~ 1e-13 here.
                assert!((fd - j.column(k)).norm() < 1e-9, "q {q:?} column {k}");
            }
        }
    }

    #[test]
    fn inverse_kinematics_round_trips_on_both_branches() {
        let g = leg();
        for q in [[0.2, 0.5, 1.0], [-0.3, -0.2, 0.7], [0.5, 1.0, 0.3]] {
            let p = g.foot_pos(q);
            let down = g.inverse(p, KneeBranch::Down, None).unwrap();
            assert!(
                down.iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-10),
                "{down:?}"
            );
            let up = g.inverse(p, KneeBranch::Up, None).unwrap();
            assert!(up[2] < 0.0 && (g.foot_pos(up) - p).norm() < 1e-12);
        }
        let far = Vector3::new(0.6, 0.0, -0.1);
        assert!(matches!(
            g.inverse(far, KneeBranch::Down, None),
            Err(IkError::OutOfReach { .. })
        ));
        let lim = JointLimits::default();
        let up = g.foot_pos([0.0, 0.9, -0.5]);
        assert!(matches!(
            g.inverse(up, KneeBranch::Up, Some(&lim)),
            Ok(_) | Err(IkError::JointLimit { .. })
        ));
        let q = [0.0, 0.2, -0.8]; // knee below its -pi/6 limit
        let e = g
            .inverse(g.foot_pos(q), KneeBranch::Up, Some(&lim))
            .unwrap_err();
        assert!(matches!(e, IkError::JointLimit { joint: 2, .. }), "{e}");
    }

    #[test]
    fn straight_line_stays_on_the_line() {
        let g = leg();
        let a = g.foot_pos([0.0, 0.5, 1.0]);
        let b = a + Vector3::new(0.05, 0.03, 0.04);
        let path = g
            .straight_line(
                a,
                b,
                0.5,
                0.01,
                KneeBranch::Down,
                Some(&JointLimits::default()),
            )
            .unwrap();
        assert_eq!(path.len(), 51);
        let dir = (b - a).normalize();
        for p in &path {
            let f = g.foot_pos(p.joint_pos_rad);
            let off = (f - a) - dir * (f - a).dot(&dir);
            assert!(off.norm() < 1e-12);
        }
        assert!((g.foot_pos(path[50].joint_pos_rad) - b).norm() < 1e-12);
        let bad = g.straight_line(
            a,
            a + Vector3::new(1.0, 0.0, 0.0),
            1.0,
            0.1,
            KneeBranch::Down,
            None,
        );
        assert!(bad.unwrap_err().time_secs > 0.0);
    }
}
