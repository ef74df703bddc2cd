//! `tripod_policies::gait` for Python: the scripted gaits as objects that give the next action.

use numpy::{PyArray1, PyReadonlyArray1, PyUntypedArrayMethods};
use pyo3::prelude::*;
use tripod_policies::gait::{GaitConfig, GaitKind, Repositioning, ScriptedGait};

use crate::config::parse;
use crate::error::{exc, guard, raise, to_py};

/// A scripted gait (`shift-and-lift` or `kick-and-swing`) for envs of `config_toml`;
/// `gait_toml` overrides its parameters (`GaitConfig` fields) over that gait's defaults.
/// Call `reset()` whenever the env resets, then `act(obs)` once per step.
#[pyclass(module = "tripod_gym._native", name = "NativeGait")]
pub struct NativeGait {
    inner: ScriptedGait,
    obs_dim: usize,
}

#[pymethods]
impl NativeGait {
    #[new]
    #[pyo3(signature = (config_toml, kind, gait_toml=None))]
    fn new(
        py: Python<'_>,
        config_toml: &str,
        kind: &str,
        gait_toml: Option<&str>,
    ) -> PyResult<Self> {
        guard(py, || {
            let cfg = parse(py, config_toml)?;
            let kind = GaitKind::from_name(kind).ok_or_else(|| {
                raise::<exc::ConfigError>(
                    py,
                    format!("unknown gait {kind:?}: one of shift-and-lift, kick-and-swing"),
                    &[],
                )
            })?;
            let gait = GaitConfig::from_toml_str(kind, gait_toml.unwrap_or(""))
                .map_err(|e| to_py(py, e))?;
            let obs_dim = tripod_env::observation::ObservationLayout::for_task(cfg.task.kind).dim;
            let inner = ScriptedGait::new(&cfg, gait).map_err(|e| to_py(py, e))?;
            Ok(Self { inner, obs_dim })
        })
    }

    /// Restarts the plan from the reset pose.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The next action (float32, 9), advancing the plan by one control period; `obs` (the
    /// env's observation, float32) gives the walk command at each cycle's start.
    #[pyo3(signature = (obs=None))]
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: Option<PyReadonlyArray1<'py, f32>>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        guard(py, || {
            let action = match &obs {
                None => self.inner.act(None),
                Some(o) => {
                    if o.len() != self.obs_dim {
                        return Err(raise::<exc::ShapeError>(
                            py,
                            format!(
                                "`obs` has shape ({},), expected ({},)",
                                o.len(),
                                self.obs_dim
                            ),
                            &[],
                        ));
                    }
                    match o.as_slice() {
                        Ok(row) => self.inner.act(Some(row)),
                        // Not contiguous: one copy.
                        Err(_) => self.inner.act(Some(&o.as_array().to_vec())),
                    }
                }
            };
            Ok(PyArray1::from_slice(py, &action))
        })
    }

    /// The gait's name.
    #[getter]
    fn kind(&self) -> &'static str {
        self.inner.config().kind.name()
    }

    /// Every parameter, as TOML.
    #[getter]
    fn config_toml(&self) -> String {
        toml::to_string(self.inner.config()).expect("every gait field is representable in TOML")
    }

    /// Planned walking speed once under way with the configured step, m/s.
    #[getter]
    fn planned_speed_m_per_s(&self) -> f64 {
        self.inner.planned_speed_m_per_s()
    }

    /// `(leg, phase)`: the leg that swings next (or now) and `lower`, `shift`, `kick` or
    /// `swing`.
    #[getter]
    fn state(&self) -> (usize, &'static str) {
        self.inner.state()
    }

    /// Swings since the reset by repositioning type: [("A", n), ("B", n), ("C", n), ("D", n)].
    #[getter]
    fn repositioning_counts(&self) -> Vec<(&'static str, u64)> {
        Repositioning::ALL
            .iter()
            .zip(self.inner.repositioning_counts())
            .map(|(r, n)| (r.letter(), n))
            .collect()
    }

    /// The planned angular velocity about the stance feet's line at each leg's lift-off,
    /// rad/s (kick-and-swing), or None.
    #[getter]
    fn planned_kick_rates_rad_per_s(&self) -> Option<[f64; 3]> {
        self.inner.planned_kick_rates_rad_per_s()
    }

    /// Leg targets out of reach (clamped to it) since construction.
    #[getter]
    fn unreachable_targets(&self) -> u64 {
        self.inner.unreachable_targets()
    }
}
