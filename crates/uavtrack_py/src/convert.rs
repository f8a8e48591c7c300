//! Conversions at the boundary: numpy action chunks in, step outputs and results out.

use crate::errors::invalid_action;
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use uavtrack_core::world::{Chunk, StepOutput, CHUNK_LEN};

/// Reads a float32 array of shape `lead + [25, 4]` (C-contiguous or not) into chunks, naming
/// what is wrong otherwise.
pub fn chunks_from(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    lead: Option<usize>,
) -> PyResult<Vec<Chunk>> {
    let expected = match lead {
        Some(n) => format!("float32 array of shape ({n}, {CHUNK_LEN}, 4)"),
        None => format!("float32 array of shape ({CHUNK_LEN}, 4)"),
    };
    let untyped = obj.cast::<PyUntypedArray>().map_err(|_| {
        invalid_action(
            py,
            format!("actions must be a numpy {expected}; got {}", type_name(obj)),
        )
    })?;
    let dtype = untyped.dtype();
    let arr = obj.cast::<PyArrayDyn<f32>>().map_err(|_| {
        invalid_action(
            py,
            format!(
                "actions must be a {expected}; got dtype {}",
                dtype.str().map(|s| s.to_string()).unwrap_or_default()
            ),
        )
    })?;
    let shape = arr.shape().to_vec();
    let ok = match lead {
        Some(n) => shape.len() == 3 && shape[0] == n && shape[1] == CHUNK_LEN && shape[2] == 4,
        None => shape.len() == 2 && shape[0] == CHUNK_LEN && shape[1] == 4,
    };
    if !ok {
        return Err(invalid_action(
            py,
            format!("actions must be a {expected}; got shape {shape:?}"),
        ));
    }
    let ro = arr.readonly();
    let view = ro.as_array();
    let n = lead.unwrap_or(1);
    let mut out = vec![[[0.0f32; 4]; CHUNK_LEN]; n];
    for (k, v) in view.iter().enumerate() {
        out[k / (CHUNK_LEN * 4)][(k / 4) % CHUNK_LEN][k % 4] = *v;
    }
    Ok(out)
}

fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "an unknown type".into())
}

pub fn chunk_to_py<'py>(py: Python<'py>, c: &Chunk) -> Bound<'py, numpy::PyArray2<f32>> {
    let flat: Vec<f32> = c.iter().flatten().copied().collect();
    PyArray1::from_vec(py, flat)
        .reshape([CHUNK_LEN, 4])
        .expect("25x4 reshape of 100 values")
}

pub fn pose4(p: &uavtrack_core::geometry::Pose4) -> [f32; 4] {
    [p.x, p.y, p.z, p.yaw]
}

/// One step's output as a dict of plain Python values and small numpy arrays.
pub fn step_to_dict<'py>(py: Python<'py>, o: &StepOutput) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("step", o.step)?;
    d.set_item("state", PyArray1::from_slice(py, &o.state))?;
    d.set_item("target_pose", PyArray1::from_slice(py, &o.target_pose))?;
    d.set_item("tracked", o.score.tracked)?;
    d.set_item("valid_control", o.score.valid_control)?;
    d.set_item("in_fov", o.score.in_fov)?;
    d.set_item("visible_fraction", o.visibility.visible_fraction)?;
    d.set_item("fov_fraction", o.visibility.fov_fraction)?;
    d.set_item("distance", o.score.distance)?;
    d.set_item("in_range", o.score.in_range)?;
    d.set_item("consecutive_misses", o.score.consecutive_misses)?;
    d.set_item("termination", o.termination.as_str())?;
    d.set_item("done", o.done())?;
    d.set_item(
        "collision",
        o.collision.map(|c| format!("{c:?}").to_lowercase()),
    )?;
    d.set_item("uav_pose", PyArray1::from_slice(py, &pose4(&o.uav)))?;
    d.set_item(
        "target_world_pose",
        PyArray1::from_slice(py, &pose4(&o.target_world)),
    )?;
    d.set_item("bbox", o.visibility.bbox.map(|b| (b[0], b[1], b[2], b[3])))?;
    d.set_item(
        "bbox_policy",
        o.bbox_policy.map(|b| (b[0], b[1], b[2], b[3])),
    )?;
    d.set_item("pixel_visible_fraction", o.pixel_visible_fraction)?;
    Ok(d)
}
