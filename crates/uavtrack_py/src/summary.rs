//! `Summarizer` and `summarize`: episode results into the core's one aggregation
//! (`uavtrack_core::summary`). Results come in as Python dicts and the summary goes out as
//! Python objects, each converted once; no JSON text crosses.

use crate::errors::IntoPyResult;
use crate::gil::enter_core;
use pyo3::prelude::*;
use pyo3::types::PySequence;
use pythonize::{depythonize, pythonize};
use serde::Deserialize;
use uavtrack_core::scoring::EpisodeResult;
use uavtrack_core::summary::Summarizer;
use uavtrack_core::CoreError;

/// An episode line as the summary reads it: the core's result and the zero-shot group.
#[derive(Deserialize)]
struct ScoredEpisode {
    #[serde(flatten)]
    result: EpisodeResult,
    #[serde(default)]
    group: Option<String>,
}

fn scored(episode: &Bound<'_, PyAny>) -> Result<ScoredEpisode, CoreError> {
    depythonize(episode).map_err(|e| CoreError::EpisodeResult(e.to_string()))
}

/// Episode results added one at a time, with the running SR and ATF; `summary()` aggregates.
#[pyclass(name = "Summarizer", module = "uavtrack._core")]
#[derive(Default)]
pub struct PySummarizer {
    inner: Summarizer,
}

/// The reason alone, without the variant's prefix.
fn reason(e: CoreError) -> String {
    match e {
        CoreError::EpisodeResult(why) => why,
        other => other.to_string(),
    }
}

impl PySummarizer {
    fn push(&mut self, episode: &Bound<'_, PyAny>) -> Result<(), CoreError> {
        let e = scored(episode)?;
        self.inner.push(e.result, e.group);
        Ok(())
    }
}

#[pymethods]
impl PySummarizer {
    #[new]
    fn new() -> Self {
        Self::default()
    }

    /// Adds one episode result (a dict as in episodes.jsonl).
    fn add(&mut self, py: Python<'_>, episode: &Bound<'_, PyAny>) -> PyResult<()> {
        self.push(episode).py_err(py)
    }

    /// Adds episode results in order; a bad one is named by its position.
    fn extend(&mut self, py: Python<'_>, episodes: &Bound<'_, PySequence>) -> PyResult<()> {
        for (i, episode) in episodes.try_iter()?.enumerate() {
            self.push(&episode?)
                .map_err(|e| CoreError::EpisodeResult(format!("episode {i}: {}", reason(e))))
                .py_err(py)?;
        }
        Ok(())
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Success rate so far, a fraction.
    #[getter]
    fn sr(&self) -> f64 {
        self.inner.sr()
    }

    /// Average tracked frames so far.
    #[getter]
    fn atf(&self) -> f64 {
        self.inner.atf()
    }

    /// The summary of every episode added (see `uavtrack.summarize`).
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let inner = &self.inner;
        let summary = enter_core(py, || Ok(inner.summary()))?;
        Ok(pythonize(py, &summary)?)
    }
}

/// The summary of episode results (dicts): SR / ATF with 95% intervals overall and per town,
/// target type, distance, cell, town x cell and zero-shot group, the prompt sensitivity, the
/// measures and their slices.
#[pyfunction]
pub fn summarize<'py>(
    py: Python<'py>,
    episodes: &Bound<'py, PySequence>,
) -> PyResult<Bound<'py, PyAny>> {
    let mut s = PySummarizer::default();
    s.extend(py, episodes)?;
    s.summary(py)
}

/// The 95% percentile bootstrap interval of the mean paired difference `other - baseline`
/// (tracked steps, or successes as 0 / 1, of two runs on the same episodes, in one order).
#[pyfunction]
pub fn paired_difference_interval(
    py: Python<'_>,
    baseline: Vec<u32>,
    other: Vec<u32>,
) -> PyResult<(f64, f64)> {
    enter_core(py, || {
        uavtrack_core::intervals::paired_difference_interval(&baseline, &other)
            .map(|[lo, hi]| (lo, hi))
    })
}
