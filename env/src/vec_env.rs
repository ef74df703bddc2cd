//! N independent tripods stepped in parallel (rayon) into contiguous buffers.
//!
//! Each worker thread steps the same contiguous run of envs at every call
//! ([`Executor::for_each_pinned`]), so an env's state stays in one core's caches.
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

use std::sync::Mutex;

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

/// The threads that step the batch: the calling thread and `num_threads - 1` pool workers,
/// each on a fixed run of envs ([`Executor::for_each_pinned`]). The caller works too, so a
/// step wakes one thread fewer, and with as many threads as cores none waits for a core
/// while the caller sleeps. (Against a rayon parallel iterator, 1 -> 2 threads went from
/// 1.58-1.64x to 1.67-1.87x holding: README, "Measured".)
enum Executor {
    Inline,
    Pool(rayon::ThreadPool),
}

impl Executor {
    fn new(num_threads: Option<usize>) -> Result<Self> {
        let n = match num_threads {
            Some(0) => return Err(Error::invalid("num_threads", 0, "must be >= 1")),
            Some(n) => n,
            None => std::thread::available_parallelism().map_or(1, |n| n.get()),
        };
        if n == 1 {
            return Ok(Executor::Inline);
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n - 1)
            .build()
            .map(Executor::Pool)
            .map_err(|e| Error::ThreadPool {
                num_threads: n,
                message: e.to_string(),
            })
    }

    fn num_threads(&self) -> usize {
        match self {
            Executor::Inline => 1,
            Executor::Pool(pool) => pool.current_num_threads() + 1,
        }
    }

    /// Calls `f` on every item. The items are split into one contiguous run per thread: the
    /// caller takes run 0 and pool worker `k` run `k + 1`, the same at every call, so an
    /// env's state stays in one core's caches from step to step (work stealing handed each
    /// env to whichever thread came first).
    fn for_each_pinned<T: Send>(&self, items: Vec<T>, f: impl Fn(T) + Sync) {
        let threads = self.num_threads().min(items.len());
        let pool = match self {
            Executor::Pool(pool) if threads > 1 => pool,
            _ => return items.into_iter().for_each(f),
        };
        // Balanced: run lengths differ by at most one.
        let (base, longer) = (items.len() / threads, items.len() % threads);
        let mut rest = items.into_iter();
        let runs: Vec<Mutex<Vec<T>>> = (0..threads)
            .map(|k| Mutex::new(rest.by_ref().take(base + usize::from(k < longer)).collect()))
            .collect();
        let take = |k: usize| match runs.get(k).map(Mutex::lock) {
            Some(Ok(mut run)) => std::mem::take(&mut *run),
            // Poisoned: `f` panicked on another thread, and the scope re-raises that.
            Some(Err(poisoned)) => std::mem::take(&mut *poisoned.into_inner()),
            None => Vec::new(),
        };
        pool.in_place_scope(|scope| {
            scope.spawn_broadcast(|_, ctx| take(ctx.index() + 1).into_iter().for_each(&f));
            take(0).into_iter().for_each(&f);
        });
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
    /// `num_envs` copies of `cfg`, stepped by `num_threads` threads: the calling thread and
    /// a dedicated pool of `num_threads - 1` (`None`: one per core; `Some(1)`: the calling
    /// thread alone).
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
        let rows = envs
            .iter_mut()
            .zip(b.observations.chunks_mut(d))
            .zip(b.info.chunks_mut(INFO_DIM))
            .zip(slots.iter_mut())
            .enumerate()
            .collect();
        self.executor
            .for_each_pinned(rows, |(i, (((env, obs), info), slot))| {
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
        let rows = envs
            .iter_mut()
            .zip(b.observations.chunks_mut(d))
            .zip(b.reward_terms.chunks_mut(t))
            .zip(b.final_observations.chunks_mut(d))
            .zip(b.info.chunks_mut(INFO_DIM))
            .zip(b.final_info.chunks_mut(INFO_DIM))
            .zip(slots.iter_mut())
            .zip(pending.iter_mut())
            .zip(actions.chunks(NUM_JOINTS))
            .collect();
        self.executor.for_each_pinned(
            rows,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinned_runs_cover_every_item_once_on_the_same_thread_each_call() {
        for threads in 1..=4 {
            let ex = Executor::new(Some(threads)).unwrap();
            assert_eq!(ex.num_threads(), threads);
            for n in 0..=9 {
                let seen = || {
                    let ids = Mutex::new(vec![None; n]);
                    let mut counts = vec![0; n];
                    ex.for_each_pinned((0..n).zip(counts.iter_mut()).collect(), |(i, c)| {
                        *c += 1;
                        ids.lock().unwrap()[i] = Some(std::thread::current().id());
                    });
                    assert!(counts.iter().all(|c| *c == 1), "{threads} {n} {counts:?}");
                    ids.into_inner().unwrap()
                };
                let first = seen();
                assert_eq!(first, seen(), "{threads} threads, {n} items: runs moved");
                let distinct: std::collections::HashSet<_> = first.iter().collect();
                assert_eq!(
                    distinct.len(),
                    threads.min(n),
                    "{threads} threads, {n} items"
                );
            }
        }
    }

    #[test]
    fn uneven_splits_step_the_same_as_one_thread() {
        let mut cfg = EnvConfig::default();
        cfg.task.kind = crate::TaskKind::Walk;
        let run = |threads| {
            let mut v =
                VecEnv::new(cfg.clone(), 5, Some(threads), AutoresetMode::SameStep).unwrap();
            v.reset(Seeds::Base(7)).unwrap();
            let actions: Vec<f32> = (0..5 * NUM_JOINTS)
                .map(|k| (k as f32 * 0.37).sin() * 0.4)
                .collect();
            for _ in 0..20 {
                v.step(&actions).unwrap();
            }
            v.buffers().clone()
        };
        let one = run(1);
        for threads in [2, 3, 8] {
            let other = run(threads);
            assert_eq!(one.observations, other.observations, "{threads} threads");
            assert_eq!(one.reward_terms, other.reward_terms, "{threads} threads");
            assert_eq!(one.info, other.info, "{threads} threads");
        }
    }
}
