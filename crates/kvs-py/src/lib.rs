//! Python bindings of kvs: the extension module `kvs._kvs`.
//!
//! The pure-Python package `kvs` (in `python/kvs`) wraps this module; users import `kvs`, not
//! `kvs._kvs`. Every function checks its arrays (shape, dtype, finiteness) and raises
//! `ValueError` naming the argument; errors of the Rust core arrive as the `kvs.KvsError` tree
//! defined in `kvs/_errors.py`.

use pyo3::prelude::*;

#[macro_use]
mod state;
mod arrays;
mod bench;
mod config;
mod control;
mod env;
mod errors;
mod ipc;
mod model;
mod sim;
mod stages;
mod vision;

/// The extension module.
#[pymodule]
fn _kvs(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<model::PyModel>()?;
    m.add_class::<control::PyObservation>()?;
    m.add_class::<control::PyController>()?;
    m.add_class::<stages::PyVsdc>()?;
    m.add_class::<stages::PyRdc>()?;
    m.add_class::<stages::PyJacobianKvs>()?;
    m.add_class::<stages::PyOptimalKvs>()?;
    m.add_function(wrap_pyfunction!(config::config_default, m)?)?;
    m.add_function(wrap_pyfunction!(config::config_normalize, m)?)?;
    m.add_function(wrap_pyfunction!(config::config_to_toml, m)?)?;
    m.add_function(wrap_pyfunction!(config::config_from_toml, m)?)?;
    m.add_function(wrap_pyfunction!(config::config_preset, m)?)?;
    m.add_function(wrap_pyfunction!(sim::run_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(sim::scenario_names, m)?)?;
    m.add_function(wrap_pyfunction!(sim::suite_case_names, m)?)?;
    m.add_function(wrap_pyfunction!(sim::suite_run, m)?)?;
    m.add_function(wrap_pyfunction!(vision::render_tag, m)?)?;
    m.add_function(wrap_pyfunction!(vision::tag_cells, m)?)?;
    m.add_function(wrap_pyfunction!(vision::detect_tag, m)?)?;
    m.add_class::<env::PyEpisode>()?;
    m.add_class::<env::PyBuiltin>()?;
    m.add_function(wrap_pyfunction!(bench::rust_timing, m)?)?;
    m.add_class::<ipc::PyVisionPublisher>()?;
    m.add_class::<ipc::PyVisionReader>()?;
    m.add_class::<ipc::PyStatusReader>()?;
    m.add_class::<ipc::PyOperator>()?;
    m.add_function(wrap_pyfunction!(ipc::monotonic_time_ns, m)?)?;
    Ok(())
}
