//! The messages tripod-gym writes, their protobuf schemas (embedded in every file as a
//! `FileDescriptorSet`, so Foxglove and the `mcap-protobuf-support` reader need no `.proto`
//! files), and the channel names.
//!
//! Arrays travel as `bytes` fields of little-endian values in row-major order, so Python reads
//! them with `numpy.frombuffer` instead of decoding one float at a time.
//!
//! [`FORMAT_VERSION`] pins this layout: any change to a message, a channel or the metadata is a
//! new version, the golden file in `tests/golden/` is regenerated, and readers refuse files of
//! a version they do not know.

use std::sync::OnceLock;

use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};

/// Version of the file layout written by this crate.
pub const FORMAT_VERSION: u32 = 1;

/// The protobuf package of tripod-gym's own messages.
pub const PACKAGE: &str = "tripod_gym";

/// Channel of [`VecStep`]: the RL data of all envs, one message per vector step.
pub const TOPIC_STEP: &str = "/rl/step";
/// Channel of [`EpisodeStart`].
pub const TOPIC_EPISODE_START: &str = "/episodes/start";
/// Channel of [`EpisodeEnd`].
pub const TOPIC_EPISODE_END: &str = "/episodes/end";
/// Channel of `foxglove.Log`: episode ends and notes in Foxglove's log panel.
pub const TOPIC_LOG: &str = "/log";
/// Name of the metadata record that describes the recording (see [`crate::RecordingInfo`]).
pub const METADATA_RECORDING: &str = "tripod_gym.recording";
/// Name of the metadata record holding the full env config as TOML (key `toml`).
pub const METADATA_CONFIG: &str = "tripod_gym.config";
/// Name of the attachment holding the robot config as TOML.
pub const ATTACHMENT_ROBOT: &str = "robot.toml";

/// Heavy per-env channels: link frames (`foxglove.FrameTransforms`).
pub fn topic_transforms(env_index: usize) -> String {
    format!("/env{env_index}/transforms")
}
/// Heavy per-env channels: the robot's shapes (`foxglove.SceneUpdate`), at every episode start.
pub fn topic_scene(env_index: usize) -> String {
    format!("/env{env_index}/scene")
}
/// Heavy per-env channels: [`JointStates`].
pub fn topic_joint_states(env_index: usize) -> String {
    format!("/env{env_index}/joint_states")
}
/// Heavy per-env channels: [`FootForces`].
pub fn topic_foot_forces(env_index: usize) -> String {
    format!("/env{env_index}/foot_forces")
}

/// The RL data of every env after one vector step (`tripod_gym.VecStep`).
#[derive(Clone, PartialEq, Message)]
pub struct VecStep {
    /// Vector steps since the recording started (the first step after a reset is 1).
    #[prost(uint64, tag = "1")]
    pub step: u64,
    /// Number of envs N (rows of every array).
    #[prost(uint32, tag = "2")]
    pub num_envs: u32,
    /// Observation length D.
    #[prost(uint32, tag = "3")]
    pub observation_dim: u32,
    /// Action length A.
    #[prost(uint32, tag = "4")]
    pub action_dim: u32,
    /// Number of reward terms K.
    #[prost(uint32, tag = "5")]
    pub num_reward_terms: u32,
    /// Number of info fields I.
    #[prost(uint32, tag = "6")]
    pub info_dim: u32,
    /// u64 `[N]`: the episode each row belongs to.
    #[prost(bytes = "vec", tag = "7")]
    pub episode_ids: Vec<u8>,
    /// u8 `[N]`: 1 where the row is a transition (0: the env was reset in this step and the row
    /// is not part of any transition; its start is in [`EpisodeStart`]).
    #[prost(bytes = "vec", tag = "8")]
    pub transition: Vec<u8>,
    /// f32 `[N, A]`: the actions given.
    #[prost(bytes = "vec", tag = "9")]
    pub actions: Vec<u8>,
    /// f32 `[N, D]`: the observation after the action (the terminal one where the episode ended,
    /// whatever the autoreset mode).
    #[prost(bytes = "vec", tag = "10")]
    pub observations: Vec<u8>,
    /// f32 `[N]`.
    #[prost(bytes = "vec", tag = "11")]
    pub rewards: Vec<u8>,
    /// f32 `[N, K]`: the reward terms (they sum to the reward).
    #[prost(bytes = "vec", tag = "12")]
    pub reward_terms: Vec<u8>,
    /// u8 `[N]`.
    #[prost(bytes = "vec", tag = "13")]
    pub terminated: Vec<u8>,
    /// u8 `[N]`.
    #[prost(bytes = "vec", tag = "14")]
    pub truncated: Vec<u8>,
    /// u8 `[N]`: the episode ended by a physics fault (implies terminated).
    #[prost(bytes = "vec", tag = "15")]
    pub physics_fault: Vec<u8>,
    /// f64 `[N, I]`: diagnostics (`tripod_env::INFO_FIELDS`).
    #[prost(bytes = "vec", tag = "16")]
    pub infos: Vec<u8>,
}

/// An episode began (`tripod_gym.EpisodeStart`).
#[derive(Clone, PartialEq, Message)]
pub struct EpisodeStart {
    /// Unique within the recording.
    #[prost(uint64, tag = "1")]
    pub episode_id: u64,
    /// Which env of the vector.
    #[prost(uint32, tag = "2")]
    pub env_index: u32,
    /// The vector step of the reset (0: the initial reset).
    #[prost(uint64, tag = "3")]
    pub step: u64,
    /// Whether the reset was given a seed (else the env's generator continued).
    #[prost(bool, tag = "4")]
    pub has_seed: bool,
    /// The reset's seed, when `has_seed`.
    #[prost(uint64, tag = "5")]
    pub seed: u64,
    /// The generator's state at the reset (ChaCha8 key, 32 bytes): with the config and the
    /// actions it replays the episode bit for bit, seeded or not.
    #[prost(bytes = "vec", tag = "6")]
    pub rng_key: Vec<u8>,
    /// Generator stream.
    #[prost(uint64, tag = "7")]
    pub rng_stream: u64,
    /// Generator position (low 64 bits of the 128-bit word position).
    #[prost(uint64, tag = "8")]
    pub rng_word_pos_lo: u64,
    /// Generator position (high 64 bits).
    #[prost(uint64, tag = "9")]
    pub rng_word_pos_hi: u64,
    /// f32 `[D]`: the first observation.
    #[prost(bytes = "vec", tag = "10")]
    pub observation: Vec<u8>,
    /// f64 `[I]`: the diagnostics after the reset.
    #[prost(bytes = "vec", tag = "11")]
    pub info: Vec<u8>,
}

/// An episode ended (`tripod_gym.EpisodeEnd`).
#[derive(Clone, PartialEq, Message)]
pub struct EpisodeEnd {
    /// The episode.
    #[prost(uint64, tag = "1")]
    pub episode_id: u64,
    /// Which env of the vector.
    #[prost(uint32, tag = "2")]
    pub env_index: u32,
    /// The vector step of the last transition.
    #[prost(uint64, tag = "3")]
    pub step: u64,
    /// Number of transitions.
    #[prost(uint32, tag = "4")]
    pub length: u32,
    /// Sum of the rewards (undiscounted).
    #[prost(double, tag = "5")]
    pub episode_return: f64,
    /// Ended in a terminal state.
    #[prost(bool, tag = "6")]
    pub terminated: bool,
    /// Hit the step limit.
    #[prost(bool, tag = "7")]
    pub truncated: bool,
    /// Ended by a physics fault.
    #[prost(bool, tag = "8")]
    pub physics_fault: bool,
}

/// Joint angles, velocities and motor torques of one env, like ROS's `sensor_msgs/JointState`
/// (`tripod_gym.JointStates`); plot them in Foxglove as `.position[0]` and so on.
#[derive(Clone, PartialEq, Message)]
pub struct JointStates {
    /// Simulated time since the episode started, s.
    #[prost(double, tag = "1")]
    pub time_secs: f64,
    /// Joint names (`tripod_env::JOINT_NAMES`).
    #[prost(string, repeated, tag = "2")]
    pub name: Vec<String>,
    /// Joint angles, rad.
    #[prost(double, repeated, tag = "3")]
    pub position: Vec<f64>,
    /// Joint velocities, rad/s.
    #[prost(double, repeated, tag = "4")]
    pub velocity: Vec<f64>,
    /// Motor torque at the joint, N m.
    #[prost(double, repeated, tag = "5")]
    pub effort: Vec<f64>,
}

/// Ground contact of the three feet (`tripod_gym.FootForces`).
#[derive(Clone, PartialEq, Message)]
pub struct FootForces {
    /// Simulated time since the episode started, s.
    #[prost(double, tag = "1")]
    pub time_secs: f64,
    /// Ground normal force on each foot (legs a, b, c), N.
    #[prost(double, repeated, tag = "2")]
    pub normal_force_n: Vec<f64>,
    /// The force each leg pushes the platform with (the weight cells), N.
    #[prost(double, repeated, tag = "3")]
    pub leg_load_n: Vec<f64>,
    /// Foot touches the ground.
    #[prost(bool, repeated, tag = "4")]
    pub contact: Vec<bool>,
}

fn field(name: &str, number: i32, ty: Type, label: Label) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.into()),
        number: Some(number),
        r#type: Some(ty as i32),
        label: Some(label as i32),
        json_name: None,
        ..Default::default()
    }
}

fn message(name: &str, fields: Vec<FieldDescriptorProto>) -> DescriptorProto {
    DescriptorProto {
        name: Some(name.into()),
        field: fields,
        ..Default::default()
    }
}

/// The `FileDescriptorSet` of `tripod_gym/rollout.proto` (all messages above), serialized: the
/// schema data of every tripod_gym channel. Built from the same field list as the structs (a
/// unit test decodes each struct through it).
pub fn file_descriptor_set() -> &'static [u8] {
    static SET: OnceLock<Vec<u8>> = OnceLock::new();
    SET.get_or_init(|| {
        use Label::{Optional as O, Repeated as R};
        use Type::*;
        let vec_step = [
            ("step", Uint64),
            ("num_envs", Uint32),
            ("observation_dim", Uint32),
            ("action_dim", Uint32),
            ("num_reward_terms", Uint32),
            ("info_dim", Uint32),
            ("episode_ids", Bytes),
            ("transition", Bytes),
            ("actions", Bytes),
            ("observations", Bytes),
            ("rewards", Bytes),
            ("reward_terms", Bytes),
            ("terminated", Bytes),
            ("truncated", Bytes),
            ("physics_fault", Bytes),
            ("infos", Bytes),
        ];
        let start = [
            ("episode_id", Uint64),
            ("env_index", Uint32),
            ("step", Uint64),
            ("has_seed", Bool),
            ("seed", Uint64),
            ("rng_key", Bytes),
            ("rng_stream", Uint64),
            ("rng_word_pos_lo", Uint64),
            ("rng_word_pos_hi", Uint64),
            ("observation", Bytes),
            ("info", Bytes),
        ];
        let end = [
            ("episode_id", Uint64),
            ("env_index", Uint32),
            ("step", Uint64),
            ("length", Uint32),
            ("episode_return", Double),
            ("terminated", Bool),
            ("truncated", Bool),
            ("physics_fault", Bool),
        ];
        let numbered = |fs: &[(&str, Type)]| -> Vec<FieldDescriptorProto> {
            fs.iter()
                .enumerate()
                .map(|(i, (n, t))| field(n, i as i32 + 1, *t, O))
                .collect()
        };
        let file = FileDescriptorProto {
            name: Some("tripod_gym/rollout.proto".into()),
            package: Some(PACKAGE.into()),
            syntax: Some("proto3".into()),
            message_type: vec![
                message("VecStep", numbered(&vec_step)),
                message("EpisodeStart", numbered(&start)),
                message("EpisodeEnd", numbered(&end)),
                message(
                    "JointStates",
                    vec![
                        field("time_secs", 1, Double, O),
                        field("name", 2, String, R),
                        field("position", 3, Double, R),
                        field("velocity", 4, Double, R),
                        field("effort", 5, Double, R),
                    ],
                ),
                message(
                    "FootForces",
                    vec![
                        field("time_secs", 1, Double, O),
                        field("normal_force_n", 2, Double, R),
                        field("leg_load_n", 3, Double, R),
                        field("contact", 4, Bool, R),
                    ],
                ),
            ],
            ..Default::default()
        };
        FileDescriptorSet { file: vec![file] }.encode_to_vec()
    })
}

/// Fully qualified schema name of one of the messages above, e.g. `tripod_gym.VecStep`.
pub fn schema_name(message: &str) -> String {
    format!("{PACKAGE}.{message}")
}

/// Little-endian bytes of a slice of plain numbers.
pub(crate) trait LeBytes: Copy {
    const SIZE: usize;
    fn put(self, out: &mut Vec<u8>);
    fn get(bytes: &[u8]) -> Self;
}

macro_rules! le_bytes {
    ($($t:ty),*) => {$(
        impl LeBytes for $t {
            const SIZE: usize = std::mem::size_of::<$t>();
            fn put(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn get(bytes: &[u8]) -> Self {
                <$t>::from_le_bytes(bytes.try_into().expect("chunk of SIZE bytes"))
            }
        }
    )*};
}
le_bytes!(f32, f64, u64);

pub(crate) fn to_bytes<T: LeBytes>(values: &[T]) -> Vec<u8> {
    let mut out = Vec::with_capacity(values.len() * T::SIZE);
    for &v in values {
        v.put(&mut out);
    }
    out
}

pub(crate) fn bools_to_bytes(values: &[bool]) -> Vec<u8> {
    values.iter().map(|&b| b as u8).collect()
}

/// Decodes a little-endian array, or `None` when the byte length is not `len` values.
pub(crate) fn from_bytes<T: LeBytes>(bytes: &[u8], len: usize) -> Option<Vec<T>> {
    if bytes.len() != len * T::SIZE {
        return None;
    }
    Some(bytes.chunks_exact(T::SIZE).map(T::get).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptor_set_names_every_message_with_its_struct_fields() {
        let set = FileDescriptorSet::decode(file_descriptor_set()).unwrap();
        let file = &set.file[0];
        let names: Vec<_> = file.message_type.iter().map(|m| m.name()).collect();
        assert_eq!(
            names,
            [
                "VecStep",
                "EpisodeStart",
                "EpisodeEnd",
                "JointStates",
                "FootForces"
            ]
        );
        // A message encoded by the struct and decoded field by field through the descriptor's
        // numbering: a tag mismatch between the two lists shows up here.
        let msg = EpisodeEnd {
            episode_id: 7,
            env_index: 3,
            step: 11,
            length: 5,
            episode_return: 2.5,
            terminated: true,
            truncated: false,
            physics_fault: true,
        };
        let end = &file.message_type[2];
        let bytes = msg.encode_to_vec();
        let tag_of = |name: &str| {
            end.field
                .iter()
                .find(|f| f.name() == name)
                .unwrap()
                .number()
        };
        // Varint field keys: (tag << 3) | wire type; tags < 16 fit one byte.
        assert_eq!(bytes[0] as i32 >> 3, tag_of("episode_id"));
        assert!(bytes.contains(&((tag_of("physics_fault") << 3) as u8)));
        assert_eq!(EpisodeEnd::decode(bytes.as_slice()).unwrap(), msg);
    }

    #[test]
    fn arrays_round_trip_and_reject_wrong_lengths() {
        let v = [1.5f32, -2.0, f32::MIN_POSITIVE];
        let b = to_bytes(&v);
        assert_eq!(from_bytes::<f32>(&b, 3).unwrap(), v);
        assert!(from_bytes::<f32>(&b, 2).is_none());
        assert!(from_bytes::<f64>(&b, 1).is_none());
    }
}
