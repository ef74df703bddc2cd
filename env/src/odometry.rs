//! Leg odometry: the platform's planar velocity and yaw rate estimated from the robot's own
//! readings, as legged robots do without a velocity sensor.
//!
//! Walk's reward scores the velocity low-passed over `task.tracking_window_secs`, which the
//! sensors do not measure, and a memoryless policy cannot integrate it. For each foot in
//! contact, assumed to roll without slipping, the platform's velocity in the base frame is
//!
//! `v_base = omega_shank x (r up) - omega x p_foot - J(q) qdot`
//!
//! with `p_foot` the foot centre (eq. 3.4 in the base frame), `J(q) qdot` its velocity relative
//! to the platform (a central difference of eq. 3.4 along `qdot`), `omega` the gyro reading,
//! `omega_shank` the shank's angular velocity, `r` the foot radius and `up` minus the gravity
//! reading. The feet's estimates are averaged weighted by their normal forces (a lightly
//! loaded foot is the likeliest to slide), turned into the heading frame with the gravity
//! reading, and low-passed with the tracking filter's gain from 0 at each reset, so the
//! estimate is the measured counterpart of what the reward scores. With no foot in contact
//! the last planar velocity is held; the yaw rate is the levelled gyro reading throughout.
//!
//! The estimator sees only [`SensorReadings`] and the nominal robot model, so the simulation
//! and the robot runtime compute the same thing ([`crate::observation`]).

use nalgebra::{UnitQuaternion, Vector3};

use crate::robot::{RobotConfig, RobotModel, NUM_LEGS};
use crate::sensors::SensorReadings;

/// Step of the central difference along `qdot`, s: small against a joint's travel per
/// second, large against rounding.
const DIFF_SECS: f64 = 1e-4;

/// The gain of a first-order low-pass of time constant `tau_secs` over a step of `dt_secs`
/// held input: `v̄ += gain (v - v̄)` with `gain = 1 - exp(-dt / tau)`, exact for a signal
/// held over the step; `tau = 0` passes the input through (gain 1).
pub fn low_pass_gain(dt_secs: f64, tau_secs: f64) -> f64 {
    if tau_secs > 0.0 {
        1.0 - (-dt_secs / tau_secs).exp()
    } else {
        1.0
    }
}

/// The leg-odometry estimator: the robot model it reads the legs with, and its low-passed
/// output.
#[derive(Clone, Debug)]
pub struct LegOdometry {
    model: RobotModel,
    foot_radius_m: f64,
    /// [`low_pass_gain`] of the control period and the tracking window.
    gain: f64,
    /// Forward and lateral velocity in the heading frame (m/s) and yaw rate (rad/s),
    /// low-passed (zero at reset).
    filtered: [f64; 3],
}

impl LegOdometry {
    /// An estimator at rest for `robot` (the nominal robot: what the runtime knows), advanced
    /// once per control period of `dt_secs` and low-passed with time constant `tau_secs`
    /// (Walk's tracking window).
    pub fn new(robot: &RobotConfig, dt_secs: f64, tau_secs: f64) -> Self {
        Self {
            model: RobotModel::new(robot),
            foot_radius_m: robot.foot_radius_m,
            gain: low_pass_gain(dt_secs, tau_secs),
            filtered: [0.0; 3],
        }
    }

    /// Back to rest (an episode's, or a run's, start).
    pub fn reset(&mut self) {
        self.filtered = [0.0; 3];
    }

    /// The low-passed estimate: forward, lateral (m/s, heading frame), yaw rate (rad/s).
    pub fn velocity(&self) -> [f64; 3] {
        self.filtered
    }

    /// The unfiltered estimate of one control step: the yaw rate from the gyro, levelled
    /// with the gravity reading, and the planar velocity from the feet in contact (`None`
    /// with no foot in contact).
    pub fn instantaneous(&self, readings: &SensorReadings) -> (Option<[f64; 2]>, f64) {
        let (model, foot_radius_m) = (&self.model, self.foot_radius_m);
        let omega = Vector3::from(readings.imu_angvel_in_base_rad_per_s);
        let g = Vector3::from(readings.imu_gravity_in_base);
        let up = if g.norm() > 0.0 {
            -g.normalize()
        } else {
            Vector3::z()
        };
        // Base to heading frame: the rotation taking the measured up onto the world's z.
        let level = UnitQuaternion::rotation_between(&up, &Vector3::z())
            .unwrap_or_else(UnitQuaternion::identity);
        let yaw_rate = (level * omega).z;
        let mut sum = Vector3::zeros();
        let mut weight = 0.0;
        for leg in 0..NUM_LEGS {
            let w = readings.foot_normal_force_n[leg].max(0.0);
            if !readings.foot_contact[leg] || w <= 0.0 {
                continue;
            }
            let q: [f64; 3] = std::array::from_fn(|k| readings.joint_pos_rad[3 * leg + k]);
            let qd: [f64; 3] = std::array::from_fn(|k| readings.joint_vel_rad_per_s[3 * leg + k]);
            let at =
                |s: f64| model.foot_pos_in_base(leg, std::array::from_fn(|k| q[k] + s * qd[k]));
            let p = at(0.0);
            let p_dot = (at(DIFF_SECS) - at(-DIFF_SECS)) / (2.0 * DIFF_SECS);
            // Shank rate: hip yaw about the mount's z, pitch and knee about the hip's y.
            let mount = model.mount_in_base(leg).rotation;
            let hip_y = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q[0]) * Vector3::y();
            let omega_shank = omega + mount * (qd[0] * Vector3::z() + (qd[1] + qd[2]) * hip_y);
            let v = omega_shank.cross(&(foot_radius_m * up)) - omega.cross(&p) - p_dot;
            sum += w * v;
            weight += w;
        }
        let planar = (weight > 0.0).then(|| {
            let v = level * (sum / weight);
            [v.x, v.y]
        });
        (planar, yaw_rate)
    }

    /// Advances the filter by one control step on this step's readings (Walk's low-pass,
    /// [`low_pass_gain`]). With no foot in contact the planar velocity is held; the yaw rate
    /// always follows the gyro (the learned walk spends steps with no foot loaded).
    pub fn update(&mut self, readings: &SensorReadings) {
        let (planar, yaw_rate) = self.instantaneous(readings);
        let gain = self.gain;
        if let Some(v) = planar {
            for (f, v) in self.filtered.iter_mut().zip(v) {
                *f += gain * (v - *f);
            }
        }
        self.filtered[2] += gain * (yaw_rate - self.filtered[2]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn standing(model: &RobotModel) -> SensorReadings {
        let nominal = model.config().nominal_pose_rad;
        SensorReadings {
            joint_pos_rad: std::array::from_fn(|j| nominal[j % 3]),
            imu_gravity_in_base: [0.0, 0.0, -1.0],
            foot_normal_force_n: [10.0; NUM_LEGS],
            foot_contact: [true; NUM_LEGS],
            ..SensorReadings::default()
        }
    }

    #[test]
    fn a_platform_sliding_over_planted_feet_reads_its_velocity() {
        // Feet fixed in the world, the platform moving at v: each foot moves at -v relative
        // to the platform. Solve J qdot = -v per leg by finite differences.
        // A point foot: the rolling term is the next test's.
        let odo = LegOdometry::new(
            &RobotConfig {
                foot_radius_m: 0.0,
                ..RobotConfig::default()
            },
            0.02,
            0.5,
        );
        let model = &odo.model;
        let mut r = standing(model);
        let v_true = Vector3::new(0.12, -0.03, 0.0);
        for leg in 0..NUM_LEGS {
            let q: [f64; 3] = std::array::from_fn(|k| r.joint_pos_rad[3 * leg + k]);
            let h = 1e-6;
            let mut jac = nalgebra::Matrix3::zeros();
            for k in 0..3 {
                let mut qp = q;
                qp[k] += h;
                let col = (model.foot_pos_in_base(leg, qp) - model.foot_pos_in_base(leg, q)) / h;
                jac.set_column(k, &col);
            }
            let qd = jac.try_inverse().unwrap() * (-v_true);
            for k in 0..3 {
                r.joint_vel_rad_per_s[3 * leg + k] = qd[k];
            }
        }
        let (v, yaw_rate) = odo.instantaneous(&r);
        let v = v.unwrap();
        assert!(
            (v[0] - v_true.x).abs() < 1e-5 && (v[1] - v_true.y).abs() < 1e-5,
            "{v:?}"
        );
        assert!(yaw_rate.abs() < 1e-12);
    }

    #[test]
    fn the_filter_follows_its_gain_and_holds_the_velocity_without_contact() {
        let model = RobotModel::new(&RobotConfig::default());
        let mut r = standing(&model);
        r.imu_angvel_in_base_rad_per_s = [0.0, 0.0, 0.2];
        // Joints still, platform turning: the feet would have to move; read as a yaw rate
        // and the -omega x p sweep, which averages to ~0 over the three symmetric feet.
        let (dt, tau) = (0.02, 0.5);
        let mut odo = LegOdometry::new(model.config(), dt, tau);
        odo.update(&r);
        let gain = 1.0 - (-dt / tau).exp();
        assert_eq!(low_pass_gain(dt, tau), gain);
        assert_eq!(low_pass_gain(dt, 0.0), 1.0);
        assert!((odo.velocity()[2] - gain * 0.2).abs() < 1e-12);
        let before = odo.velocity();
        r.foot_contact = [false; NUM_LEGS];
        odo.update(&r);
        // In the air: the planar velocity held, the yaw rate still following the gyro.
        assert_eq!(odo.velocity()[..2], before[..2]);
        let yaw = before[2] + gain * (0.2 - before[2]);
        assert!((odo.velocity()[2] - yaw).abs() < 1e-12);
        assert!(odo.instantaneous(&r).0.is_none());
        odo.reset();
        assert_eq!(odo.velocity(), [0.0; 3]);
    }
}
