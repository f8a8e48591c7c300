//! `uavtrack._core.VecWorld`: N worlds stepped together on a rayon pool, GIL released.

use crate::convert::{chunks_from, steps_to_dict};
use crate::errors::IntoPyResult;
use crate::gil::enter_core;
use crate::world::{config, parse_mode};
use numpy::{PyArray1, PyArray3, PyArray5, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use uavtrack_core::episode::EpisodeSpec;
use uavtrack_core::error::invalid;
use uavtrack_core::runner::VecWorld;
use uavtrack_core::world::{StepOutput, CHUNK_LEN};

#[pyclass(name = "VecWorld", module = "uavtrack._core")]
pub struct PyVecWorld {
    inner: VecWorld,
}

#[pymethods]
impl PyVecWorld {
    #[new]
    #[pyo3(signature = (spec_jsons, threads = 0, ticks_per_step = 5, images = false))]
    fn new(
        py: Python<'_>,
        spec_jsons: Vec<String>,
        threads: usize,
        ticks_per_step: usize,
        images: bool,
    ) -> PyResult<Self> {
        let inner = enter_core(py, || {
            let specs = spec_jsons
                .iter()
                .map(|s| EpisodeSpec::from_json(s))
                .collect::<Result<Vec<_>, _>>()?;
            VecWorld::new(specs, config(ticks_per_step, images, false), threads)
        })?;
        Ok(Self { inner })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Steps every running world with its chunk (float32 [N, 25, 4]); finished worlds hold.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let chunks = chunks_from(py, actions, Some(self.inner.len()))?;
        let inner = &mut self.inner;
        let outs = enter_core(py, || inner.step(&chunks))?;
        steps_to_dict(py, &outs)
    }

    /// The expert's chunks for all worlds, float32 [N, 25, 4]; with `plan`, its continuous
    /// plans (the collections' `action.plan`).
    #[pyo3(signature = (mode = "expert", plan = false))]
    fn expert_actions<'py>(
        &mut self,
        py: Python<'py>,
        mode: &str,
        plan: bool,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let mode = parse_mode(py, mode)?;
        let inner = &mut self.inner;
        let chunks = enter_core(py, || {
            Ok(if plan {
                inner.expert_plans(mode)
            } else {
                inner.expert_chunks(mode)
            })
        })?;
        let n = chunks.len();
        let flat: Vec<f32> = chunks.iter().flatten().flatten().copied().collect();
        PyArray1::from_vec(py, flat).reshape([n, CHUNK_LEN, 4])
    }

    /// Starts a new episode in world `index`; returns its first output (a batch of one).
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        index: usize,
        spec_json: &str,
    ) -> PyResult<Bound<'py, PyDict>> {
        let inner = &mut self.inner;
        let out = enter_core(py, || {
            let spec = EpisodeSpec::from_json(spec_json)?;
            inner.reset(index, spec).copied()
        })?;
        steps_to_dict(py, &[out])
    }

    /// The latest outputs of all worlds.
    fn observation<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let outs: Vec<StepOutput> = self.inner.worlds.iter().map(|w| *w.last()).collect();
        steps_to_dict(py, &outs)
    }

    /// The frame histories of the worlds at `indices` (all worlds by default), uint8
    /// [K, 4, 224, 224, 3]; None without images.
    #[pyo3(signature = (indices = None))]
    fn images<'py>(
        &self,
        py: Python<'py>,
        indices: Option<Vec<usize>>,
    ) -> PyResult<Option<Bound<'py, PyArray5<u8>>>> {
        let n = self.inner.len();
        let picked: Vec<usize> = indices.unwrap_or_else(|| (0..n).collect());
        if let Some(&bad) = picked.iter().find(|&&i| i >= n) {
            return Err(invalid(
                "indices",
                bad,
                &format!("world indices in [0, {n})"),
            ))
            .py_err(py);
        }
        let s = self.inner.worlds[0].config.camera.policy_size as usize;
        let mut flat = Vec::with_capacity(picked.len() * 4 * s * s * 3);
        for &i in &picked {
            match self.inner.worlds[i].images() {
                Some(f) => flat.extend_from_slice(f),
                None => return Ok(None),
            }
        }
        Ok(Some(PyArray1::from_vec(py, flat).reshape([
            picked.len(),
            4,
            s,
            s,
            3,
        ])?))
    }

    /// World `index`'s episode result as JSON.
    fn result_json(&self, py: Python<'_>, index: usize) -> PyResult<String> {
        let n = self.inner.len();
        match self.inner.worlds.get(index) {
            Some(w) => Ok(serde_json::to_string(&w.result()).unwrap_or_default()),
            None => Err(invalid(
                "index",
                index,
                &format!("a world index in [0, {n})"),
            ))
            .py_err(py),
        }
    }

    fn results_json(&self) -> Vec<String> {
        self.inner
            .worlds
            .iter()
            .map(|w| serde_json::to_string(&w.result()).unwrap_or_default())
            .collect()
    }

    fn spec_jsons(&self) -> Vec<String> {
        self.inner.worlds.iter().map(|w| w.spec.to_json()).collect()
    }
}
