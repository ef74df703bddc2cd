//! `tripod_env::gait` for Python: the scripted gaits as objects that give the next action.

use numpy::PyArray1;
use pyo3::prelude::*;
use tripod_env::gait::{ShiftAndLift, ShiftAndLiftConfig};

use crate::config::parse;
use crate::error::{guard, raise, to_py};

/// The shift-and-lift walking gait for envs of `config_toml`; `gait_toml` overrides its
/// parameters (`ShiftAndLiftConfig` fields). Call `reset()` whenever the env resets, then
/// `act()` once per step.
#[pyclass(module = "tripod_gym._native", name = "NativeShiftAndLift")]
pub struct NativeShiftAndLift {
    inner: ShiftAndLift,
}

#[pymethods]
impl NativeShiftAndLift {
    #[new]
    #[pyo3(signature = (config_toml, gait_toml=None))]
    fn new(py: Python<'_>, config_toml: &str, gait_toml: Option<&str>) -> PyResult<Self> {
        guard(py, || {
            let cfg = parse(py, config_toml)?;
            let gait: ShiftAndLiftConfig = match gait_toml {
                None => ShiftAndLiftConfig::default(),
                Some(t) => toml::from_str(t).map_err(|e| {
                    raise(py, "ConfigError", format!("invalid gait config: {e}"), &[])
                })?,
            };
            let inner = ShiftAndLift::new(&cfg, gait).map_err(|e| to_py(py, e))?;
            Ok(Self { inner })
        })
    }

    /// Restarts the plan from the reset pose.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The next action (float32, 9), advancing the plan by one control period.
    fn act<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        guard(py, || Ok(PyArray1::from_slice(py, &self.inner.act())))
    }

    /// Planned walking speed once under way, m/s.
    #[getter]
    fn planned_speed_m_per_s(&self) -> f64 {
        self.inner.planned_speed_m_per_s()
    }

    /// `(leg, phase)`: the leg that swings next (or now) and `lower`, `shift` or `swing`.
    #[getter]
    fn state(&self) -> (usize, &'static str) {
        self.inner.state()
    }
}
