//! Maps `tripod_env::Error` to the exception classes of `tripod_gym.errors` (defined in
//! Python, so they can also subclass `ValueError`/`RuntimeError`), with the error's structured
//! fields as attributes, and keeps panics out of Python.

use std::panic::{catch_unwind, AssertUnwindSafe};

use pyo3::prelude::*;
use pyo3::types::PyDict;
use tripod_env::Error;

/// Typed handles to the exception classes of `tripod_gym.errors` (`import_exception!`: the
/// classes are defined in Python, where they also subclass `ValueError` and friends).
pub mod exc {
    pyo3::import_exception!(tripod_gym.errors, ActionOutOfRangeError);
    pyo3::import_exception!(tripod_gym.errors, ActionShapeError);
    pyo3::import_exception!(tripod_gym.errors, AnalysisError);
    pyo3::import_exception!(tripod_gym.errors, ConfigError);
    pyo3::import_exception!(tripod_gym.errors, CorruptRecordingError);
    pyo3::import_exception!(tripod_gym.errors, InternalError);
    pyo3::import_exception!(tripod_gym.errors, NonFiniteActionError);
    pyo3::import_exception!(tripod_gym.errors, PolicyError);
    pyo3::import_exception!(tripod_gym.errors, PolicyFileError);
    pyo3::import_exception!(tripod_gym.errors, PolicyMismatchError);
    pyo3::import_exception!(tripod_gym.errors, PolicySpecError);
    pyo3::import_exception!(tripod_gym.errors, RecordingError);
    pyo3::import_exception!(tripod_gym.errors, RecordingVersionError);
    pyo3::import_exception!(tripod_gym.errors, ResetNeeded);
    pyo3::import_exception!(tripod_gym.errors, ShapeError);
    pyo3::import_exception!(tripod_gym.errors, TripodError);
    pyo3::import_exception!(tripod_gym.errors, TripodIOError);
}

/// Builds an instance of the exception class `E` with `message` and `attrs` set.
pub fn raise<E: pyo3::PyTypeInfo>(
    py: Python<'_>,
    message: String,
    attrs: &[(&str, Py<PyAny>)],
) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let kwargs = PyDict::new(py);
        for (k, v) in attrs {
            kwargs.set_item(k, v)?;
        }
        let exc = E::type_object(py).call((message.clone(),), Some(&kwargs))?;
        Ok(PyErr::from_value(exc))
    };
    // If the Python package itself is broken, still raise something readable.
    build().unwrap_or_else(|e| e)
}

/// Converts a core error into the matching Python exception.
pub fn to_py(py: Python<'_>, err: Error) -> PyErr {
    let msg = err.to_string();
    let o = |v: Py<PyAny>| v;
    macro_rules! obj {
        ($v:expr) => {
            o($v.into_pyobject(py)
                .map(|b| b.into_any().unbind())
                .unwrap_or_else(|_| py.None()))
        };
    }
    match err {
        Error::InvalidConfig {
            field,
            value,
            reason,
        } => raise::<exc::ConfigError>(
            py,
            msg,
            &[
                ("field", obj!(field)),
                ("value", obj!(value)),
                ("reason", obj!(reason)),
            ],
        ),
        Error::ConfigParse { origin, message } => raise::<exc::ConfigError>(
            py,
            msg,
            &[
                ("origin", obj!(origin.map(|p| p.display().to_string()))),
                ("reason", obj!(message)),
            ],
        ),
        Error::Io { path, .. } => {
            raise::<exc::TripodIOError>(py, msg, &[("path", obj!(path.display().to_string()))])
        }
        Error::NonFiniteAction {
            env_index,
            entry,
            joint,
            value,
        } => raise::<exc::NonFiniteActionError>(
            py,
            msg,
            &[
                ("env_index", obj!(env_index)),
                ("entry", obj!(entry)),
                ("joint", obj!(joint)),
                ("value", obj!(value)),
            ],
        ),
        Error::ActionOutOfRange {
            env_index,
            entry,
            joint,
            value,
            ..
        } => raise::<exc::ActionOutOfRangeError>(
            py,
            msg,
            &[
                ("env_index", obj!(env_index)),
                ("entry", obj!(entry)),
                ("joint", obj!(joint)),
                ("value", obj!(value)),
            ],
        ),
        Error::BufferSize {
            name,
            expected,
            actual,
        } => {
            let attrs = [
                ("name", obj!(name)),
                ("expected", obj!(expected)),
                ("actual", obj!(actual)),
            ];
            if name == "actions" || name == "action" {
                raise::<exc::ActionShapeError>(py, msg, &attrs)
            } else {
                raise::<exc::ShapeError>(py, msg, &attrs)
            }
        }
        Error::NeedsReset { env_index } => {
            raise::<exc::ResetNeeded>(py, msg, &[("env_index", obj!(env_index))])
        }
        other => raise::<exc::TripodError>(py, other.to_string(), &[]),
    }
}

/// Runs `f`, turning a panic into `tripod_gym.errors.InternalError` (a bug in tripod-gym,
/// never the caller's fault; the object stays usable only if the panic left it consistent).
pub fn guard<T>(py: Python<'_>, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(raise::<exc::InternalError>(
                py,
                format!("internal error in tripod-gym (please report): {what}"),
                &[],
            ))
        }
    }
}

/// Converts a policy error into the matching Python exception (`PolicySpecError`,
/// `PolicyFileError`, `PolicyMismatchError`, or the env error's class).
pub fn policy_to_py(py: Python<'_>, err: tripod_policies::Error) -> PyErr {
    use tripod_policies::Error as P;
    let msg = err.to_string();
    let s = |v: String| py_str(py, v);
    match err {
        P::Spec { spec, reason } => {
            raise::<exc::PolicySpecError>(py, msg, &[("spec", s(spec)), ("reason", s(reason))])
        }
        P::BadFile { path, reason } => raise::<exc::PolicyFileError>(
            py,
            msg,
            &[
                ("path", s(path.display().to_string())),
                ("reason", s(reason)),
            ],
        ),
        P::ContractMismatch { field, policy, env } => raise::<exc::PolicyMismatchError>(
            py,
            msg,
            &[("field", s(field)), ("policy", s(policy)), ("env", s(env))],
        ),
        P::BufferSize {
            name,
            expected,
            actual,
        } => to_py(
            py,
            Error::BufferSize {
                name,
                expected,
                actual,
            },
        ),
        P::Env(e) => to_py(py, e),
        P::Inference(_) => raise::<exc::PolicyError>(py, msg, &[]),
    }
}

/// A Rust string as a Python object (None if Python cannot make one).
pub fn py_str(py: Python<'_>, v: String) -> Py<PyAny> {
    v.into_pyobject(py)
        .map(|b| b.into_any().unbind())
        .unwrap_or_else(|_| py.None())
}
