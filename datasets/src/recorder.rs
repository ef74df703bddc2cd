//! [`Recorder`]: turns a [`VecEnv`]'s resets and steps into MCAP messages.
//!
//! Call [`Recorder::record_reset`] after every `VecEnv::reset`/`reset_masked` and
//! [`Recorder::record_step`] after every `VecEnv::step`, with the same arguments. The recorder
//! reads everything else (observations, rewards, terms, flags, link poses) from the env.
//! [`EnvRecorder`] does the same for one [`TripodEnv`] (a gymnasium `Env`): its recordings
//! are those of a batch of one without autoreset, so every reader and replay takes them.

use std::collections::BTreeMap;

use foxglove::messages::{
    Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms, Log, Pose,
    Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};
use nalgebra::Isometry3;
use prost::Message;
use tripod_env::env::INFO_DIM;
use tripod_env::robot::{LINK_NAMES, NUM_LEGS};
use tripod_env::vec_env::VecBuffers;
use tripod_env::{AutoresetMode, Seeds, StepOutcome, TripodEnv, VecEnv, JOINT_NAMES, NUM_JOINTS};

use crate::error::{Error, Result};
use crate::schema::{self, bools_to_bytes, to_bytes, EpisodeEnd, EpisodeStart, VecStep};
use crate::writer::{ChannelId, RolloutWriter, SchemaDef, WriteStats, WriteSummary};

/// What the recorder writes besides the RL data.
#[derive(Clone, Debug)]
pub struct RecorderOptions {
    heavy_envs: Vec<usize>,
    policy: String,
    shard_max_episodes: Option<u64>,
    extra_metadata: BTreeMap<String, String>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self {
            heavy_envs: vec![0],
            policy: "unknown".into(),
            shard_max_episodes: None,
            extra_metadata: BTreeMap::new(),
        }
    }
}

impl RecorderOptions {
    /// The defaults: 3D and joint channels for env 0 only, policy `unknown`, no episode-count
    /// sharding.
    pub fn new() -> Self {
        Self::default()
    }

    /// Envs that get the heavy channels (link transforms, scene, joint states, foot forces)
    /// (default: `[0]`; empty: none).
    pub fn heavy_envs(mut self, envs: Vec<usize>) -> Self {
        self.heavy_envs = envs;
        self
    }

    /// The policy's identity (a run folder, `random`, a scripted gait's name) (default:
    /// `unknown`).
    pub fn policy(mut self, policy: impl Into<String>) -> Self {
        self.policy = policy.into();
        self
    }

    /// With a sharded writer: start a new shard after this many completed episodes (default:
    /// no limit).
    pub fn shard_max_episodes(mut self, episodes: Option<u64>) -> Self {
        self.shard_max_episodes = episodes;
        self
    }

    /// Checks the options against a batch of `num_envs` envs (every heavy env exists), as
    /// [`Recorder::new`] does: call it before creating the file to fail without one.
    pub fn check(&self, num_envs: usize) -> Result<()> {
        match self.heavy_envs.iter().find(|&&i| i >= num_envs) {
            Some(&i) => Err(Error::Invalid {
                name: "heavy_envs",
                value: i.to_string(),
                reason: format!("the vector has {num_envs} envs"),
            }),
            None => Ok(()),
        }
    }

    /// One more entry of the recording's metadata record.
    pub fn metadata(mut self, key: impl Into<String>, value: impl Into<String>) -> Self {
        self.extra_metadata.insert(key.into(), value.into());
        self
    }
}

struct Heavy {
    env: usize,
    transforms: ChannelId,
    scene: ChannelId,
    joints: ChannelId,
    feet: ChannelId,
}

/// What a [`Recorder`] reads: a batch of envs and the buffers of its last reset or step.
/// [`VecEnv`] is one; [`EnvRecorder`] presents a single [`TripodEnv`] as a batch of one.
pub trait RecordSource {
    /// Envs in the batch.
    fn num_envs(&self) -> usize;
    /// Observation length.
    fn observation_dim(&self) -> usize;
    /// Reward term names.
    fn reward_terms(&self) -> &'static [&'static str];
    /// How episodes restart.
    fn autoreset_mode(&self) -> AutoresetMode;
    /// The outputs of the last reset or step.
    fn buffers(&self) -> &VecBuffers;
    /// Env `i`.
    fn env(&self, i: usize) -> &TripodEnv;
}

impl RecordSource for VecEnv {
    fn num_envs(&self) -> usize {
        VecEnv::num_envs(self)
    }
    fn observation_dim(&self) -> usize {
        VecEnv::observation_dim(self)
    }
    fn reward_terms(&self) -> &'static [&'static str] {
        VecEnv::reward_terms(self)
    }
    fn autoreset_mode(&self) -> AutoresetMode {
        VecEnv::autoreset_mode(self)
    }
    fn buffers(&self) -> &VecBuffers {
        VecEnv::buffers(self)
    }
    fn env(&self, i: usize) -> &TripodEnv {
        VecEnv::env(self, i)
    }
}

/// One env and its one-row buffers, as a [`RecordSource`].
struct Single<'a> {
    env: &'a TripodEnv,
    buffers: &'a VecBuffers,
}

impl RecordSource for Single<'_> {
    fn num_envs(&self) -> usize {
        1
    }
    fn observation_dim(&self) -> usize {
        self.env.observation_dim()
    }
    fn reward_terms(&self) -> &'static [&'static str] {
        self.env.reward_terms()
    }
    fn autoreset_mode(&self) -> AutoresetMode {
        AutoresetMode::Disabled
    }
    fn buffers(&self) -> &VecBuffers {
        self.buffers
    }
    fn env(&self, _i: usize) -> &TripodEnv {
        self.env
    }
}

/// `Ok` when a slice called `name` holds `expected` values.
fn check_len(name: &'static str, len: usize, expected: usize) -> Result<()> {
    if len == expected {
        return Ok(());
    }
    Err(Error::Invalid {
        name,
        value: len.to_string(),
        reason: format!("expected {expected} values"),
    })
}

/// Records one [`TripodEnv`] stepped by its caller (a gymnasium `Env`: no autoreset, the
/// caller resets). Call [`EnvRecorder::record_reset`] after every `reset` and
/// [`EnvRecorder::record_step`] after every `step` with what they returned; the file is that
/// of a batch of one (env index 0, autoreset disabled).
pub struct EnvRecorder {
    recorder: Recorder,
    buffers: VecBuffers,
}

impl EnvRecorder {
    /// Registers the channels and writes the metadata, as [`Recorder::new`].
    pub fn new(writer: RolloutWriter, env: &TripodEnv, options: RecorderOptions) -> Result<Self> {
        let buffers = VecBuffers::zeroed(1, env.observation_dim(), env.reward_terms().len());
        let recorder = Recorder::new(
            writer,
            &Single {
                env,
                buffers: &buffers,
            },
            options,
        )?;
        Ok(Self { recorder, buffers })
    }

    /// Records `env.reset(seed, obs)`, just made; an episode still running is dropped.
    pub fn record_reset(&mut self, env: &TripodEnv, seed: Option<u64>, obs: &[f32]) -> Result<()> {
        self.fill(env, obs)?;
        self.buffers.reward_terms.fill(0.0);
        let seeds = match seed {
            Some(s) => Seeds::Base(s),
            None => Seeds::Continue,
        };
        let src = Single {
            env,
            buffers: &self.buffers,
        };
        self.recorder.record_reset(&src, None, seeds)
    }

    /// Records `env.step(action, obs, terms)`, just made, which returned `outcome`.
    pub fn record_step(
        &mut self,
        env: &TripodEnv,
        action: &[f32],
        obs: &[f32],
        outcome: &StepOutcome,
        terms: &[f32],
    ) -> Result<()> {
        self.fill(env, obs)?;
        check_len("reward terms", terms.len(), self.buffers.reward_terms.len())?;
        let b = &mut self.buffers;
        b.reward_terms.copy_from_slice(terms);
        b.rewards[0] = outcome.reward;
        b.terminated[0] = outcome.terminated;
        b.truncated[0] = outcome.truncated;
        b.physics_fault[0] = outcome.physics_fault;
        let src = Single {
            env,
            buffers: &self.buffers,
        };
        self.recorder.record_step(&src, action)
    }

    fn fill(&mut self, env: &TripodEnv, obs: &[f32]) -> Result<()> {
        check_len("observation", obs.len(), self.buffers.observations.len())?;
        self.buffers.observations.copy_from_slice(obs);
        self.buffers.info.copy_from_slice(env.info());
        Ok(())
    }

    /// The recorder (its counters).
    pub fn recorder(&self) -> &Recorder {
        &self.recorder
    }

    /// Finishes the files, as [`Recorder::finish`].
    pub fn finish(self) -> Result<WriteSummary> {
        self.recorder.finish()
    }
}

/// Records a [`VecEnv`]'s rollouts (see the module docs).
pub struct Recorder {
    writer: RolloutWriter,
    options: RecorderOptions,
    step_channel: ChannelId,
    start_channel: ChannelId,
    end_channel: ChannelId,
    log_channel: ChannelId,
    heavy: Vec<Heavy>,
    num_envs: usize,
    obs_dim: usize,
    num_terms: usize,
    dt_ns: u64,
    step: u64,
    next_episode_id: u64,
    episode_ids: Vec<u64>,
    /// An episode is in progress (started and not ended) in this env.
    running: Vec<bool>,
    lengths: Vec<u32>,
    returns: Vec<f64>,
    episodes_completed: u64,
    episodes_in_shard: u64,
}

impl Recorder {
    /// Registers the channels and writes the metadata (the recording's description, the full
    /// config as TOML) and the robot config attachment.
    pub fn new(
        mut writer: RolloutWriter,
        vec: &impl RecordSource,
        options: RecorderOptions,
    ) -> Result<Self> {
        let n = vec.num_envs();
        options.check(n)?;
        let set = schema::file_descriptor_set();
        let ours = |m: &str| SchemaDef::protobuf(schema::schema_name(m), set);
        let step_channel = writer.add_channel(schema::TOPIC_STEP, ours("VecStep"))?;
        let start_channel =
            writer.add_channel(schema::TOPIC_EPISODE_START, ours("EpisodeStart"))?;
        let end_channel = writer.add_channel(schema::TOPIC_EPISODE_END, ours("EpisodeEnd"))?;
        let log_channel =
            writer.add_side_channel(schema::TOPIC_LOG, SchemaDef::foxglove::<Log>())?;
        let mut heavy = Vec::new();
        for &env in &options.heavy_envs {
            heavy.push(Heavy {
                env,
                transforms: writer.add_side_channel(
                    &schema::topic_transforms(env),
                    SchemaDef::foxglove::<FrameTransforms>(),
                )?,
                scene: writer.add_side_channel(
                    &schema::topic_scene(env),
                    SchemaDef::foxglove::<SceneUpdate>(),
                )?,
                joints: writer
                    .add_side_channel(&schema::topic_joint_states(env), ours("JointStates"))?,
                feet: writer
                    .add_side_channel(&schema::topic_foot_forces(env), ours("FootForces"))?,
            });
        }
        let env0 = vec.env(0);
        let cfg = env0.config();
        let info = crate::RecordingInfo {
            format_version: schema::FORMAT_VERSION,
            tripod_gym_version: env!("CARGO_PKG_VERSION").to_string(),
            task: cfg.task.kind.name().to_string(),
            num_envs: n,
            observation_dim: vec.observation_dim(),
            action_dim: NUM_JOINTS,
            reward_terms: vec.reward_terms().iter().map(|s| s.to_string()).collect(),
            info_fields: tripod_env::INFO_FIELDS
                .iter()
                .map(|(s, _)| s.to_string())
                .collect(),
            control_dt_secs: cfg.sim.control_dt_secs(),
            autoreset_mode: format!("{:?}", vec.autoreset_mode()),
            policy: options.policy.clone(),
            heavy_envs: options.heavy_envs.clone(),
        };
        let mut entries = info.to_metadata();
        for (k, v) in &options.extra_metadata {
            entries.insert(k.clone(), v.clone());
        }
        writer.write_metadata(schema::METADATA_RECORDING, entries)?;
        let toml = cfg.to_toml_string();
        writer.write_metadata(
            schema::METADATA_CONFIG,
            BTreeMap::from([("toml".to_string(), toml)]),
        )?;
        let robot = toml::to_string(&cfg.robot).map_err(|e| Error::Invalid {
            name: "robot config",
            value: "RobotConfig".into(),
            reason: e.to_string(),
        })?;
        writer.attach(
            schema::ATTACHMENT_ROBOT,
            "application/toml",
            robot.into_bytes(),
        )?;
        let dt_ns = (cfg.sim.control_dt_secs() * 1e9).round() as u64;
        Ok(Self {
            writer,
            options,
            step_channel,
            start_channel,
            end_channel,
            log_channel,
            heavy,
            num_envs: n,
            obs_dim: vec.observation_dim(),
            num_terms: vec.reward_terms().len(),
            dt_ns,
            step: 0,
            next_episode_id: 0,
            episode_ids: vec![0; n],
            running: vec![false; n],
            lengths: vec![0; n],
            returns: vec![0.0; n],
            episodes_completed: 0,
            episodes_in_shard: 0,
        })
    }

    fn check_envs(&self, vec: &impl RecordSource) -> Result<()> {
        if vec.num_envs() != self.num_envs || vec.observation_dim() != self.obs_dim {
            return Err(Error::Invalid {
                name: "vec env",
                value: format!("{} envs x {} obs", vec.num_envs(), vec.observation_dim()),
                reason: format!(
                    "the recorder was made for {} envs x {} obs",
                    self.num_envs, self.obs_dim
                ),
            });
        }
        Ok(())
    }

    fn log_time(&self) -> u64 {
        self.step * self.dt_ns
    }

    /// Records a reset of the envs in `mask` (all when `None`) with `seeds`, as just given to
    /// `VecEnv::reset_masked`. An episode still running in a reset env is dropped from the
    /// dataset (it has no end).
    pub fn record_reset(
        &mut self,
        vec: &impl RecordSource,
        mask: Option<&[bool]>,
        seeds: Seeds,
    ) -> Result<()> {
        self.check_envs(vec)?;
        for i in 0..self.num_envs {
            if mask.is_some_and(|m| !m.get(i).copied().unwrap_or(false)) {
                continue;
            }
            let seed = match seeds {
                Seeds::Continue => None,
                Seeds::Base(s) => Some(s.wrapping_add(i as u64)),
                Seeds::List(s) => s.get(i).copied(),
            };
            let obs = &vec.buffers().observations[i * self.obs_dim..(i + 1) * self.obs_dim];
            let info = &vec.buffers().info[i * INFO_DIM..(i + 1) * INFO_DIM];
            self.start_episode(vec.env(i), i, seed, obs, info)?;
        }
        Ok(())
    }

    fn start_episode(
        &mut self,
        env: &TripodEnv,
        i: usize,
        seed: Option<u64>,
        obs: &[f32],
        info: &[f64],
    ) -> Result<()> {
        let id = self.next_episode_id;
        self.next_episode_id += 1;
        self.episode_ids[i] = id;
        self.running[i] = true;
        self.lengths[i] = 0;
        self.returns[i] = 0.0;
        let rng = env.episode_rng_state();
        let msg = EpisodeStart {
            episode_id: id,
            env_index: i as u32,
            step: self.step,
            has_seed: seed.is_some(),
            seed: seed.unwrap_or(0),
            rng_key: rng.key.to_vec(),
            rng_stream: rng.stream,
            rng_word_pos_lo: rng.word_pos as u64,
            rng_word_pos_hi: (rng.word_pos >> 64) as u64,
            observation: to_bytes(obs),
            info: to_bytes(info),
        };
        let t = self.log_time();
        self.writer
            .write(self.start_channel, t, msg.encode_to_vec())?;
        if let Some(h) = self.heavy.iter().position(|h| h.env == i) {
            let scene = scene_of(env, i, t);
            self.writer
                .write(self.heavy[h].scene, t, scene.encode_to_vec())?;
            self.write_heavy(env, h, t)?;
        }
        Ok(())
    }

    /// Records the step `VecEnv::step(actions)` just made.
    pub fn record_step(&mut self, vec: &impl RecordSource, actions: &[f32]) -> Result<()> {
        self.check_envs(vec)?;
        let (n, d, k) = (self.num_envs, self.obs_dim, self.num_terms);
        check_len("actions", actions.len(), n * NUM_JOINTS)?;
        self.step += 1;
        let t = self.log_time();
        let b = vec.buffers();
        let same_step = b.has_final.iter().any(|&h| h);
        // Rows that are transitions: the env had a running episode and was not merely reset
        // (next-step autoreset) in this step.
        let transition: Vec<bool> = (0..n)
            .map(|i| self.running[i] && (b.has_final[i] || !b.reset_in_step[i]))
            .collect();
        let observations = if same_step {
            let mut o = b.observations.clone();
            for i in (0..n).filter(|&i| b.has_final[i]) {
                o[i * d..(i + 1) * d].copy_from_slice(&b.final_observations[i * d..(i + 1) * d]);
            }
            to_bytes(&o)
        } else {
            to_bytes(&b.observations)
        };
        let infos = if same_step {
            let mut o = b.info.clone();
            for i in (0..n).filter(|&i| b.has_final[i]) {
                o[i * INFO_DIM..(i + 1) * INFO_DIM]
                    .copy_from_slice(&b.final_info[i * INFO_DIM..(i + 1) * INFO_DIM]);
            }
            to_bytes(&o)
        } else {
            to_bytes(&b.info)
        };
        let msg = VecStep {
            step: self.step,
            num_envs: n as u32,
            observation_dim: d as u32,
            action_dim: NUM_JOINTS as u32,
            num_reward_terms: k as u32,
            info_dim: INFO_DIM as u32,
            episode_ids: to_bytes(&self.episode_ids),
            transition: bools_to_bytes(&transition),
            actions: to_bytes(actions),
            observations,
            rewards: to_bytes(&b.rewards),
            reward_terms: to_bytes(&b.reward_terms),
            terminated: bools_to_bytes(&b.terminated),
            truncated: bools_to_bytes(&b.truncated),
            physics_fault: bools_to_bytes(&b.physics_fault),
            infos,
        };
        self.writer
            .write(self.step_channel, t, msg.encode_to_vec())?;

        for (i, &is_transition) in transition.iter().enumerate() {
            if is_transition {
                self.lengths[i] += 1;
                self.returns[i] += b.rewards[i] as f64;
                if b.terminated[i] || b.truncated[i] {
                    self.end_episode(i, b.terminated[i], b.truncated[i], b.physics_fault[i])?;
                }
            }
        }
        for h in 0..self.heavy.len() {
            let i = self.heavy[h].env;
            if transition[i] && !b.reset_in_step[i] {
                self.write_heavy(vec.env(i), h, t)?;
            }
        }
        // Resets within this step: next-step rows, and same-step ends (already closed above).
        for i in 0..n {
            if b.reset_in_step[i] {
                let obs = &b.observations[i * d..(i + 1) * d];
                let info = &b.info[i * INFO_DIM..(i + 1) * INFO_DIM];
                self.start_episode(vec.env(i), i, None, obs, info)?;
            }
        }
        if self
            .options
            .shard_max_episodes
            .is_some_and(|m| self.episodes_in_shard >= m)
        {
            self.writer.rotate()?;
            self.episodes_in_shard = 0;
        }
        Ok(())
    }

    fn end_episode(
        &mut self,
        i: usize,
        terminated: bool,
        truncated: bool,
        fault: bool,
    ) -> Result<()> {
        self.running[i] = false;
        let msg = EpisodeEnd {
            episode_id: self.episode_ids[i],
            env_index: i as u32,
            step: self.step,
            length: self.lengths[i],
            episode_return: self.returns[i],
            terminated,
            truncated,
            physics_fault: fault,
        };
        let t = self.log_time();
        self.writer
            .write(self.end_channel, t, msg.encode_to_vec())?;
        let outcome = if fault {
            "physics fault"
        } else if terminated {
            "terminated"
        } else {
            "truncated"
        };
        let log = Log {
            timestamp: Some(timestamp(t)),
            level: if fault { 4 } else { 2 },
            message: format!(
                "env {i} episode {} {outcome} after {} steps, return {:.3}",
                msg.episode_id, msg.length, msg.episode_return
            ),
            name: "tripod_gym.recorder".into(),
            file: String::new(),
            line: 0,
        };
        self.writer
            .write(self.log_channel, t, log.encode_to_vec())?;
        self.episodes_completed += 1;
        self.episodes_in_shard += 1;
        Ok(())
    }

    fn write_heavy(&mut self, env: &TripodEnv, h: usize, t: u64) -> Result<()> {
        let Some(state) = env.state() else {
            return Ok(()); // a physics fault left no state to draw
        };
        let i = self.heavy[h].env;
        let ts = Some(timestamp(t));
        let transforms = FrameTransforms {
            transforms: state
                .world_from_links
                .iter()
                .zip(LINK_NAMES)
                .map(|(pose, name)| FrameTransform {
                    timestamp: ts,
                    parent_frame_id: "world".into(),
                    child_frame_id: frame_name(i, name),
                    translation: Some(vec3(pose)),
                    rotation: Some(quat(pose)),
                })
                .collect(),
        };
        let effort = env.joint_effort_nm();
        let joints = schema::JointStates {
            time_secs: state.time_secs,
            name: JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
            position: state.joint_pos_rad.to_vec(),
            velocity: state.joint_vel_rad_per_s.to_vec(),
            effort: effort.to_vec(),
        };
        let feet = schema::FootForces {
            time_secs: state.time_secs,
            normal_force_n: state.foot_normal_force_n.to_vec(),
            leg_load_n: state.leg_load_n.to_vec(),
            contact: env.readings().foot_contact.to_vec(),
        };
        let hv = &self.heavy[h];
        let (ct, cj, cf) = (hv.transforms, hv.joints, hv.feet);
        self.writer.write(ct, t, transforms.encode_to_vec())?;
        self.writer.write(cj, t, joints.encode_to_vec())?;
        self.writer.write(cf, t, feet.encode_to_vec())?;
        Ok(())
    }

    /// Episodes ended so far.
    pub fn episodes_completed(&self) -> u64 {
        self.episodes_completed
    }

    /// Vector steps recorded so far.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// The writer's counters.
    pub fn stats(&self) -> WriteStats {
        self.writer.stats()
    }

    /// Finishes the files (episodes still running are left without an end and are not part of
    /// the dataset).
    pub fn finish(self) -> Result<WriteSummary> {
        self.writer.finish()
    }
}

fn timestamp(t_ns: u64) -> Timestamp {
    Timestamp::new((t_ns / 1_000_000_000) as u32, (t_ns % 1_000_000_000) as u32)
}

fn frame_name(env: usize, link: &str) -> String {
    format!("env{env}/{link}")
}

fn vec3(p: &Isometry3<f64>) -> Vector3 {
    let t = p.translation.vector;
    Vector3 {
        x: t.x,
        y: t.y,
        z: t.z,
    }
}

fn quat(p: &Isometry3<f64>) -> Quaternion {
    let q = p.rotation.quaternion();
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

fn pose_at(x: f64) -> Pose {
    Pose {
        position: Some(Vector3 { x, y: 0.0, z: 0.0 }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}

/// The robot's collision shapes as scene entities locked to the link frames.
fn scene_of(env: &TripodEnv, i: usize, t: u64) -> SceneUpdate {
    let r = &env.episode_params().config.robot;
    let color = |r, g, b| Some(Color { r, g, b, a: 1.0 });
    let w = r.link_width_m;
    let mut entities = vec![SceneEntity {
        timestamp: Some(timestamp(t)),
        frame_id: frame_name(i, LINK_NAMES[0]),
        id: format!("env{i}/platform"),
        frame_locked: true,
        cylinders: vec![CylinderPrimitive {
            pose: Some(pose_at(0.0)),
            size: Some(Vector3 {
                x: 2.0 * r.platform_radius_m,
                y: 2.0 * r.platform_radius_m,
                z: r.platform_thickness_m,
            }),
            bottom_scale: 1.0,
            top_scale: 1.0,
            color: color(0.3, 0.5, 0.8),
        }],
        ..Default::default()
    }];
    let lengths = [r.hip_length_m, r.thigh_length_m, r.shank_length_m];
    for leg in 0..NUM_LEGS {
        for (k, len) in lengths.iter().enumerate() {
            let link = LINK_NAMES[1 + 3 * leg + k];
            let mut e = SceneEntity {
                timestamp: Some(timestamp(t)),
                frame_id: frame_name(i, link),
                id: format!("env{i}/{link}"),
                frame_locked: true,
                cubes: vec![CubePrimitive {
                    pose: Some(pose_at(len / 2.0)),
                    size: Some(Vector3 {
                        x: *len,
                        y: w,
                        z: w,
                    }),
                    color: color(0.8, 0.8, 0.8),
                }],
                ..Default::default()
            };
            if k == 2 {
                let d = 2.0 * r.foot_radius_m;
                e.spheres.push(SpherePrimitive {
                    pose: Some(pose_at(*len)),
                    size: Some(Vector3 { x: d, y: d, z: d }),
                    color: color(0.9, 0.3, 0.2),
                });
            }
            entities.push(e);
        }
    }
    SceneUpdate {
        deletions: vec![],
        entities,
    }
}
