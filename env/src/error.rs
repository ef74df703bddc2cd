//! The crate's one error type. Every fallible public function returns [`Result`].

use std::path::PathBuf;

/// Everything that can go wrong in `tripod-env`, with structured fields so callers (the Python
/// bridge above all) can map each case to a specific exception without parsing messages.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A configuration value is outside its allowed range.
    #[error("invalid config: `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// Dotted path of the field, e.g. `robot.platform.mass_kg`.
        field: String,
        /// The offending value, formatted.
        value: String,
        /// What is allowed instead.
        reason: String,
    },
    /// A TOML document could not be parsed into a configuration (syntax error, unknown key,
    /// wrong type). `message` names the key and the line.
    #[error("could not parse config{}: {message}", origin.as_ref().map(|p| format!(" {}", p.display())).unwrap_or_default())]
    ConfigParse {
        /// The file it came from, if any.
        origin: Option<PathBuf>,
        /// The parser's description, naming the offending key.
        message: String,
    },
    /// A file could not be read or written.
    #[error("could not access {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// An action entry is NaN or infinite.
    #[error(
        "action of env {env_index}, entry {entry} (`{joint}`), is {value}: actions must be finite"
    )]
    NonFiniteAction {
        /// Index of the env in the batch (0 for a single env).
        env_index: usize,
        /// Index into the action vector.
        entry: usize,
        /// Joint name of that entry.
        joint: &'static str,
        /// The value received.
        value: f32,
    },
    /// An action entry lies outside the action space `[-1, 1]`.
    #[error("action of env {env_index}, entry {entry} (`{joint}`), is {value}: outside the action space [{low}, {high}]")]
    ActionOutOfRange {
        /// Index of the env in the batch (0 for a single env).
        env_index: usize,
        /// Index into the action vector.
        entry: usize,
        /// Joint name of that entry.
        joint: &'static str,
        /// The value received.
        value: f32,
        /// Lower bound of the action space.
        low: f32,
        /// Upper bound of the action space.
        high: f32,
    },
    /// A caller-provided buffer has the wrong length.
    #[error("`{name}` has length {actual}, expected {expected}")]
    BufferSize {
        /// What the buffer is (`actions`, `seeds`, `reset_mask`, ...).
        name: &'static str,
        /// The length required.
        expected: usize,
        /// The length received.
        actual: usize,
    },
    /// `step` was called on an env whose episode has ended, with autoreset disabled, or before
    /// the first `reset`.
    #[error("env {env_index} has no running episode: call reset first")]
    NeedsReset {
        /// Index of the env in the batch.
        env_index: usize,
    },
    /// The worker thread pool could not be created.
    #[error("could not build a thread pool of {num_threads} threads: {message}")]
    ThreadPool {
        /// Threads requested.
        num_threads: usize,
        /// The reason.
        message: String,
    },
}

/// `Result` with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// Shorthand for [`Error::InvalidConfig`].
    pub fn invalid(
        field: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        Error::InvalidConfig {
            field: field.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}
