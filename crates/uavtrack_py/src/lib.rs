//! Python bindings of uavtrack's core: thin wrappers that convert, release the GIL and map
//! errors. All logic lives in `uavtrack_core`.

mod collect;
mod convert;
mod episodes;
mod errors;
mod gil;
mod protocol;
mod servo;
mod suite;
mod summary;
mod town;
mod vec_world;
mod world;

use pyo3::prelude::*;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("ALL_TOWNS", uavtrack_core::town::ALL_TOWNS.to_vec())?;
    m.add("SEEN_TOWNS", uavtrack_core::town::SEEN_TOWNS.to_vec())?;
    m.add("UNSEEN_TOWNS", uavtrack_core::town::UNSEEN_TOWNS.to_vec())?;
    m.add(
        "SERVO_NOISE_AXES",
        uavtrack_core::servo::NOISE_AXES.to_vec(),
    )?;
    m.add_class::<town::PyTown>()?;
    m.add_class::<world::PyWorld>()?;
    m.add_class::<vec_world::PyVecWorld>()?;
    m.add_function(wrap_pyfunction!(episodes::sample_spec, m)?)?;
    m.add_function(wrap_pyfunction!(episodes::validate_spec, m)?)?;
    m.add_function(wrap_pyfunction!(episodes::seen_instructions, m)?)?;
    m.add_function(wrap_pyfunction!(episodes::run_builtin, m)?)?;
    m.add_class::<summary::PySummarizer>()?;
    m.add_function(wrap_pyfunction!(summary::summarize, m)?)?;
    m.add_function(wrap_pyfunction!(summary::paired_difference_interval, m)?)?;
    m.add_function(wrap_pyfunction!(episodes::project_points, m)?)?;
    m.add_function(wrap_pyfunction!(episodes::camera_model, m)?)?;
    m.add_function(wrap_pyfunction!(episodes::relative_pose, m)?)?;
    m.add_function(wrap_pyfunction!(episodes::benchmark_render, m)?)?;
    m.add_function(wrap_pyfunction!(protocol::protocol_preset, m)?)?;
    m.add_function(wrap_pyfunction!(protocol::validate_protocol, m)?)?;
    m.add_function(wrap_pyfunction!(protocol::protocol_constants, m)?)?;
    m.add_function(wrap_pyfunction!(servo::servo_chunks, m)?)?;
    m.add_function(wrap_pyfunction!(servo::servo_coast, m)?)?;
    m.add_function(wrap_pyfunction!(suite::build_suite, m)?)?;
    m.add_function(wrap_pyfunction!(suite::standard_cells, m)?)?;
    collect::register(m)?;
    Ok(())
}
