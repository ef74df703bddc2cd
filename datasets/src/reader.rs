//! Reading recordings back: episodes with their arrays, from one file or many shards.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use prost::Message;
use tripod_env::RngState;

use crate::error::{Error, Result};
use crate::schema::{self, from_bytes, EpisodeEnd, EpisodeStart, VecStep};
use crate::RecordingInfo;

/// One complete episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// Id, unique within the recording.
    pub episode_id: u64,
    /// The env of the vector it ran in.
    pub env_index: usize,
    /// The reset's seed, if it had one.
    pub seed: Option<u64>,
    /// The generator's state at the reset (replays the episode with the config and actions).
    pub rng_state: RngState,
    /// f32 `[T + 1, D]`: the first observation, then one per step.
    pub observations: Vec<f32>,
    /// f32 `[T, A]`.
    pub actions: Vec<f32>,
    /// f32 `[T]`.
    pub rewards: Vec<f32>,
    /// f32 `[T, K]`.
    pub reward_terms: Vec<f32>,
    /// `[T]`.
    pub terminations: Vec<bool>,
    /// `[T]`. An episode ended outside the env has its last entry set (as gymnasium's
    /// `TimeLimit` sets it), though the env's own flag was not.
    pub truncations: Vec<bool>,
    /// `[T]`.
    pub physics_faults: Vec<bool>,
    /// f64 `[T + 1, I]`: diagnostics after the reset, then after each step.
    pub infos: Vec<f64>,
    /// The end record.
    pub end: EpisodeEnd,
    /// Ended outside the env (a wrapper's time limit, a reset mid-episode, the recording
    /// stopped or closed), not by the env's termination or step limit.
    pub truncated_outside_env: bool,
}

impl Episode {
    /// Number of transitions T.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether the episode has no transition.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }
}

/// A recording read back.
#[derive(Clone, Debug)]
pub struct Recording {
    /// The recording's description (from the first file).
    pub info: RecordingInfo,
    /// The full env config, TOML.
    pub config_toml: String,
    /// Complete episodes, in the order they ended.
    pub episodes: Vec<Episode>,
    /// Episodes that started but did not end in the files read.
    pub incomplete_episodes: usize,
    /// Messages per channel topic, over all files.
    pub message_counts: BTreeMap<String, u64>,
}

/// The `.mcap` files of `path`: the file itself, or a directory's files in name order.
pub fn recording_files(path: impl AsRef<Path>) -> Result<Vec<PathBuf>> {
    let path = path.as_ref();
    if path.is_dir() {
        let mut files: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| Error::io(path, "listing directory", e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(Error::format(path, "no .mcap files in this directory"));
        }
        Ok(files)
    } else if path.exists() {
        Ok(vec![path.to_path_buf()])
    } else {
        Err(Error::io(
            path,
            "opening",
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or directory"),
        ))
    }
}

/// Checks that `bytes` begin and end as a finished MCAP file, before the MCAP reader follows
/// offsets read from a footer that a cut-short file does not have.
fn check_framing(path: &Path, bytes: &[u8]) -> Result<()> {
    let magic = mcap::MAGIC;
    if !bytes.starts_with(magic) {
        let what = if bytes.is_empty() {
            "it is empty"
        } else {
            "it does not begin with MCAP's magic bytes"
        };
        return Err(Error::Mcap {
            path: path.to_path_buf(),
            message: format!("{what}: not an MCAP file"),
        });
    }
    if bytes.len() < 2 * magic.len() || !bytes.ends_with(magic) {
        return Err(Error::Mcap {
            path: path.to_path_buf(),
            message: format!(
                "it ends without MCAP's footer: the file was cut short (a killed writer, a \
                 partial copy); {}",
                crate::error::recover_hint(path)
            ),
        });
    }
    check_crcs(path, bytes)
}

/// Checks the data-section and summary CRCs of a finished file (the mcap crate checks only
/// chunk CRCs), so that a changed byte anywhere, in metadata or an index too, is an error
/// rather than a silently different value.
fn check_crcs(path: &Path, bytes: &[u8]) -> Result<()> {
    // Footer record: opcode, length, summary_start, summary_offset_start, summary_crc; then
    // the end magic.
    const FOOTER_LEN: usize = 1 + 8 + 8 + 8 + 4;
    // Data End record: opcode, length, data_section_crc.
    const DATA_END_LEN: usize = 1 + 8 + 4;
    let magic = mcap::MAGIC.len();
    let u64_at = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().expect("8 bytes"));
    let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().expect("4 bytes"));
    let damaged = |what: &str| Error::Mcap {
        path: path.to_path_buf(),
        message: format!("{what}; {}", crate::error::recover_hint(path)),
    };
    let Some(footer) = bytes.len().checked_sub(magic + FOOTER_LEN) else {
        return Err(damaged("it is too short for MCAP's footer"));
    };
    if footer < magic || bytes[footer] != 0x02 {
        return Err(damaged("its footer record is damaged"));
    }
    let summary_start = u64_at(footer + 9);
    let data_end = if summary_start == 0 {
        footer
    } else {
        summary_start as usize
    };
    if summary_start as usize > footer || data_end < magic + DATA_END_LEN {
        return Err(damaged("its footer points outside the file"));
    }
    let summary_crc = u32_at(footer + 25);
    if summary_crc != 0 {
        let calculated = crc32fast::hash(&bytes[data_end..footer + 25]);
        if calculated != summary_crc {
            return Err(damaged(&format!(
                "the summary's checksum does not match (saved {summary_crc:08X}, computed \
                 {calculated:08X}), so bytes were changed"
            )));
        }
    }
    let record = data_end - DATA_END_LEN;
    if bytes[record] != 0x0F {
        return Err(damaged("its data end record is missing or damaged"));
    }
    let data_crc = u32_at(record + 9);
    if data_crc != 0 {
        let calculated = crc32fast::hash(&bytes[..record]);
        if calculated != data_crc {
            return Err(damaged(&format!(
                "the data section's checksum does not match (saved {data_crc:08X}, computed \
                 {calculated:08X}), so bytes were changed"
            )));
        }
    }
    Ok(())
}

/// The summary section of a finished file.
fn summary_of(path: &Path, bytes: &[u8]) -> Result<mcap::Summary> {
    check_framing(path, bytes)?;
    mcap::Summary::read(bytes)
        .map_err(|e| Error::damaged(path, &e))?
        .ok_or_else(|| {
            Error::format(
                path,
                format!(
                    "the file has no summary (was the writer killed?); {}",
                    crate::error::recover_hint(path)
                ),
            )
        })
}

/// Reads the description and config of one file (from its metadata records).
pub fn read_info(path: &Path, bytes: &[u8]) -> Result<(RecordingInfo, String)> {
    let summary = summary_of(path, bytes)?;
    let mut info = None;
    let mut config = None;
    for idx in &summary.metadata_indexes {
        if idx.name == schema::METADATA_RECORDING || idx.name == schema::METADATA_CONFIG {
            let m = mcap::read::metadata(bytes, idx).map_err(|e| Error::damaged(path, &e))?;
            if idx.name == schema::METADATA_RECORDING {
                info = Some(RecordingInfo::from_metadata(path, &m.metadata)?);
            } else {
                config = m.metadata.get("toml").cloned();
            }
        }
    }
    let info = info.ok_or_else(|| {
        Error::format(
            path,
            format!(
                "no `{}` metadata record: not a tripod-gym recording",
                schema::METADATA_RECORDING
            ),
        )
    })?;
    let config = config.ok_or_else(|| {
        Error::format(
            path,
            format!("no `{}` metadata record", schema::METADATA_CONFIG),
        )
    })?;
    Ok((info, config))
}

/// Every metadata record of one file: record name -> entries (the file's summary must be
/// there; the error says to run `tripod recover` where it is not).
pub fn read_metadata(path: &Path) -> Result<BTreeMap<String, BTreeMap<String, String>>> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, "reading", e))?;
    let summary = summary_of(path, &bytes)?;
    let mut out = BTreeMap::new();
    for idx in &summary.metadata_indexes {
        let m = mcap::read::metadata(&bytes, idx).map_err(|e| Error::damaged(path, &e))?;
        out.insert(m.name, m.metadata);
    }
    Ok(out)
}

#[derive(Default)]
struct Partial {
    start: Option<EpisodeStart>,
    observations: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    reward_terms: Vec<f32>,
    terminations: Vec<bool>,
    truncations: Vec<bool>,
    physics_faults: Vec<bool>,
    infos: Vec<f64>,
}

/// Reads every complete episode of a recording (a file, or a directory of shards read in name
/// order; episodes may span shards). Checks the format version, the schemas, the chunk CRCs
/// and every array's size. Files of several recordings are an error here (their episodes
/// would not share one [`RecordingInfo`]); [`EpisodeReader`] reads them one after another.
pub fn read_recording(path: impl AsRef<Path>) -> Result<Recording> {
    let path = path.as_ref();
    let mut reader = EpisodeReader::new();
    let mut episodes = Vec::new();
    for file in recording_files(path)? {
        episodes.extend(reader.read_file(&file)?);
        if reader.recordings() > 1 {
            return Err(Error::format(
                &file,
                "this file begins another recording than the files before it in the same \
                 folder (a different layout, or its steps start over): read them one at a \
                 time, or as a list with `tripod_gym.datasets.load_episodes`",
            ));
        }
    }
    let incomplete_episodes = reader.incomplete_episodes();
    let (info, config_toml) = reader.current.expect("at least one file was read");
    Ok(Recording {
        info,
        config_toml,
        episodes,
        incomplete_episodes,
        message_counts: reader.counts,
    })
}

/// Reads recordings file by file (shards in order), keeping the episodes that span files:
/// memory holds one file and the episodes still running. The Python reader
/// (`tripod_gym.datasets.load_episodes`) is this.
///
/// A file whose layout (env count, observation size, reward terms, info fields) differs from
/// the file before it, or whose steps start over, begins another recording: the episodes
/// still open in the previous one are counted as incomplete and dropped.
#[derive(Default)]
pub struct EpisodeReader {
    current: Option<(RecordingInfo, String)>,
    partial: HashMap<u64, Partial>,
    counts: BTreeMap<String, u64>,
    /// The vector step of the last episode or step message read.
    last_step: Option<u64>,
    /// Episodes with transitions left open when a recording ended, and episodes whose start
    /// is missing (a gap in the ids).
    dropped: usize,
    /// The id the next episode start of this recording should have.
    next_id: u64,
    recordings: usize,
}

impl EpisodeReader {
    /// A reader that has read nothing.
    pub fn new() -> Self {
        Self::default()
    }

    /// The description and config of the recording being read (None before a file was read).
    pub fn info(&self) -> Option<&(RecordingInfo, String)> {
        self.current.as_ref()
    }

    /// Recordings begun in the files read so far.
    pub fn recordings(&self) -> usize {
        self.recordings
    }

    /// Episodes that are not whole in the files read so far: begun and not ended, left open
    /// when a recording ended, or begun in a file not read (a shard left out, or one before
    /// the first file: a gap in the episode ids). Episodes read that took no step hold no
    /// transition and are not counted.
    pub fn incomplete_episodes(&self) -> usize {
        self.dropped + self.open_with_steps()
    }

    /// Open episodes that took a step (one that took none holds no transition).
    fn open_with_steps(&self) -> usize {
        self.partial
            .values()
            .filter(|p| !p.rewards.is_empty())
            .count()
    }

    /// The previous recording is over: its open episodes are dropped and counted.
    fn begin_recording(&mut self) {
        self.dropped += self.open_with_steps();
        self.partial.clear();
        self.last_step = None;
        self.next_id = 0;
        self.recordings += 1;
    }

    /// Reads the next file; returns the episodes that ended in it, in the order they ended.
    pub fn read_file(&mut self, file: &Path) -> Result<Vec<Episode>> {
        let file = &file.to_path_buf();
        let bytes = std::fs::read(file).map_err(|e| Error::io(file, "reading", e))?;
        let (info, config) = read_info(file, &bytes)?;
        let shape = |i: &RecordingInfo| {
            (
                i.num_envs,
                i.observation_dim,
                i.action_dim,
                i.reward_terms.clone(),
                i.info_fields.clone(),
            )
        };
        let same_layout = self
            .current
            .as_ref()
            .is_some_and(|(i0, _)| shape(i0) == shape(&info));
        if !same_layout {
            self.begin_recording();
        }
        self.current = Some((info.clone(), config));
        // Whether this file's first step number was compared with the last file's.
        let mut continuity_checked = !same_layout;
        let mut episodes = Vec::new();
        let (n, d, a) = (info.num_envs, info.observation_dim, info.action_dim);
        let (k, ni) = (info.reward_terms.len(), info.info_fields.len());
        let stream = mcap::MessageStream::new_with_options(
            &bytes,
            mcap::read::Options::ValidateChunkCrcs.into(),
        )
        .map_err(|e| Error::damaged(file, &e))?;
        let mut index_on: HashMap<String, u64> = HashMap::new();
        for msg in stream {
            let msg = msg.map_err(|e| Error::damaged(file, &e))?;
            let topic = msg.channel.topic.clone();
            let index = {
                let c = index_on.entry(topic.clone()).or_default();
                *c += 1;
                *c - 1
            };
            *self.counts.entry(topic.clone()).or_insert(0) += 1;
            let schema_name = msg.channel.schema.as_ref().map(|s| s.name.clone());
            let decode_err = |m: String| Error::Decode {
                path: file.clone(),
                topic: topic.clone(),
                index,
                message: m,
            };
            let expect_schema = |want: &str| -> Result<()> {
                let got = schema_name.clone().unwrap_or_default();
                if got != schema::schema_name(want) {
                    return Err(Error::UnknownSchema {
                        path: file.clone(),
                        topic: topic.clone(),
                        schema: got,
                        encoding: msg
                            .channel
                            .schema
                            .as_ref()
                            .map(|s| s.encoding.clone())
                            .unwrap_or_default(),
                    });
                }
                Ok(())
            };
            match topic.as_str() {
                schema::TOPIC_EPISODE_START => {
                    expect_schema("EpisodeStart")?;
                    let s = EpisodeStart::decode(msg.data.as_ref())
                        .map_err(|e| decode_err(e.to_string()))?;
                    self.continuity(&mut continuity_checked, s.step);
                    let obs = from_bytes::<f32>(&s.observation, d)
                        .ok_or_else(|| decode_err(format!("observation is not {d} f32")))?;
                    let inf = from_bytes::<f64>(&s.info, ni)
                        .ok_or_else(|| decode_err(format!("info is not {ni} f64")))?;
                    if s.rng_key.len() != 32 {
                        return Err(decode_err("rng_key is not 32 bytes".into()));
                    }
                    // Ids are given in order from 0: a gap is episodes whose start is in a file
                    // not read (a shard left out, or before the first file).
                    self.dropped += s.episode_id.saturating_sub(self.next_id) as usize;
                    self.next_id = self.next_id.max(s.episode_id + 1);
                    self.partial.insert(
                        s.episode_id,
                        Partial {
                            observations: obs,
                            infos: inf,
                            start: Some(s),
                            ..Default::default()
                        },
                    );
                }
                schema::TOPIC_STEP => {
                    expect_schema("VecStep")?;
                    let s = VecStep::decode(msg.data.as_ref())
                        .map_err(|e| decode_err(e.to_string()))?;
                    self.continuity(&mut continuity_checked, s.step);
                    let dims = (s.num_envs as usize, s.observation_dim as usize);
                    if dims != (n, d) || s.action_dim as usize != a {
                        return Err(decode_err("array sizes differ from the metadata".into()));
                    }
                    let bad = |f: &str| decode_err(format!("{f} has the wrong size"));
                    let ids =
                        from_bytes::<u64>(&s.episode_ids, n).ok_or_else(|| bad("episode_ids"))?;
                    let obs = from_bytes::<f32>(&s.observations, n * d)
                        .ok_or_else(|| bad("observations"))?;
                    let act = from_bytes::<f32>(&s.actions, n * a).ok_or_else(|| bad("actions"))?;
                    let rew = from_bytes::<f32>(&s.rewards, n).ok_or_else(|| bad("rewards"))?;
                    let terms = from_bytes::<f32>(&s.reward_terms, n * k)
                        .ok_or_else(|| bad("reward_terms"))?;
                    let infos = from_bytes::<f64>(&s.infos, n * ni).ok_or_else(|| bad("infos"))?;
                    for (name, f) in [
                        ("transition", &s.transition),
                        ("terminated", &s.terminated),
                        ("truncated", &s.truncated),
                        ("physics_fault", &s.physics_fault),
                    ] {
                        if f.len() != n {
                            return Err(bad(name));
                        }
                    }
                    for i in 0..n {
                        if s.transition[i] == 0 {
                            continue;
                        }
                        // Rows of episodes that started before the files read are skipped.
                        let Some(p) = self.partial.get_mut(&ids[i]) else {
                            continue;
                        };
                        p.observations.extend_from_slice(&obs[i * d..(i + 1) * d]);
                        p.actions.extend_from_slice(&act[i * a..(i + 1) * a]);
                        p.rewards.push(rew[i]);
                        p.reward_terms.extend_from_slice(&terms[i * k..(i + 1) * k]);
                        p.terminations.push(s.terminated[i] != 0);
                        p.truncations.push(s.truncated[i] != 0);
                        p.physics_faults.push(s.physics_fault[i] != 0);
                        p.infos.extend_from_slice(&infos[i * ni..(i + 1) * ni]);
                    }
                }
                schema::TOPIC_EPISODE_END => {
                    expect_schema("EpisodeEnd")?;
                    let e = EpisodeEnd::decode(msg.data.as_ref())
                        .map_err(|e| decode_err(e.to_string()))?;
                    self.continuity(&mut continuity_checked, e.step);
                    // An id not seen yet: its start (and those before it) are in a file not
                    // read.
                    self.dropped += (e.episode_id + 1).saturating_sub(self.next_id) as usize;
                    self.next_id = self.next_id.max(e.episode_id + 1);
                    let Some(mut p) = self.partial.remove(&e.episode_id) else {
                        continue; // its start is in a file not read (counted at the gap)
                    };
                    let s = p.start.take().expect("partials are made from starts");
                    // The recorder ends an episode cut short from outside with a truncated end
                    // whose last step is neither terminated nor truncated.
                    let truncated_outside_env = e.truncated
                        && !e.terminated
                        && p.truncations.last() == Some(&false)
                        && p.terminations.last() == Some(&false);
                    if truncated_outside_env {
                        *p.truncations.last_mut().expect("checked") = true;
                    }
                    if p.rewards.len() != e.length as usize {
                        // Steps in a file not read (a shard left out of a list; the CRCs rule
                        // out damage): the episode is incomplete.
                        self.dropped += 1;
                        continue;
                    }
                    episodes.push(Episode {
                        episode_id: e.episode_id,
                        env_index: s.env_index as usize,
                        seed: s.has_seed.then_some(s.seed),
                        rng_state: RngState {
                            key: s.rng_key.as_slice().try_into().expect("checked at start"),
                            stream: s.rng_stream,
                            word_pos: (s.rng_word_pos_hi as u128) << 64 | s.rng_word_pos_lo as u128,
                        },
                        observations: p.observations,
                        actions: p.actions,
                        rewards: p.rewards,
                        reward_terms: p.reward_terms,
                        terminations: p.terminations,
                        truncations: p.truncations,
                        physics_faults: p.physics_faults,
                        infos: p.infos,
                        end: e,
                        truncated_outside_env,
                    });
                }
                _ => {}
            }
        }
        Ok(episodes)
    }

    /// Steps of one recording never go back: a file whose first step number is below the
    /// last file's begins another recording.
    fn continuity(&mut self, checked: &mut bool, step: u64) {
        if !*checked {
            *checked = true;
            if self.last_step.is_some_and(|last| step < last) {
                self.begin_recording();
            }
        }
        self.last_step = Some(step);
    }
}
