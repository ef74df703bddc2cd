//! Configuration: Python dicts in, the core's validated canonical TOML out, plus the static
//! facts the Python side derives spaces and docs from (observation layout, reward terms,
//! info fields, joint names).

use pyo3::prelude::*;
use pyo3::types::PyDict;
use tripod_env::observation::ObservationLayout;
use tripod_env::{EnvConfig, TaskKind, INFO_FIELDS, JOINT_NAMES};

use crate::error::{exc, guard, raise, to_py};

/// Parses a canonical or partial TOML document into a validated config.
pub fn parse(py: Python<'_>, toml_text: &str) -> PyResult<EnvConfig> {
    EnvConfig::from_toml_str(toml_text).map_err(|e| to_py(py, e))
}

fn task_kind(py: Python<'_>, task: &str) -> PyResult<TaskKind> {
    let value = toml::Value::String(task.to_owned());
    value.try_into().map_err(|_| {
        raise::<exc::ConfigError>(
            py,
            format!(
                "invalid config: `task.kind` = {task:?}: must be one of {}",
                task_names().join(", ")
            ),
            &[],
        )
    })
}

/// Every task's name (`tripod_env::TaskKind::ALL`), the list the package derives its own from.
#[pyfunction]
fn task_names() -> Vec<&'static str> {
    TaskKind::ALL.iter().map(|t| t.name()).collect()
}

/// The default configuration, every field, as TOML.
#[pyfunction]
fn default_config_toml() -> String {
    EnvConfig::default().to_toml_string()
}

/// Merges a (nested) dict over the defaults, applies presets (`robot.mass_preset`,
/// `motor.preset`), validates, and returns the full canonical TOML. Raises `ConfigError`
/// naming the field on any problem.
#[pyfunction]
fn normalize_config(py: Python<'_>, overrides: &Bound<'_, PyDict>) -> PyResult<String> {
    guard(py, || {
        let table: toml::Table = pythonize::depythonize(overrides.as_any()).map_err(|e| {
            raise::<exc::ConfigError>(
                py,
                format!("could not convert config overrides to TOML: {e}"),
                &[],
            )
        })?;
        let text = toml::to_string(&table).map_err(|e| {
            raise::<exc::ConfigError>(
                py,
                format!("config overrides are not representable in TOML: {e}"),
                &[],
            )
        })?;
        Ok(parse(py, &text)?.to_toml_string())
    })
}

/// Reads a TOML file over the defaults and returns the canonical TOML.
#[pyfunction]
fn load_config_file(py: Python<'_>, path: std::path::PathBuf) -> PyResult<String> {
    guard(py, || {
        EnvConfig::from_toml_file(&path)
            .map(|c| c.to_toml_string())
            .map_err(|e| to_py(py, e))
    })
}

/// Observation blocks of a task: `(name, offset, size, unit)`.
#[pyfunction]
fn observation_layout(
    py: Python<'_>,
    task: &str,
) -> PyResult<Vec<(&'static str, usize, usize, &'static str)>> {
    let layout = ObservationLayout::for_task(task_kind(py, task)?);
    Ok(layout
        .blocks
        .iter()
        .map(|b| (b.name, b.offset, b.size, b.unit))
        .collect())
}

/// Reward term names of a task, in summation order.
#[pyfunction]
fn reward_terms(py: Python<'_>, task: &str) -> PyResult<Vec<&'static str>> {
    Ok(task_kind(py, task)?.reward_terms().to_vec())
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(default_config_toml, m)?)?;
    m.add_function(wrap_pyfunction!(task_names, m)?)?;
    m.add_function(wrap_pyfunction!(normalize_config, m)?)?;
    m.add_function(wrap_pyfunction!(load_config_file, m)?)?;
    m.add_function(wrap_pyfunction!(observation_layout, m)?)?;
    m.add_function(wrap_pyfunction!(reward_terms, m)?)?;
    m.add("INFO_FIELDS", INFO_FIELDS.to_vec())?;
    m.add("JOINT_NAMES", JOINT_NAMES.to_vec())?;
    Ok(())
}
