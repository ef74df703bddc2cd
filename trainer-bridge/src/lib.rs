//! `tripod_gym._native`: the Python face of `tripod-env`.
//!
//! This crate only converts types (numpy arrays, dicts, exceptions) and releases the GIL
//! around simulation work; it holds no physics. Its modules mirror `tripod-env`'s one to one:
//! [`config`], [`vec_env`] (the single env is a vector of one), [`physics`], [`analysis`], [`gait`] and [`policies`] (tripod-policies), [`datasets`] (tripod-datasets) and [`error`]. No Rust panic reaches Python: every entry
//! point runs under [`error::guard`], which turns a panic into `tripod_gym.InternalError`.

use pyo3::prelude::*;

pub mod analysis;
pub mod config;
pub mod cosim;
pub mod datasets;
pub mod error;
pub mod gait;
pub mod model_export;
pub mod physics;
pub mod policies;
pub mod vec_env;

/// The extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    config::register(m)?;
    analysis::register(m)?;
    physics::register(m)?;
    model_export::register(m)?;
    datasets::register(m)?;
    policies::register(m)?;
    m.add_class::<vec_env::NativeVecEnv>()?;
    m.add_class::<vec_env::VecStepResult>()?;
    m.add_class::<gait::NativeGait>()?;
    m.add_class::<cosim::NativeCoSimEnv>()?;
    m.add_function(wrap_pyfunction!(vec_env::bench_batch, m)?)?;
    Ok(())
}
