//! Shared helpers for the contract tests.

use tripod_env::{Backend, EnvConfig, SensorConfig, TripodEnv};

/// Both physics backends: the physics contracts hold on each.
pub const BACKENDS: [Backend; 2] = [Backend::Reduced, Backend::Rapier];

/// A config with ideal sensors and no reset noise, for validation against analytic models.
pub fn validation_config() -> EnvConfig {
    validation_config_on(Backend::default())
}

/// [`validation_config`] on the given backend.
pub fn validation_config_on(backend: Backend) -> EnvConfig {
    let mut cfg = EnvConfig::default();
    cfg.sim.backend = backend;
    cfg.sensors = SensorConfig::ideal();
    cfg.task.reset_joint_noise_rad = 0.0;
    cfg
}

/// [`validation_config_on`] with every joint locked at the nominal pose (ideal-torque mode at
/// zero torque), sampled every physics step: the robot as one rigid body, for drop, slide and
/// tipping tests.
pub fn rigid_robot_config(backend: Backend) -> EnvConfig {
    let mut cfg = validation_config_on(backend);
    cfg.robot.joint_limits = tripod_env::robot::JointLimits::locked_at(cfg.robot.nominal_pose_rad);
    cfg.motor.mode = tripod_env::ControlMode::Torque;
    cfg.sim.control_decimation = 1;
    cfg.task.max_episode_steps = 100_000;
    cfg
}

/// The config's nominal leg pose on all three legs, in `JOINT_NAMES` order.
pub fn nominal_joint_angles(cfg: &EnvConfig) -> [f64; tripod_env::NUM_JOINTS] {
    std::array::from_fn(|j| cfg.robot.nominal_pose_rad[j % 3])
}

/// FNV-1a over a stream of 64-bit words: a stable hash independent of std's hasher.
#[derive(Clone, Copy, Debug)]
pub struct Fnv(pub u64);

impl Default for Fnv {
    fn default() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv {
    /// Mixes in one word.
    pub fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
    /// Mixes in f32 values bit for bit.
    pub fn f32s(&mut self, xs: &[f32]) {
        xs.iter().for_each(|x| self.word(x.to_bits() as u64));
    }
    /// Mixes in f64 values bit for bit.
    pub fn f64s(&mut self, xs: &[f64]) {
        xs.iter().for_each(|x| self.word(x.to_bits()));
    }
    /// Mixes in flags.
    pub fn bools(&mut self, xs: &[bool]) {
        xs.iter().for_each(|x| self.word(*x as u64));
    }
}

/// Runs `env` with zero actions for `steps` control steps, calling `f` after each.
pub fn run_zero_actions(env: &mut TripodEnv, steps: usize, mut f: impl FnMut(&TripodEnv)) {
    let mut obs = vec![0.0; env.observation_dim()];
    let mut terms = vec![0.0; env.reward_terms().len()];
    for _ in 0..steps {
        let out = env
            .step(&[0.0; 9], &mut obs, &mut terms)
            .expect("valid step");
        f(env);
        if out.terminated || out.truncated {
            break;
        }
    }
}
