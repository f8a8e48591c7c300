//! The protocol: its presets, validation and the paper's constants, for Python.

use crate::errors::IntoPyResult;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use uavtrack_core::protocol::{self as p, Protocol};

/// A named preset ("default" or "strict") as JSON.
#[pyfunction]
pub fn protocol_preset(py: Python<'_>, name: &str) -> PyResult<String> {
    Protocol::preset(name).map(|p| p.to_json()).py_err(py)
}

/// Validates a protocol's JSON; returns it normalised and its label ("default", "strict" or
/// "custom").
#[pyfunction]
pub fn validate_protocol(py: Python<'_>, protocol_json: &str) -> PyResult<(String, String)> {
    let protocol = Protocol::from_json(protocol_json).py_err(py)?;
    Ok((protocol.to_json(), protocol.label().to_string()))
}

/// Every constant of the paper that the core names, by name.
#[pyfunction]
pub fn protocol_constants(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("PRESETS", Protocol::PRESETS.to_vec())?;
    d.set_item("SUBSTITUTION_GROUPS", p::SUBSTITUTION_GROUPS.to_vec())?;
    d.set_item("CAMERA_WIDTH", p::CAMERA_WIDTH)?;
    d.set_item("CAMERA_HEIGHT", p::CAMERA_HEIGHT)?;
    d.set_item("CAMERA_HFOV_DEG", p::CAMERA_HFOV_DEG)?;
    d.set_item("CAMERA_MOUNT_BELOW_M", p::CAMERA_MOUNT_BELOW_M)?;
    d.set_item("CAMERA_PITCH_DEG", p::CAMERA_PITCH_DEG)?;
    d.set_item("POLICY_FRAME", p::POLICY_FRAME)?;
    d.set_item("HISTORY_FRAMES", p::HISTORY_FRAMES)?;
    d.set_item("CHUNK_LEN", p::CHUNK_LEN)?;
    d.set_item("ACTION_DIM", p::ACTION_DIM)?;
    d.set_item("STATE_DIM", p::STATE_DIM)?;
    d.set_item("TARGET_POSE_DIM", p::TARGET_POSE_DIM)?;
    d.set_item("CONTROL_HZ", p::CONTROL_HZ)?;
    d.set_item("TICKS_PER_STEP", p::TICKS_PER_STEP)?;
    d.set_item("MAX_HORIZONTAL_STEP_M", p::MAX_HORIZONTAL_STEP_M)?;
    d.set_item(
        "PEDESTRIAN_HORIZONTAL_STEP_M",
        p::PEDESTRIAN_HORIZONTAL_STEP_M,
    )?;
    d.set_item("MAX_VERTICAL_STEP_M", p::MAX_VERTICAL_STEP_M)?;
    d.set_item("MAX_YAW_STEP_DEG", p::MAX_YAW_STEP_DEG)?;
    d.set_item("PAPER_APF_MIN_ALTITUDE_M", p::PAPER_APF_MIN_ALTITUDE_M)?;
    d.set_item("MIN_ALTITUDE_M", p::MIN_ALTITUDE_M)?;
    d.set_item("UAV_RADIUS_M", p::UAV_RADIUS_M)?;
    d.set_item("VEHICLE_MAX_DISTANCE_M", p::VEHICLE_MAX_DISTANCE_M.to_vec())?;
    d.set_item(
        "PEDESTRIAN_MAX_DISTANCE_M",
        p::PEDESTRIAN_MAX_DISTANCE_M.to_vec(),
    )?;
    d.set_item("TOLERANCE_STEPS", p::TOLERANCE_STEPS)?;
    d.set_item("HORIZON_STEPS", p::HORIZON_STEPS)?;
    d.set_item("MAIN_TEXT_HORIZON_STEPS", p::MAIN_TEXT_HORIZON_STEPS)?;
    d.set_item("LEGACY_START_SCALE", p::LEGACY_START_SCALE)?;
    d.set_item("N_VEHICLES", p::N_VEHICLES)?;
    d.set_item("N_PEDESTRIANS", p::N_PEDESTRIANS)?;
    d.set_item("APF_MAX_REPULSION", p::APF_MAX_REPULSION)?;
    d.set_item("APF_MARGIN_PEDESTRIAN_M", p::APF_MARGIN_PEDESTRIAN_M)?;
    d.set_item("APF_MARGIN_VEHICLE_M", p::APF_MARGIN_VEHICLE_M)?;
    d.set_item("APF_MARGIN_STATIC_M", p::APF_MARGIN_STATIC_M)?;
    d.set_item("PERTURBATION_REGRESSION", p::PERTURBATION_REGRESSION)?;
    d.set_item("N_PROMPTS", p::N_PROMPTS)?;
    d.set_item("N_SEEN_PROMPTS", p::N_SEEN_PROMPTS)?;
    d.set_item("N_ZERO_SHOT_PROMPTS", p::N_ZERO_SHOT_PROMPTS)?;
    d.set_item("PAPER_LATENCY_S", p::PAPER_LATENCY_S)?;
    d.set_item("PAPER_LATENCY_SAMPLES", p::PAPER_LATENCY_SAMPLES)?;
    let weather = PyDict::new(py);
    for (name, lo, hi) in p::WEATHER_RANGES {
        weather.set_item(name, (lo, hi))?;
    }
    d.set_item("WEATHER_RANGES", weather)?;
    let table = PyDict::new(py);
    for (target, rows) in [
        ("vehicle", p::VEHICLE_START_TABLE),
        ("pedestrian", p::PEDESTRIAN_START_TABLE),
    ] {
        let per = PyDict::new(py);
        for (name, row) in ["close", "suitable", "far"].iter().zip(rows) {
            let r = PyDict::new(py);
            r.set_item("x", row.x)?;
            r.set_item("y", row.y)?;
            r.set_item("z", row.z)?;
            r.set_item("yaw", row.yaw.to_vec())?;
            per.set_item(*name, r)?;
        }
        table.set_item(target, per)?;
    }
    d.set_item("START_TABLE", table)?;
    Ok(d)
}
