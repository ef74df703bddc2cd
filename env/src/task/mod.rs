//! Tasks: what the robot is asked to do, the reward terms that say how well it does, and when
//! an episode ends.
//!
//! Each task is one module ([`stand`], [`walk`], [`lift_leg`]) implementing [`Task`]: its
//! command and observation block, its reward terms and its termination. The registry below
//! ([`TaskKind`]) lists them once; every other list of tasks, in Rust and in Python, is
//! derived from it. Adding a task is one module plus one registry line.
//!
//! A task builds its reward as name-value pairs ([`RewardTerms::push`], as gymnasium's
//! `reward_info`), so a term's name and value cannot drift apart; the reward is their sum in
//! push order, in `f32`, and summing the reported terms in that order reproduces it exactly.
//! The term names a task reports ([`TaskKind::reward_terms`]) are the names its reward
//! function pushes. With `h` the platform height, `n_z` the world-z component of the platform
//! normal, `a` the action (9 entries), `a'` the previous action, `P_j = V_j i_j` the
//! electrical power of motor `j`, `dt_c` the control period:
//!
//! | term | formula | tasks |
//! |---|---|---|
//! | `alive` | `w_alive` while not terminated | all |
//! | `height` | `-w_height (h - h*)^2` | stand, walk |
//! | `upright` | `-w_upright (1 - n_z)` | all |
//! | `lin_vel_tracking` | `w_lin exp(-abs(v̄_xy - c_xy)^2 / sigma_v^2)`, `v̄_xy` the heading-frame velocity low-passed over `tracking_window_secs` | walk |
//! | `yaw_rate_tracking` | `w_yaw exp(-(w̄_z - c_yaw)^2 / sigma_w^2)`, `w̄_z` the yaw rate low-passed alike | walk |
//! | `air_time` | `-w_air sum over feet touching down of max(t_min - t_air, 0)`, `t_air` the time the foot was off the ground, s | walk |
//! | `foot_slip` | `-w_slip sum over feet in contact of abs(v_foot_xy)`, the feet's horizontal speed, m/s | walk |
//! | `foot_clearance` | `w_clear min(z_foot - r_foot, h_lift) / h_lift`, lifted foot | lift-leg |
//! | `support` | `w_support (feet in contact among the other two) / 2` | lift-leg |
//! | `ctrl` | `-w_ctrl mean(a^2)` | all |
//! | `action_rate` | `-w_rate mean((a - a')^2)` | all |
//! | `energy` | `-w_energy sum_j max(P_j, 0) dt` over the control period, J | all |
//!
//! Every task ends an episode when the platform tilts beyond `max_tilt_rad` or the body
//! touches the ground ([`fallen`]), and, when `max_tracking_error_rad` is set, when a joint
//! stays that far from its target as long as the robot runtime's safety stop allows (the
//! env checks it: it needs the targets).

use std::sync::OnceLock;

use nalgebra::{UnitQuaternion, Vector3};
use rand::RngCore;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::physics::RobotState;
use crate::robot::{RobotConfig, RobotModel, NUM_JOINTS, NUM_LEGS};
use crate::validate;

pub mod lift_leg;
pub mod stand;
pub mod walk;

/// One task: what a task module provides.
pub trait Task: Sync {
    /// The task's observation block after the common ones: (name, size, unit), or `None`.
    fn command_block(&self) -> Option<(&'static str, usize, &'static str)>;
    /// Whether the observation holds the leg-odometry estimate ([`crate::odometry`]), before
    /// the command block (default: no).
    fn leg_odometry(&self) -> bool {
        false
    }
    /// Samples the episode's task variables at reset.
    fn sample(&self, cfg: &TaskConfig, rng: &mut dyn RngCore) -> TaskState;
    /// Writes the task's observation block (length of [`Task::command_block`]).
    fn write_observation(&self, state: &TaskState, out: &mut [f32]) {
        let _ = (state, out);
    }
    /// Advances the task's running state after each control step of `dt_secs`, from the
    /// state and the feet's contact readings, before the reward is computed (default:
    /// nothing to advance).
    fn advance(
        &self,
        cfg: &TaskConfig,
        task: &mut TaskState,
        state: &RobotState,
        foot_contact: &[bool; NUM_LEGS],
        dt_secs: f64,
    ) {
        let _ = (cfg, task, state, foot_contact, dt_secs);
    }
    /// Pushes the reward terms, the same names in the same order on every call.
    fn reward(&self, inp: &RewardInputs, terms: &mut RewardTerms);
    /// Whether the state ends the episode as a failure (default: [`fallen`]).
    fn terminated(&self, cfg: &TaskConfig, state: &RobotState) -> bool {
        fallen(cfg, state)
    }
}

/// The registry: one line per task (variant, config name, implementation).
macro_rules! registry {
    ($( $(#[$attr:meta])* $variant:ident = $name:literal => $task:expr, )*) => {
        /// Which task the env poses (the registry of tasks).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
        pub enum TaskKind {
            $( $(#[$attr])* #[serde(rename = $name)] $variant, )*
        }

        impl TaskKind {
            /// Every task: the one list the command lines, the bindings and the Python
            /// registry derive theirs from.
            pub const ALL: &'static [TaskKind] = &[$(TaskKind::$variant),*];

            /// The task's name in configs and on command lines (`stand`, `walk`, `lift-leg`).
            pub fn name(self) -> &'static str {
                match self { $(TaskKind::$variant => $name,)* }
            }

            /// The task's implementation.
            pub fn task(self) -> &'static dyn Task {
                match self { $(TaskKind::$variant => &$task,)* }
            }
        }
    };
}

registry! {
    /// Hold the standing height with a level platform.
    #[default]
    Stand = "stand" => stand::Stand,
    /// Track a commanded forward/lateral velocity and yaw rate, sampled per episode.
    Walk = "walk" => walk::Walk,
    /// Lift one foot and balance on the other two (the thesis's two-leg stance).
    LiftLeg = "lift-leg" => lift_leg::LiftLeg,
}

impl TaskKind {
    /// The task called `name`.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|k| k.name() == name)
    }

    /// Names of the reward terms, in summation order: the names the task's reward function
    /// pushes (found once by running it on a neutral input).
    pub fn reward_terms(self) -> &'static [&'static str] {
        static NAMES: OnceLock<Vec<Vec<&'static str>>> = OnceLock::new();
        let all = NAMES.get_or_init(|| {
            let state = RobotState::default();
            let inp = RewardInputs {
                cfg: &TaskConfig::default(),
                task: &TaskState::default(),
                state: &state,
                action: &[0.0; NUM_JOINTS],
                prev_action: &[0.0; NUM_JOINTS],
                energy_j: 0.0,
                foot_contact: &[false; NUM_LEGS],
                terminated: false,
                target_height_m: 0.0,
                foot_radius_m: 0.0,
            };
            Self::ALL
                .iter()
                .map(|k| {
                    let mut terms = RewardTerms::new();
                    k.task().reward(&inp, &mut terms);
                    terms.names().to_vec()
                })
                .collect()
        });
        let index = Self::ALL.iter().position(|k| *k == self).expect("in ALL");
        &all[index]
    }

    /// Size and meaning of the task's block in the observation (may be empty).
    pub fn command_block(self) -> Option<(&'static str, usize, &'static str)> {
        self.task().command_block()
    }
}

/// Most reward terms any task has.
pub const MAX_REWARD_TERMS: usize = 16;

/// A reward as name-value pairs, in summation order.
#[derive(Clone, Debug)]
pub struct RewardTerms {
    names: [&'static str; MAX_REWARD_TERMS],
    values: [f32; MAX_REWARD_TERMS],
    len: usize,
}

impl Default for RewardTerms {
    fn default() -> Self {
        Self::new()
    }
}

impl RewardTerms {
    /// No terms yet.
    pub fn new() -> Self {
        Self {
            names: [""; MAX_REWARD_TERMS],
            values: [0.0; MAX_REWARD_TERMS],
            len: 0,
        }
    }

    /// Adds a term (rounded to `f32`, the precision the reward is reported in).
    pub fn push(&mut self, name: &'static str, value: f64) {
        assert!(
            self.len < MAX_REWARD_TERMS,
            "more than {MAX_REWARD_TERMS} reward terms"
        );
        self.names[self.len] = name;
        self.values[self.len] = value as f32;
        self.len += 1;
    }

    /// Term names, in push order.
    pub fn names(&self) -> &[&'static str] {
        &self.names[..self.len]
    }

    /// Term values, in push order.
    pub fn values(&self) -> &[f32] {
        &self.values[..self.len]
    }

    /// The value of the term called `name`.
    pub fn get(&self, name: &str) -> Option<f32> {
        self.names()
            .iter()
            .position(|n| *n == name)
            .map(|i| self.values[i])
    }

    /// The reward: the terms summed in push order, in `f32`.
    pub fn total(&self) -> f32 {
        self.values().iter().fold(0.0f32, |t, v| t + v)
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
    /// Yaw-rate tracking (default: 1.0).
    pub yaw_rate_tracking: f64,
    /// Steps shorter than `min_air_time_secs`, per second short at each touchdown, 1/s
    /// (default: 20).
    pub air_time: f64,
    /// Horizontal speed of the feet in contact, s/m (default: 1.0).
    pub foot_slip: f64,
    /// Lifted foot's clearance (default: 2.0).
    pub foot_clearance: f64,
    /// Support feet in contact (default: 0.5).
    pub support: f64,
    /// Mean squared action (default: 0.02).
    pub ctrl: f64,
    /// Mean squared action change (default: 0.2).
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
            yaw_rate_tracking: 1.0,
            air_time: 20.0,
            foot_slip: 1.0,
            foot_clearance: 2.0,
            support: 0.5,
            ctrl: 0.02,
            action_rate: 0.2,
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
    /// Termination: a joint in position mode whose target is further than this from its
    /// measured angle for more than `max_tracking_error_steps` consecutive control steps
    /// ends the episode, as the robot runtime's safety stop does (a joint blocked or
    /// pressing; tripod-driver's `SafetyConfig` stops at 0.6 rad held 25 cycles); 0 turns it
    /// off, rad (default: 0).
    pub max_tracking_error_rad: f64,
    /// Termination: see `max_tracking_error_rad`, control steps (default: 10).
    pub max_tracking_error_steps: usize,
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
    /// Walk: share of episodes commanded to turn on the spot, their forward and lateral
    /// commands zero and the yaw rate drawn as usual; a uniform draw seldom asks for it,
    /// and a policy trained without it turns only by walking forward, 0-1 (default: 0).
    pub command_turn_in_place_share: f64,
    /// Walk: share of episodes commanded to stand still, every command zero (Isaac Lab's
    /// `rel_standing_envs`), 0-1, at most 1 with `command_turn_in_place_share` (default: 0).
    pub command_standing_share: f64,
    /// Walk: tracking tolerance sigma_v, m/s (default: 0.1).
    pub lin_vel_sigma_m_per_s: f64,
    /// Walk: tracking tolerance sigma_w, rad/s (default: 0.15).
    pub yaw_rate_sigma_rad_per_s: f64,
    /// Walk: time constant of the first-order low-pass on the heading-frame velocity and
    /// yaw rate that the tracking terms compare with the command; 0 compares the
    /// instantaneous values, s (default: 0.5). A statically stable gait moves its body in
    /// bursts within each step, so what it can track is the speed over about a gait cycle.
    pub tracking_window_secs: f64,
    /// Walk: the shortest time a foot should stay off the ground in a step; shorter steps
    /// (hops, shuffles, a vibrating foot) are penalised by `air_time`, s (default: 0.2).
    pub min_air_time_secs: f64,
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
            max_tracking_error_rad: 0.0,
            max_tracking_error_steps: 10,
            target_height_m: None,
            reset_joint_noise_rad: 0.02,
            command_forward_m_per_s: [0.0, 0.2],
            command_lateral_m_per_s: [-0.05, 0.05],
            command_yaw_rate_rad_per_s: [-0.3, 0.3],
            command_turn_in_place_share: 0.0,
            command_standing_share: 0.0,
            lin_vel_sigma_m_per_s: 0.1,
            yaw_rate_sigma_rad_per_s: 0.15,
            tracking_window_secs: 0.5,
            min_air_time_secs: 0.2,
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
        validate::in_range(
            prefix,
            "max_tracking_error_rad",
            self.max_tracking_error_rad,
            0.0,
            10.0,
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
        validate::in_range(
            prefix,
            "command_turn_in_place_share",
            self.command_turn_in_place_share,
            0.0,
            1.0,
        )?;
        validate::in_range(
            prefix,
            "command_standing_share",
            self.command_standing_share,
            0.0,
            1.0 - self.command_turn_in_place_share,
        )?;
        validate::positive(prefix, "lin_vel_sigma_m_per_s", self.lin_vel_sigma_m_per_s)?;
        validate::positive(
            prefix,
            "yaw_rate_sigma_rad_per_s",
            self.yaw_rate_sigma_rad_per_s,
        )?;
        validate::in_range(
            prefix,
            "tracking_window_secs",
            self.tracking_window_secs,
            0.0,
            60.0,
        )?;
        validate::in_range(
            prefix,
            "min_air_time_secs",
            self.min_air_time_secs,
            0.0,
            60.0,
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
            ("air_time", w.air_time),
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
    /// Walk: forward and lateral velocity in the heading frame (m/s) and yaw rate (rad/s),
    /// low-passed over `tracking_window_secs` (zero at reset: the robot starts at rest).
    pub filtered_velocity: [f64; 3],
    /// Walk: per foot, the time it has been off the ground, s (0 while in contact).
    pub foot_air_secs: [f64; NUM_LEGS],
    /// Walk: per foot, how long it was off the ground if it touched down in this control
    /// step, else 0, s.
    pub touchdown_air_secs: [f64; NUM_LEGS],
}

/// What the reward reads.
pub struct RewardInputs<'a> {
    /// The task's config.
    pub cfg: &'a TaskConfig,
    /// This episode's task variables.
    pub task: &'a TaskState,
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

/// Whether the robot has fallen: tilt beyond `max_tilt_rad`, or the body on the ground.
pub fn fallen(cfg: &TaskConfig, state: &RobotState) -> bool {
    state.tilt_rad() > cfg.max_tilt_rad || state.body_ground_contact
}

/// The terms every task shares (see the module docs for the formulas).
pub mod terms {
    use super::*;

    /// `alive`: `w_alive` while not terminated.
    pub fn alive(inp: &RewardInputs) -> f64 {
        if inp.terminated {
            0.0
        } else {
            inp.cfg.weights.alive
        }
    }

    /// `height`: `-w_height (h - h*)^2`.
    pub fn height(inp: &RewardInputs) -> f64 {
        let h = inp.state.world_from_base.translation.vector.z;
        -inp.cfg.weights.height * (h - inp.target_height_m).powi(2)
    }

    /// `upright`: `-w_upright (1 - n_z)`.
    pub fn upright(inp: &RewardInputs) -> f64 {
        let n_z = (inp.state.world_from_base.rotation * Vector3::z()).z;
        -inp.cfg.weights.upright * (1.0 - n_z)
    }

    /// `ctrl`: `-w_ctrl mean(a^2)`.
    pub fn ctrl(inp: &RewardInputs) -> f64 {
        let n = NUM_JOINTS as f64;
        -inp.cfg.weights.ctrl * (inp.action.iter().map(|a| (*a as f64).powi(2)).sum::<f64>() / n)
    }

    /// `action_rate`: `-w_rate mean((a - a')^2)`.
    pub fn action_rate(inp: &RewardInputs) -> f64 {
        let n = NUM_JOINTS as f64;
        let rate = inp
            .action
            .iter()
            .zip(inp.prev_action)
            .map(|(a, b)| (*a as f64 - *b as f64).powi(2))
            .sum::<f64>()
            / n;
        -inp.cfg.weights.action_rate * rate
    }

    /// `energy`: `-w_energy E`, E the electrical energy drawn over the control period, J.
    pub fn energy(inp: &RewardInputs) -> f64 {
        -inp.cfg.weights.energy * inp.energy_j
    }

    /// Pushes the last three terms every task ends with: `ctrl`, `action_rate`, `energy`.
    pub fn push_effort(inp: &RewardInputs, out: &mut RewardTerms) {
        out.push("ctrl", ctrl(inp));
        out.push("action_rate", action_rate(inp));
        out.push("energy", energy(inp));
    }
}

/// Uniform in `[r0, r1]`, or `r0` when the range is empty (the generator is then not
/// advanced).
pub(crate) fn uniform(rng: &mut dyn RngCore, r: [f64; 2]) -> f64 {
    use rand::Rng;
    if r[0] < r[1] {
        rng.random_range(r[0]..=r[1])
    } else {
        r[0]
    }
}

#[cfg(test)]
pub(crate) mod test_support {
    use nalgebra::{Isometry3, Translation3};

    use super::*;

    /// A tilted, moving state with distinct values everywhere a term reads.
    pub fn state() -> RobotState {
        let mut s = RobotState {
            world_from_base: Isometry3::from_parts(
                Translation3::new(0.1, -0.2, 0.27),
                UnitQuaternion::from_euler_angles(0.1, -0.05, 0.8),
            ),
            base_linvel_in_world_m_per_s: Vector3::new(0.12, -0.03, 0.01),
            base_angvel_in_world_rad_per_s: Vector3::new(0.02, 0.01, 0.15),
            ..RobotState::default()
        };
        s.foot_pos_in_world_m[2] = Vector3::new(0.0, 0.0, 0.045);
        s
    }

    /// Inputs over `state` with distinct actions, energy and contacts.
    pub fn inputs<'a>(
        cfg: &'a TaskConfig,
        task: &'a TaskState,
        state: &'a RobotState,
    ) -> RewardInputs<'a> {
        static ACTION: [f32; NUM_JOINTS] = [0.1, -0.2, 0.3, 0.0, 0.5, -0.6, 0.7, 0.05, -0.9];
        static PREV: [f32; NUM_JOINTS] = [0.0, 0.1, 0.3, -0.2, 0.5, 0.0, 0.6, 0.05, -0.8];
        static CONTACT: [bool; NUM_LEGS] = [true, false, true];
        RewardInputs {
            cfg,
            task,
            state,
            action: &ACTION,
            prev_action: &PREV,
            energy_j: 1.7,
            foot_contact: &CONTACT,
            terminated: false,
            target_height_m: 0.31,
            foot_radius_m: 0.02,
        }
    }

    /// The first pair of terms whose values do not match `expected` (name -> value), or
    /// `Ok` when every term is there with its value.
    pub fn check(terms: &RewardTerms, expected: &[(&str, f64)]) -> std::result::Result<(), String> {
        if terms.names().len() != expected.len() {
            return Err(format!("terms {:?}, expected {expected:?}", terms.names()));
        }
        for (name, want) in expected {
            let got = terms.get(name).ok_or_else(|| format!("no term {name}"))?;
            if (got as f64 - want).abs() > 1e-6 * want.abs().max(1e-3) {
                return Err(format!("{name} = {got}, its formula gives {want}"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::*;
    use super::*;

    #[test]
    fn registry_names_round_trip_through_serde_and_from_name() {
        for kind in TaskKind::ALL {
            assert_eq!(TaskKind::from_name(kind.name()), Some(*kind));
            let toml = toml::to_string(&TaskConfig {
                kind: *kind,
                ..Default::default()
            })
            .unwrap();
            assert!(
                toml.contains(&format!("kind = \"{}\"", kind.name())),
                "{toml}"
            );
        }
        assert_eq!(TaskKind::from_name("fly"), None);
    }

    #[test]
    fn common_terms_follow_their_formulas() {
        let cfg = TaskConfig::default();
        let task = TaskState::default();
        let s = state();
        let inp = inputs(&cfg, &task, &s);
        let w = &cfg.weights;
        let n_z = (s.world_from_base.rotation * Vector3::z()).z;
        assert_eq!(terms::alive(&inp), w.alive);
        assert_eq!(
            terms::alive(&RewardInputs {
                terminated: true,
                ..inputs(&cfg, &task, &s)
            }),
            0.0
        );
        assert!((terms::height(&inp) - -w.height * (0.27f64 - 0.31).powi(2)).abs() < 1e-12);
        assert!((terms::upright(&inp) - -w.upright * (1.0 - n_z)).abs() < 1e-12);
        assert!(terms::upright(&inp) < 0.0);
        let a2: f64 = inp.action.iter().map(|a| (*a as f64).powi(2)).sum();
        assert!((terms::ctrl(&inp) - -w.ctrl * a2 / 9.0).abs() < 1e-12);
        // Entries 0, 1, 3, 5, 6 and 8 changed: by 0.1, 0.3, 0.2, 0.6, 0.1 and 0.1.
        let d2 = 0.01 + 0.09 + 0.04 + 0.36 + 0.01 + 0.01;
        assert!((terms::action_rate(&inp) - -w.action_rate * d2 / 9.0).abs() < 1e-6);
        assert!((terms::energy(&inp) - -w.energy * 1.7).abs() < 1e-12);
    }

    #[test]
    fn swapped_terms_fail_the_formula_check() {
        // The check the task tests use must catch two terms whose values were swapped.
        let cfg = TaskConfig::default();
        let task = TaskState::default();
        let s = state();
        let inp = inputs(&cfg, &task, &s);
        let expected = [
            ("alive", terms::alive(&inp)),
            ("height", terms::height(&inp)),
            ("upright", terms::upright(&inp)),
            ("ctrl", terms::ctrl(&inp)),
            ("action_rate", terms::action_rate(&inp)),
            ("energy", terms::energy(&inp)),
        ];
        let mut right = RewardTerms::new();
        let mut swapped = RewardTerms::new();
        for (name, v) in expected {
            right.push(name, v);
        }
        for (i, (name, _)) in expected.iter().enumerate() {
            let j = match i {
                1 => 2,
                2 => 1,
                i => i,
            };
            swapped.push(name, expected[j].1);
        }
        check(&right, &expected).unwrap();
        let e = check(&swapped, &expected).unwrap_err();
        assert!(e.contains("height") || e.contains("upright"), "{e}");
    }

    #[test]
    fn the_reward_is_the_f32_sum_in_push_order() {
        let mut t = RewardTerms::new();
        t.push("a", 1e8);
        t.push("b", 1.0);
        t.push("c", -1e8);
        // In f32, (1e8 + 1) - 1e8 = 0: the order is part of the contract.
        assert_eq!(t.total(), 0.0);
        assert_eq!(t.names(), ["a", "b", "c"]);
        assert_eq!(t.get("b"), Some(1.0));
    }

    #[test]
    fn reported_names_are_the_pushed_names() {
        for kind in TaskKind::ALL {
            let names = kind.reward_terms();
            assert_eq!(names[0], "alive");
            assert_eq!(&names[names.len() - 3..], ["ctrl", "action_rate", "energy"]);
            let mut uniq = names.to_vec();
            uniq.sort();
            uniq.dedup();
            assert_eq!(uniq.len(), names.len(), "{kind:?}: {names:?}");
        }
    }
}
