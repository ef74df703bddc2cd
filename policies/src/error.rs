//! The crate's one error type.

use std::path::PathBuf;

/// What can go wrong making or running a policy.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A policy spec that names no policy.
    #[error("policy {spec:?}: {reason}")]
    Spec {
        /// The spec as given.
        spec: String,
        /// Why it is not one.
        reason: String,
    },
    /// A policy file that cannot be read or is not a valid tripod-gym ONNX policy (corrupt,
    /// truncated, missing metadata, an unsupported format version).
    #[error("policy file {}: {reason}", path.display())]
    BadFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// A policy whose control contract differs from the env or robot it is asked to drive.
    #[error(
        "the policy does not match the env: {field} is {policy} in the policy and {env} in the env"
    )]
    ContractMismatch {
        /// The contract field that differs (`task`, `control_dt_secs`,
        /// `action_map.position_action_scale_rad`, `observation_layout[6]`, ...).
        field: String,
        /// Its value in the policy file.
        policy: String,
        /// Its value for the env.
        env: String,
    },
    /// A buffer of the wrong length.
    #[error("{name} has length {actual}, expected {expected}")]
    BufferSize {
        /// Which buffer.
        name: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        actual: usize,
    },
    /// The inference engine failed on a model that loaded (not expected for a checked file).
    #[error("inference failed: {0}")]
    Inference(String),
    /// An env config error (a gait's parameters, a config that does not validate).
    #[error(transparent)]
    Env(#[from] tripod_env::Error),
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, Error>;
