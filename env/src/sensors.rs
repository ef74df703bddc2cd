//! Sensor models: what the robot's own sensors report, built from the simulated state.
//!
//! The same [`SensorReadings`] struct is what a hardware driver fills on the real robot, so the
//! observation built from it (see [`crate::observation`]) is shared by simulation and robot.

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::physics::RobotState;
use crate::robot::{NUM_JOINTS, NUM_LEGS};
use crate::validate;

/// Resolution and noise of every sensor. Noise is zero-mean Gaussian, drawn from the env's
/// seeded generator, so it is part of the determinism contract.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Joint encoder resolution; angles are rounded to multiples of it, rad
    /// (default: 2pi/4096, a 12-bit magnetic encoder). 0 disables quantisation.
    pub encoder_resolution_rad: f64,
    /// Joint angle noise std, rad (default: 0.001).
    pub joint_pos_noise_std_rad: f64,
    /// Joint velocity noise std, rad/s (default: 0.02).
    pub joint_vel_noise_std_rad_per_s: f64,
    /// Noise std of each component of the IMU's gravity direction (unit vector) (default: 0.005).
    pub imu_gravity_noise_std: f64,
    /// IMU angular velocity noise std, rad/s (default: 0.01).
    pub imu_angvel_noise_std_rad_per_s: f64,
    /// Weight-cell (leg load) noise std, N (default: 0.1).
    pub leg_load_noise_std_n: f64,
    /// A foot is flagged in contact when its normal force exceeds this, N (default: 0.5).
    pub contact_force_threshold_n: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            encoder_resolution_rad: std::f64::consts::TAU / 4096.0,
            joint_pos_noise_std_rad: 0.001,
            joint_vel_noise_std_rad_per_s: 0.02,
            imu_gravity_noise_std: 0.005,
            imu_angvel_noise_std_rad_per_s: 0.01,
            leg_load_noise_std_n: 0.1,
            contact_force_threshold_n: 0.5,
        }
    }
}

impl SensorConfig {
    /// A noiseless, unquantised configuration (for analysis and validation).
    pub fn ideal() -> Self {
        Self {
            encoder_resolution_rad: 0.0,
            joint_pos_noise_std_rad: 0.0,
            joint_vel_noise_std_rad_per_s: 0.0,
            imu_gravity_noise_std: 0.0,
            imu_angvel_noise_std_rad_per_s: 0.0,
            leg_load_noise_std_n: 0.0,
            ..Self::default()
        }
    }

    pub(crate) fn validate(&self, prefix: &str) -> Result<()> {
        validate::non_negative(
            prefix,
            "encoder_resolution_rad",
            self.encoder_resolution_rad,
        )?;
        validate::non_negative(
            prefix,
            "joint_pos_noise_std_rad",
            self.joint_pos_noise_std_rad,
        )?;
        validate::non_negative(
            prefix,
            "joint_vel_noise_std_rad_per_s",
            self.joint_vel_noise_std_rad_per_s,
        )?;
        validate::non_negative(prefix, "imu_gravity_noise_std", self.imu_gravity_noise_std)?;
        validate::non_negative(
            prefix,
            "imu_angvel_noise_std_rad_per_s",
            self.imu_angvel_noise_std_rad_per_s,
        )?;
        validate::non_negative(prefix, "leg_load_noise_std_n", self.leg_load_noise_std_n)?;
        validate::non_negative(
            prefix,
            "contact_force_threshold_n",
            self.contact_force_threshold_n,
        )
    }
}

/// One reading of every sensor on the robot, in SI units.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SensorReadings {
    /// Joint angles from the encoders, rad ([`crate::robot::JOINT_NAMES`] order).
    pub joint_pos_rad: [f64; NUM_JOINTS],
    /// Joint velocities reported by the drivers, rad/s.
    pub joint_vel_rad_per_s: [f64; NUM_JOINTS],
    /// Direction of gravity in the platform frame (unit vector; [0, 0, -1] when level).
    pub imu_gravity_in_base: [f64; 3],
    /// Platform angular velocity in the platform frame, rad/s.
    pub imu_angvel_in_base_rad_per_s: [f64; 3],
    /// Weight-cell readings between platform and hips: the force each leg pushes the platform
    /// with, along the platform normal, N.
    pub leg_load_n: [f64; NUM_LEGS],
    /// Foot normal forces, N.
    pub foot_normal_force_n: [f64; NUM_LEGS],
    /// Foot contact flags (normal force above the threshold).
    pub foot_contact: [bool; NUM_LEGS],
}

/// Reads the sensors from a simulated state; `noise_scale` multiplies every noise std
/// (domain randomisation).
pub fn read_sensors<R: Rng>(
    cfg: &SensorConfig,
    noise_scale: f64,
    state: &RobotState,
    rng: &mut R,
) -> SensorReadings {
    let mut gauss = |std: f64| -> f64 {
        if std > 0.0 {
            let n: f64 = StandardNormal.sample(rng);
            n * std * noise_scale
        } else {
            0.0
        }
    };
    let mut out = SensorReadings::default();
    for j in 0..NUM_JOINTS {
        let mut q = state.joint_pos_rad[j] + gauss(cfg.joint_pos_noise_std_rad);
        if cfg.encoder_resolution_rad > 0.0 {
            q = (q / cfg.encoder_resolution_rad).round() * cfg.encoder_resolution_rad;
        }
        out.joint_pos_rad[j] = q;
        out.joint_vel_rad_per_s[j] =
            state.joint_vel_rad_per_s[j] + gauss(cfg.joint_vel_noise_std_rad_per_s);
    }
    let base_from_world: UnitQuaternion<f64> = state.world_from_base.rotation.inverse();
    let g = base_from_world * Vector3::new(0.0, 0.0, -1.0);
    let mut g_noisy = g + Vector3::new(
        gauss(cfg.imu_gravity_noise_std),
        gauss(cfg.imu_gravity_noise_std),
        gauss(cfg.imu_gravity_noise_std),
    );
    let n = g_noisy.norm();
    if n > 1e-9 {
        g_noisy /= n;
    }
    out.imu_gravity_in_base = g_noisy.into();
    let w = base_from_world * state.base_angvel_in_world_rad_per_s;
    out.imu_angvel_in_base_rad_per_s =
        [0, 1, 2].map(|k| w[k] + gauss(cfg.imu_angvel_noise_std_rad_per_s));
    for leg in 0..NUM_LEGS {
        out.leg_load_n[leg] = state.leg_load_n[leg] + gauss(cfg.leg_load_noise_std_n);
        out.foot_normal_force_n[leg] = state.foot_normal_force_n[leg];
        out.foot_contact[leg] = state.foot_normal_force_n[leg] > cfg.contact_force_threshold_n;
    }
    out
}
