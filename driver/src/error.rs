//! The driver's errors.

use std::path::PathBuf;

/// Everything the driver, the robot description and the HIL robot can fail with.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The serial port could not be opened or configured.
    #[error("serial port {path}: {source}")]
    Port {
        /// The port.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Reading or writing the bus failed (the adapter is gone, the pty closed).
    #[error("bus I/O: {0}")]
    Io(#[from] std::io::Error),
    /// A device did not answer before the deadline.
    #[error("device {id}: no reply within {timeout_ms:.1} ms")]
    Timeout {
        /// The device.
        id: u8,
        /// The wait, ms.
        timeout_ms: f64,
    },
    /// A device answered with an error in its status packet.
    #[error("device {id}: {name} (status error {error:#04x}{alert})", name = status_error_name(error & 0x7F), alert = if error & 0x80 != 0 { ", alert: hardware error" } else { "" })]
    Status {
        /// The device.
        id: u8,
        /// The status packet's error byte.
        error: u8,
    },
    /// A reply of the wrong shape (length, ID, instruction).
    #[error("device {id}: {reason}")]
    BadReply {
        /// The device.
        id: u8,
        /// What was wrong.
        reason: String,
    },
    /// An argument the protocol cannot carry.
    #[error("{0}")]
    Invalid(String),
    /// The robot description (robot.toml) is invalid; `field` is its dotted path.
    #[error("robot description: {field}: {reason}")]
    Config {
        /// The offending field, e.g. `joints.leg1_knee.id`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// robot.toml could not be read or parsed.
    #[error("robot description {path}: {reason}")]
    ConfigFile {
        /// The file.
        path: PathBuf,
        /// The parse or read error.
        reason: String,
    },
    /// The env's model or config refused something.
    #[error(transparent)]
    Env(#[from] tripod_env::Error),
}

/// `Result` with the driver's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

/// A name for a status packet's error number (its low 7 bits), for messages.
pub fn status_error_name(number: u8) -> &'static str {
    match number {
        0 => "none",
        1 => "result fail",
        2 => "instruction error",
        3 => "CRC error",
        4 => "data range error",
        5 => "data length error",
        6 => "data limit error",
        7 => "access error",
        _ => "unknown error",
    }
}
