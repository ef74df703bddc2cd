//! Scripted gaits: the thesis's motions as controllers that produce the env's actions, so
//! they stand in for a policy anywhere one is accepted (`tripod rollout --policy
//! shift-and-lift`, `python -m tripod_gym rollout|sim2sim --policy shift-and-lift`). They
//! are the baseline a learned gait has to beat.
//!
//! [`ShiftAndLift`] is the thesis's "move the centre of pressure towards the support line of
//! the two stance legs, then reposition the third leg" strategy (section 3.2.1, repositioning
//! type A of fig. 3.10), applied to each leg in turn and composed into walking:
//!
//! 1. *lower*: the platform sinks by `lower_m` over `settle_secs` (more reach for the legs);
//! 2. *shift* (`shift_secs`): with all feet planted, the platform moves horizontally from
//!    the centroid of the three feet a fraction `shift_fraction` of the way towards the
//!    midpoint of the two stance feet, moving the centre of pressure towards their support
//!    line;
//! 3. *swing* (`swing_secs`): the free foot rises by `lift_height_m` (half a sine) and moves
//!    `step_length_m` along the heading (minimum-jerk), then lands;
//! 4. the next leg, in the order a, b, c, a, c, b (alternating the sense of rotation halves
//!    the sideways drift a fixed a, b, c order builds up, measured 0.13 -> 0.08 m in 10 s).
//!
//! Every foot target is turned into joint angles by the closed-form inverse kinematics of
//! [`crate::analysis::kinematics`], then into position-mode actions around the nominal pose.
//! It is open loop (it plans in the frame the robot was reset in and does not read the
//! observation), as the thesis's motion generator is. A full shift (fraction 1) is out of
//! reach for this robot's legs and mass distribution, as the thesis found; with a partial
//! shift the robot tips briefly towards the swinging leg and the landing catches it, so the
//! swing must be fast (the default 0.16 s).

use nalgebra::{Point3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::analysis::kinematics::{KneeBranch, LegGeometry};
use crate::config::EnvConfig;
use crate::error::{Error, Result};
use crate::motor::ControlMode;
use crate::robot::{RobotModel, NUM_JOINTS, NUM_LEGS};

/// Parameters of [`ShiftAndLift`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShiftAndLiftConfig {
    /// How far each foot moves per step, m (default: 0.06).
    pub step_length_m: f64,
    /// Foot clearance at mid-swing, m (default: 0.03).
    pub lift_height_m: f64,
    /// Fraction of the way from the feet's centroid to the stance feet's midpoint the
    /// platform moves before a swing, 0..1 (default: 0.5).
    pub shift_fraction: f64,
    /// Duration of each shift, s (default: 0.3).
    pub shift_secs: f64,
    /// Duration of each swing, s (default: 0.16).
    pub swing_secs: f64,
    /// How far the platform sinks at the start, m (default: 0.03).
    pub lower_m: f64,
    /// Duration of the initial lowering, s (default: 0.5).
    pub settle_secs: f64,
    /// Walking direction in the reset frame, rad (default: 0, the +x axis, towards leg a).
    pub heading_rad: f64,
}

impl Default for ShiftAndLiftConfig {
    fn default() -> Self {
        Self {
            step_length_m: 0.06,
            lift_height_m: 0.03,
            shift_fraction: 0.5,
            shift_secs: 0.3,
            swing_secs: 0.16,
            lower_m: 0.03,
            settle_secs: 0.5,
            heading_rad: 0.0,
        }
    }
}

impl ShiftAndLiftConfig {
    fn validate(&self) -> Result<()> {
        let positive = [
            ("gait.shift_secs", self.shift_secs),
            ("gait.swing_secs", self.swing_secs),
            ("gait.settle_secs", self.settle_secs),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(name, v, "must be > 0"));
            }
        }
        let non_negative = [
            ("gait.step_length_m", self.step_length_m),
            ("gait.lift_height_m", self.lift_height_m),
            ("gait.lower_m", self.lower_m),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::invalid(name, v, "must be >= 0"));
            }
        }
        if !(0.0..=1.0).contains(&self.shift_fraction) {
            return Err(Error::invalid(
                "gait.shift_fraction",
                self.shift_fraction,
                "must be in [0, 1]",
            ));
        }
        if !self.heading_rad.is_finite() {
            return Err(Error::invalid(
                "gait.heading_rad",
                self.heading_rad,
                "must be finite",
            ));
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Lower,
    Shift,
    Swing,
}

/// Swing order: a, b, c, then a, c, b (mirror images, so sideways drifts cancel in part).
const ORDER: [usize; 6] = [0, 1, 2, 0, 2, 1];

/// Minimum-jerk time law: 0 -> 1 with zero velocity and acceleration at both ends.
fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// The shift-and-lift walking gait (see the module docs). One instance per env; call
/// [`ShiftAndLift::reset`] whenever that env resets.
#[derive(Clone, Debug)]
pub struct ShiftAndLift {
    cfg: ShiftAndLiftConfig,
    model: RobotModel,
    geometry: LegGeometry,
    nominal: [f64; 3],
    action_scale_rad: f64,
    control_dt_secs: f64,
    /// Base height above the foot centres at the nominal pose, m.
    standing_height_m: f64,
    // Plan, in the reset frame (x, y horizontal; feet on the plane of their centres).
    feet: [Vector2<f64>; NUM_LEGS],
    base: Vector2<f64>,
    height_m: f64,
    phase: Phase,
    phase_secs: f64,
    leg: usize,
    order_index: usize,
    base_from: Vector2<f64>,
    base_to: Vector2<f64>,
    foot_from: Vector2<f64>,
}

impl ShiftAndLift {
    /// A gait for envs made with `env` (position control mode required).
    pub fn new(env: &EnvConfig, cfg: ShiftAndLiftConfig) -> Result<Self> {
        env.validate()?;
        cfg.validate()?;
        if env.motor.mode != ControlMode::Position {
            return Err(Error::invalid(
                "motor.mode",
                format!("{:?}", env.motor.mode).to_lowercase(),
                "the scripted gaits command joint positions: use position",
            ));
        }
        let model = RobotModel::new(&env.robot);
        let geometry = LegGeometry::of(&env.robot);
        let nominal = env.robot.nominal_pose_rad;
        let standing_height_m = -geometry.foot_pos(nominal).z;
        let mut g = Self {
            cfg,
            model,
            geometry,
            nominal,
            action_scale_rad: env.motor.position_action_scale_rad,
            control_dt_secs: env.sim.control_dt_secs(),
            standing_height_m,
            feet: [Vector2::zeros(); NUM_LEGS],
            base: Vector2::zeros(),
            height_m: standing_height_m,
            phase: Phase::Lower,
            phase_secs: 0.0,
            leg: 0,
            order_index: 0,
            base_from: Vector2::zeros(),
            base_to: Vector2::zeros(),
            foot_from: Vector2::zeros(),
        };
        g.reset();
        Ok(g)
    }

    /// Restarts the plan from the reset pose (robot at the origin, nominal pose).
    pub fn reset(&mut self) {
        for leg in 0..NUM_LEGS {
            let p = self.model.foot_pos_in_base(leg, self.nominal);
            self.feet[leg] = Vector2::new(p.x, p.y);
        }
        self.base = Vector2::zeros();
        self.height_m = self.standing_height_m;
        self.phase = Phase::Lower;
        self.phase_secs = 0.0;
        self.order_index = 0;
        self.leg = ORDER[0];
    }

    fn start_shift(&mut self) {
        self.phase = Phase::Shift;
        self.phase_secs = 0.0;
        self.base_from = self.base;
        let centroid = (self.feet[0] + self.feet[1] + self.feet[2]) / 3.0;
        let stance_mid = (0..NUM_LEGS)
            .filter(|&l| l != self.leg)
            .map(|l| self.feet[l])
            .sum::<Vector2<f64>>()
            / 2.0;
        self.base_to = centroid + self.cfg.shift_fraction * (stance_mid - centroid);
    }

    /// Which leg swings next (or now), and the phase's name (`lower`, `shift`, `swing`).
    pub fn state(&self) -> (usize, &'static str) {
        let name = match self.phase {
            Phase::Lower => "lower",
            Phase::Shift => "shift",
            Phase::Swing => "swing",
        };
        (self.leg, name)
    }

    /// The joint-angle targets for the plan at its current time, rad.
    pub fn joint_targets_rad(&self) -> [f64; NUM_JOINTS] {
        let mut lift = [0.0; NUM_LEGS];
        if self.phase == Phase::Swing {
            let s = (self.phase_secs / self.cfg.swing_secs).clamp(0.0, 1.0);
            lift[self.leg] = self.cfg.lift_height_m * (std::f64::consts::PI * s).sin();
        }
        let mut q = [0.0; NUM_JOINTS];
        for leg in 0..NUM_LEGS {
            let rel = self.feet[leg] - self.base;
            let in_base = Point3::new(rel.x, rel.y, -self.height_m + lift[leg]);
            let in_mount: Vector3<f64> = (self.model.mount_in_base(leg).inverse() * in_base).coords;
            // Out of reach (only with extreme parameters): hold the leg's last nominal angles.
            let ql = self
                .geometry
                .inverse(in_mount, KneeBranch::Down, None)
                .unwrap_or(self.nominal);
            q[3 * leg..3 * leg + 3].copy_from_slice(&ql);
        }
        q
    }

    /// The action for the next control step (position targets around the nominal pose,
    /// scaled to [-1, 1]); advances the plan by one control period.
    pub fn act(&mut self) -> [f32; NUM_JOINTS] {
        self.advance(self.control_dt_secs);
        let q = self.joint_targets_rad();
        std::array::from_fn(|j| {
            ((q[j] - self.nominal[j % 3]) / self.action_scale_rad).clamp(-1.0, 1.0) as f32
        })
    }

    fn advance(&mut self, dt: f64) {
        self.phase_secs += dt;
        let c = &self.cfg;
        match self.phase {
            Phase::Lower => {
                let s = min_jerk(self.phase_secs / c.settle_secs);
                self.height_m = self.standing_height_m - c.lower_m * s;
                if self.phase_secs >= c.settle_secs {
                    self.start_shift();
                }
            }
            Phase::Shift => {
                let s = min_jerk(self.phase_secs / c.shift_secs);
                self.base = self.base_from + (self.base_to - self.base_from) * s;
                if self.phase_secs >= c.shift_secs {
                    self.phase = Phase::Swing;
                    self.phase_secs = 0.0;
                    self.foot_from = self.feet[self.leg];
                }
            }
            Phase::Swing => {
                let step = c.step_length_m * Vector2::new(c.heading_rad.cos(), c.heading_rad.sin());
                let s = min_jerk(self.phase_secs / c.swing_secs);
                self.feet[self.leg] = self.foot_from + step * s;
                if self.phase_secs >= c.swing_secs {
                    self.feet[self.leg] = self.foot_from + step;
                    self.order_index = (self.order_index + 1) % ORDER.len();
                    self.leg = ORDER[self.order_index];
                    self.start_shift();
                }
            }
        }
    }

    /// Planned platform speed along the heading once walking, m/s: one step per leg cycle.
    pub fn planned_speed_m_per_s(&self) -> f64 {
        let c = &self.cfg;
        c.step_length_m / (NUM_LEGS as f64 * (c.shift_secs + c.swing_secs))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_start_at_the_nominal_pose_and_stay_within_the_joint_limits() {
        let env = EnvConfig::default();
        let mut g = ShiftAndLift::new(&env, ShiftAndLiftConfig::default()).unwrap();
        let q0 = g.joint_targets_rad();
        for j in 0..NUM_JOINTS {
            assert!(
                (q0[j] - env.robot.nominal_pose_rad[j % 3]).abs() < 1e-9,
                "joint {j}"
            );
        }
        let mut seen_swing = [false; NUM_LEGS];
        for _ in 0..500 {
            let a = g.act();
            assert!(a.iter().all(|x| x.is_finite() && x.abs() <= 1.0));
            let q = g.joint_targets_rad();
            for (j, qj) in q.iter().enumerate() {
                let [lo, hi] = env.robot.joint_limits.of_joint(j % 3);
                assert!(
                    (lo..=hi).contains(qj),
                    "joint {j} at {qj} outside [{lo}, {hi}]"
                );
            }
            let (leg, phase) = g.state();
            if phase == "swing" {
                seen_swing[leg] = true;
            }
        }
        assert_eq!(seen_swing, [true; NUM_LEGS], "every leg swings within 10 s");
    }

    #[test]
    fn bad_parameters_and_modes_are_refused() {
        let env = EnvConfig::default();
        let bad = ShiftAndLiftConfig {
            shift_fraction: 1.5,
            ..Default::default()
        };
        assert!(ShiftAndLift::new(&env, bad).is_err());
        let mut torque = EnvConfig::default();
        torque.motor.mode = ControlMode::Torque;
        assert!(ShiftAndLift::new(&torque, ShiftAndLiftConfig::default()).is_err());
    }
}
