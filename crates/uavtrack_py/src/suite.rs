//! Suites: the core's grid of episodes with a stable identity.

use crate::gil::enter_core;
use pyo3::prelude::*;
use uavtrack_core::error::CoreError;
use uavtrack_core::protocol::Protocol;
use uavtrack_core::suite::{Cell, SuiteGrid};

/// The six (target type, distance) cells of the paper's tables as JSON, vehicles first.
#[pyfunction]
pub fn standard_cells() -> String {
    serde_json::to_string(&Cell::standard()).unwrap_or_default()
}

/// The episodes of a suite as JSON (a list of {key, town, cell, index, spec}), in suite order.
///
/// `cells_json` lists the suite's canonical cells ({target_type, distance, phrase, label});
/// `keep_towns` and `keep_cells` (indices into the cells) select a subset of the same episodes.
#[pyfunction]
#[pyo3(signature = (suite, towns, cells_json, episodes_per_cell, seed, protocol_json, keep_towns = None, keep_cells = None, threads = 0))]
#[allow(clippy::too_many_arguments)]
pub fn build_suite(
    py: Python<'_>,
    suite: String,
    towns: Vec<String>,
    cells_json: &str,
    episodes_per_cell: u32,
    seed: u64,
    protocol_json: &str,
    keep_towns: Option<Vec<String>>,
    keep_cells: Option<Vec<usize>>,
    threads: usize,
) -> PyResult<String> {
    enter_core(py, || {
        let cells: Vec<Cell> = serde_json::from_str(cells_json)
            .map_err(|e| CoreError::Spec(format!("bad suite cells: {e}")))?;
        let grid = SuiteGrid {
            suite,
            towns,
            cells,
            episodes_per_cell,
            seed,
            protocol: Protocol::from_json(protocol_json)?,
        };
        let episodes = grid.build(
            |s| {
                keep_towns.as_ref().is_none_or(|t| t.contains(&s.town))
                    && keep_cells.as_ref().is_none_or(|c| c.contains(&s.cell))
            },
            threads,
        )?;
        Ok(serde_json::to_string(&episodes).unwrap_or_default())
    })
}
