//! One tripod environment: reset, step, observation, reward, episode ends.

use std::collections::VecDeque;
use std::panic::{catch_unwind, AssertUnwindSafe};

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::action::ActionMap;
use crate::config::{ActionBounds, EnvConfig};
use crate::error::{Error, Result};
use crate::motor::{ControlMode, Motor, MotorCommand};
use crate::observation::{build_observation, ObservationLayout};
use crate::odometry::LegOdometry;
use crate::physics::{
    self, Backend, InitialState, JointDrive, PhysicsBackend, RobotState, StateDetail,
};
use crate::randomization::Perturbation;
use crate::robot::{RobotModel, JOINT_NAMES, NUM_JOINTS};
use crate::sensors::{read_sensors, SensorReadings};
use crate::task::{heading_frame_velocity, RewardInputs, RewardTerms, TaskState};

/// Names and units of the per-step diagnostics in [`TripodEnv::info`] (privileged ground
/// truth for logging and evaluation, never part of the observation).
pub const INFO_FIELDS: [(&str, &str); 8] = [
    ("base_x", "m"),
    ("base_y", "m"),
    ("base_height", "m"),
    ("forward_velocity", "m/s"),
    ("lateral_velocity", "m/s"),
    ("yaw_rate", "rad/s"),
    ("tilt", "rad"),
    ("electrical_power", "W"),
];

/// Number of [`INFO_FIELDS`].
pub const INFO_DIM: usize = INFO_FIELDS.len();

/// How a step ended.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepOutcome {
    /// Sum of the reward terms.
    pub reward: f32,
    /// The episode ended in a terminal state (fall, body contact, physics fault).
    pub terminated: bool,
    /// The episode hit the step limit.
    pub truncated: bool,
    /// The simulation blew up (non-finite or implausible state, or an engine panic); implies
    /// `terminated`.
    pub physics_fault: bool,
}

/// Checks an action against the action space and returns it as an array, clipped when the
/// config says so. Runs before any simulation work, so a bad action changes nothing.
pub fn checked_action(
    action: &[f32],
    bounds: ActionBounds,
    env_index: usize,
) -> Result<[f32; NUM_JOINTS]> {
    if action.len() != NUM_JOINTS {
        return Err(Error::BufferSize {
            name: "action",
            expected: NUM_JOINTS,
            actual: action.len(),
        });
    }
    let mut out = [0.0f32; NUM_JOINTS];
    for (entry, (o, a)) in out.iter_mut().zip(action).enumerate() {
        if !a.is_finite() {
            return Err(Error::NonFiniteAction {
                env_index,
                entry,
                joint: JOINT_NAMES[entry],
                value: *a,
            });
        }
        *o = match bounds {
            ActionBounds::Clip => a.clamp(-1.0, 1.0),
            ActionBounds::Error if (-1.0..=1.0).contains(a) => *a,
            ActionBounds::Error => {
                return Err(Error::ActionOutOfRange {
                    env_index,
                    entry,
                    joint: JOINT_NAMES[entry],
                    value: *a,
                    low: -1.0,
                    high: 1.0,
                })
            }
        };
    }
    Ok(out)
}

/// The physical parameters of one episode: the config with the episode's [`Perturbation`]
/// applied (the config itself when randomisation is off).
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeParams {
    /// The config with masses, friction, restitution and backend as sampled.
    pub config: EnvConfig,
    /// Motor torque factor.
    pub motor_strength_scale: f64,
    /// Actuation latency, physics steps.
    pub latency_steps: usize,
    /// Sensor noise factor.
    pub sensor_noise_scale: f64,
}

impl EpisodeParams {
    /// `base` perturbed by `perturbation`.
    pub fn new(base: &EnvConfig, perturbation: Option<Perturbation>) -> Self {
        let mut config = base.clone();
        let Some(p) = perturbation else {
            return Self {
                latency_steps: base.motor.latency_steps,
                config,
                motor_strength_scale: 1.0,
                sensor_noise_scale: 1.0,
            };
        };
        let robot = &mut config.robot;
        for (link, scale) in [
            &mut robot.platform,
            &mut robot.hip,
            &mut robot.thigh,
            &mut robot.shank,
        ]
        .into_iter()
        .zip(p.link_mass_scale)
        {
            *link = link.scaled(scale);
        }
        robot.platform.com_in_link_m[0] += p.platform_com_offset_m[0];
        robot.platform.com_in_link_m[1] += p.platform_com_offset_m[1];
        config.contact.friction_coefficient = p.friction_coefficient;
        config.contact.restitution = p.restitution;
        if p.on_rapier {
            config.sim.backend = Backend::Rapier;
        }
        Self {
            config,
            motor_strength_scale: p.motor_strength_scale,
            latency_steps: p.latency_steps,
            sensor_noise_scale: p.sensor_noise_scale,
        }
    }
}

/// A single tripod environment. See the crate docs for the task, observation and reward.
pub struct TripodEnv {
    base_cfg: EnvConfig,
    layout: ObservationLayout,
    num_reward_terms: usize,
    episode: EpisodeParams,
    model: RobotModel,
    motor: Motor,
    physics: Option<Box<dyn PhysicsBackend>>,
    rng: ChaCha8Rng,
    task: TaskState,
    last_action: [f32; NUM_JOINTS],
    /// The last control step's position targets, rad (the rate limit's reference).
    position_targets_rad: [f64; NUM_JOINTS],
    readings: SensorReadings,
    /// The leg-odometry estimator on the nominal robot (what the robot runtime knows), for
    /// the tasks that observe it.
    odometry: Option<LegOdometry>,
    commands: VecDeque<[MotorCommand; NUM_JOINTS]>,
    elapsed_steps: usize,
    episode_running: bool,
    next_push_secs: f64,
    target_height_m: f64,
    obs: Vec<f32>,
    info: [f64; INFO_DIM],
    episode_rng: RngState,
    joint_effort_nm: [f64; NUM_JOINTS],
    /// Per joint, consecutive control steps with its target beyond
    /// `task.max_tracking_error_rad` of its measured angle.
    tracking_over_steps: [usize; NUM_JOINTS],
    /// The action of an external step begun and not yet ended
    /// ([`TripodEnv::begin_external_step`]).
    external_action: Option<[f32; NUM_JOINTS]>,
    /// Simulated time of the last external step's state (of the reset while there is none),
    /// s: when random pushes fall due in co-simulation.
    external_time_secs: f64,
}

/// The full state of an env's random generator (ChaCha8: key, stream, position). Captured at
/// the start of every reset, it makes any episode replayable, also one that continued the
/// generator of the episode before it rather than starting from a seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct RngState {
    /// The 256-bit key.
    pub key: [u8; 32],
    /// The stream number.
    pub stream: u64,
    /// Position in the stream, in 32-bit words.
    pub word_pos: u128,
}

impl RngState {
    fn of(rng: &ChaCha8Rng) -> Self {
        Self {
            key: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos(),
        }
    }

    fn to_rng(self) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::from_seed(self.key);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos);
        rng
    }
}

impl TripodEnv {
    /// Creates an env from a config (validated here). Call [`TripodEnv::reset`] before stepping.
    pub fn new(cfg: EnvConfig) -> Result<Self> {
        cfg.validate()?;
        let layout = ObservationLayout::for_task(cfg.task.kind);
        let model = RobotModel::new(&cfg.robot);
        let episode = EpisodeParams::new(&cfg, None);
        let odometry = cfg.leg_odometry();
        Ok(Self {
            num_reward_terms: cfg.task.kind.reward_terms().len(),
            obs: vec![0.0; layout.dim],
            layout,
            motor: Motor::new(&cfg.motor, 1.0),
            target_height_m: cfg.task.resolved_target_height_m(&model),
            model,
            episode,
            base_cfg: cfg,
            physics: None,
            rng: ChaCha8Rng::seed_from_u64(0),
            task: TaskState::default(),
            last_action: [0.0; NUM_JOINTS],
            position_targets_rad: [0.0; NUM_JOINTS],
            readings: SensorReadings::default(),
            odometry,
            commands: VecDeque::new(),
            elapsed_steps: 0,
            episode_running: false,
            next_push_secs: f64::INFINITY,
            info: [0.0; INFO_DIM],
            episode_rng: RngState::default(),
            joint_effort_nm: [0.0; NUM_JOINTS],
            tracking_over_steps: [0; NUM_JOINTS],
            external_action: None,
            external_time_secs: 0.0,
        })
    }

    /// The config the env was made with.
    pub fn config(&self) -> &EnvConfig {
        &self.base_cfg
    }

    /// The observation layout.
    pub fn observation_layout(&self) -> &ObservationLayout {
        &self.layout
    }

    /// Observation length.
    pub fn observation_dim(&self) -> usize {
        self.layout.dim
    }

    /// Reward term names, in summation order.
    pub fn reward_terms(&self) -> &'static [&'static str] {
        self.base_cfg.task.kind.reward_terms()
    }

    /// Starts an episode. With a seed, the env's generator restarts from it; without, it
    /// continues. Writes the first observation into `obs_out`.
    pub fn reset(&mut self, seed: Option<u64>, obs_out: &mut [f32]) -> Result<()> {
        if obs_out.len() != self.layout.dim {
            return Err(Error::BufferSize {
                name: "observation",
                expected: self.layout.dim,
                actual: obs_out.len(),
            });
        }
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        self.reset_from_rng(obs_out)
    }

    /// Starts an episode with the generator set to `state` (as [`TripodEnv::episode_rng_state`]
    /// reported for a recorded episode): the episode then replays bit for bit under the same
    /// config and actions.
    pub fn reset_with_rng_state(&mut self, state: RngState, obs_out: &mut [f32]) -> Result<()> {
        if obs_out.len() != self.layout.dim {
            return Err(Error::BufferSize {
                name: "observation",
                expected: self.layout.dim,
                actual: obs_out.len(),
            });
        }
        self.rng = state.to_rng();
        self.reset_from_rng(obs_out)
    }

    /// The generator's state at the start of the current episode's reset.
    pub fn episode_rng_state(&self) -> RngState {
        self.episode_rng
    }

    fn reset_from_rng(&mut self, obs_out: &mut [f32]) -> Result<()> {
        self.episode_rng = RngState::of(&self.rng);
        let perturbation = self.base_cfg.randomization.sample(&mut self.rng);
        self.episode = EpisodeParams::new(&self.base_cfg, perturbation);
        let cfg = &self.episode.config;
        self.model = RobotModel::new(&cfg.robot);
        self.motor = Motor::new(&cfg.motor, self.episode.motor_strength_scale);
        self.task = cfg.task.kind.task().sample(&cfg.task, &mut self.rng);
        self.target_height_m = cfg.task.resolved_target_height_m(&self.model);

        let nominal = cfg.robot.nominal_pose_rad;
        let noise = cfg.task.reset_joint_noise_rad;
        let mut q0 = [0.0; NUM_JOINTS];
        for (j, q) in q0.iter_mut().enumerate() {
            let [lo, hi] = cfg.robot.joint_limits.of_joint(j % 3);
            let dq = if noise > 0.0 {
                self.rng.random_range(-noise..=noise)
            } else {
                0.0
            };
            *q = (nominal[j % 3] + dq).clamp(lo, hi);
        }
        let init = InitialState::standing(
            &self.model,
            q0,
            UnitQuaternion::identity(),
            cfg.robot.foot_radius_m,
        );
        self.reset_to(&init)?;
        obs_out.copy_from_slice(&self.obs);
        Ok(())
    }

    /// Starts an episode from an explicit initial state, keeping the episode parameters and
    /// command already sampled (used by [`TripodEnv::reset`] and by validation tests).
    pub fn reset_to(&mut self, init: &InitialState) -> Result<()> {
        let cfg = &self.episode.config;
        let params = cfg.physics_params();
        let built = catch_unwind(AssertUnwindSafe(|| physics::build(&params, init)));
        let mut backend = built.map_err(|_| {
            Error::invalid(
                "robot",
                "(geometry)",
                "the physics engine rejected the model",
            )
        })?;
        let hold: [MotorCommand; NUM_JOINTS] = std::array::from_fn(|j| match cfg.motor.mode {
            ControlMode::Position => MotorCommand::Position(init.joint_pos_rad[j]),
            ControlMode::Voltage => MotorCommand::Voltage(0.0),
            ControlMode::Torque => MotorCommand::Torque(0.0),
        });
        self.commands.clear();
        self.commands
            .extend(std::iter::repeat_n(hold, self.episode.latency_steps + 1));
        // One physics step holding the initial pose, so the first reading already carries the
        // contact forces and leg loads of standing (as the robot's first reading would).
        let s = backend.state();
        let (drive, _) = self.drive(&hold, &s.joint_pos_rad, &s.joint_vel_rad_per_s);
        backend.step(&drive, None);
        self.physics = Some(backend);
        self.last_action = [0.0; NUM_JOINTS];
        // The rate limit starts from the pose the motors hold at reset.
        self.position_targets_rad = init.joint_pos_rad;
        self.joint_effort_nm = [0.0; NUM_JOINTS];
        self.tracking_over_steps = [0; NUM_JOINTS];
        self.elapsed_steps = 0;
        self.episode_running = true;
        let dr = &cfg.randomization;
        self.next_push_secs = if dr.enabled && dr.push_interval_secs > 0.0 {
            dr.push_interval_secs * self.rng.random_range(0.5..1.5)
        } else {
            f64::INFINITY
        };
        let state = self.physics.as_ref().expect("just built").state().clone();
        self.external_action = None;
        self.external_time_secs = state.time_secs;
        if let Some(odometry) = &mut self.odometry {
            odometry.reset();
        }
        self.observe(&state);
        self.update_info(&state, 0.0);
        Ok(())
    }

    /// The joint drives for `commands` in `state`, and the electrical power drawn (W, motoring
    /// only).
    fn drive(
        &self,
        commands: &[MotorCommand; NUM_JOINTS],
        q_rad: &[f64; NUM_JOINTS],
        qd_rad_per_s: &[f64; NUM_JOINTS],
    ) -> (JointDrive, f64) {
        let mut drive = JointDrive::default();
        let mut power = 0.0;
        for (j, command) in commands.iter().enumerate() {
            let d = self.motor.drive(*command, q_rad[j], qd_rad_per_s[j]);
            drive.torque_nm[j] = d.explicit_torque_nm;
            drive.damping_nm_s_per_rad[j] = d.damping_nm_s_per_rad;
            power += (d.voltage_v * d.current_a).max(0.0);
        }
        (drive, power)
    }

    fn observe(&mut self, state: &RobotState) {
        let cfg = &self.episode.config;
        self.readings = read_sensors(
            &cfg.sensors,
            self.episode.sensor_noise_scale,
            state,
            &mut self.rng,
        );
        if let Some(odometry) = &mut self.odometry {
            odometry.update(&self.readings);
        }
        build_observation(
            cfg.task.kind,
            &self.readings,
            cfg.robot.nominal_pose_rad,
            &self.last_action,
            self.odometry.as_ref(),
            &self.task,
            &mut self.obs,
        );
    }

    fn update_info(&mut self, state: &RobotState, power_w: f64) {
        let p = state.world_from_base.translation.vector;
        let v = heading_frame_velocity(state);
        self.info = [
            p.x,
            p.y,
            p.z,
            v.x,
            v.y,
            state.base_angvel_in_world_rad_per_s.z,
            state.tilt_rad(),
            power_w,
        ];
    }

    /// Counts, per joint in position mode, the control steps its (rate-limited) target has
    /// been beyond `task.max_tracking_error_rad` of its encoder reading; whether one has
    /// been for more than `max_tracking_error_steps` (the robot runtime's safety stop).
    fn tracking_stop(&mut self) -> bool {
        let cfg = &self.episode.config;
        let limit = cfg.task.max_tracking_error_rad;
        if limit <= 0.0 || cfg.motor.mode != ControlMode::Position {
            return false;
        }
        let mut stop = false;
        for (j, over) in self.tracking_over_steps.iter_mut().enumerate() {
            let error = (self.position_targets_rad[j] - self.readings.joint_pos_rad[j]).abs();
            *over = if error > limit { *over + 1 } else { 0 };
            stop |= *over > cfg.task.max_tracking_error_steps;
        }
        stop
    }

    /// Advances one control step. `action` is checked first (length, finite, range); on error
    /// nothing has changed. Writes the observation, the reward terms (length
    /// `reward_terms().len()`) and returns the outcome.
    pub fn step(
        &mut self,
        action: &[f32],
        obs_out: &mut [f32],
        reward_terms_out: &mut [f32],
    ) -> Result<StepOutcome> {
        let action = checked_action(action, self.base_cfg.action_bounds, 0)?;
        self.step_checked(&action, obs_out, reward_terms_out)
    }

    /// [`TripodEnv::step`] for an action already checked by [`checked_action`].
    pub fn step_checked(
        &mut self,
        action: &[f32; NUM_JOINTS],
        obs_out: &mut [f32],
        reward_terms_out: &mut [f32],
    ) -> Result<StepOutcome> {
        self.check_step(obs_out, reward_terms_out)?;
        let map = ActionMap::of(&self.episode.config);
        let mut command = map.commands(action);
        map.limit_target_steps(&mut command, &mut self.position_targets_rad);
        Ok(self.advance(&command, action, None, obs_out, reward_terms_out))
    }

    /// Advances one control step with each joint's motor command given directly, as the
    /// hardware-in-the-loop robot does with its servos' goals (`MotorCommand::Torque(0.0)`
    /// for a servo with torque off), plus an optional push of the platform (a momentum
    /// change, N s). The observation's last-action block and the action-rate term see the
    /// action that targets the same positions ([`ActionMap::action_for_targets`]; zero for
    /// joints not in position control).
    pub fn step_motor_commands(
        &mut self,
        commands: &[MotorCommand; NUM_JOINTS],
        push_n_s: Option<[f64; 3]>,
        obs_out: &mut [f32],
        reward_terms_out: &mut [f32],
    ) -> Result<StepOutcome> {
        self.check_step(obs_out, reward_terms_out)?;
        let map = ActionMap::of(&self.episode.config);
        let mut targets = [0.0; NUM_JOINTS];
        let mut position = [false; NUM_JOINTS];
        for (j, c) in commands.iter().enumerate() {
            if let MotorCommand::Position(q) = c {
                targets[j] = *q;
                position[j] = true;
            } else {
                targets[j] = map.nominal_rad(j);
            }
        }
        let mut action = map.action_for_targets(&targets);
        for (j, (a, p)) in action.iter_mut().zip(position).enumerate() {
            if p {
                // (The robot runtime has already limited these goals.)
                self.position_targets_rad[j] = targets[j];
            } else {
                *a = 0.0;
            }
        }
        let push = push_n_s.map(Vector3::from);
        Ok(self.advance(commands, &action, push, obs_out, reward_terms_out))
    }

    /// `Ok` when the output buffers fit and an episode is running (nothing changes on error).
    fn check_step(&self, obs_out: &[f32], reward_terms_out: &[f32]) -> Result<()> {
        if obs_out.len() != self.layout.dim {
            return Err(Error::BufferSize {
                name: "observation",
                expected: self.layout.dim,
                actual: obs_out.len(),
            });
        }
        if reward_terms_out.len() != self.num_reward_terms {
            return Err(Error::BufferSize {
                name: "reward_terms",
                expected: self.num_reward_terms,
                actual: reward_terms_out.len(),
            });
        }
        if !self.episode_running || self.physics.is_none() {
            return Err(Error::NeedsReset { env_index: 0 });
        }
        Ok(())
    }

    /// One control step of `command` (buffers and episode checked by [`Self::check_step`]).
    fn advance(
        &mut self,
        command: &[MotorCommand; NUM_JOINTS],
        action: &[f32; NUM_JOINTS],
        external_push: Option<Vector3<f64>>,
        obs_out: &mut [f32],
        reward_terms_out: &mut [f32],
    ) -> StepOutcome {
        let command = *command;
        let cfg = &self.episode.config;
        let dt = cfg.sim.physics_dt_secs;
        let decimation = cfg.sim.control_decimation;
        let mut push = external_push;
        let mut physics = self.physics.take().expect("checked by the caller");
        if let Some(random) = self.draw_push(physics.state().time_secs) {
            push = Some(push.map_or(random, |p| p + random));
        }
        let mut energy_j = 0.0;
        let mut fault = false;
        let mut last_drive = None;
        for k in 0..decimation {
            self.commands.push_back(command);
            let applied = self
                .commands
                .pop_front()
                .expect("queue holds latency + 1 commands");
            physics.set_state_detail(StateDetail::within_control_step(k, decimation));
            let result = catch_unwind(AssertUnwindSafe(|| {
                let s = physics.state();
                let (drive, power) = self.drive(&applied, &s.joint_pos_rad, &s.joint_vel_rad_per_s);
                physics.step(&drive, if k == 0 { push } else { None });
                (drive, power, physics.state().is_sane())
            }));
            match result {
                Ok((drive, power, sane)) => {
                    energy_j += power * dt;
                    last_drive = Some(drive);
                    if !sane {
                        fault = true;
                        break;
                    }
                }
                Err(_) => {
                    fault = true;
                    break;
                }
            }
        }
        if let Some(drive) = last_drive {
            // The last physics step's motor torques. The damping is implicit: its torque acts
            // on the end-of-step velocity.
            let qd = &physics.state().joint_vel_rad_per_s;
            for (j, effort) in self.joint_effort_nm.iter_mut().enumerate() {
                *effort = drive.torque_nm[j] - drive.damping_nm_s_per_rad[j] * qd[j];
            }
        }
        self.elapsed_steps += 1;
        let prev_action = self.last_action;
        self.last_action = *action;
        let outcome = if fault {
            // The world is unusable: rebuilt at the next reset.
            self.physics = None;
            self.end_in_fault(reward_terms_out)
        } else {
            let state = physics.state().clone();
            self.physics = Some(physics);
            self.score(&state, action, &prev_action, energy_j, reward_terms_out)
        };
        obs_out.copy_from_slice(&self.obs);
        outcome
    }

    /// Ends the episode in a physics fault: no reward, the last good observation kept, the
    /// episode flagged.
    fn end_in_fault(&mut self, reward_terms_out: &mut [f32]) -> StepOutcome {
        reward_terms_out.fill(0.0);
        self.episode_running = false;
        StepOutcome {
            reward: 0.0,
            terminated: true,
            truncated: false,
            physics_fault: true,
        }
    }

    /// The random push due at `time_secs` (a momentum change of the platform, N s), if one
    /// is, and the time of the next.
    fn draw_push(&mut self, time_secs: f64) -> Option<Vector3<f64>> {
        if time_secs < self.next_push_secs {
            return None;
        }
        let cfg = &self.episode.config;
        let dr = &cfg.randomization;
        let angle = self.rng.random_range(0.0..std::f64::consts::TAU);
        let dv = self.rng.random_range(0.0..=dr.push_velocity_m_per_s);
        let mass = cfg.robot.total_mass_kg();
        let random = Vector3::new(angle.cos(), angle.sin(), 0.0) * dv * mass;
        self.next_push_secs += dr.push_interval_secs * self.rng.random_range(0.5..1.5);
        Some(random)
    }

    /// Everything after the physics of a control step that ended in `state`: sensors and
    /// observation, the task's running state, termination, the reward terms (into
    /// `reward_terms_out`) and the info. `energy_j`: electrical energy drawn over the step.
    fn score(
        &mut self,
        state: &RobotState,
        action: &[f32; NUM_JOINTS],
        prev_action: &[f32; NUM_JOINTS],
        energy_j: f64,
        reward_terms_out: &mut [f32],
    ) -> StepOutcome {
        self.observe(state);
        let cfg = &self.episode.config;
        let control_dt = cfg.sim.control_dt_secs();
        let task = cfg.task.kind.task();
        task.advance(
            &cfg.task,
            &mut self.task,
            state,
            &self.readings.foot_contact,
            control_dt,
        );
        let stopped = self.tracking_stop();
        let cfg = &self.episode.config;
        let terminated = task.terminated(&cfg.task, state) || stopped;
        let truncated = !terminated && self.elapsed_steps >= cfg.task.max_episode_steps;
        let inputs = RewardInputs {
            cfg: &cfg.task,
            task: &self.task,
            state,
            action,
            prev_action,
            energy_j,
            foot_contact: &self.readings.foot_contact,
            terminated,
            target_height_m: self.target_height_m,
            foot_radius_m: cfg.robot.foot_radius_m,
        };
        let mut terms = RewardTerms::new();
        task.reward(&inputs, &mut terms);
        debug_assert_eq!(terms.names(), cfg.task.kind.reward_terms());
        reward_terms_out.copy_from_slice(terms.values());
        let reward = terms.total();
        self.update_info(state, energy_j / control_dt);
        self.episode_running = !(terminated || truncated);
        StepOutcome {
            reward,
            terminated,
            truncated,
            physics_fault: false,
        }
    }

    /// Co-simulation, first half: another engine (MuJoCo in `python -m tripod_gym sim2sim`)
    /// simulates this control step. Checks `action` as [`TripodEnv::step`] does and returns
    /// the joints' position targets (rate-limited as in a step), which the engine's servos
    /// track (the episode's actuation latency is the engine's to apply: commands take effect
    /// `latency_steps + 1` physics steps late here), and the random push due now, a momentum
    /// change of the platform's centre of mass (N s) for the engine to apply in the step's
    /// first physics step. Then simulate, and call [`TripodEnv::end_external_step`] with the
    /// resulting state. Position mode only; one step at a time (a reset abandons a begun
    /// one). This env's own backend does not move.
    #[allow(clippy::type_complexity)]
    pub fn begin_external_step(
        &mut self,
        action: &[f32],
    ) -> Result<([f64; NUM_JOINTS], Option<[f64; 3]>)> {
        let action = checked_action(action, self.base_cfg.action_bounds, 0)?;
        if !self.episode_running || self.physics.is_none() {
            return Err(Error::NeedsReset { env_index: 0 });
        }
        if self.external_action.is_some() {
            return Err(Error::invalid(
                "external step",
                "begun twice",
                "end the begun step (end_external_step) or reset first",
            ));
        }
        if self.episode.config.motor.mode != ControlMode::Position {
            return Err(Error::invalid(
                "motor.mode",
                format!("{:?}", self.episode.config.motor.mode),
                "an external engine's servos take position targets: position mode only",
            ));
        }
        let map = ActionMap::of(&self.episode.config);
        let mut command = map.commands(&action);
        map.limit_target_steps(&mut command, &mut self.position_targets_rad);
        self.external_action = Some(action);
        let push = self
            .draw_push(self.external_time_secs)
            .map(|p| [p.x, p.y, p.z]);
        Ok((self.position_targets_rad, push))
    }

    /// Co-simulation: what this episode's motor model (strength randomisation included) does
    /// to each joint tracking position `targets_rad` at angles `q_rad` and velocities
    /// `qd_rad_per_s`, for an external engine to apply in one physics step; and the
    /// electrical power drawn (W, motoring only).
    pub fn external_motor_drive(
        &self,
        targets_rad: &[f64; NUM_JOINTS],
        q_rad: &[f64; NUM_JOINTS],
        qd_rad_per_s: &[f64; NUM_JOINTS],
    ) -> (JointDrive, f64) {
        self.drive(
            &targets_rad.map(MotorCommand::Position),
            q_rad,
            qd_rad_per_s,
        )
    }

    /// Co-simulation, second half: scores the control step an external engine simulated,
    /// ending in `state`, exactly as a step of this env's own backend is scored (sensors,
    /// observation, task, termination, reward terms, info). `energy_j`: the electrical energy
    /// the step drew (from [`TripodEnv::external_motor_drive`]'s power), or None for the
    /// motor model's power at `state` over the control period (when the engine's servos are
    /// not this motor model). A state that is not sane ([`RobotState::is_sane`]) ends the
    /// episode as a physics fault.
    pub fn end_external_step(
        &mut self,
        state: &RobotState,
        energy_j: Option<f64>,
        obs_out: &mut [f32],
        reward_terms_out: &mut [f32],
    ) -> Result<StepOutcome> {
        self.check_step(obs_out, reward_terms_out)?;
        let Some(action) = self.external_action.take() else {
            return Err(Error::invalid(
                "external step",
                "end without begin",
                "call begin_external_step with the action first",
            ));
        };
        self.elapsed_steps += 1;
        self.external_time_secs = state.time_secs;
        let prev_action = self.last_action;
        self.last_action = action;
        let outcome = if !state.is_sane() {
            self.end_in_fault(reward_terms_out)
        } else {
            let energy_j = energy_j.unwrap_or_else(|| {
                let (_, power_w) = self.external_motor_drive(
                    &self.position_targets_rad,
                    &state.joint_pos_rad,
                    &state.joint_vel_rad_per_s,
                );
                power_w * self.episode.config.sim.control_dt_secs()
            });
            self.score(state, &action, &prev_action, energy_j, reward_terms_out)
        };
        obs_out.copy_from_slice(&self.obs);
        Ok(outcome)
    }

    /// Torque each motor applied at its joint in the last physics step, N m ([`JOINT_NAMES`]
    /// order; zero before the first step of an episode).
    pub fn joint_effort_nm(&self) -> &[f64; NUM_JOINTS] {
        &self.joint_effort_nm
    }

    /// Whether an episode is running (false before the first reset and after an episode end).
    pub fn episode_running(&self) -> bool {
        self.episode_running
    }

    /// Control steps since the last reset.
    pub fn elapsed_steps(&self) -> usize {
        self.elapsed_steps
    }

    /// The ground-truth state (None after a physics fault, until the next reset).
    pub fn state(&self) -> Option<&RobotState> {
        self.physics.as_ref().map(|p| p.state())
    }

    /// The latest sensor readings.
    pub fn readings(&self) -> &SensorReadings {
        &self.readings
    }

    /// Diagnostics of the latest step, in [`INFO_FIELDS`] order.
    pub fn info(&self) -> &[f64; INFO_DIM] {
        &self.info
    }

    /// The latest observation.
    pub fn observation(&self) -> &[f32] {
        &self.obs
    }

    /// This episode's task variables (command, lifted leg).
    pub fn task_state(&self) -> &TaskState {
        &self.task
    }

    /// This episode's physical parameters (after domain randomisation).
    pub fn episode_params(&self) -> &EpisodeParams {
        &self.episode
    }

    /// The robot model of this episode.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rapier_episode_runs_on_rapier() {
        let mut cfg = EnvConfig::default();
        cfg.randomization.enabled = true;
        cfg.randomization.rapier_episode_share = 1.0;
        let mut env = TripodEnv::new(cfg.clone()).unwrap();
        let mut obs = vec![0.0; env.observation_dim()];
        env.reset(Some(1), &mut obs).unwrap();
        assert_eq!(env.episode_params().config.sim.backend, Backend::Rapier);
        cfg.randomization.rapier_episode_share = 0.0;
        let mut env = TripodEnv::new(cfg).unwrap();
        env.reset(Some(1), &mut obs).unwrap();
        assert_eq!(env.episode_params().config.sim.backend, Backend::Reduced);
    }

    /// An external engine that reports exactly what this env's backend simulated gets the
    /// same observation, reward terms and episode end: the co-simulation path scores with
    /// the same code.
    #[test]
    fn an_external_step_scores_like_the_env_s_own() {
        // Randomisation on, pushes every ~0.2 s: the push draws keep the generators of
        // both envs in step, or the sensor noise would differ.
        let mut cfg = EnvConfig::default();
        cfg.randomization.enabled = true;
        cfg.randomization.push_interval_secs = 0.2;
        cfg.randomization.push_velocity_m_per_s = 0.1;
        let mut own = TripodEnv::new(cfg.clone()).unwrap();
        let mut ext = TripodEnv::new(cfg).unwrap();
        let dim = own.observation_dim();
        let (mut obs_a, mut obs_b) = (vec![0.0; dim], vec![0.0; dim]);
        let k = own.reward_terms().len();
        let (mut terms_a, mut terms_b) = (vec![0.0; k], vec![0.0; k]);
        own.reset(Some(7), &mut obs_a).unwrap();
        ext.reset(Some(7), &mut obs_b).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut pushes = 0;
        for _ in 0..60 {
            let action: Vec<f32> = (0..NUM_JOINTS)
                .map(|_| rng.random_range(-0.5..0.5))
                .collect();
            let a = own.step(&action, &mut obs_a, &mut terms_a).unwrap();
            let (targets, push) = ext.begin_external_step(&action).unwrap();
            assert_eq!(targets, own.position_targets_rad);
            pushes += usize::from(push.is_some());
            let state = own.state().unwrap().clone();
            let energy = own.info()[INFO_DIM - 1] * own.config().sim.control_dt_secs();
            let b = ext
                .end_external_step(&state, Some(energy), &mut obs_b, &mut terms_b)
                .unwrap();
            assert_eq!(obs_a, obs_b);
            for (x, y) in terms_a.iter().zip(&terms_b) {
                assert!(
                    (x - y).abs() <= 1e-6 * x.abs().max(1.0),
                    "{terms_a:?} {terms_b:?}"
                );
            }
            assert_eq!((a.terminated, a.truncated), (b.terminated, b.truncated));
        }
        assert!(pushes >= 3, "{pushes} pushes in 1.2 s");
        // An end without a begin, a second begin, and a torque-mode env are refused; a reset
        // abandons a begun step.
        assert!(ext
            .end_external_step(own.state().unwrap(), None, &mut obs_b, &mut terms_b)
            .is_err());
        ext.begin_external_step(&[0.0; NUM_JOINTS]).unwrap();
        assert!(ext.begin_external_step(&[0.0; NUM_JOINTS]).is_err());
        ext.reset(Some(1), &mut obs_b).unwrap();
        assert!(ext
            .end_external_step(own.state().unwrap(), None, &mut obs_b, &mut terms_b)
            .is_err());
        let mut torque = EnvConfig::default();
        torque.motor.mode = ControlMode::Torque;
        let mut env = TripodEnv::new(torque).unwrap();
        env.reset(Some(0), &mut obs_a).unwrap();
        assert!(env.begin_external_step(&[0.0; NUM_JOINTS]).is_err());
    }
}
