//! # tripod-driver
//!
//! The tripod's hardware driver: what sits between the runtime (`tripod-runtime`, which runs
//! a policy on the robot) and the wires.
//!
//! - [`protocol`]: Dynamixel Protocol 2.0 packets (CRC-16, byte stuffing, a resynchronising
//!   decoder);
//! - [`table`]: the X-series control table and the sensor hub's (addresses, units, scaling);
//! - [`bus`]: the [`RobotBus`] trait the runtime drives, and [`Protocol2Bus`], its
//!   implementation over any byte [`bus::Transport`] (a serial port: a USB adapter on the
//!   robot, a pseudo-terminal in tests); replies are matched by ID under a deadline, so one
//!   silent servo fails only itself;
//! - [`clock`]: waiting for a deadline (the runtime's loop, the HIL robot's replies);
//! - [`robot`]: the robot description (`robot.toml`): servo IDs, zero offsets, directions,
//!   limits, the bus, the safety thresholds;
//! - [`hil`]: the hardware-in-the-loop robot: the simulation, in real time, answering as the
//!   nine servos and the sensor hub on a pseudo-terminal, with fault injection.

pub mod bus;
pub mod clock;
pub mod error;
pub mod hil;
pub mod protocol;
pub mod robot;
pub mod table;

pub use bus::{BusReadings, DeviceInfo, Protocol2Bus, RobotBus};
pub use error::{Error, Result};
pub use robot::RobotDescription;
