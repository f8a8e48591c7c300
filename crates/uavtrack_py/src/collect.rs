//! Dataset collection: the collection's episode specs and expert episodes recorded in parallel.

use crate::gil::enter_core;
use crate::world::config;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use uavtrack_core::episode::EpisodeSpec;
use uavtrack_core::error::invalid;
use uavtrack_core::protocol::{Protocol, CAMERA_HEIGHT, CAMERA_WIDTH, CHUNK_LEN, POLICY_FRAME};
use uavtrack_core::recording::{
    collection_specs as core_specs, record_episodes, Recording, Source,
};
use uavtrack_core::Result;

/// The specs of collection episodes `start .. start + count` over `towns` (JSON: a list of
/// {key, town, cell, index, spec}), in order; episode `k` depends on (seed, k, towns,
/// protocol) alone.
#[pyfunction]
#[pyo3(signature = (towns, seed, start, count, protocol_json, threads = 0))]
pub fn collection_specs(
    py: Python<'_>,
    towns: Vec<String>,
    seed: u64,
    start: u64,
    count: usize,
    protocol_json: &str,
    threads: usize,
) -> PyResult<String> {
    enter_core(py, || {
        let protocol = Protocol::from_json(protocol_json)?;
        let episodes = core_specs(&towns, seed, start, count, &protocol, threads)?;
        Ok(serde_json::to_string(&episodes).unwrap_or_default())
    })
}

fn to_dict<'py>(py: Python<'py>, r: Recording) -> PyResult<Bound<'py, PyDict>> {
    let n = r.steps();
    let s = POLICY_FRAME;
    let d = PyDict::new(py);
    d.set_item(
        "frames",
        PyArray1::from_vec(py, r.frames).reshape([n, s, s, 3])?,
    )?;
    d.set_item("state", PyArray1::from_vec(py, r.state).reshape([n, 4])?)?;
    d.set_item(
        "action",
        PyArray1::from_vec(py, r.action).reshape([n, CHUNK_LEN, 4])?,
    )?;
    d.set_item(
        "plan",
        PyArray1::from_vec(py, r.plan).reshape([n, CHUNK_LEN, 4])?,
    )?;
    d.set_item(
        "target_pose",
        PyArray1::from_vec(py, r.target_pose).reshape([n, 4])?,
    )?;
    d.set_item(
        "target_box",
        PyArray1::from_vec(py, r.target_box).reshape([n, 4])?,
    )?;
    d.set_item(
        "uav_pose",
        PyArray1::from_vec(py, r.uav_pose).reshape([n, 4])?,
    )?;
    d.set_item("tracked", PyArray1::from_vec(py, r.tracked))?;
    if !r.native_frames.is_empty() {
        let shape = [n, CAMERA_HEIGHT, CAMERA_WIDTH, 3];
        let frames = PyArray1::from_vec(py, r.native_frames).reshape(shape)?;
        d.set_item("native_frames", frames)?;
    }
    d.set_item("spec_json", r.spec.to_json())?;
    d.set_item(
        "result_json",
        serde_json::to_string(&r.result).unwrap_or_default(),
    )?;
    Ok(d)
}

/// Runs episodes flown by `modes[i]` ("expert", "perturbed", "wander" or "servo") in parallel on
/// `threads` threads and records every step. Returns one dict per episode, in order: `frames`
/// uint8 [T, 224, 224, 3], `state` [T, 4], `action` and `plan` [T, 25, 4], `target_pose`,
/// `target_box` and `uav_pose` [T, 4] float32, `tracked` bool [T], `spec_json`, `result_json`; with `native`,
/// also `native_frames` uint8 [T, 600, 800, 3].
#[pyfunction]
#[pyo3(signature = (spec_jsons, modes, threads = 0, ticks_per_step = 5, native = false))]
pub fn record_expert_episodes<'py>(
    py: Python<'py>,
    spec_jsons: Vec<String>,
    modes: Vec<String>,
    threads: usize,
    ticks_per_step: usize,
    native: bool,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let recordings = enter_core(py, || {
        if modes.len() != spec_jsons.len() {
            return Err(invalid(
                "modes",
                format!("{} modes", modes.len()),
                &format!("one mode per spec ({})", spec_jsons.len()),
            ));
        }
        let episodes = spec_jsons
            .iter()
            .zip(&modes)
            .map(|(s, m)| Ok((EpisodeSpec::from_json(s)?, m.parse::<Source>()?)))
            .collect::<Result<Vec<_>>>()?;
        let config = config(ticks_per_step, true, false);
        config.validate()?;
        record_episodes(&episodes, &config, threads, native)
    })?;
    recordings.into_iter().map(|r| to_dict(py, r)).collect()
}

/// Adds this module's functions to `_core`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(collection_specs, m)?)?;
    m.add_function(wrap_pyfunction!(record_expert_episodes, m)?)?;
    Ok(())
}
