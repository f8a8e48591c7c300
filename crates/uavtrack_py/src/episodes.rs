//! Module-level functions: episode sampling, built-in closed-loop runs, the camera.

use crate::errors::IntoPyResult;
use crate::gil::enter_core;
use crate::world::config;
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use uavtrack_core::actors::TargetType;
use uavtrack_core::episode::EpisodeSpec;
use uavtrack_core::error::invalid;
use uavtrack_core::geometry::{CameraModel, Pose4, Vec3};
use uavtrack_core::protocol::Protocol;
use uavtrack_core::runner::{run_episodes, BuiltinPolicy};
use uavtrack_core::scoring::DistanceCategory;
use uavtrack_core::Result;

/// Samples an episode spec under a protocol (JSON; the default preset if None); returns it as JSON.
#[pyfunction]
#[pyo3(signature = (town, seed, target_type, distance, *, protocol = None, phrase = None))]
pub fn sample_spec(
    py: Python<'_>,
    town: &str,
    seed: u64,
    target_type: &str,
    distance: &str,
    protocol: Option<&str>,
    phrase: Option<&str>,
) -> PyResult<String> {
    enter_core(py, || {
        let protocol = match protocol {
            Some(text) => Protocol::from_json(text)?,
            None => Protocol::default(),
        };
        EpisodeSpec::sample_for(
            town,
            seed,
            target_type.parse::<TargetType>()?,
            distance.parse::<DistanceCategory>()?,
            &protocol,
            phrase,
        )
        .map(|s| s.to_json())
    })
}

/// The seen instruction vocabulary as JSON: a list of {target_type, phrase, distance,
/// instruction}.
#[pyfunction]
pub fn seen_instructions() -> String {
    serde_json::to_string(&uavtrack_core::instructions::seen_instructions()).unwrap_or_default()
}

/// Validates a spec JSON and returns it normalised.
#[pyfunction]
pub fn validate_spec(py: Python<'_>, spec_json: &str) -> PyResult<String> {
    enter_core(py, || {
        EpisodeSpec::from_json(spec_json).map(|s| s.to_json())
    })
}

/// Runs episodes to their end with a built-in policy ("expert", "perturbed", "hover") in
/// parallel; returns one result dict per spec.
#[pyfunction]
#[pyo3(signature = (spec_jsons, policy, threads = 0, ticks_per_step = 5))]
pub fn run_builtin<'py>(
    py: Python<'py>,
    spec_jsons: Vec<String>,
    policy: &str,
    threads: usize,
    ticks_per_step: usize,
) -> PyResult<Bound<'py, PyAny>> {
    let results = enter_core(py, || {
        let policy = BuiltinPolicy::parse(policy)?;
        let specs = spec_jsons
            .iter()
            .map(|s| EpisodeSpec::from_json(s))
            .collect::<Result<Vec<_>>>()?;
        let config = config(ticks_per_step, false, false);
        config.validate()?;
        run_episodes(&specs, policy, &config, threads)
    })?;
    Ok(pythonize::pythonize(py, &results)?)
}

fn pose_of(p: [f32; 4]) -> Pose4 {
    Pose4::new(p[0], p[1], p[2], p[3])
}

/// Projects world points [N, 3] through the camera of a UAV at `uav_pose` (x, y, z, yaw).
///
/// Returns a dict: `camera` [N, 3] (optical frame: x right, y down, z forward), `native` [N, 2]
/// and `policy` [N, 2] pixel coordinates (NaN behind the camera), `in_image` [N] bool.
#[pyfunction]
pub fn project_points<'py>(
    py: Python<'py>,
    uav_pose: [f32; 4],
    points: PyReadonlyArray2<'py, f32>,
) -> PyResult<Bound<'py, PyDict>> {
    let view = points.as_array();
    if view.ncols() != 3 {
        return Err(invalid(
            "points",
            format!("shape {:?}", view.shape()),
            "float32 array of shape (N, 3)",
        ))
        .py_err(py);
    }
    let cam = CameraModel::default();
    let pose = cam.pose(&pose_of(uav_pose));
    let mut pts: Vec<Vec3> = view
        .rows()
        .into_iter()
        .map(|r| Vec3::new(r[0], r[1], r[2]))
        .collect();
    pose.world_to_camera_batch(&mut pts);
    let n = pts.len();
    let mut native = Vec::with_capacity(2 * n);
    let mut policy = Vec::with_capacity(2 * n);
    let mut inside = Vec::with_capacity(n);
    for p in &pts {
        match cam.project_camera(*p) {
            Some(px) => {
                let q = cam.to_policy(px);
                native.extend([px.0, px.1]);
                policy.extend([q.0, q.1]);
                inside.push(cam.in_image(px));
            }
            None => {
                native.extend([f32::NAN; 2]);
                policy.extend([f32::NAN; 2]);
                inside.push(false);
            }
        }
    }
    let d = PyDict::new(py);
    let camera: Vec<f32> = pts.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    d.set_item("camera", PyArray1::from_vec(py, camera).reshape([n, 3])?)?;
    d.set_item("native", PyArray1::from_vec(py, native).reshape([n, 2])?)?;
    d.set_item("policy", PyArray1::from_vec(py, policy).reshape([n, 2])?)?;
    d.set_item("in_image", PyArray1::from_vec(py, inside))?;
    Ok(d)
}

/// The camera model as a dict (intrinsics and mount).
#[pyfunction]
pub fn camera_model(py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
    let cam = CameraModel::default();
    let d = PyDict::new(py);
    d.set_item("width", cam.width)?;
    d.set_item("height", cam.height)?;
    d.set_item("hfov_deg", cam.hfov_deg)?;
    d.set_item("vfov_deg", cam.vfov_deg())?;
    d.set_item("focal_px", cam.focal())?;
    d.set_item("mount", cam.mount)?;
    d.set_item("pitch_deg", cam.pitch_deg)?;
    d.set_item("policy_size", cam.policy_size)?;
    d.set_item("letterbox_content", cam.letterbox_content())?;
    d.set_item("letterbox_offset", cam.letterbox_offset())?;
    Ok(d)
}

/// The target pose `P_t` of `target` (x, y, z, yaw) seen from `uav` (x, y, z, yaw), body frame.
#[pyfunction]
pub fn relative_pose(uav: [f32; 4], target: [f32; 4]) -> [f32; 4] {
    uavtrack_core::geometry::relative_pose(&pose_of(uav), &pose_of(target))
}

/// Benchmark helper: renders the start view of `spec_json` `frames` times, frame-parallel on
/// `threads` threads, and returns the elapsed seconds (the renderer's throughput, measured
/// without Python in the loop).
#[pyfunction]
#[pyo3(signature = (spec_json, frames, native = false, threads = 0))]
pub fn benchmark_render(
    py: Python<'_>,
    spec_json: &str,
    frames: usize,
    native: bool,
    threads: usize,
) -> PyResult<f64> {
    enter_core(py, || {
        let world = uavtrack_core::world::World::new(
            EpisodeSpec::from_json(spec_json)?,
            config(5, false, false),
        )?;
        let opts = uavtrack_core::render::RenderOptions {
            native,
            ..Default::default()
        };
        world.time_renders(&opts, frames, threads)
    })
}
