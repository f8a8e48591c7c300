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

/// One field of one step's output, typed by how it converts: a plain Python value for a single
/// step, one element of a stacked numpy array for a batch.
enum Field {
    Bool(bool),
    U32(u32),
    F32(f32),
    /// None in a single step, NaN in a batch.
    OptF32(Option<f32>),
    Vec4([f32; 4]),
    /// A box: a tuple or None in a single step, a row of 4 floats (NaN when absent) in a batch.
    OptBox(Option<[f32; 4]>),
    Str(&'static str),
    OptStr(Option<String>),
}

/// Every field of a step output, in one place for both converters: the single dict and the
/// batched one have these keys, with the same meaning.
fn fields(o: &StepOutput) -> [(&'static str, Field); 19] {
    use Field::*;
    [
        ("step", U32(o.step)),
        ("state", Vec4(o.state)),
        ("target_pose", Vec4(o.target_pose)),
        ("tracked", Bool(o.score.tracked)),
        ("valid_control", Bool(o.score.valid_control)),
        ("in_fov", Bool(o.score.in_fov)),
        ("visible_fraction", F32(o.visibility.visible_fraction)),
        ("fov_fraction", F32(o.visibility.fov_fraction)),
        ("distance", F32(o.score.distance)),
        ("in_range", Bool(o.score.in_range)),
        ("consecutive_misses", U32(o.score.consecutive_misses)),
        ("termination", Str(o.termination.as_str())),
        ("done", Bool(o.done())),
        (
            "collision",
            OptStr(o.collision.map(|c| format!("{c:?}").to_lowercase())),
        ),
        ("uav_pose", Vec4(pose4(&o.uav))),
        ("target_world_pose", Vec4(pose4(&o.target_world))),
        ("bbox", OptBox(o.visibility.bbox)),
        ("bbox_policy", OptBox(o.bbox_policy)),
        ("pixel_visible_fraction", OptF32(o.pixel_visible_fraction)),
    ]
}

impl Field {
    fn to_single<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(match self {
            Field::Bool(v) => v.into_pyobject(py)?.to_owned().into_any(),
            Field::U32(v) => v.into_pyobject(py)?.into_any(),
            Field::F32(v) => v.into_pyobject(py)?.into_any(),
            Field::OptF32(v) => v.into_pyobject(py)?.into_any(),
            Field::Vec4(v) => PyArray1::from_slice(py, v).into_any(),
            Field::OptBox(v) => v.map(|b| (b[0], b[1], b[2], b[3])).into_pyobject(py)?,
            Field::Str(v) => v.into_pyobject(py)?.into_any(),
            Field::OptStr(v) => v.into_pyobject(py)?.into_any(),
        })
    }
}

/// The same field of every step of a batch as one numpy array with a leading axis: bool,
/// uint32 and float32 arrays, float32 `[N, 4]` for poses and boxes (an absent box or pixel
/// fraction is NaN), object arrays of str (None for no collision) for the names.
fn stack<'py>(py: Python<'py>, column: &[&Field]) -> PyResult<Bound<'py, PyAny>> {
    let n = column.len();
    // Every row has the same variant for a key (`fields` fixes it), so the first row's variant
    // decides the array; a row of another variant cannot occur and would read as NaN or false.
    let bools = || -> Vec<bool> {
        column
            .iter()
            .map(|v| matches!(v, Field::Bool(true)))
            .collect()
    };
    let u32s = || -> Vec<u32> {
        column
            .iter()
            .map(|v| if let Field::U32(x) = v { *x } else { 0 })
            .collect()
    };
    Ok(match column.first() {
        Some(Field::Bool(_)) => PyArray1::from_vec(py, bools()).into_any(),
        Some(Field::U32(_)) => PyArray1::from_vec(py, u32s()).into_any(),
        Some(Field::F32(_) | Field::OptF32(_)) => PyArray1::from_vec(
            py,
            column
                .iter()
                .map(|v| match v {
                    Field::F32(x) | Field::OptF32(Some(x)) => *x,
                    _ => f32::NAN,
                })
                .collect::<Vec<f32>>(),
        )
        .into_any(),
        Some(Field::Vec4(_) | Field::OptBox(_)) => {
            let flat: Vec<f32> = column
                .iter()
                .flat_map(|v| match v {
                    Field::Vec4(x) | Field::OptBox(Some(x)) => *x,
                    _ => [f32::NAN; 4],
                })
                .collect();
            PyArray1::from_vec(py, flat).reshape([n, 4])?.into_any()
        }
        Some(Field::Str(_) | Field::OptStr(_)) | None => {
            let items = column
                .iter()
                .map(|v| v.to_single(py).map(Bound::unbind))
                .collect::<PyResult<Vec<Py<PyAny>>>>()?;
            PyArray1::from_vec(py, items).into_any()
        }
    })
}

/// One step's output as a dict of plain Python values and small numpy arrays.
pub fn step_to_dict<'py>(py: Python<'py>, o: &StepOutput) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (key, value) in fields(o) {
        d.set_item(key, value.to_single(py)?)?;
    }
    Ok(d)
}

/// A batch of step outputs as a dict with the keys of [`step_to_dict`], each value the single
/// steps' values stacked along a leading axis (see [`stack`]).
pub fn steps_to_dict<'py>(py: Python<'py>, outs: &[StepOutput]) -> PyResult<Bound<'py, PyDict>> {
    let rows: Vec<_> = outs.iter().map(fields).collect();
    let d = PyDict::new(py);
    let Some(first) = rows.first() else {
        return Ok(d);
    };
    for (j, (key, _)) in first.iter().enumerate() {
        let column: Vec<&Field> = rows.iter().map(|r| &r[j].1).collect();
        d.set_item(*key, stack(py, &column)?)?;
    }
    Ok(d)
}
