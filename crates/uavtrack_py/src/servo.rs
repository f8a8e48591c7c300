//! The `servo` baseline's pursuit controller (`uavtrack_core::servo`), one chunk per row.

use crate::errors::IntoPyResult;
use crate::gil::enter_core;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use uavtrack_core::actors::TargetType;
use uavtrack_core::error::invalid;
use uavtrack_core::protocol::CHUNK_LEN;
use uavtrack_core::scoring::DistanceCategory;
use uavtrack_core::servo::{coast, servo_chunk, ServoGoal};
use uavtrack_core::Result;

fn rows(name: &str, a: &PyReadonlyArray2<'_, f32>, n: usize) -> Result<Vec<[f32; 4]>> {
    let view = a.as_array();
    if view.shape() != [n, 4] {
        return Err(invalid(
            name,
            format!("shape {:?}", view.shape()),
            &format!("float32 [{n}, 4], a row per instruction"),
        ));
    }
    Ok(view
        .rows()
        .into_iter()
        .map(|r| [r[0], r[1], r[2], r[3]])
        .collect())
}

/// The controller's chunks `[B, 25, 4]` from pose estimates `[B, 4]` (a row with NaN hovers),
/// the estimates one step before `[B, 4]` (NaN: none), and each row's target type and
/// distance category.
#[pyfunction]
pub fn servo_chunks<'py>(
    py: Python<'py>,
    estimates: PyReadonlyArray2<'py, f32>,
    previous: PyReadonlyArray2<'py, f32>,
    target_types: Vec<String>,
    distances: Vec<String>,
) -> PyResult<Bound<'py, PyArray3<f32>>> {
    let n = target_types.len();
    let now = rows("estimates", &estimates, n).py_err(py)?;
    let before = rows("previous", &previous, n).py_err(py)?;
    let flat = enter_core(py, || {
        if distances.len() != n {
            return Err(invalid(
                "distances",
                distances.len(),
                &format!("one per target type ({n})"),
            ));
        }
        let mut flat = Vec::with_capacity(n * CHUNK_LEN * 4);
        for i in 0..n {
            let goal = ServoGoal::of(
                target_types[i].parse::<TargetType>()?,
                distances[i].parse::<DistanceCategory>()?,
            );
            flat.extend(servo_chunk(now[i], Some(before[i]), goal).iter().flatten());
        }
        Ok(flat)
    })?;
    PyArray1::from_vec(py, flat).reshape([n, CHUNK_LEN, 4])
}

/// Estimates `previous` `[B, 4]` carried one step by the UAV's motion `states` `[B, 4]` (S_t).
#[pyfunction]
pub fn servo_coast<'py>(
    py: Python<'py>,
    previous: PyReadonlyArray2<'py, f32>,
    states: PyReadonlyArray2<'py, f32>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let n = previous.as_array().nrows();
    let before = rows("previous", &previous, n).py_err(py)?;
    let motion = rows("states", &states, n).py_err(py)?;
    let flat: Vec<f32> = before
        .iter()
        .zip(&motion)
        .flat_map(|(p, s)| coast(*p, *s))
        .collect();
    PyArray1::from_vec(py, flat).reshape([n, 4])
}
