//! `tripod_env::model_export` for Python: the configured robot as URDF or MJCF files.

use std::collections::BTreeMap;
use std::path::PathBuf;

use pyo3::prelude::*;
use tripod_env::model_export::{model_files as files_of, write_model as write, ModelFormat};

use crate::config::parse;
use crate::error::{guard, to_py};

fn format_of(py: Python<'_>, format: &str) -> PyResult<ModelFormat> {
    ModelFormat::from_name(format).map_err(|e| to_py(py, e))
}

/// The files of `format` (`urdf` or `mjcf`) for the config, as name -> text.
#[pyfunction]
fn model_files(
    py: Python<'_>,
    config_toml: &str,
    format: &str,
) -> PyResult<BTreeMap<String, String>> {
    guard(py, || {
        let cfg = parse(py, config_toml)?;
        let files = files_of(&cfg, format_of(py, format)?).map_err(|e| to_py(py, e))?;
        Ok(files.into_iter().map(|f| (f.name, f.text)).collect())
    })
}

/// Writes the files into `out_dir`; returns their paths.
#[pyfunction]
fn write_model(
    py: Python<'_>,
    config_toml: &str,
    format: &str,
    out_dir: PathBuf,
) -> PyResult<Vec<String>> {
    guard(py, || {
        let cfg = parse(py, config_toml)?;
        let paths = write(&cfg, format_of(py, format)?, &out_dir).map_err(|e| to_py(py, e))?;
        Ok(paths.iter().map(|p| p.display().to_string()).collect())
    })
}

/// Adds the functions to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(model_files, m)?)?;
    m.add_function(wrap_pyfunction!(write_model, m)?)?;
    Ok(())
}
