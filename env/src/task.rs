//! Tasks: what the robot is asked to do, the reward terms that say how well it does, and when
//! an episode ends.
//!
//! Every term is computed on its own and the reward is their sum, in the order of
//! [`TaskKind::reward_terms`], in `f32`: summing the reported terms in that order reproduces
//! the reward exactly. With `h` the platform height, `n_z` the world-z component of the
//! platform normal, `a` the action (9 entries), `a'` the previous action, `P_j = V_j i_j` the
//! electrical power of motor `j`, `dt_c` the control period:
//!
//! | term | formula | tasks |
//! |---|---|---|
//! | `alive` | `w_alive` while not terminated | all |
//! | `height` | `-w_height (h - h*)^2` | stand, walk |
//! | `upright` | `-w_upright (1 - n_z)` | all |
//! | `lin_vel_tracking` | `w_lin exp(-abs(v_xy - c_xy)^2 / sigma_v^2)`, `v_xy` in the heading frame | walk |
//! | `yaw_rate_tracking` | `w_yaw exp(-(w_z - c_yaw)^2 / sigma_w^2)` | walk |
//! | `foot_clearance` | `w_clear min(z_foot - r_foot, h_lift) / h_lift`, lifted foot | lift-leg |
//! | `support` | `w_support (feet in contact among the other two) / 2` | lift-leg |
//! | `ctrl` | `-w_ctrl mean(a^2)` | all |
//! | `action_rate` | `-w_rate mean((a - a')^2)` | all |
//! | `energy` | `-w_energy sum_j max(P_j, 0) dt` over the control period, J | all |

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::physics::RobotState;
use crate::robot::{RobotConfig, RobotModel, NUM_JOINTS, NUM_LEGS};
use crate::validate;

/// Which task the env poses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TaskKind {
    /// Hold the standing height with a level platform.
    #[default]
    Stand,
    /// Track a commanded forward/lateral velocity and yaw rate, sampled per episode.
    Walk,
    /// Lift one foot and balance on the other two (the thesis's two-leg stance).
    LiftLeg,
}

impl TaskKind {
    /// Every task: the one list the command lines, the bindings and the registry derive
    /// theirs from.
    pub const ALL: [TaskKind; 3] = [TaskKind::Stand, TaskKind::Walk, TaskKind::LiftLeg];

    /// The task's name in configs and on command lines (`stand`, `walk`, `lift-leg`).
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::Stand => "stand",
            TaskKind::Walk => "walk",
            TaskKind::LiftLeg => "lift-leg",
        }
    }

    /// The task called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == name)
    }

    /// Names of the reward terms, in summation order.
    pub fn reward_terms(self) -> &'static [&'static str] {
        match self {
            TaskKind::Stand => &[
                "alive",
                "height",
                "upright",
                "ctrl",
                "action_rate",
                "energy",
            ],
            TaskKind::Walk => &[
                "alive",
                "lin_vel_tracking",
                "yaw_rate_tracking",
                "upright",
                "height",
                "ctrl",
                "action_rate",
                "energy",
            ],
            TaskKind::LiftLeg => &[
                "alive",
                "foot_clearance",
                "support",
                "upright",
                "ctrl",
                "action_rate",
                "energy",
            ],
        }
    }

    /// Size and meaning of the task's block in the observation (may be empty).
    pub fn command_block(self) -> Option<(&'static str, usize, &'static str)> {
        match self {
            TaskKind::Stand => None,
            TaskKind::Walk => Some(("command", 3, "m/s, m/s, rad/s (forward, lateral, yaw rate)")),
            TaskKind::LiftLeg => Some(("lift_leg_one_hot", NUM_LEGS, "1")),
        }
    }
}

/// Weights of the reward terms (see the module docs for the formulas).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardWeights {
    /// Per step while not terminated (default: 1.0).
    pub alive: f64,
    /// Height error, 1/m^2 (default: 50).
    pub height: f64,
    /// Tilt, 1 - n_z (default: 1.0).
    pub upright: f64,
    /// Planar velocity tracking (default: 2.0).
    pub lin_vel_tracking: f64,
    /// Yaw-rate tracking (default: 0.5).
    pub yaw_rate_tracking: f64,
    /// Lifted foot's clearance (default: 2.0).
    pub foot_clearance: f64,
    /// Support feet in contact (default: 0.5).
    pub support: f64,
    /// Mean squared action (default: 0.02).
    pub ctrl: f64,
    /// Mean squared action change (default: 0.05).
    pub action_rate: f64,
    /// Electrical energy drawn, 1/J (default: 0.005).
    pub energy: f64,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self {
            alive: 1.0,
            height: 50.0,
            upright: 1.0,
            lin_vel_tracking: 2.0,
            yaw_rate_tracking: 0.5,
            foot_clearance: 2.0,
            support: 0.5,
            ctrl: 0.02,
            action_rate: 0.05,
            energy: 0.005,
        }
    }
}

/// The task, its commands, rewards and episode ends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {
    /// The task (default: stand).
    pub kind: TaskKind,
    /// Truncation: episode length in control steps (default: 1000, 20 s at 50 Hz).
    pub max_episode_steps: usize,
    /// Termination: platform tilt beyond this, rad (default: 0.7, 40 deg).
    pub max_tilt_rad: f64,
    /// Target platform height; absent means the nominal pose's standing height, m
    /// (default: absent, 0.31 m for the prototype).
    pub target_height_m: Option<f64>,
    /// Reset: uniform noise added to each nominal joint angle, rad (default: 0.02).
    pub reset_joint_noise_rad: f64,
    /// Walk: forward velocity command range, m/s (default: [0.0, 0.2]).
    pub command_forward_m_per_s: [f64; 2],
    /// Walk: lateral velocity command range, m/s (default: [-0.05, 0.05]).
    pub command_lateral_m_per_s: [f64; 2],
    /// Walk: yaw rate command range, rad/s (default: [-0.3, 0.3]).
    pub command_yaw_rate_rad_per_s: [f64; 2],
    /// Walk: tracking tolerance sigma_v, m/s (default: 0.1).
    pub lin_vel_sigma_m_per_s: f64,
    /// Walk: tracking tolerance sigma_w, rad/s (default: 0.3).
    pub yaw_rate_sigma_rad_per_s: f64,
    /// LiftLeg: which foot to lift (0, 1, 2); absent means sampled per episode
    /// (default: absent).
    pub lift_leg: Option<usize>,
    /// LiftLeg: clearance at which the reward saturates, m (default: 0.05).
    pub lift_height_m: f64,
    /// Reward weights.
    pub weights: RewardWeights,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            kind: TaskKind::Stand,
            max_episode_steps: 1000,
            max_tilt_rad: 0.7,
            target_height_m: None,
            reset_joint_noise_rad: 0.02,
            command_forward_m_per_s: [0.0, 0.2],
            command_lateral_m_per_s: [-0.05, 0.05],
            command_yaw_rate_rad_per_s: [-0.3, 0.3],
            lin_vel_sigma_m_per_s: 0.1,
            yaw_rate_sigma_rad_per_s: 0.3,
            lift_leg: None,
            lift_height_m: 0.05,
            weights: RewardWeights::default(),
        }
    }
}

impl TaskConfig {
    pub(crate) fn validate(&self, prefix: &str, robot: &RobotConfig) -> Result<()> {
        validate::at_least_usize(prefix, "max_episode_steps", self.max_episode_steps, 1)?;
        validate::in_range(
            prefix,
            "max_tilt_rad",
            self.max_tilt_rad,
            0.01,
            std::f64::consts::PI,
        )?;
        if let Some(h) = self.target_height_m {
            validate::positive(prefix, "target_height_m", h)?;
        }
        let reach = robot.thigh_length_m + robot.shank_length_m;
        validate::in_range(
            prefix,
            "reset_joint_noise_rad",
            self.reset_joint_noise_rad,
            0.0,
            0.5,
        )?;
        validate::interval(
            prefix,
            "command_forward_m_per_s",
            self.command_forward_m_per_s,
            -10.0 * reach,
            10.0 * reach,
        )?;
        validate::interval(
            prefix,
            "command_lateral_m_per_s",
            self.command_lateral_m_per_s,
            -10.0 * reach,
            10.0 * reach,
        )?;
        validate::interval(
            prefix,
            "command_yaw_rate_rad_per_s",
            self.command_yaw_rate_rad_per_s,
            -10.0,
            10.0,
        )?;
        validate::positive(prefix, "lin_vel_sigma_m_per_s", self.lin_vel_sigma_m_per_s)?;
        validate::positive(
            prefix,
            "yaw_rate_sigma_rad_per_s",
            self.yaw_rate_sigma_rad_per_s,
        )?;
        if let Some(leg) = self.lift_leg {
            if leg >= NUM_LEGS {
                return Err(Error::invalid(
                    validate::path(prefix, "lift_leg"),
                    leg,
                    "must be 0, 1 or 2",
                ));
            }
        }
        validate::positive(prefix, "lift_height_m", self.lift_height_m)?;
        let w = &self.weights;
        let wp = validate::path(prefix, "weights");
        for (name, v) in [
            ("alive", w.alive),
            ("height", w.height),
            ("upright", w.upright),
            ("lin_vel_tracking", w.lin_vel_tracking),
            ("yaw_rate_tracking", w.yaw_rate_tracking),
            ("foot_clearance", w.foot_clearance),
            ("support", w.support),
            ("ctrl", w.ctrl),
            ("action_rate", w.action_rate),
            ("energy", w.energy),
        ] {
            validate::non_negative(&wp, name, v)?;
        }
        Ok(())
    }

    /// The height the stand and walk tasks hold, m.
    pub fn resolved_target_height_m(&self, model: &RobotModel) -> f64 {
        self.target_height_m
            .unwrap_or_else(|| model.standing_base_height(model.config().nominal_pose_rad))
    }
}

/// Per-episode task variables.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TaskState {
    /// Walk command: forward, lateral (m/s, heading frame), yaw rate (rad/s).
    pub command: [f64; 3],
    /// LiftLeg: the foot to lift.
    pub lift_leg: usize,
}

impl TaskState {
    /// Samples the episode's command.
    pub fn sample<R: Rng>(cfg: &TaskConfig, rng: &mut R) -> Self {
        let mut u = |r: [f64; 2]| {
            if r[0] < r[1] {
                rng.random_range(r[0]..=r[1])
            } else {
                r[0]
            }
        };
        match cfg.kind {
            TaskKind::Stand => Self::default(),
            TaskKind::Walk => Self {
                command: [
                    u(cfg.command_forward_m_per_s),
                    u(cfg.command_lateral_m_per_s),
                    u(cfg.command_yaw_rate_rad_per_s),
                ],
                lift_leg: 0,
            },
            TaskKind::LiftLeg => Self {
                command: [0.0; 3],
                lift_leg: cfg
                    .lift_leg
                    .unwrap_or_else(|| rng.random_range(0..NUM_LEGS)),
            },
        }
    }

    /// Writes the task's observation block.
    pub fn write_observation(&self, kind: TaskKind, out: &mut [f32]) {
        match kind {
            TaskKind::Stand => {}
            TaskKind::Walk => {
                for (o, c) in out.iter_mut().zip(self.command) {
                    *o = c as f32;
                }
            }
            TaskKind::LiftLeg => {
                for (k, o) in out.iter_mut().enumerate() {
                    *o = if k == self.lift_leg { 1.0 } else { 0.0 };
                }
            }
        }
    }
}

/// What the reward needs beyond the state.
pub struct RewardInputs<'a> {
    /// The state after the control step.
    pub state: &'a RobotState,
    /// This step's action.
    pub action: &'a [f32; NUM_JOINTS],
    /// The previous step's action.
    pub prev_action: &'a [f32; NUM_JOINTS],
    /// Electrical energy drawn over the control period, J (positive power only).
    pub energy_j: f64,
    /// Foot contact flags.
    pub foot_contact: &'a [bool; NUM_LEGS],
    /// Whether this step terminated the episode.
    pub terminated: bool,
    /// Target platform height, m.
    pub target_height_m: f64,
    /// Foot radius, m.
    pub foot_radius_m: f64,
}

/// Velocity of the platform in its heading frame (world frame turned by the platform's yaw).
pub fn heading_frame_velocity(state: &RobotState) -> Vector3<f64> {
    let fwd = state.world_from_base.rotation * Vector3::x();
    let yaw = fwd.y.atan2(fwd.x);
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -yaw) * state.base_linvel_in_world_m_per_s
}

/// Computes the reward terms into `terms` (length = number of terms) and returns their sum.
pub fn compute_reward(
    cfg: &TaskConfig,
    task: &TaskState,
    inp: &RewardInputs,
    terms: &mut [f32],
) -> f32 {
    let w = &cfg.weights;
    let s = inp.state;
    let h = s.world_from_base.translation.vector.z;
    let n_z = (s.world_from_base.rotation * Vector3::z()).z;
    let n = NUM_JOINTS as f64;
    let ctrl = inp.action.iter().map(|a| (*a as f64).powi(2)).sum::<f64>() / n;
    let rate = inp
        .action
        .iter()
        .zip(inp.prev_action)
        .map(|(a, b)| (*a as f64 - *b as f64).powi(2))
        .sum::<f64>()
        / n;
    let alive = if inp.terminated { 0.0 } else { w.alive };
    let height = -w.height * (h - inp.target_height_m).powi(2);
    let upright = -w.upright * (1.0 - n_z);
    let ctrl = -w.ctrl * ctrl;
    let action_rate = -w.action_rate * rate;
    let energy = -w.energy * inp.energy_j;
    let values: [f64; 8];
    let used = match cfg.kind {
        TaskKind::Stand => {
            values = [alive, height, upright, ctrl, action_rate, energy, 0.0, 0.0];
            6
        }
        TaskKind::Walk => {
            let v = heading_frame_velocity(s);
            let c = task.command;
            let err = (v.x - c[0]).powi(2) + (v.y - c[1]).powi(2);
            let lin = w.lin_vel_tracking * (-err / cfg.lin_vel_sigma_m_per_s.powi(2)).exp();
            let yaw_err = (s.base_angvel_in_world_rad_per_s.z - c[2]).powi(2);
            let yaw = w.yaw_rate_tracking * (-yaw_err / cfg.yaw_rate_sigma_rad_per_s.powi(2)).exp();
            values = [alive, lin, yaw, upright, height, ctrl, action_rate, energy];
            8
        }
        TaskKind::LiftLeg => {
            let lifted = task.lift_leg;
            let clearance = (s.foot_pos_in_world_m[lifted].z - inp.foot_radius_m).max(0.0);
            let clear = w.foot_clearance * clearance.min(cfg.lift_height_m) / cfg.lift_height_m;
            let support_feet = (0..NUM_LEGS)
                .filter(|l| *l != lifted && inp.foot_contact[*l])
                .count();
            let support = w.support * support_feet as f64 / 2.0;
            values = [
                alive,
                clear,
                support,
                upright,
                ctrl,
                action_rate,
                energy,
                0.0,
            ];
            7
        }
    };
    let mut total = 0.0f32;
    for (t, v) in terms.iter_mut().zip(&values[..used]) {
        *t = *v as f32;
        total += *t;
    }
    total
}
