//! # tripod-runtime
//!
//! A policy on the robot. The flow: `python -m tripod_gym train` (SB3) writes a run,
//! `export` writes `policy.onnx`; `tripod-policies` loads it and checks its contract; this
//! crate runs it at its control period against a [`tripod_driver::RobotBus`] (Protocol 2.0
//! servos and the sensor hub: the robot, or the hardware-in-the-loop robot on a
//! pseudo-terminal); `tripod-driver` speaks to the wires.
//!
//! Every cycle, on absolute deadlines: read (one sync read of the servos, one read of the
//! hub), the leg-odometry estimate (the env's [`tripod_env::odometry::LegOdometry`] on the
//! readings, reset when Run starts), the observation (through
//! [`tripod_env::observation::build_observation`], as in simulation), the policy, the action map (the policy's own [`tripod_env::ActionMap`]),
//! safety (clamp to the joint limits, limit the rate, then the checks of
//! [`safety::Monitor`]), write (one sync write). The states: Disarmed, Verify, Hold, Ramp,
//! Run, SafeStop ([`safety::State`]); any fault latches SafeStop with torque off.
//! [`sim2real`] compares a run's log with the simulation started from the same state.

pub mod error;
pub mod log;
pub mod runner;
pub mod safety;
pub mod sim2real;

pub use error::{Error, Result};
pub use runner::{deploy, DeployOptions, RunReport, TimingStats};
pub use safety::{Device, State, StopReason};
pub use sim2real::{sim2real, BlockComparison, Sim2RealReport};
