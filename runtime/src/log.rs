//! Every deployed run is recorded to MCAP in the rollout schema: the Run phase is one episode
//! of a batch of one (observations, actions; rewards, reward terms and the simulator's info
//! fields are NaN: nothing measures them on a robot), and `/robot/cycle` carries every cycle
//! of every state ([`tripod_datasets::schema::RobotCycle`]: safety state, timing, targets,
//! readings, bus errors). `load_episodes`, `tripod info` and Foxglove read it as any
//! recording.

use std::path::Path;

use prost::Message;
use tripod_datasets::schema::{self, RobotCycle};
use tripod_datasets::writer::{ChannelId, SchemaDef};
use tripod_datasets::{RecordSource, Recorder, RecorderOptions, WriteSummary, WriterOptions};
use tripod_env::env::INFO_DIM;
use tripod_env::vec_env::VecBuffers;
use tripod_env::{AutoresetMode, EnvConfig, RngState, Seeds, TripodEnv, NUM_JOINTS};

use crate::error::Result;

/// The run's one-row buffers, as a [`RecordSource`] with nothing simulated.
struct RobotRow<'a> {
    cfg: &'a EnvConfig,
    buffers: &'a VecBuffers,
}

impl RecordSource for RobotRow<'_> {
    fn num_envs(&self) -> usize {
        1
    }
    fn observation_dim(&self) -> usize {
        self.buffers.observations.len()
    }
    fn reward_terms(&self) -> &'static [&'static str] {
        self.cfg.task.kind.reward_terms()
    }
    fn autoreset_mode(&self) -> AutoresetMode {
        AutoresetMode::Disabled
    }
    fn buffers(&self) -> &VecBuffers {
        self.buffers
    }
    fn config(&self) -> &EnvConfig {
        self.cfg
    }
    fn rng_state(&self, _i: usize) -> RngState {
        RngState {
            key: [0; 32],
            stream: 0,
            word_pos: 0,
        }
    }
    fn env(&self, _i: usize) -> Option<&TripodEnv> {
        None
    }
}

/// The MCAP log of a deployed run.
pub struct RunLog {
    cfg: EnvConfig,
    recorder: Recorder,
    buffers: VecBuffers,
    cycle_channel: ChannelId,
    dt_ns: u64,
    episode_open: bool,
}

impl RunLog {
    /// Creates `path` for a run of a policy made for `cfg`; `metadata` goes into the
    /// recording's metadata (robot description, policy, command).
    pub fn create(
        path: &Path,
        cfg: &EnvConfig,
        policy: &str,
        metadata: &[(&str, String)],
    ) -> Result<Self> {
        let obs_dim = tripod_env::observation::ObservationLayout::for_task(cfg.task.kind).dim;
        let terms = cfg.task.kind.reward_terms().len();
        let buffers = VecBuffers::zeroed(1, obs_dim, terms);
        let writer = WriterOptions::new().create(path)?;
        let mut options = RecorderOptions::new()
            .heavy_envs(Vec::new())
            .policy(policy)
            .metadata("source", "robot");
        for (k, v) in metadata {
            options = options.metadata(*k, v.clone());
        }
        let mut recorder = Recorder::new(
            writer,
            &RobotRow {
                cfg,
                buffers: &buffers,
            },
            options,
        )?;
        let cycle_channel = recorder.writer_mut().add_side_channel(
            schema::TOPIC_ROBOT_CYCLE,
            SchemaDef::protobuf(
                schema::schema_name("RobotCycle"),
                schema::robot_descriptor_set(),
            ),
        )?;
        Ok(Self {
            cfg: cfg.clone(),
            recorder,
            buffers,
            cycle_channel,
            dt_ns: (cfg.sim.control_dt_secs() * 1e9).round() as u64,
            episode_open: false,
        })
    }

    /// The Run phase begins with observation `obs`.
    pub fn start(&mut self, obs: &[f32]) -> Result<()> {
        self.buffers.observations.copy_from_slice(obs);
        self.buffers.info.fill(f64::NAN);
        let src = RobotRow {
            cfg: &self.cfg,
            buffers: &self.buffers,
        };
        self.recorder.record_reset(&src, None, Seeds::Continue)?;
        self.episode_open = true;
        Ok(())
    }

    /// One Run cycle: the action sent, the observation after it; `end`: `Some(fault)` on the
    /// run's last cycle (terminated when a fault stopped it, truncated otherwise).
    pub fn step(
        &mut self,
        action: &[f32; NUM_JOINTS],
        obs: &[f32],
        end: Option<bool>,
    ) -> Result<()> {
        if !self.episode_open {
            return Ok(());
        }
        let b = &mut self.buffers;
        b.observations.copy_from_slice(obs);
        b.rewards[0] = f32::NAN;
        b.reward_terms.fill(f32::NAN);
        b.info[..INFO_DIM].fill(f64::NAN);
        b.terminated[0] = end == Some(true);
        b.truncated[0] = end == Some(false);
        b.physics_fault[0] = false;
        let src = RobotRow {
            cfg: &self.cfg,
            buffers: &self.buffers,
        };
        self.recorder.record_step(&src, action)?;
        if end.is_some() {
            self.episode_open = false;
        }
        Ok(())
    }

    /// Whether the Run episode is open (started, not ended).
    pub fn episode_open(&self) -> bool {
        self.episode_open
    }

    /// One cycle of any state.
    pub fn cycle(&mut self, msg: &RobotCycle) -> Result<()> {
        let t = msg.cycle * self.dt_ns;
        self.recorder
            .writer_mut()
            .write(self.cycle_channel, t, msg.encode_to_vec())?;
        Ok(())
    }

    /// Closes the file.
    pub fn finish(self) -> Result<WriteSummary> {
        Ok(self.recorder.finish()?)
    }
}
