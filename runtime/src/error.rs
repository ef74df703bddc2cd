//! The runtime's errors (a safety stop is not one: it is the [`crate::StopReason`] of a run
//! that ended as it must).

/// What keeps a run from starting or its log from being written.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The driver failed (opening the port, the robot description).
    #[error(transparent)]
    Driver(#[from] tripod_driver::Error),
    /// The env (the simulation sim2real runs) refused something.
    #[error(transparent)]
    Env(#[from] tripod_env::Error),
    /// The policy failed to load or does not fit the robot.
    #[error(transparent)]
    Policy(#[from] tripod_policies::Error),
    /// The run's log could not be written.
    #[error("run log: {0}")]
    Log(#[from] tripod_datasets::Error),
    /// An option is invalid.
    #[error("{0}")]
    Invalid(String),
}

/// `Result` with the runtime's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
