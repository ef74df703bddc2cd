//! # tripod-datasets
//!
//! Rollouts of [`tripod_env`] recorded to MCAP files that open in Foxglove as a 3D scene with
//! plots, load in Python as datasets (`tripod_gym.datasets`) and replay bit for bit.
//!
//! - [`writer`]: [`RolloutWriter`], MCAP on its own thread behind a bounded queue, sharding;
//! - [`schema`]: the messages, their embedded protobuf schemas, the channels, the format
//!   version;
//! - [`recorder`]: [`Recorder`], a `VecEnv`'s resets and steps as messages;
//! - [`reader`]: episodes back as arrays, over one file or many shards;
//! - [`replay`]: re-simulation of a recorded episode, compared bit for bit;
//! - [`recover`](mod@recover): what a killed writer left, rebuilt into a complete file;
//!
//! ## Channels (format version 1)
//!
//! | topic | schema | when |
//! |---|---|---|
//! | `/rl/step` | `tripod_gym.VecStep` | every vector step: all envs' RL data as arrays |
//! | `/episodes/start` | `tripod_gym.EpisodeStart` | every reset: seed, generator state, first observation |
//! | `/episodes/end` | `tripod_gym.EpisodeEnd` | every episode end: length, return, outcome |
//! | `/log` | `foxglove.Log` | every episode end, as text |
//! | `/envN/transforms` | `foxglove.FrameTransforms` | heavy envs, every step: `world` to each link |
//! | `/envN/scene` | `foxglove.SceneUpdate` | heavy envs, every reset: the robot's shapes |
//! | `/envN/joint_states` | `tripod_gym.JointStates` | heavy envs, every step |
//! | `/envN/foot_forces` | `tripod_gym.FootForces` | heavy envs, every step |
//!
//! Metadata `tripod_gym.recording` describes the recording ([`RecordingInfo`]);
//! `tripod_gym.config` holds the full env config as TOML; attachment `robot.toml` the robot.
//! Log times are simulated time since the recording started (vector step x control period),
//! so files are reproducible. The `/log` and `/envN/*` channels are side channels
//! ([`RolloutWriter::add_side_channel`]): chunks of their own, which readers of the RL data
//! skip without decompressing.

use std::collections::BTreeMap;
use std::path::Path;

pub mod error;
pub mod live;
pub mod reader;
pub mod recorder;
pub mod recover;
pub mod replay;
pub mod schema;
pub mod writer;

pub use error::{Error, Result};
pub use reader::{
    read_metadata, read_recording, recording_files, Episode, EpisodeReader, Recording,
};
pub use recorder::{EnvRecorder, RecordSource, Recorder, RecorderOptions};
pub use recover::{recover, RecoverReport};
pub use replay::{replay_episode, Mismatch, ReplayReport};
pub use writer::{Compression, RolloutWriter, WriteStats, WriteSummary, WriterOptions};

/// The description of a recording, its `tripod_gym.recording` metadata record.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingInfo {
    /// [`schema::FORMAT_VERSION`] of the writer.
    pub format_version: u32,
    /// tripod-gym version of the writer.
    pub tripod_gym_version: String,
    /// Task (`stand`, `walk`, `liftleg`).
    pub task: String,
    /// Envs in the vector.
    pub num_envs: usize,
    /// Observation length.
    pub observation_dim: usize,
    /// Action length.
    pub action_dim: usize,
    /// Reward term names, in summation order.
    pub reward_terms: Vec<String>,
    /// Info field names.
    pub info_fields: Vec<String>,
    /// Control period, s.
    pub control_dt_secs: f64,
    /// Autoreset mode of the vector.
    pub autoreset_mode: String,
    /// The policy's identity.
    pub policy: String,
    /// Envs with the heavy channels.
    pub heavy_envs: Vec<usize>,
}

fn join<T: ToString>(v: &[T]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

impl RecordingInfo {
    /// As metadata entries (all values are strings; lists are comma-separated).
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("format_version".into(), self.format_version.to_string()),
            ("tripod_gym_version".into(), self.tripod_gym_version.clone()),
            ("task".into(), self.task.clone()),
            ("num_envs".into(), self.num_envs.to_string()),
            ("observation_dim".into(), self.observation_dim.to_string()),
            ("action_dim".into(), self.action_dim.to_string()),
            ("reward_terms".into(), join(&self.reward_terms)),
            ("info_fields".into(), join(&self.info_fields)),
            ("control_dt_secs".into(), self.control_dt_secs.to_string()),
            ("autoreset_mode".into(), self.autoreset_mode.clone()),
            ("policy".into(), self.policy.clone()),
            ("heavy_envs".into(), join(&self.heavy_envs)),
        ])
    }

    /// From metadata entries; refuses other format versions.
    pub fn from_metadata(path: &Path, m: &BTreeMap<String, String>) -> Result<Self> {
        let get = |k: &str| {
            m.get(k)
                .cloned()
                .ok_or_else(|| Error::format(path, format!("recording metadata lacks `{k}`")))
        };
        let version = get("format_version")?;
        if version != schema::FORMAT_VERSION.to_string() {
            return Err(Error::Version {
                path: path.to_path_buf(),
                found: version,
                supported: schema::FORMAT_VERSION,
            });
        }
        let num = |k: &str| -> Result<usize> {
            get(k)?.parse().map_err(|_| {
                Error::format(path, format!("recording metadata `{k}` is not a number"))
            })
        };
        let list = |k: &str| -> Result<Vec<String>> {
            Ok(get(k)?
                .split(',')
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .collect())
        };
        Ok(Self {
            format_version: schema::FORMAT_VERSION,
            tripod_gym_version: get("tripod_gym_version")?,
            task: get("task")?,
            num_envs: num("num_envs")?,
            observation_dim: num("observation_dim")?,
            action_dim: num("action_dim")?,
            reward_terms: list("reward_terms")?,
            info_fields: list("info_fields")?,
            control_dt_secs: get("control_dt_secs")?.parse().map_err(|_| {
                Error::format(path, "recording metadata `control_dt_secs` is not a number")
            })?,
            autoreset_mode: get("autoreset_mode")?,
            policy: get("policy")?,
            heavy_envs: list("heavy_envs")?
                .iter()
                .map(|s| s.parse().map_err(|_| Error::format(path, "bad heavy_envs")))
                .collect::<Result<_>>()?,
        })
    }
}
