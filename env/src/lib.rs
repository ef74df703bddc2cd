//! # tripod-env
//!
//! A fast, vectorised, bit-deterministic simulation of the ten-link triradially symmetric
//! tripod robot of the NTNU master thesis (2019) for reinforcement learning, on two physics
//! engines (reduced coordinates, rapier3d).
//!
//! - [`robot`]: geometry, mass distribution presets (simple, semi-simple, full) and leg
//!   kinematics (eq. 3.4);
//! - [`motor`]: DC motor + gearbox actuators (position, voltage, ideal torque modes), the
//!   default servo class and the fit to the thesis's table 3.10;
//! - [`physics`]: the narrow backend interface, the reduced-coordinate backend (default) and
//!   the rapier3d backend;
//! - [`sensors`], [`odometry`], [`observation`]: what the robot measures, the velocity it
//!   estimates from that (leg odometry), and what the policy sees (shared by simulation and
//!   robot);
//! - [`task`]: stand, walk and lift-leg tasks, reward terms, episode ends;
//! - [`randomization`]: domain randomisation;
//! - [`env`], [`vec_env`]: one env, and N envs stepped with rayon into contiguous buffers;
//! - [`action`]: the one map from actions to motor commands (env, gaits and robot use it);
//! - [`analysis`]: analytic models used as oracles (and the scripted gaits' inverse
//!   kinematics and kick planning, in `tripod-policies`);
//! - [`model_export`]: the configured robot as URDF or MJCF (Pinocchio, MuJoCo, rviz);
//! - [`validate`]: config-validation helpers that name the field.
//!
//! ```
//! use tripod_env::{EnvConfig, TripodEnv};
//! let mut env = TripodEnv::new(EnvConfig::default()).unwrap();
//! let mut obs = vec![0.0; env.observation_dim()];
//! let mut terms = vec![0.0; env.reward_terms().len()];
//! env.reset(Some(42), &mut obs).unwrap();
//! let out = env.step(&[0.0; 9], &mut obs, &mut terms).unwrap();
//! assert_eq!(out.reward, terms.iter().sum::<f32>());
//! ```

pub mod action;
pub mod analysis;
pub mod config;
pub mod env;
pub mod error;
pub mod model_export;
pub mod motor;
pub mod observation;
pub mod odometry;
pub mod physics;
pub mod randomization;
pub mod robot;
pub mod sensors;
pub mod task;
pub mod validate;
pub mod vec_env;

pub use action::ActionMap;
pub use config::{ActionBounds, EnvConfig};
pub use env::{RngState, StepOutcome, TripodEnv, INFO_FIELDS};
pub use error::{Error, Result};
pub use motor::{ControlMode, MotorConfig, MotorPreset};
pub use physics::{Backend, ContactConfig, RapierConfig, SimConfig};
pub use randomization::RandomizationConfig;
pub use robot::{MassPreset, RobotConfig, RobotModel, JOINT_NAMES, NUM_JOINTS};
pub use sensors::SensorConfig;
pub use task::{TaskConfig, TaskKind};
pub use vec_env::{AutoresetMode, Seeds, VecEnv};
