//! `tripod-policies` for Python: every policy spec behind one class, the policy-file
//! contract for the exporter, and the `tripod` command line (which `python -m tripod_gym
//! rollout` forwards to).

use std::sync::Mutex;

use numpy::{PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use tripod_env::NUM_JOINTS;
use tripod_policies::{LoadedSpec, PolicyBatch, PolicyContract, PolicySpec};

use crate::config::parse;
use crate::error::{guard, policy_to_py};

/// A policy for `num_envs` envs: `zero`, `random[:SEED]` (`random` takes `seed`), a scripted
/// gait, or a learned policy (an ONNX file or a run folder), run in Rust. `config_toml` is
/// the env config it drives (default: a learned policy's own, else the defaults); a learned
/// policy whose contract differs is refused with `PolicyMismatchError` naming the field.
#[pyclass(module = "tripod_gym._native", name = "NativePolicy")]
pub struct NativePolicy {
    // pyo3 classes are Sync; a batch's policies are Send (tract's planned state is not Sync).
    inner: Mutex<PolicyBatch>,
    name: String,
    num_envs: usize,
    obs_dim: usize,
    config_toml: String,
    contract: PolicyContract,
    metadata: Option<Vec<(String, String)>>,
}

#[pymethods]
impl NativePolicy {
    #[new]
    #[pyo3(signature = (spec, config_toml=None, num_envs=1, seed=0))]
    fn new(
        py: Python<'_>,
        spec: &str,
        config_toml: Option<&str>,
        num_envs: usize,
        seed: u64,
    ) -> PyResult<Self> {
        guard(py, || {
            let spec: PolicySpec = spec.parse().map_err(|e| policy_to_py(py, e))?;
            let cfg = config_toml.map(|t| parse(py, t)).transpose()?;
            let (inner, cfg, metadata) = py
                .detach(|| -> tripod_policies::Result<_> {
                    let loaded = LoadedSpec::load(spec)?;
                    let cfg = loaded.env_config(cfg);
                    let batch = loaded.batch(&cfg, num_envs, seed)?;
                    let metadata = loaded.model().map(|m| {
                        let mut meta: Vec<_> = m
                            .metadata()
                            .iter()
                            .map(|(k, v)| (k.clone(), v.clone()))
                            .collect();
                        meta.sort();
                        meta
                    });
                    Ok((batch, cfg, metadata))
                })
                .map_err(|e| policy_to_py(py, e))?;
            Ok(Self {
                name: inner.name().to_string(),
                num_envs: inner.num_envs(),
                obs_dim: inner.observation_dim(),
                inner: Mutex::new(inner),
                config_toml: cfg.to_toml_string(),
                contract: PolicyContract::of(&cfg),
                metadata,
            })
        })
    }

    /// Actions (float32, `(num_envs, 9)`) for observations (float32, `(num_envs, obs_dim)`).
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        guard(py, || {
            let (n, dim) = (self.num_envs, self.obs_dim);
            let out = PyArray2::<f32>::zeros(py, [n, NUM_JOINTS], false);
            let copied;
            let view = obs.as_array();
            // ndarray's slice is only the row-major (C-order) one; numpy's `as_slice` also
            // hands out a Fortran-order buffer, whose rows are not the observations.
            let obs_slice = match view.as_slice() {
                Some(s) => s,
                None => {
                    copied = view.iter().copied().collect::<Vec<f32>>();
                    &copied
                }
            };
            if obs.shape() != [n, dim] {
                return Err(policy_to_py(
                    py,
                    tripod_policies::Error::BufferSize {
                        name: "observations",
                        expected: n * dim,
                        actual: obs.len(),
                    },
                ));
            }
            {
                let mut actions = out.readwrite();
                let actions = actions.as_slice_mut().expect("fresh arrays are contiguous");
                let inner = &self.inner;
                py.detach(|| lock(inner).act(obs_slice, actions))
                    .map_err(|e| policy_to_py(py, e))?;
            }
            Ok(out)
        })
    }

    /// Env `env` (every env without one) started a new episode.
    #[pyo3(signature = (env=None))]
    fn reset(&mut self, env: Option<usize>) -> PyResult<()> {
        let n = self.num_envs;
        let mut inner = lock(&self.inner);
        match env {
            Some(i) if i >= n => Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "env {i} of a batch of {n}"
            ))),
            Some(i) => {
                inner.reset(i);
                Ok(())
            }
            None => {
                (0..n).for_each(|i| inner.reset(i));
                Ok(())
            }
        }
    }

    /// The label recordings carry.
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// Envs in the batch.
    #[getter]
    fn num_envs(&self) -> usize {
        self.num_envs
    }

    /// Observation length per env.
    #[getter]
    fn observation_dim(&self) -> usize {
        self.obs_dim
    }

    /// The env config the policy drives (TOML).
    #[getter]
    fn config_toml(&self) -> &str {
        &self.config_toml
    }

    /// The control contract of that config (task, observation layout, action map, joint
    /// names, control period), as a dict.
    #[getter]
    fn contract<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        pythonize::pythonize(py, &self.contract).map_err(PyErr::from)
    }

    /// A learned policy's file metadata (key, value), else None.
    #[getter]
    fn metadata(&self) -> Option<Vec<(String, String)>> {
        self.metadata.clone()
    }
}

/// The batch, also after a panic in another call (which `guard` already reported).
fn lock(m: &Mutex<PolicyBatch>) -> std::sync::MutexGuard<'_, PolicyBatch> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The metadata entries (key, value) that state the contract of envs of `config_toml`, as
/// `python -m tripod_gym export` writes them into a policy file.
#[pyfunction]
fn policy_metadata(py: Python<'_>, config_toml: &str) -> PyResult<Vec<(String, String)>> {
    Ok(PolicyContract::metadata(&parse(py, config_toml)?))
}

/// The named policy specs (`zero`, `random[:SEED]`, the gaits).
#[pyfunction]
fn policy_names() -> Vec<String> {
    PolicySpec::named()
}

/// Runs the `tripod` command line with `argv` (program name first), GIL released; returns
/// its exit status.
#[pyfunction]
fn cli_main(py: Python<'_>, argv: Vec<String>) -> i32 {
    py.detach(|| tripod_cli::main(argv))
}

/// Registers the functions (the class is added by the module).
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<NativePolicy>()?;
    m.add_function(wrap_pyfunction!(policy_metadata, m)?)?;
    m.add_function(wrap_pyfunction!(policy_names, m)?)?;
    m.add_function(wrap_pyfunction!(cli_main, m)?)?;
    Ok(())
}
