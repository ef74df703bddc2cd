//! One [`TripodEnv`] recorded as a batch of one env without autoreset ([`EnvRecorder`]).

use super::*;

/// One env and its one-row buffers, as a [`RecordSource`].
pub(super) struct Single<'a> {
    pub(super) env: &'a TripodEnv,
    pub(super) buffers: &'a VecBuffers,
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
    fn config(&self) -> &EnvConfig {
        self.env.config()
    }
    fn rng_state(&self, _i: usize) -> RngState {
        self.env.episode_rng_state()
    }
    fn env(&self, _i: usize) -> Option<&TripodEnv> {
        Some(self.env)
    }
}

/// `Ok` when a slice called `name` holds `expected` values.
pub(super) fn check_len(name: &'static str, len: usize, expected: usize) -> Result<()> {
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
    pub(super) recorder: Recorder,
    pub(super) buffers: VecBuffers,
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

    /// Records `env.reset(seed, obs)`, just made; an episode still running ends, truncated
    /// outside the env (see [`Recorder::record_reset`]).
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

    pub(super) fn fill(&mut self, env: &TripodEnv, obs: &[f32]) -> Result<()> {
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
