//! The robot description, `robot.toml`: which device is which joint, how its ticks map to the
//! model's joint angle, the bus, and the runtime's safety thresholds. It is validated on
//! load; an error names the field.
//!
//! ```toml
//! [bus]
//! baud_rate = 1000000
//!
//! [joints.leg_a_hip_yaw]
//! id = 1
//! zero_offset_rad = 0.0
//! direction = 1
//! ```
//!
//! Joint angle and servo ticks: `q_rad = direction * (ticks - 2048) * 2 pi / 4096 +
//! zero_offset_rad`. Calibration (`tripod calibrate`) measures the offsets with the robot in
//! a known pose.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use tripod_env::{EnvConfig, JOINT_NAMES, NUM_JOINTS};

use crate::error::{Error, Result};
use crate::protocol::MAX_DEVICE_ID;
use crate::table::{self, CENTER_TICK, RAD_PER_TICK};

/// The serial bus.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// Baud rate, bit/s; one the X series supports (default: 1000000). 57,600, the servos'
    /// factory setting, is too slow for 50 Hz with nine servos.
    pub baud_rate: u32,
    /// Return delay the servos are set to, us, even (default: 0; the factory 500 us per reply
    /// adds up over a sync read).
    pub return_delay_us: u32,
    /// Bus watchdog the servos are set to, ms, a multiple of 20 in 20..=2540: a servo whose
    /// host stops writing stops itself (default: 100).
    pub watchdog_ms: u32,
    /// Slack for the replies of an instruction beyond their wire time and return delay, ms
    /// (default: 4). A device that misses it is counted missing for that cycle. It covers
    /// the host's scheduling and the adapter's latency, and bounds the cycle: with every
    /// reply missing a cycle's bus work takes 13.5 ms at 4 ms (17.5 ms at 6, too close to
    /// 20 ms). On this project's 2-core machine without real-time priority the bus work
    /// took 4 ms at the median and up to 10 ms, and about one 20 s run in 16 lost a
    /// servo's reply two cycles running: a SafeStop, as it must be.
    pub reply_timeout_ms: f64,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            baud_rate: 1_000_000,
            return_delay_us: 0,
            watchdog_ms: 100,
            reply_timeout_ms: 4.0,
        }
    }
}

/// One joint's servo.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointConfig {
    /// Device ID on the bus, 0..=252 (no default).
    pub id: u8,
    /// Joint angle at the centre tick (2048), rad (default: 0).
    #[serde(default)]
    pub zero_offset_rad: f64,
    /// +1 when ticks increase with the model's joint angle, -1 otherwise (default: 1).
    #[serde(default = "one")]
    pub direction: i8,
}

fn one() -> i8 {
    1
}

/// The sensor hub (`docs/hardware.md`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HubConfig {
    /// Device ID (default: 100).
    pub id: u8,
}

impl Default for HubConfig {
    fn default() -> Self {
        Self { id: 100 }
    }
}

/// The runtime's safety thresholds. Any one crossed sends it to SafeStop (latched).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Platform tilt (angle between the gravity reading and the platform's down axis) beyond
    /// which the robot has fallen, rad (default: 0.8).
    pub max_tilt_rad: f64,
    /// |goal - present position| of any joint, rad (default: 0.6)...
    pub max_tracking_error_rad: f64,
    /// ...for more than this many consecutive cycles (default: 25, 0.5 s at 50 Hz): a joint
    /// blocked or dragged, not one lagging its target or carrying load. A position servo runs
    /// behind its goal by design (its torque comes from the error): in simulation the main
    /// job's walk holds a stance leg's hip pitch 0.6-1.0 rad behind its goal for up to 16
    /// cycles while another leg swings (10 cycles safe-stopped every deployed run).
    pub max_tracking_error_cycles: u32,
    /// |present current| of any servo, A (default: 5.0: above the default motor's 4.5 A
    /// limit, which the servo's own limiter holds in normal work; beyond it the limiter or
    /// the current sensor has failed).
    pub max_current_a: f64,
    /// Servo temperature, deg C (default: 70; the servos cut off at 80).
    pub max_temperature_c: f64,
    /// Consecutive cycles a device may miss its reply (default: 1: the second miss stops).
    pub max_missed_cycles: u32,
    /// A cycle that ends this late past its deadline is an overrun, ms (default: 10).
    pub max_overrun_ms: f64,
    /// Consecutive overruns allowed (default: 1).
    pub max_overruns: u32,
    /// Joint speed of the start-up ramp to the nominal pose, rad/s (default: 0.5).
    pub ramp_speed_rad_per_s: f64,
    /// Joint target rate limit while running, rad/s (default: 0, meaning the limit the policy
    /// trained with, its action map's `max_target_step_rad`, or for a policy trained without
    /// one [`TARGET_RATE_PER_NO_LOAD_SPEED`] times the motor preset's no-load speed; a value
    /// set here applies where it is stricter). The target must be free to lead the joint: a
    /// position servo's torque comes from the error, and a target held to the joint's own top
    /// speed starves it (measured on the HIL robot, a walking policy trained without a limit:
    /// 45% of its simulated speed at 1x, 89% at 4x, 105% unlimited).
    pub max_target_rate_rad_per_s: f64,
    /// Time to hold the measured pose with torque on before the ramp, s (default: 0.5).
    pub hold_secs: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            max_tilt_rad: 0.8,
            max_tracking_error_rad: 0.6,
            max_tracking_error_cycles: 25,
            max_current_a: 5.0,
            max_temperature_c: 70.0,
            max_missed_cycles: 1,
            max_overrun_ms: 10.0,
            max_overruns: 1,
            ramp_speed_rad_per_s: 0.5,
            max_target_rate_rad_per_s: 0.0,
            hold_secs: 0.5,
        }
    }
}

/// The default target rate limit, as a multiple of the motor's no-load speed.
pub const TARGET_RATE_PER_NO_LOAD_SPEED: f64 = 4.0;

/// The robot description (`robot.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotDescription {
    /// The bus.
    pub bus: BusConfig,
    /// The sensor hub.
    pub hub: HubConfig,
    /// One servo per joint, by the model's joint names (`leg_a_hip_yaw` ...) (default: IDs
    /// 1..=9 in joint order, offset 0, direction 1).
    pub joints: BTreeMap<String, JointConfig>,
    /// Safety thresholds.
    pub safety: SafetyConfig,
}

impl Default for RobotDescription {
    fn default() -> Self {
        Self {
            bus: BusConfig::default(),
            hub: HubConfig::default(),
            joints: JOINT_NAMES
                .iter()
                .enumerate()
                .map(|(j, name)| {
                    (
                        name.to_string(),
                        JointConfig {
                            id: j as u8 + 1,
                            zero_offset_rad: 0.0,
                            direction: 1,
                        },
                    )
                })
                .collect(),
            safety: SafetyConfig::default(),
        }
    }
}

fn bad(field: impl Into<String>, reason: impl Into<String>) -> Error {
    Error::Config {
        field: field.into(),
        reason: reason.into(),
    }
}

impl RobotDescription {
    /// Reads and validates a robot.toml.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|e| Error::ConfigFile {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Self::parse(&text).map_err(|e| match e {
            Error::ConfigFile { reason, .. } => Error::ConfigFile {
                path: path.to_path_buf(),
                reason,
            },
            e => e,
        })
    }

    /// Parses and validates robot.toml text.
    pub fn parse(text: &str) -> Result<Self> {
        let d: Self = toml::from_str(text).map_err(|e| Error::ConfigFile {
            path: "robot.toml".into(),
            reason: e.to_string(),
        })?;
        d.validate()?;
        Ok(d)
    }

    /// The description as TOML.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("the description serialises")
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        let b = &self.bus;
        if table::baud_code(b.baud_rate).is_none() {
            return Err(bad(
                "bus.baud_rate",
                format!("{} is not an X-series baud rate (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000, 4500000)", b.baud_rate),
            ));
        }
        if b.return_delay_us > 508 || !b.return_delay_us.is_multiple_of(2) {
            return Err(bad("bus.return_delay_us", "must be even, 0..=508"));
        }
        if b.watchdog_ms != 0
            && (!b.watchdog_ms.is_multiple_of(20) || !(20..=2540).contains(&b.watchdog_ms))
        {
            return Err(bad(
                "bus.watchdog_ms",
                "must be a multiple of 20 in 20..=2540 (0: off)",
            ));
        }
        if !(b.reply_timeout_ms.is_finite() && b.reply_timeout_ms > 0.0) {
            return Err(bad("bus.reply_timeout_ms", "must be positive"));
        }
        for name in self.joints.keys() {
            if !JOINT_NAMES.contains(&name.as_str()) {
                return Err(bad(
                    format!("joints.{name}"),
                    format!(
                        "not a joint of the model (joints: {})",
                        JOINT_NAMES.join(", ")
                    ),
                ));
            }
        }
        let mut seen: BTreeMap<u8, String> = BTreeMap::new();
        for name in JOINT_NAMES {
            let Some(j) = self.joints.get(name) else {
                return Err(bad(format!("joints.{name}"), "missing"));
            };
            let field = |f: &str| format!("joints.{name}.{f}");
            if j.id > MAX_DEVICE_ID {
                return Err(bad(
                    field("id"),
                    format!("{} is above {MAX_DEVICE_ID}", j.id),
                ));
            }
            if let Some(other) = seen.insert(j.id, name.to_string()) {
                return Err(bad(field("id"), format!("{} is also {other}'s", j.id)));
            }
            if j.direction != 1 && j.direction != -1 {
                return Err(bad(field("direction"), "must be 1 or -1"));
            }
            if !(j.zero_offset_rad.is_finite() && j.zero_offset_rad.abs() <= std::f64::consts::PI) {
                return Err(bad(
                    field("zero_offset_rad"),
                    "must be finite, within [-pi, pi]",
                ));
            }
        }
        if self.hub.id > MAX_DEVICE_ID {
            return Err(bad(
                "hub.id",
                format!("{} is above {MAX_DEVICE_ID}", self.hub.id),
            ));
        }
        if let Some(other) = seen.get(&self.hub.id) {
            return Err(bad("hub.id", format!("{} is also {other}'s", self.hub.id)));
        }
        let s = &self.safety;
        for (name, v) in [
            ("max_tilt_rad", s.max_tilt_rad),
            ("max_tracking_error_rad", s.max_tracking_error_rad),
            ("max_current_a", s.max_current_a),
            ("max_temperature_c", s.max_temperature_c),
            ("max_overrun_ms", s.max_overrun_ms),
            ("ramp_speed_rad_per_s", s.ramp_speed_rad_per_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(format!("safety.{name}"), "must be positive"));
            }
        }
        for (name, v) in [
            ("max_target_rate_rad_per_s", s.max_target_rate_rad_per_s),
            ("hold_secs", s.hold_secs),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(format!("safety.{name}"), "must be non-negative"));
            }
        }
        Ok(())
    }

    /// The joints' configs in the model's joint order.
    pub fn joints_in_order(&self) -> [&JointConfig; NUM_JOINTS] {
        JOINT_NAMES.map(|n| &self.joints[n])
    }

    /// Servo IDs in joint order.
    pub fn servo_ids(&self) -> [u8; NUM_JOINTS] {
        self.joints_in_order().map(|j| j.id)
    }

    /// Joint angle of joint `j` at `ticks`, rad.
    pub fn joint_rad(&self, j: usize, ticks: i32) -> f64 {
        let c = self.joints_in_order()[j];
        c.direction as f64 * (ticks - CENTER_TICK) as f64 * RAD_PER_TICK + c.zero_offset_rad
    }

    /// Joint velocity of joint `j` from the servo's velocity units, rad/s.
    pub fn joint_vel_rad_per_s(&self, j: usize, units: i32) -> f64 {
        let c = self.joints_in_order()[j];
        c.direction as f64 * units as f64 * table::VELOCITY_RAD_PER_S_PER_UNIT
    }

    /// Ticks for joint `j` at angle `q_rad` (rounded).
    pub fn ticks(&self, j: usize, q_rad: f64) -> i32 {
        let c = self.joints_in_order()[j];
        CENTER_TICK
            + ((q_rad - c.zero_offset_rad) * c.direction as f64 / RAD_PER_TICK).round() as i32
    }

    /// The servo's position limits for joint `j` under `cfg`'s joint limits, ticks
    /// (min, max).
    pub fn tick_limits(&self, j: usize, cfg: &EnvConfig) -> (i32, i32) {
        let lim = cfg.robot.joint_limits.of_joint(j % 3);
        let (a, b) = (self.ticks(j, lim[0]), self.ticks(j, lim[1]));
        (a.min(b), a.max(b))
    }

    /// Offsets that make the present ticks read as `pose_rad` (calibration: the robot held
    /// in a known pose).
    pub fn calibrated(&self, ticks: &[i32; NUM_JOINTS], pose_rad: &[f64; NUM_JOINTS]) -> Self {
        let mut d = self.clone();
        for (j, name) in JOINT_NAMES.iter().enumerate() {
            let c = d.joints.get_mut(*name).expect("validated");
            c.zero_offset_rad =
                pose_rad[j] - c.direction as f64 * (ticks[j] - CENTER_TICK) as f64 * RAD_PER_TICK;
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_round_trips() {
        let d = RobotDescription::default();
        d.validate().unwrap();
        assert_eq!(RobotDescription::parse(&d.to_toml_string()).unwrap(), d);
    }

    #[test]
    fn errors_name_the_field() {
        let base = RobotDescription::default().to_toml_string();
        let cases = [
            ("baud_rate = 1000000", "baud_rate = 57601", "bus.baud_rate"),
            ("watchdog_ms = 100", "watchdog_ms = 30", "bus.watchdog_ms"),
            (
                "[joints.leg_a_knee]\nid = 3",
                "[joints.leg_a_knee]\nid = 1",
                "joints.leg_a_knee.id",
            ),
            (
                "[joints.leg_a_knee]\nid = 3\nzero_offset_rad = 0.0\ndirection = 1",
                "[joints.leg_a_knee]\nid = 3\nzero_offset_rad = 0.0\ndirection = 2",
                "joints.leg_a_knee.direction",
            ),
            (
                "[joints.leg_a_knee]",
                "[joints.leg_z_knee]",
                "joints.leg_z_knee",
            ),
            ("[hub]\nid = 100", "[hub]\nid = 2", "hub.id"),
            (
                "max_tilt_rad = 0.8",
                "max_tilt_rad = -1.0",
                "safety.max_tilt_rad",
            ),
        ];
        for (from, to, field) in cases {
            assert!(base.contains(from), "{from:?} not in\n{base}");
            let text = base.replace(from, to);
            let err = RobotDescription::parse(&text).unwrap_err().to_string();
            assert!(err.contains(field), "{to:?}: {err}");
        }
        let err = RobotDescription::parse("[bus]\nbaud = 1")
            .unwrap_err()
            .to_string();
        assert!(err.contains("baud"), "{err}");
        // A description that leaves a joint out says which.
        let err = RobotDescription::parse("[joints.leg_a_knee]\nid = 3")
            .unwrap_err()
            .to_string();
        assert!(err.contains("joints.leg_a_hip_yaw: missing"), "{err}");
    }

    #[test]
    fn ticks_and_angles_invert_and_calibration_zeroes() {
        let mut d = RobotDescription::default();
        d.joints.get_mut("leg_b_knee").unwrap().direction = -1;
        d.joints.get_mut("leg_b_knee").unwrap().zero_offset_rad = 0.3;
        for j in 0..NUM_JOINTS {
            for q in [-1.0, 0.0, 0.7] {
                assert!((d.joint_rad(j, d.ticks(j, q)) - q).abs() <= RAD_PER_TICK);
            }
        }
        let ticks = [1000, 2048, 3000, 2100, 1900, 2500, 2048, 2048, 100];
        let pose = [0.1; NUM_JOINTS];
        let c = d.calibrated(&ticks, &pose);
        for (j, &t) in ticks.iter().enumerate() {
            assert!((c.joint_rad(j, t) - 0.1).abs() < 1e-12);
        }
    }
}
