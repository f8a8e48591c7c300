//! Bridges the core's `CoreError` to the Python exception hierarchy of `uavtrack.errors`.
//!
//! The classes live in Python so that they can subclass both `UavTrackError` and the matching
//! built-in (`ValueError`, `RuntimeError`); this module looks them up when an error is raised.

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use uavtrack_core::CoreError;

fn raise(py: Python<'_>, class: &str, message: String, fallback_value_error: bool) -> PyErr {
    let made = py
        .import("uavtrack.errors")
        .and_then(|m| m.getattr(class))
        .and_then(|cls| cls.call1((message.clone(),)));
    match made {
        Ok(exc) => PyErr::from_value(exc),
        Err(_) if fallback_value_error => PyValueError::new_err(message),
        Err(_) => PyRuntimeError::new_err(message),
    }
}

/// The Python exception for a core error.
pub fn to_py(py: Python<'_>, e: CoreError) -> PyErr {
    let msg = e.to_string();
    match e {
        CoreError::UnknownTown { .. } => raise(py, "UnknownTownError", msg, true),
        CoreError::InvalidParameter { .. } => raise(py, "InvalidParameterError", msg, true),
        CoreError::ActionShape { .. } => raise(py, "InvalidActionError", msg, true),
        CoreError::EpisodeNotRunning(_) => raise(py, "EpisodeNotRunningError", msg, false),
        CoreError::Sampling { .. } => raise(py, "SamplingError", msg, false),
        CoreError::Spec(_) | CoreError::EpisodeResult(_) => raise(py, "SpecError", msg, true),
    }
}

/// A shape or dtype error found at the boundary, before the core is called.
pub fn invalid_action(py: Python<'_>, message: String) -> PyErr {
    raise(py, "InvalidActionError", message, true)
}

/// A Rust panic caught before it could cross into Python.
pub fn internal(py: Python<'_>, message: String) -> PyErr {
    raise(
        py,
        "InternalError",
        format!("internal error in uavtrack's core (please report): {message}"),
        false,
    )
}

/// Extension for `Result<T, CoreError>`.
pub trait IntoPyResult<T> {
    fn py_err(self, py: Python<'_>) -> PyResult<T>;
}

impl<T> IntoPyResult<T> for Result<T, CoreError> {
    fn py_err(self, py: Python<'_>) -> PyResult<T> {
        self.map_err(|e| to_py(py, e))
    }
}
