//! `uavtrack._core.World`: one episode's world.

use crate::convert::{chunk_to_py, chunks_from, step_to_dict};
use crate::errors::IntoPyResult;
use crate::gil::enter_core;
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use uavtrack_core::episode::EpisodeSpec;
use uavtrack_core::expert::ExpertMode;
use uavtrack_core::world::{World, WorldConfig};

pub fn parse_mode(py: Python<'_>, mode: &str) -> PyResult<ExpertMode> {
    match mode {
        "expert" => Ok(ExpertMode::Expert),
        "perturbed" => Ok(ExpertMode::Perturbed),
        other => Err(uavtrack_core::CoreError::InvalidParameter {
            name: "mode".into(),
            got: format!("{other:?}"),
            expected: "\"expert\" or \"perturbed\"".into(),
        })
        .py_err(py),
    }
}

pub fn config(ticks_per_step: usize) -> WorldConfig {
    WorldConfig {
        ticks_per_step,
        ..WorldConfig::default()
    }
}

#[pyclass(name = "World", module = "uavtrack._core")]
pub struct PyWorld {
    inner: World,
}

#[pymethods]
impl PyWorld {
    #[new]
    #[pyo3(signature = (spec_json, ticks_per_step = 5))]
    fn new(py: Python<'_>, spec_json: &str, ticks_per_step: usize) -> PyResult<Self> {
        let inner = enter_core(py, || {
            World::new(EpisodeSpec::from_json(spec_json)?, config(ticks_per_step))
        })?;
        Ok(Self { inner })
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
