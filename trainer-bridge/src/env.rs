//! `NativeEnv`: one [`TripodEnv`]; `tripod_gym.TripodEnv` (a `gymnasium.Env`) wraps it.

use std::sync::Mutex;

use numpy::{PyArray1, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use tripod_datasets::EnvRecorder;
use tripod_env::TripodEnv;

use crate::config::parse;
use crate::datasets::{
    dataset_error_to_py, parse_compression, recording_stats, recording_summary, RecordingArgs,
    RecordingStats, RecordingSummary,
};
use crate::error::{exc, guard, raise, to_py};

/// One simulated tripod. Built from canonical TOML (see `normalize_config`).
#[pyclass(module = "tripod_gym._native", name = "NativeEnv")]
pub struct NativeEnv {
    inner: Mutex<Inner>,
    config_toml: String,
    obs_dim: usize,
    reward_terms: Vec<&'static str>,
}

/// `(observation, info)`.
type ResetResult<'py> = (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f64>>);

/// What `NativeEnv.step` returns, by name.
#[pyclass(module = "tripod_gym._native", frozen, get_all)]
pub struct StepResult {
    /// f32 `(D,)`.
    pub observation: Py<PyArray1<f32>>,
    /// The sum of the reward terms.
    pub reward: f32,
    /// The episode ended in a terminal state.
    pub terminated: bool,
    /// The episode hit the step limit.
    pub truncated: bool,
    /// The episode ended by a physics fault (implies terminated).
    pub physics_fault: bool,
    /// f32 `(K,)`: the reward terms.
    pub reward_terms: Py<PyArray1<f32>>,
    /// f64 `(I,)`: the diagnostics (`INFO_FIELDS`).
    pub info: Py<PyArray1<f64>>,
}

struct Inner {
    env: TripodEnv,
    /// Where resets and steps are recorded, between `start_recording` and `stop_recording`.
    recorder: Option<EnvRecorder>,
}

impl NativeEnv {
    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // A panic is caught before it can poison anything we rely on; recover the guard.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Runs `f` on the env with the GIL released; errors become Python exceptions.
    fn with_inner<T: Send>(
        &self,
        py: Python<'_>,
        f: impl FnOnce(&mut Inner) -> Result<T, tripod_datasets::Error> + Send,
    ) -> PyResult<T> {
        py.detach(|| f(&mut self.lock()))
            .map_err(|e| dataset_error_to_py(py, e))
    }
}

#[pymethods]
impl NativeEnv {
    #[new]
    fn new(py: Python<'_>, config_toml: &str) -> PyResult<Self> {
        guard(py, || {
            let cfg = parse(py, config_toml)?;
            let config_toml = cfg.to_toml_string();
            let env = TripodEnv::new(cfg).map_err(|e| to_py(py, e))?;
            Ok(Self {
                obs_dim: env.observation_dim(),
                reward_terms: env.reward_terms().to_vec(),
                inner: Mutex::new(Inner {
                    env,
                    recorder: None,
                }),
                config_toml,
            })
        })
    }

    /// The canonical config TOML.
    #[getter]
    fn config_toml(&self) -> &str {
        &self.config_toml
    }

    /// Observation length.
    #[getter]
    fn observation_dim(&self) -> usize {
        self.obs_dim
    }

    /// Reward term names.
    #[getter]
    fn reward_terms(&self) -> Vec<&'static str> {
        self.reward_terms.clone()
    }

    /// Starts an episode; `seed` restarts the generator, `None` continues it.
    /// Returns `(observation, info)`.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&self, py: Python<'py>, seed: Option<u64>) -> PyResult<ResetResult<'py>> {
        guard(py, || {
            let mut obs = vec![0.0f32; self.obs_dim];
            let info = self.with_inner(py, |inner| {
                inner.env.reset(seed, &mut obs)?;
                if let Some(r) = inner.recorder.as_mut() {
                    r.record_reset(&inner.env, seed, &obs)?;
                }
                Ok(*inner.env.info())
            })?;
            Ok((PyArray1::from_vec(py, obs), PyArray1::from_slice(py, &info)))
        })
    }

    /// Advances one control step with a float32 action of length 9.
    fn step<'py>(
        &self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<StepResult> {
        guard(py, || {
            if action.len() != tripod_env::NUM_JOINTS {
                return Err(raise::<exc::ActionShapeError>(
                    py,
                    format!(
                        "action has shape ({},), expected ({},)",
                        action.len(),
                        tripod_env::NUM_JOINTS
                    ),
                    &[],
                ));
            }
            let action: Vec<f32> = action.as_array().iter().copied().collect();
            let mut obs = vec![0.0f32; self.obs_dim];
            let mut terms = vec![0.0f32; self.reward_terms.len()];
            let (out, info) = self.with_inner(py, |inner| {
                let out = inner.env.step(&action, &mut obs, &mut terms)?;
                if let Some(r) = inner.recorder.as_mut() {
                    r.record_step(&inner.env, &action, &obs, &out, &terms)?;
                }
                Ok((out, *inner.env.info()))
            })?;
            Ok(StepResult {
                observation: PyArray1::from_vec(py, obs).unbind(),
                reward: out.reward,
                terminated: out.terminated,
                truncated: out.truncated,
                physics_fault: out.physics_fault,
                reward_terms: PyArray1::from_vec(py, terms).unbind(),
                info: PyArray1::from_slice(py, &info).unbind(),
            })
        })
    }

    /// Control steps since the last reset.
    #[getter]
    fn elapsed_steps(&self) -> usize {
        self.lock().env.elapsed_steps()
    }

    /// The episode's task command (walk: forward m/s, lateral m/s, yaw rate rad/s).
    #[getter]
    fn command(&self) -> [f64; 3] {
        self.lock().env.task_state().command
    }

    /// Ground truth of the current state as a dict of floats and lists (None after a physics
    /// fault): platform pose and velocity, joint angles and velocities.
    fn ground_truth<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<Option<Bound<'py, pyo3::types::PyDict>>> {
        let inner = self.lock();
        let Some(s) = inner.env.state() else {
            return Ok(None);
        };
        let d = pyo3::types::PyDict::new(py);
        let t = s.world_from_base.translation.vector;
        let q = s.world_from_base.rotation.coords; // x, y, z, w
        d.set_item("base_pos_in_world_m", [t.x, t.y, t.z])?;
        d.set_item("base_quat_in_world_wxyz", [q.w, q.x, q.y, q.z])?;
        d.set_item("joint_pos_rad", s.joint_pos_rad.to_vec())?;
        d.set_item("joint_vel_rad_per_s", s.joint_vel_rad_per_s.to_vec())?;
        d.set_item("time_secs", s.time_secs)?;
        Ok(Some(d))
    }

    /// Starts recording every reset and step to MCAP, as `NativeVecEnv.start_recording` does
    /// (the file is that of a batch of one env, autoreset disabled).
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
                let (writer, options) = args.open(inner.recorder.is_some(), 1)?;
                inner.recorder = Some(EnvRecorder::new(writer, &inner.env, options)?);
                Ok(())
            })
        })
    }

    /// Whether a recording is running.
    #[getter]
    fn recording(&self) -> bool {
        self.lock().recorder.is_some()
    }

    /// The running recording's counters: `episodes`, `steps`, `messages`, `message_bytes`,
    /// `stall_secs` (None when not recording).
    fn recording_stats(&self) -> Option<RecordingStats> {
        self.lock()
            .recorder
            .as_ref()
            .map(|r| recording_stats(r.recorder()))
    }

    /// Finishes the recording and returns `(files, messages, message_bytes, file_bytes,
    /// stall_secs)`.
    fn stop_recording(&self, py: Python<'_>) -> PyResult<RecordingSummary> {
        guard(py, || {
            self.with_inner(py, |inner| {
                recording_summary(inner.recorder.take().map(EnvRecorder::finish))
            })
        })
    }
}
