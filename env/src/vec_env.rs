//! N independent tripods stepped in parallel (rayon) into contiguous buffers.
//!
//! Autoreset follows gymnasium 1.x (`gymnasium.vector.AutoresetMode`):
//! - **next-step** (default): an env whose episode ended is reset by the *next* `step`, which
//!   ignores its action and returns the reset observation with reward 0, terminated = truncated
//!   = false.
//! - **same-step**: an env whose episode ends is reset within the same `step`; `observations`
//!   holds the reset observation, `final_observations` the terminal one, `has_final` marks it.
//! - **disabled**: the caller resets ended envs with [`VecEnv::reset_masked`]; stepping one
//!   before that is an [`Error::NeedsReset`].
//!
//! Determinism: each env owns its generator (seeded `seed + index` or from an explicit list)
//! and its world, and nothing is shared during a step, so results are bit-identical for any
//! thread count.

use rayon::prelude::*;

use crate::config::EnvConfig;
use crate::env::{checked_action, RngState, StepOutcome, TripodEnv, INFO_DIM};
use crate::error::{Error, Result};
use crate::robot::NUM_JOINTS;

/// Autoreset behaviour, as gymnasium defines it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AutoresetMode {
    /// Reset on the step after the episode end (gymnasium's default).
    #[default]
    NextStep,
    /// Reset in the same step; the terminal observation goes to `final_observations`.
    SameStep,
    /// Never reset automatically.
    Disabled,
}

#[derive(Default)]
struct Slot {
    outcome: StepOutcome,
    has_final: bool,
    was_reset: bool,
    error: Option<Error>,
}

/// Output buffers of the batch, reused across steps (no allocation in the step path).
#[derive(Debug, Default, Clone)]
pub struct VecBuffers {
    /// `num_envs x obs_dim`, row-major.
    pub observations: Vec<f32>,
    /// `num_envs`.
    pub rewards: Vec<f32>,
    /// `num_envs`.
    pub terminated: Vec<bool>,
    /// `num_envs`.
    pub truncated: Vec<bool>,
    /// `num_envs`: the episode ended by a physics fault.
    pub physics_fault: Vec<bool>,
    /// `num_envs x num_reward_terms`.
    pub reward_terms: Vec<f32>,
    /// `num_envs x obs_dim`: terminal observations (same-step mode), valid where `has_final`.
    pub final_observations: Vec<f32>,
    /// `num_envs`: `final_observations` row is valid.
    pub has_final: Vec<bool>,
    /// `num_envs`: the last `step` started a new episode in this env (next-step mode: the row
    /// is the reset, its action was ignored; same-step mode: equals `has_final`).
    pub reset_in_step: Vec<bool>,
    /// `num_envs x INFO_DIM` diagnostics ([`crate::env::INFO_FIELDS`]).
    pub info: Vec<f64>,
    /// `num_envs x INFO_DIM` diagnostics of the terminal step (same-step mode).
    pub final_info: Vec<f64>,
}

impl VecBuffers {
    /// Buffers for `num_envs` envs of `obs_dim` observations and `num_terms` reward terms,
    /// all zero.
    pub fn zeroed(num_envs: usize, obs_dim: usize, num_terms: usize) -> Self {
        Self {
            observations: vec![0.0; num_envs * obs_dim],
            rewards: vec![0.0; num_envs],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            physics_fault: vec![false; num_envs],
            reward_terms: vec![0.0; num_envs * num_terms],
            final_observations: vec![0.0; num_envs * obs_dim],
            has_final: vec![false; num_envs],
            reset_in_step: vec![false; num_envs],
            info: vec![0.0; num_envs * INFO_DIM],
            final_info: vec![0.0; num_envs * INFO_DIM],
        }
    }
}

enum Executor {
    Global,
    Pool(rayon::ThreadPool),
}

impl Executor {
    fn new(num_threads: Option<usize>) -> Result<Self> {
        Ok(match num_threads {
            Some(0) => return Err(Error::invalid("num_threads", 0, "must be >= 1")),
            None => Executor::Global,
            Some(n) => Executor::Pool(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .map_err(|e| Error::ThreadPool {
                        num_threads: n,
                        message: e.to_string(),
                    })?,
            ),
        })
    }

    /// Runs `f` so that the parallel iterators inside it use this executor's threads.
    fn run<F: FnOnce() + Send>(&self, f: F) {
        match self {
            Executor::Pool(pool) => pool.install(f),
            Executor::Global => f(),
        }
    }
}

/// Seeds for a reset.
#[derive(Clone, Copy, Debug)]
pub enum Seeds<'a> {
    /// Continue each env's generator.
    Continue,
    /// Env `i` gets `seed + i`.
    Base(u64),
    /// Env `i` gets `seeds[i]`.
    List(&'a [u64]),
}

/// The vectorised environment.
pub struct VecEnv {
    envs: Vec<TripodEnv>,
    executor: Executor,
    mode: AutoresetMode,
    obs_dim: usize,
    num_terms: usize,
    /// Envs whose episode ended at the previous step (next-step mode).
    pending_reset: Vec<bool>,
    slots: Vec<Slot>,
    buffers: VecBuffers,
}

impl VecEnv {
    /// `num_envs` copies of `cfg`. `num_threads`: `None` uses rayon's global pool (all cores),
    /// `Some(n)` builds a dedicated pool of `n` threads (`Some(1)`: one worker, no parallelism).
    pub fn new(
        cfg: EnvConfig,
        num_envs: usize,
        num_threads: Option<usize>,
        mode: AutoresetMode,
    ) -> Result<Self> {
        if num_envs == 0 {
            return Err(Error::invalid("num_envs", 0, "must be >= 1"));
        }
        let executor = Executor::new(num_threads)?;
        let envs = (0..num_envs)
            .map(|_| TripodEnv::new(cfg.clone()))
            .collect::<Result<Vec<_>>>()?;
        let obs_dim = envs[0].observation_dim();
        let num_terms = envs[0].reward_terms().len();
        let buffers = VecBuffers::zeroed(num_envs, obs_dim, num_terms);
        Ok(Self {
            envs,
            executor,
            mode,
            obs_dim,
            num_terms,
            pending_reset: vec![false; num_envs],
            slots: (0..num_envs).map(|_| Slot::default()).collect(),
            buffers,
        })
    }

    /// Replaces the worker pool (same meaning of `num_threads` as in [`VecEnv::new`]). Results
    /// do not depend on it. After `fork()`, the child inherits no worker threads: a dedicated
    /// pool must be rebuilt there before the next step (the Python bridge does it).
    pub fn set_num_threads(&mut self, num_threads: Option<usize>) -> Result<()> {
        self.executor = Executor::new(num_threads)?;
        Ok(())
    }

    /// Number of envs.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Observation length of one env.
    pub fn observation_dim(&self) -> usize {
        self.obs_dim
    }

    /// Reward term names.
    pub fn reward_terms(&self) -> &'static [&'static str] {
        self.envs[0].reward_terms()
    }

    /// The autoreset mode.
    pub fn autoreset_mode(&self) -> AutoresetMode {
        self.mode
    }

    /// The output buffers of the last `reset`/`step`.
    pub fn buffers(&self) -> &VecBuffers {
        &self.buffers
    }

    /// Env `i` (for its state, readings, layout, config).
    pub fn env(&self, i: usize) -> &TripodEnv {
        &self.envs[i]
    }

    /// Resets every env. See [`VecEnv::reset_masked`].
    pub fn reset(&mut self, seeds: Seeds) -> Result<()> {
        self.reset_masked(None, seeds)
    }

    /// Resets the envs where `mask` is true (all when `None`); the others keep their state and
    /// their rows of the buffers. Seeds apply by env index.
    pub fn reset_masked(&mut self, mask: Option<&[bool]>, seeds: Seeds) -> Result<()> {
        let n = self.envs.len();
        if let Some(m) = mask {
            if m.len() != n {
                return Err(Error::BufferSize {
                    name: "reset_mask",
                    expected: n,
                    actual: m.len(),
                });
            }
        }
        if let Seeds::List(s) = seeds {
            if s.len() != n {
                return Err(Error::BufferSize {
                    name: "seeds",
                    expected: n,
                    actual: s.len(),
                });
            }
        }
        let d = self.obs_dim;
        let b = &mut self.buffers;
        let envs = &mut self.envs;
        let slots = &mut self.slots;
        self.executor.run(|| {
            envs.par_iter_mut()
                .zip(b.observations.par_chunks_mut(d))
                .zip(b.info.par_chunks_mut(INFO_DIM))
                .zip(slots.par_iter_mut())
                .enumerate()
                .for_each(|(i, (((env, obs), info), slot))| {
                    slot.error = None;
                    if mask.is_some_and(|m| !m[i]) {
                        return;
                    }
                    let seed = match seeds {
                        Seeds::Continue => None,
                        Seeds::Base(s) => Some(s.wrapping_add(i as u64)),
                        Seeds::List(s) => Some(s[i]),
                    };
                    if let Err(e) = env.reset(seed, obs) {
                        slot.error = Some(e);
                    }
                    info.copy_from_slice(env.info());
                });
        });
        for i in 0..n {
            if let Some(e) = self.slots[i].error.take() {
                return Err(e);
            }
            if mask.is_none_or(|m| m[i]) {
                self.clear_step_outputs(i);
            }
        }
        Ok(())
    }

    /// Resets env `i` with its generator set to `state` (a recorded episode's
    /// [`TripodEnv::episode_rng_state`]): the episode then replays bit for bit.
    pub fn reset_env_with_rng_state(&mut self, i: usize, state: RngState) -> Result<()> {
        let n = self.envs.len();
        if i >= n {
            return Err(Error::invalid("env_index", i, "is not below num_envs"));
        }
        let d = self.obs_dim;
        let b = &mut self.buffers;
        self.envs[i].reset_with_rng_state(state, &mut b.observations[i * d..(i + 1) * d])?;
        b.info[i * INFO_DIM..(i + 1) * INFO_DIM].copy_from_slice(self.envs[i].info());
        self.clear_step_outputs(i);
        Ok(())
    }

    /// After env `i` was reset: no pending autoreset, and its step outputs (reward, terms,
    /// flags) read as those of a fresh episode.
    fn clear_step_outputs(&mut self, i: usize) {
        self.pending_reset[i] = false;
        let b = &mut self.buffers;
        b.rewards[i] = 0.0;
        b.terminated[i] = false;
        b.truncated[i] = false;
        b.physics_fault[i] = false;
        b.has_final[i] = false;
        b.reset_in_step[i] = false;
        b.reward_terms[i * self.num_terms..(i + 1) * self.num_terms].fill(0.0);
    }

    /// Steps every env with `actions` (`num_envs x 9`, row-major). All actions are checked
    /// before any env moves: on error, nothing has changed.
    pub fn step(&mut self, actions: &[f32]) -> Result<()> {
        let n = self.envs.len();
        if actions.len() != n * NUM_JOINTS {
            return Err(Error::BufferSize {
                name: "actions",
                expected: n * NUM_JOINTS,
                actual: actions.len(),
            });
        }
        let bounds = self.envs[0].config().action_bounds;
        for i in 0..n {
            // Next-step autoreset ignores the action of an env being reset.
            if self.pending_reset[i] {
                continue;
            }
            checked_action(&actions[i * NUM_JOINTS..(i + 1) * NUM_JOINTS], bounds, i)?;
            if !self.envs[i].episode_running() {
                return Err(Error::NeedsReset { env_index: i });
            }
        }
        let (d, t, mode) = (self.obs_dim, self.num_terms, self.mode);
        let b = &mut self.buffers;
        let envs = &mut self.envs;
        let slots = &mut self.slots;
        let pending = &mut self.pending_reset;
        self.executor.run(|| {
            envs.par_iter_mut()
                .zip(b.observations.par_chunks_mut(d))
                .zip(b.reward_terms.par_chunks_mut(t))
                .zip(b.final_observations.par_chunks_mut(d))
                .zip(b.info.par_chunks_mut(INFO_DIM))
                .zip(b.final_info.par_chunks_mut(INFO_DIM))
                .zip(slots.par_iter_mut())
                .zip(pending.par_iter_mut())
                .zip(actions.par_chunks(NUM_JOINTS))
                .for_each(
                    |(
                        (((((((env, obs), terms), final_obs), info), final_info), slot), pending),
                        action,
                    )| {
                        *slot = Slot::default();
                        if *pending {
                            *pending = false;
                            slot.was_reset = true;
                            terms.fill(0.0);
                            if let Err(e) = env.reset(None, obs) {
                                slot.error = Some(e);
                            }
                            info.copy_from_slice(env.info());
                            return;
                        }
                        let action = checked_action(action, bounds, 0)
                            .and_then(|a| env.step_checked(&a, obs, terms));
                        match action {
                            Ok(outcome) => slot.outcome = outcome,
                            Err(e) => {
                                slot.error = Some(e);
                                return;
                            }
                        }
                        info.copy_from_slice(env.info());
                        if slot.outcome.terminated || slot.outcome.truncated {
                            match mode {
                                AutoresetMode::NextStep => *pending = true,
                                AutoresetMode::SameStep => {
                                    final_obs.copy_from_slice(obs);
                                    final_info.copy_from_slice(info);
                                    slot.has_final = true;
                                    slot.was_reset = true;
                                    if let Err(e) = env.reset(None, obs) {
                                        slot.error = Some(e);
                                    }
                                    info.copy_from_slice(env.info());
                                }
                                AutoresetMode::Disabled => {}
                            }
                        }
                    },
                );
        });
        let b = &mut self.buffers;
        for (i, slot) in self.slots.iter_mut().enumerate() {
            if let Some(e) = slot.error.take() {
                return Err(e);
            }
            b.rewards[i] = slot.outcome.reward;
            b.terminated[i] = slot.outcome.terminated;
            b.truncated[i] = slot.outcome.truncated;
            b.physics_fault[i] = slot.outcome.physics_fault;
            b.has_final[i] = slot.has_final;
            b.reset_in_step[i] = slot.was_reset;
        }
        Ok(())
    }
}
