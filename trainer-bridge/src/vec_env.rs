//! `NativeVecEnv`: the core's [`VecEnv`]; `tripod_gym.vector.TripodVectorEnv` and
//! `tripod_gym.sb3.TripodVecEnv` wrap it. One call steps every env with the GIL released.

use std::sync::Mutex;
use std::time::Instant;

use numpy::ndarray::Array2;
use numpy::PyUntypedArrayMethods;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use tripod_env::vec_env::VecBuffers;
use tripod_env::{AutoresetMode, Seeds, VecEnv, INFO_FIELDS, NUM_JOINTS};

use tripod_datasets::live::LiveView;
use tripod_datasets::Recorder;

use crate::config::parse;
use crate::datasets::{
    dataset_error_to_py, parse_compression, recording_stats, recording_summary, RecordingArgs,
    RecordingStats, RecordingSummary,
};
use crate::error::{exc, guard, raise, to_py};

const INFO_DIM: usize = INFO_FIELDS.len();

fn parse_mode(py: Python<'_>, mode: &str) -> PyResult<AutoresetMode> {
    match mode {
        "next-step" => Ok(AutoresetMode::NextStep),
        "same-step" => Ok(AutoresetMode::SameStep),
        "disabled" => Ok(AutoresetMode::Disabled),
        other => Err(raise::<exc::ConfigError>(
            py,
            format!("invalid autoreset mode {other:?}: must be next-step, same-step or disabled"),
            &[],
        )),
    }
}

fn resolve_threads(num_threads: Option<usize>) -> usize {
    num_threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// N tripods stepped in parallel. Results do not depend on the thread count.
#[pyclass(module = "tripod_gym._native", name = "NativeVecEnv")]
pub struct NativeVecEnv {
    inner: Mutex<Inner>,
    config_toml: String,
    num_envs: usize,
    obs_dim: usize,
    reward_terms: Vec<&'static str>,
    num_threads: usize,
}

struct Inner {
    vec: VecEnv,
    /// Where resets and steps are recorded, between `start_recording` and `stop_recording`.
    recorder: Option<Recorder>,
    /// The live view's server, between `start_live_view` and `stop_live_view`.
    live: Option<LiveView>,
    /// Process that built the worker pool: a forked child has no workers and rebuilds it.
    pool_pid: u32,
}

/// `(observations, info)` after a reset.
type ResetArrays<'py> = (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f64>>);

/// What `NativeVecEnv.step` returns: fresh copies of the step buffers, by name.
#[pyclass(module = "tripod_gym._native", frozen, get_all)]
pub struct VecStepResult {
    /// f32 `(N, D)`: the observations (the next episode's first where an env reset).
    pub observations: Py<PyArray2<f32>>,
    /// f32 `(N,)`.
    pub rewards: Py<PyArray1<f32>>,
    /// bool `(N,)`.
    pub terminated: Py<PyArray1<bool>>,
    /// bool `(N,)`.
    pub truncated: Py<PyArray1<bool>>,
    /// bool `(N,)`: the episode ended by a physics fault.
    pub physics_fault: Py<PyArray1<bool>>,
    /// f32 `(N, K)`: the reward terms (those of the terminal step where `has_final`).
    pub reward_terms: Py<PyArray2<f32>>,
    /// f64 `(N, I)`: the diagnostics (`INFO_FIELDS`).
    pub info: Py<PyArray2<f64>>,
    /// bool `(N,)`: the env ended an episode in this step and its final observation is in
    /// `final_observations` (same-step mode only).
    pub has_final: Py<PyArray1<bool>>,
    /// f32 `(N, D)`, or None when no env has a final observation.
    pub final_observations: Option<Py<PyArray2<f32>>>,
    /// f64 `(N, I)`, or None when no env has a final observation.
    pub final_info: Option<Py<PyArray2<f64>>>,
}

impl NativeVecEnv {
    /// The state, for a read of env `env` (a `ShapeError` when there is no such env).
    fn lock_env(&self, py: Python<'_>, env: usize) -> PyResult<std::sync::MutexGuard<'_, Inner>> {
        if env >= self.num_envs {
            return Err(raise::<exc::ShapeError>(
                py,
                format!("env index {env} out of range for {} envs", self.num_envs),
                &[],
            ));
        }
        Ok(self.inner.lock().unwrap_or_else(|p| p.into_inner()))
    }

    fn with_inner<T: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut Inner) -> Result<T, tripod_datasets::Error> + Send,
    ) -> PyResult<T> {
        let threads = self.num_threads;
        py.detach(|| {
            let mut inner = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            let pid = std::process::id();
            if inner.pool_pid != pid {
                inner.vec.set_num_threads(Some(threads))?;
                inner.pool_pid = pid;
            }
            f(&mut inner)
        })
        .map_err(|e| dataset_error_to_py(py, e))
    }

    /// Moves a row-major buffer into a `rows x cols` numpy array (no second copy).
    fn array2<'py, T: numpy::Element>(
        py: Python<'py>,
        data: Vec<T>,
        cols: usize,
    ) -> Bound<'py, PyArray2<T>> {
        Array2::from_shape_vec((data.len() / cols.max(1), cols), data)
            .expect("buffer is rows x cols")
            .into_pyarray(py)
    }
}

#[pymethods]
impl NativeVecEnv {
    /// `autoreset_mode`: `next-step`, `same-step` or `disabled`. `num_threads`: worker threads
    /// (default: all cores).
    #[new]
    #[pyo3(signature = (config_toml, num_envs, autoreset_mode="next-step", num_threads=None))]
    fn new(
        py: Python<'_>,
        config_toml: &str,
        num_envs: usize,
        autoreset_mode: &str,
        num_threads: Option<usize>,
    ) -> PyResult<Self> {
        guard(py, || {
            let cfg = parse(py, config_toml)?;
            let config_toml = cfg.to_toml_string();
            let mode = parse_mode(py, autoreset_mode)?;
            if num_threads == Some(0) {
                return Err(raise::<exc::ConfigError>(
                    py,
                    "invalid config: `num_threads` = 0: must be >= 1".into(),
                    &[],
                ));
            }
            let threads = resolve_threads(num_threads);
            let vec = py
                .detach(|| VecEnv::new(cfg, num_envs, Some(threads), mode))
                .map_err(|e| to_py(py, e))?;
            Ok(Self {
                num_envs,
                obs_dim: vec.observation_dim(),
                reward_terms: vec.reward_terms().to_vec(),
                inner: Mutex::new(Inner {
                    vec,
                    recorder: None,
                    live: None,
                    pool_pid: std::process::id(),
                }),
                config_toml,
                num_threads: threads,
            })
        })
    }

    /// The canonical config TOML.
    #[getter]
    fn config_toml(&self) -> &str {
        &self.config_toml
    }

    /// Number of envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// Observation length of one env.
    #[getter]
    fn observation_dim(&self) -> usize {
        self.obs_dim
    }

    /// Reward term names.
    #[getter]
    fn reward_terms(&self) -> Vec<&'static str> {
        self.reward_terms.clone()
    }

    /// Worker threads.
    #[getter]
    fn num_threads(&self) -> usize {
        self.num_threads
    }

    /// Resets the envs where `mask` is true (all when None). `seed`: env i gets `seed + i`;
    /// `seeds`: one per env; neither: generators continue. Returns `(observations, info)`
    /// for all envs (rows of unmasked envs unchanged).
    #[pyo3(signature = (seed=None, seeds=None, mask=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
        seeds: Option<Vec<u64>>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
    ) -> PyResult<ResetArrays<'py>> {
        guard(py, || {
            let mask: Option<Vec<bool>> = mask.map(|m| m.as_array().to_vec());
            let (obs, info) = self.with_inner(py, |inner| {
                let s = match (&seeds, seed) {
                    (Some(list), _) => Seeds::List(list),
                    (None, Some(s)) => Seeds::Base(s),
                    (None, None) => Seeds::Continue,
                };
                inner.vec.reset_masked(mask.as_deref(), s)?;
                if let Some(r) = inner.recorder.as_mut() {
                    r.record_reset(&inner.vec, mask.as_deref(), s)?;
                }
                if let Some(live) = inner.live.as_mut() {
                    live.publish(&inner.vec)?;
                }
                let b = inner.vec.buffers();
                Ok((b.observations.clone(), b.info.clone()))
            })?;
            Ok((
                Self::array2(py, obs, self.obs_dim),
                Self::array2(py, info, INFO_DIM),
            ))
        })
    }

    /// Steps all envs with float32 actions of shape `(num_envs, 9)`. Returns a
    /// `VecStepResult` of fresh arrays. In same-step mode the reward terms and physics_fault
    /// of an env with `has_final` are those of its terminal step.
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<VecStepResult> {
        guard(py, || {
            let shape = actions.shape();
            if shape != [self.num_envs, NUM_JOINTS] {
                return Err(raise::<exc::ActionShapeError>(
                    py,
                    format!(
                        "actions have shape {shape:?}, expected ({}, {NUM_JOINTS})",
                        self.num_envs
                    ),
                    &[],
                ));
            }
            // Copied while holding the GIL: with the GIL released, another Python thread
            // could write into the caller's array between the core's checks and its use.
            let owned: Vec<f32> = actions.as_array().iter().copied().collect();
            let flat: &[f32] = &owned;
            let b: VecBuffers = self.with_inner(py, |inner| {
                inner.vec.step(flat)?;
                if let Some(r) = inner.recorder.as_mut() {
                    r.record_step(&inner.vec, flat)?;
                }
                if let Some(live) = inner.live.as_mut() {
                    live.publish(&inner.vec)?;
                }
                Ok(inner.vec.buffers().clone())
            })?;
            let any_final = b.has_final.iter().any(|&f| f);
            Ok(VecStepResult {
                observations: Self::array2(py, b.observations, self.obs_dim).unbind(),
                rewards: PyArray1::from_vec(py, b.rewards).unbind(),
                terminated: PyArray1::from_vec(py, b.terminated).unbind(),
                truncated: PyArray1::from_vec(py, b.truncated).unbind(),
                physics_fault: PyArray1::from_vec(py, b.physics_fault).unbind(),
                reward_terms: Self::array2(py, b.reward_terms, self.reward_terms.len()).unbind(),
                info: Self::array2(py, b.info, INFO_DIM).unbind(),
                has_final: PyArray1::from_vec(py, b.has_final).unbind(),
                final_observations: any_final
                    .then(|| Self::array2(py, b.final_observations, self.obs_dim).unbind()),
                final_info: any_final.then(|| Self::array2(py, b.final_info, INFO_DIM).unbind()),
            })
        })
    }

    /// Control steps since env `env`'s last reset.
    fn elapsed_steps(&self, py: Python<'_>, env: usize) -> PyResult<usize> {
        let inner = self.lock_env(py, env)?;
        Ok(inner.vec.env(env).elapsed_steps())
    }

    /// Env `env`'s task command (walk: forward m/s, lateral m/s, yaw rate rad/s).
    fn command(&self, py: Python<'_>, env: usize) -> PyResult<[f64; 3]> {
        let inner = self.lock_env(py, env)?;
        Ok(inner.vec.env(env).task_state().command)
    }

    /// Ground truth of env `env`'s state as a dict of floats and lists (None after a physics
    /// fault): platform pose and velocity, joint angles and velocities.
    fn ground_truth<'py>(
        &self,
        py: Python<'py>,
        env: usize,
    ) -> PyResult<Option<Bound<'py, pyo3::types::PyDict>>> {
        let inner = self.lock_env(py, env)?;
        let Some(s) = inner.vec.env(env).state() else {
            return Ok(None);
        };
        Ok(Some(ground_truth_dict(py, s)?))
    }

    /// Starts recording every reset and step to MCAP at `path` (a file; with `shard=True` a
    /// directory of `rollout-NNNNN.mcap` shards). `heavy_envs`: envs with the 3D and joint
    /// channels. `policy`: the policy's identity, stored in the metadata. `metadata`: extra
    /// metadata entries. The file is created here: a bad path fails before any stepping.
    #[pyo3(signature = (path, *, heavy_envs=vec![0], policy="unknown".to_string(), compression="zstd", shard=false, shard_max_mb=None, shard_max_episodes=None, metadata=None))]
    #[allow(clippy::too_many_arguments)]
    fn start_recording(
        &self,
        py: Python<'_>,
        path: std::path::PathBuf,
        heavy_envs: Vec<usize>,
        policy: String,
        compression: &str,
        shard: bool,
        shard_max_mb: Option<u64>,
        shard_max_episodes: Option<u64>,
        metadata: Option<std::collections::BTreeMap<String, String>>,
    ) -> PyResult<()> {
        guard(py, || {
            let args = RecordingArgs {
                path,
                heavy_envs,
                policy,
                compression: parse_compression(py, compression)?,
                shard,
                shard_max_mb,
                shard_max_episodes,
                metadata,
            };
            self.with_inner(py, |inner| {
                let (writer, options) =
                    args.open(inner.recorder.is_some(), inner.vec.num_envs())?;
                inner.recorder = Some(Recorder::new(writer, &inner.vec, options)?);
                Ok(())
            })
        })
    }

    /// Whether a recording is running.
    #[getter]
    fn recording(&self, py: Python<'_>) -> PyResult<bool> {
        self.with_inner(py, |inner| Ok(inner.recorder.is_some()))
    }

    /// The running recording's counters: `episodes`, `steps`, `messages`, `message_bytes`,
    /// `stall_secs` (None when not recording).
    fn recording_stats(&self, py: Python<'_>) -> PyResult<Option<RecordingStats>> {
        self.with_inner(py, |inner| Ok(inner.recorder.as_ref().map(recording_stats)))
    }

    /// Finishes the recording (summary and index written; episodes still running are not part
    /// of it) and returns `(files, messages, message_bytes, file_bytes, stall_secs)`.
    fn stop_recording(&self, py: Python<'_>) -> PyResult<RecordingSummary> {
        guard(py, || {
            self.with_inner(py, |inner| {
                recording_summary(inner.recorder.take().map(Recorder::finish))
            })
        })
    }

    /// Starts the live view: a Foxglove WebSocket server on `host:port` (0: any free port)
    /// streaming envs `envs` after every reset and step. Returns the port.
    #[pyo3(signature = (host="127.0.0.1".to_string(), port=tripod_datasets::live::DEFAULT_PORT, envs=vec![0]))]
    fn start_live_view(
        &self,
        py: Python<'_>,
        host: String,
        port: u16,
        envs: Vec<usize>,
    ) -> PyResult<u16> {
        guard(py, || {
            self.with_inner(py, |inner| {
                if let Some(&i) = envs.iter().find(|&&i| i >= inner.vec.num_envs()) {
                    return Err(tripod_datasets::Error::Invalid {
                        name: "live view env",
                        value: i.to_string(),
                        reason: format!("the batch has {} envs", inner.vec.num_envs()),
                    });
                }
                inner.live = None; // a running one stops first, freeing its port
                let mut live = LiveView::start(&host, port, envs)?;
                live.publish(&inner.vec)?;
                let port = live.port();
                inner.live = Some(live);
                Ok(port)
            })
        })
    }

    /// Stops the live view (nothing if none runs).
    fn stop_live_view(&self, py: Python<'_>) -> PyResult<()> {
        guard(py, || {
            self.with_inner(py, |inner| {
                inner.live = None;
                Ok(())
            })
        })
    }

    /// `(port, clients connected)` of the running live view, or None.
    fn live_view(&self, py: Python<'_>) -> PyResult<Option<(u16, usize)>> {
        self.with_inner(py, |inner| {
            Ok(inner.live.as_ref().map(|l| (l.port(), l.client_count())))
        })
    }

    /// Rebuilds the worker pool with `num_threads` threads (results do not change).
    fn set_num_threads(&mut self, py: Python<'_>, num_threads: usize) -> PyResult<()> {
        if num_threads == 0 {
            return Err(raise::<exc::ConfigError>(
                py,
                "invalid config: `num_threads` = 0: must be >= 1".into(),
                &[],
            ));
        }
        guard(py, || {
            self.with_inner(py, |inner| {
                Ok(inner.vec.set_num_threads(Some(num_threads))?)
            })?;
            self.num_threads = num_threads;
            Ok(())
        })
    }
}

/// The state as `ground_truth` gives it: platform pose (position, quaternion wxyz), joint
/// angles and rates, time.
pub(crate) fn ground_truth_dict<'py>(
    py: Python<'py>,
    s: &tripod_env::physics::RobotState,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    let d = pyo3::types::PyDict::new(py);
    let t = s.world_from_base.translation.vector;
    let q = s.world_from_base.rotation.coords; // x, y, z, w
    d.set_item("base_pos_in_world_m", [t.x, t.y, t.z])?;
    d.set_item("base_quat_in_world_wxyz", [q.w, q.x, q.y, q.z])?;
    d.set_item("joint_pos_rad", s.joint_pos_rad.to_vec())?;
    d.set_item("joint_vel_rad_per_s", s.joint_vel_rad_per_s.to_vec())?;
    d.set_item("time_secs", s.time_secs)?;
    Ok(d)
}

/// Env steps per second of the Rust batch alone (no Python in the loop): `num_envs` envs
/// stepped `num_steps` times, after one warm-up step, with `actions` (`cycle x num_envs x
/// 9`: step k takes batch `k % cycle`, so Python-side timings can use the very same ones).
#[pyfunction]
#[pyo3(signature = (config_toml, actions, num_steps, num_threads=None))]
pub fn bench_batch(
    py: Python<'_>,
    config_toml: &str,
    actions: numpy::PyReadonlyArray3<'_, f32>,
    num_steps: usize,
    num_threads: Option<usize>,
) -> PyResult<f64> {
    guard(py, || {
        let cfg = parse(py, config_toml)?;
        let threads = resolve_threads(num_threads);
        let (cycle, num_envs) = (actions.shape()[0], actions.shape()[1]);
        if cycle == 0 {
            return Err(raise::<exc::ShapeError>(
                py,
                "actions: no batch".into(),
                &[],
            ));
        }
        let batches: Vec<Vec<f32>> = actions
            .as_array()
            .outer_iter()
            .map(|b| b.iter().copied().collect())
            .collect();
        py.detach(|| {
            let mut vec = VecEnv::new(cfg, num_envs, Some(threads), AutoresetMode::NextStep)?;
            vec.reset(Seeds::Base(0))?;
            // The warm-up is the cycle's first step, as in the Python APIs' timing.
            vec.step(&batches[0])?;
            let start = Instant::now();
            for k in 1..=num_steps {
                vec.step(&batches[k % cycle])?;
            }
            Ok((num_envs * num_steps) as f64 / start.elapsed().as_secs_f64())
        })
        .map_err(|e| to_py(py, e))
    })
}
