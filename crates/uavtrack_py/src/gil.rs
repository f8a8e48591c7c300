//! Runs core work with the GIL released and panics caught, so that other Python threads keep
//! running and no Rust panic ever reaches Python.

use crate::errors::{internal, to_py};
use pyo3::prelude::*;
use std::panic::{catch_unwind, AssertUnwindSafe};
use uavtrack_core::CoreError;

/// Calls `f` without the GIL; a core error becomes its Python exception, a panic an `InternalError`.
pub fn enter_core<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: FnOnce() -> Result<T, CoreError> + Send,
    T: Send,
{
    match py.detach(|| catch_unwind(AssertUnwindSafe(f))) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(py, e)),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(internal(py, msg))
        }
    }
}
