//! `uavtrack._core.World`: one episode's world.

use crate::convert::{chunk_to_py, chunks_from, step_to_dict};
use crate::errors::IntoPyResult;
use crate::gil::enter_core;
use numpy::{PyArray1, PyArray2, PyArray3, PyArray4, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use uavtrack_core::episode::EpisodeSpec;
use uavtrack_core::expert::ExpertMode;
use uavtrack_core::render::{Frame, RenderOptions};
use uavtrack_core::world::{World, WorldConfig};

pub fn parse_mode(py: Python<'_>, mode: &str) -> PyResult<ExpertMode> {
    mode.parse::<ExpertMode>().py_err(py)
}

pub fn config(ticks_per_step: usize, images: bool, antialias: bool) -> WorldConfig {
    WorldConfig {
        ticks_per_step,
        images,
        antialias,
        ..WorldConfig::default()
    }
}

/// A frame's RGB as a numpy uint8 [H, W, 3] array that takes over the buffer (no copy).
pub fn rgb_to_py(py: Python<'_>, f: Frame) -> PyResult<Bound<'_, PyArray3<u8>>> {
    let (h, w) = (f.height, f.width);
    PyArray1::from_vec(py, f.rgb).reshape([h, w, 3])
}

#[pyclass(name = "World", module = "uavtrack._core")]
pub struct PyWorld {
    inner: World,
}

impl PyWorld {
    /// Renders the camera view with the GIL released, both image bands in parallel.
    fn render_frame(&self, py: Python<'_>, native: bool, antialias: bool) -> PyResult<Frame> {
        let world = &self.inner;
        let opts = RenderOptions {
            native,
            antialias,
            bands: 2,
            ..RenderOptions::default()
        };
        enter_core(py, || Ok(world.render(&opts)))
    }
}

#[pymethods]
impl PyWorld {
    #[new]
    #[pyo3(signature = (spec_json, ticks_per_step = 5, images = false, antialias = false))]
    fn new(
        py: Python<'_>,
        spec_json: &str,
        ticks_per_step: usize,
        images: bool,
        antialias: bool,
    ) -> PyResult<Self> {
        let inner = enter_core(py, || {
            World::new(
                EpisodeSpec::from_json(spec_json)?,
                config(ticks_per_step, images, antialias),
            )
        })?;
        Ok(Self { inner })
    }

    /// The policy's frame history, uint8 [4, 224, 224, 3] (t-3 .. t), or None without images.
    fn images<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyArray4<u8>>>> {
        let Some(frames) = self.inner.images() else {
            return Ok(None);
        };
        let s = self.inner.config.camera.policy_size as usize;
        Ok(Some(
            PyArray1::from_slice(py, frames).reshape([4, s, s, 3])?,
        ))
    }

    /// Renders the camera now: the 224x224 policy frame, or the 800x600 native frame.
    #[pyo3(signature = (native = false, antialias = false))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        native: bool,
        antialias: bool,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let frame = self.render_frame(py, native, antialias)?;
        rgb_to_py(py, frame)
    }

    /// Renders the camera now with its buffers: `rgb` [H, W, 3] uint8, `depth` [H, W] float32
    /// (metres along the optical axis, inf for sky and padding), `ids` [H, W] uint32
    /// (0 = scene, actor index + 1).
    #[pyo3(signature = (native = false, antialias = false))]
    fn render_buffers<'py>(
        &self,
        py: Python<'py>,
        native: bool,
        antialias: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mut frame = self.render_frame(py, native, antialias)?;
        let (h, w) = (frame.height, frame.width);
        let d = PyDict::new(py);
        d.set_item(
            "depth",
            PyArray1::from_vec(py, std::mem::take(&mut frame.depth)).reshape([h, w])?,
        )?;
        d.set_item(
            "ids",
            PyArray1::from_vec(py, std::mem::take(&mut frame.ids)).reshape([h, w])?,
        )?;
        d.set_item("rgb", rgb_to_py(py, frame)?)?;
        Ok(d)
    }

    /// A top-down map of the town with the actors, the target (ringed) and the UAV (arrow).
    #[pyo3(signature = (size = 1024))]
    fn render_topdown<'py>(
        &self,
        py: Python<'py>,
        size: usize,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let world = &self.inner;
        let frame = enter_core(py, || world.render_topdown(size))?;
        rgb_to_py(py, frame)
    }

    /// Executes an action chunk (float32 [25, 4]); returns the step's output dict.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let chunk = chunks_from(py, actions, None)?[0];
        let world = &mut self.inner;
        let out = enter_core(py, || world.step(&chunk))?;
        step_to_dict(py, &out)
    }

    /// The privileged expert's chunk for the current state (advances the expert's own state).
    #[pyo3(signature = (mode = "expert"))]
    fn expert_action<'py>(
        &mut self,
        py: Python<'py>,
        mode: &str,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let mode = parse_mode(py, mode)?;
        let world = &mut self.inner;
        let chunk = enter_core(py, || Ok(world.expert_chunk(mode)))?;
        Ok(chunk_to_py(py, &chunk))
    }

    /// The latest output (after reset: the start, with step 0).
    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        step_to_dict(py, self.inner.last())
    }

    fn result_json(&self) -> String {
        serde_json::to_string(&self.inner.result()).unwrap_or_default()
    }

    #[getter]
    fn spec_json(&self) -> String {
        self.inner.spec.to_json()
    }

    #[getter]
    fn done(&self) -> bool {
        self.inner.done()
    }

    #[getter]
    fn steps(&self) -> u32 {
        self.inner.scorer.steps
    }

    #[getter]
    fn target_index(&self) -> usize {
        self.inner.spec.target
    }

    /// Attributes of every actor as JSON (a list, target at `target_index`), each with its
    /// instruction `phrase` and, for vehicles, its `color_name`.
    fn actor_attributes_json(&self) -> String {
        let attrs: Vec<serde_json::Value> = self
            .inner
            .actors
            .list
            .iter()
            .map(|a| {
                let mut v = serde_json::to_value(&a.attrs).unwrap_or_default();
                v["phrase"] = a.attrs.phrase().into();
                v["color_name"] = a.attrs.color_name().into();
                v
            })
            .collect();
        serde_json::to_string(&attrs).unwrap_or_default()
    }

    /// Actor poses [N, 4] (x, y, z, yaw of the box centre), half extents [N, 3] and velocities [N, 3].
    fn actor_state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let list = &self.inner.actors.list;
        let n = list.len();
        let poses: Vec<f32> = list
            .iter()
            .flat_map(|a| [a.pose.x, a.pose.y, a.pose.z, a.pose.yaw])
            .collect();
        let half: Vec<f32> = list
            .iter()
            .flat_map(|a| [a.half.x, a.half.y, a.half.z])
            .collect();
        let vel: Vec<f32> = list
            .iter()
            .flat_map(|a| [a.velocity.x, a.velocity.y, a.velocity.z])
            .collect();
        let d = PyDict::new(py);
        d.set_item("poses", PyArray1::from_vec(py, poses).reshape([n, 4])?)?;
        d.set_item(
            "half_extents",
            PyArray1::from_vec(py, half).reshape([n, 3])?,
        )?;
        d.set_item("velocities", PyArray1::from_vec(py, vel).reshape([n, 3])?)?;
        Ok(d)
    }
}
