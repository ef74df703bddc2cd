//! Re-simulating a recorded episode from its generator state, config and actions, and checking
//! that every number matches bit for bit (the determinism contract).

use std::path::Path;

use tripod_env::env::INFO_DIM;
use tripod_env::{AutoresetMode, EnvConfig, Seeds, VecEnv, NUM_JOINTS};

use crate::error::{Error, Result};
use crate::reader::{Episode, Recording};
use crate::recorder::{Recorder, RecorderOptions};
use crate::schema;
use crate::writer::WriterOptions;

/// Where a replay first differed from the recording.
#[derive(Clone, Debug, PartialEq)]
pub struct Mismatch {
    /// Transition index (0: the reset observation).
    pub step: usize,
    /// Which array.
    pub field: &'static str,
    /// Element within the row.
    pub element: usize,
    /// Recorded value.
    pub recorded: f64,
    /// Replayed value.
    pub replayed: f64,
}

/// The outcome of [`replay_episode`].
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayReport {
    /// The episode.
    pub episode_id: u64,
    /// Transitions replayed.
    pub steps: usize,
    /// The first difference, if any (`None`: bit-identical).
    pub first_mismatch: Option<Mismatch>,
}

impl ReplayReport {
    /// Whether the replay matched bit for bit.
    pub fn matches(&self) -> bool {
        self.first_mismatch.is_none()
    }
}

fn compare<T: Copy + Into<f64> + PartialEq>(
    field: &'static str,
    step: usize,
    recorded: &[T],
    replayed: &[T],
    bits: impl Fn(T) -> u64,
) -> Option<Mismatch> {
    recorded
        .iter()
        .zip(replayed)
        .position(|(a, b)| bits(*a) != bits(*b))
        .map(|element| Mismatch {
            step,
            field,
            element,
            recorded: recorded[element].into(),
            replayed: replayed[element].into(),
        })
}

/// Replays episode `episode_id` of `recording`; with `out`, also records the replay there
/// (heavy channels on) for side-by-side viewing.
pub fn replay_episode(
    recording: &Recording,
    episode_id: u64,
    out: Option<&Path>,
) -> Result<ReplayReport> {
    if recording
        .message_counts
        .contains_key(schema::TOPIC_ROBOT_CYCLE)
    {
        return Err(Error::Invalid {
            name: "recording",
            value: format!("episode {episode_id}"),
            reason: "recorded on a robot (it has /robot/cycle): there is no simulation to re-run; `tripod sim2real` compares it with one".into(),
        });
    }
    let ep: &Episode = recording
        .episodes
        .iter()
        .find(|e| e.episode_id == episode_id)
        .ok_or_else(|| Error::NoSuchEpisode {
            path: "recording".into(),
            episode_id,
            available: recording.episodes.len(),
        })?;
    let cfg = EnvConfig::from_toml_str(&recording.config_toml)?;
    let mut vec = VecEnv::new(cfg, 1, Some(1), AutoresetMode::Disabled)?;
    vec.reset_env_with_rng_state(0, ep.rng_state)?;
    let mut recorder = match out {
        None => None,
        Some(p) => Some(Recorder::new(
            WriterOptions::new().create(p)?,
            &vec,
            RecorderOptions::new()
                .heavy_envs(vec![0])
                .policy(format!("replay of episode {episode_id}")),
        )?),
    };
    if let Some(r) = recorder.as_mut() {
        let seeds = ep.seed.map(|s| [s]);
        let seeds = match &seeds {
            Some(s) => Seeds::List(s),
            None => Seeds::Continue,
        };
        r.record_reset(&vec, None, seeds)?;
    }
    let d = vec.observation_dim();
    let k = vec.reward_terms().len();
    let f32_bits = |x: f32| x.to_bits() as u64;
    let f64_bits = |x: f64| x.to_bits();
    let mut first = compare(
        "observations",
        0,
        &ep.observations[..d],
        &vec.buffers().observations,
        f32_bits,
    )
    .or_else(|| {
        compare(
            "infos",
            0,
            &ep.infos[..INFO_DIM],
            &vec.buffers().info,
            f64_bits,
        )
    });
    let mut steps = 0;
    for t in 0..ep.len() {
        if first.is_some() {
            break;
        }
        let action = &ep.actions[t * NUM_JOINTS..(t + 1) * NUM_JOINTS];
        vec.step(action)?;
        steps += 1;
        if let Some(r) = recorder.as_mut() {
            r.record_step(&vec, action)?;
        }
        let b = vec.buffers();
        let flag = |x: bool| if x { 1.0f32 } else { 0.0 };
        first = compare(
            "observations",
            t + 1,
            &ep.observations[(t + 1) * d..(t + 2) * d],
            &b.observations,
            f32_bits,
        )
        .or_else(|| {
            compare(
                "rewards",
                t + 1,
                &ep.rewards[t..t + 1],
                &b.rewards,
                f32_bits,
            )
        })
        .or_else(|| {
            compare(
                "reward_terms",
                t + 1,
                &ep.reward_terms[t * k..(t + 1) * k],
                &b.reward_terms,
                f32_bits,
            )
        })
        .or_else(|| {
            compare(
                "infos",
                t + 1,
                &ep.infos[(t + 1) * INFO_DIM..(t + 2) * INFO_DIM],
                &b.info,
                f64_bits,
            )
        })
        .or_else(|| {
            compare(
                "flags",
                t + 1,
                &[
                    flag(ep.terminations[t]),
                    // Cut short outside the env: the env itself did not truncate.
                    flag(ep.truncations[t] && !(ep.truncated_outside_env && t + 1 == ep.len())),
                    flag(ep.physics_faults[t]),
                ],
                &[
                    flag(b.terminated[0]),
                    flag(b.truncated[0]),
                    flag(b.physics_fault[0]),
                ],
                f32_bits,
            )
        });
    }
    if let Some(r) = recorder {
        r.finish()?;
    }
    Ok(ReplayReport {
        episode_id,
        steps,
        first_mismatch: first,
    })
}
