//! The one map from the action space to motor commands: the env applies it, the scripted
//! gaits invert it, the robot runtime applies it to the real servos, and a policy file
//! records it so that a policy trained on one map is never run on another.

use serde::{Deserialize, Serialize};

use crate::config::EnvConfig;
use crate::motor::{ControlMode, MotorCommand};
use crate::robot::{JointLimits, NUM_JOINTS};

/// How an action in [-1, 1]^9 becomes motor commands.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActionMap {
    /// The motors' control mode.
    pub mode: ControlMode,
    /// Nominal pose per leg joint (hip yaw, hip pitch, knee), rad: action 0 in position mode.
    pub nominal_pose_rad: [f64; 3],
    /// Position mode: rad of target per unit of action.
    pub position_action_scale_rad: f64,
    /// Joint limits the position targets are clamped to, rad.
    pub joint_limits: JointLimits,
    /// Voltage mode: V per unit of action.
    pub supply_voltage_v: f64,
    /// Torque mode: N m per unit of action.
    pub torque_limit_nm: f64,
    /// Position mode: the most a target moves from one control step to the next, rad (0: no
    /// limit; `motor.max_target_rate_rad_per_s` times the control period). Absent from
    /// policy files made before it existed: 0.
    #[serde(default)]
    pub max_target_step_rad: f64,
}

impl ActionMap {
    /// The map of an env config.
    pub fn of(cfg: &EnvConfig) -> Self {
        Self {
            mode: cfg.motor.mode,
            nominal_pose_rad: cfg.robot.nominal_pose_rad,
            position_action_scale_rad: cfg.motor.position_action_scale_rad,
            joint_limits: cfg.robot.joint_limits,
            supply_voltage_v: cfg.motor.supply_voltage_v,
            torque_limit_nm: cfg.motor.torque_limit_nm,
            max_target_step_rad: cfg.motor.max_target_rate_rad_per_s * cfg.sim.control_dt_secs(),
        }
    }

    /// Position mode: holds each position command within [`Self::max_target_step_rad`] of the
    /// last step's target `previous_rad`, then records the commanded targets there (a no-op
    /// limit when the step is 0). The env applies it; the robot runtime holds its goals to the
    /// same step (`tripod_runtime::safety::limit_targets`, which also clamps to the limits).
    pub fn limit_target_steps(
        &self,
        commands: &mut [MotorCommand; NUM_JOINTS],
        previous_rad: &mut [f64; NUM_JOINTS],
    ) {
        let step = self.max_target_step_rad;
        for (c, prev) in commands.iter_mut().zip(previous_rad.iter_mut()) {
            if let MotorCommand::Position(q) = c {
                if step > 0.0 {
                    *q = q.clamp(*prev - step, *prev + step);
                }
                *prev = *q;
            }
        }
    }

    /// Nominal angle of joint `j` (0..9), rad.
    pub fn nominal_rad(&self, j: usize) -> f64 {
        self.nominal_pose_rad[j % 3]
    }

    /// The motor command for each joint of a checked action (entries in [-1, 1]).
    pub fn commands(&self, action: &[f32; NUM_JOINTS]) -> [MotorCommand; NUM_JOINTS] {
        std::array::from_fn(|j| {
            let a = action[j] as f64;
            match self.mode {
                ControlMode::Position => {
                    MotorCommand::Position(self.position_target_rad(j, action[j]))
                }
                ControlMode::Voltage => MotorCommand::Voltage(a * self.supply_voltage_v),
                ControlMode::Torque => MotorCommand::Torque(a * self.torque_limit_nm),
            }
        })
    }

    /// Position mode: the target angle of joint `j` for action entry `a`, clamped to the
    /// joint's limits, rad.
    pub fn position_target_rad(&self, j: usize, a: f32) -> f64 {
        let [lo, hi] = self.joint_limits.of_joint(j % 3);
        (self.nominal_rad(j) + a as f64 * self.position_action_scale_rad).clamp(lo, hi)
    }

    /// Position mode, inverted: the action that targets joint angles `q_rad`, clipped to
    /// [-1, 1] (targets beyond the action range saturate).
    pub fn action_for_targets(&self, q_rad: &[f64; NUM_JOINTS]) -> [f32; NUM_JOINTS] {
        std::array::from_fn(|j| {
            ((q_rad[j] - self.nominal_rad(j)) / self.position_action_scale_rad).clamp(-1.0, 1.0)
                as f32
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn position_targets_round_trip_through_the_inverse() {
        let map = ActionMap::of(&EnvConfig::default());
        let action: [f32; NUM_JOINTS] = std::array::from_fn(|j| (j as f32 - 4.0) / 5.0);
        let q: [f64; NUM_JOINTS] = std::array::from_fn(|j| map.position_target_rad(j, action[j]));
        let back = map.action_for_targets(&q);
        for j in 0..NUM_JOINTS {
            assert!((back[j] - action[j]).abs() < 1e-6, "joint {j}");
        }
        assert_eq!(
            map.action_for_targets(&[10.0; NUM_JOINTS]),
            [1.0; NUM_JOINTS]
        );
    }

    #[test]
    fn zero_action_targets_the_nominal_pose_and_targets_respect_the_limits() {
        let cfg = EnvConfig::default();
        let map = ActionMap::of(&cfg);
        for (j, c) in map.commands(&[0.0; NUM_JOINTS]).iter().enumerate() {
            assert_eq!(
                *c,
                MotorCommand::Position(cfg.robot.nominal_pose_rad[j % 3])
            );
        }
        let mut wide = map;
        wide.position_action_scale_rad = 10.0;
        let [lo, hi] = cfg.robot.joint_limits.of_joint(2);
        assert_eq!(wide.position_target_rad(2, 1.0), hi);
        assert_eq!(wide.position_target_rad(5, -1.0), lo);
    }

    #[test]
    fn target_steps_are_limited_only_when_a_rate_is_set() {
        let mut cfg = EnvConfig::default();
        let map = ActionMap::of(&cfg);
        assert_eq!(map.max_target_step_rad, 0.0);
        let mut prev = std::array::from_fn(|j| map.nominal_rad(j));
        let mut c = map.commands(&[1.0; NUM_JOINTS]);
        let free = c;
        map.limit_target_steps(&mut c, &mut prev);
        assert_eq!(c, free, "no rate: the targets pass");
        cfg.motor.max_target_rate_rad_per_s = 5.0;
        let map = ActionMap::of(&cfg);
        let step = 5.0 * cfg.sim.control_dt_secs();
        assert!((map.max_target_step_rad - step).abs() < 1e-12);
        let start: [f64; NUM_JOINTS] = std::array::from_fn(|j| map.nominal_rad(j));
        let mut prev = start;
        let mut c = map.commands(&[1.0; NUM_JOINTS]);
        map.limit_target_steps(&mut c, &mut prev);
        for j in 0..NUM_JOINTS {
            assert_eq!(c[j], MotorCommand::Position(start[j] + step), "joint {j}");
            assert_eq!(prev[j], start[j] + step);
        }
    }

    #[test]
    fn voltage_and_torque_modes_scale_by_their_limits() {
        let mut cfg = EnvConfig::default();
        cfg.motor.mode = ControlMode::Voltage;
        let c = ActionMap::of(&cfg).commands(&[0.5; NUM_JOINTS]);
        assert_eq!(
            c[0],
            MotorCommand::Voltage(0.5 * cfg.motor.supply_voltage_v)
        );
        cfg.motor.mode = ControlMode::Torque;
        let c = ActionMap::of(&cfg).commands(&[-0.25; NUM_JOINTS]);
        assert_eq!(
            c[8],
            MotorCommand::Torque(-0.25 * cfg.motor.torque_limit_nm)
        );
    }
}
