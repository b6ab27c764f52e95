//! The Python module `echoslam._native`: worlds, sensors and the echo engine, scenarios and the
//! simulator, drift, the SLAM core and its evaluation, over the same crates as the command-line tool,
//! with numpy arrays in and out. The pure-Python package `echoslam` wraps it (datasets as memory-mapped
//! arrays) and re-exports it.

use pyo3::create_exception;
use pyo3::prelude::*;
use pyo3::types::PyAny;

mod echo;
mod simulation;
mod slam;
mod world;

create_exception!(
    echoslam,
    EchoslamError,
    pyo3::exceptions::PyValueError,
    "Bad input or a failed run; the message is the command-line tool's for the same failure."
);

/// Turns any error into an [`EchoslamError`] carrying its display text (causes included).
pub(crate) fn error(e: impl std::fmt::Display) -> PyErr {
    EchoslamError::new_err(e.to_string())
}

/// Parses JSON text into Python objects with the standard library, so numbers keep every bit.
pub(crate) fn from_json<'py>(
    py: Python<'py>,
    value: &serde_json::Value,
) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(error)?;
    py.import("json")?.call_method1("loads", (text,))
}

/// Python objects as JSON, through the standard library (a dict, or JSON text as it is).
pub(crate) fn to_json(value: &Bound<'_, PyAny>) -> PyResult<serde_json::Value> {
    let text: String = if let Ok(text) = value.extract::<String>() {
        text
    } else {
        value
            .py()
            .import("json")?
            .call_method1("dumps", (value,))?
            .extract()?
    };
    serde_json::from_str(&text).map_err(|e| error(format!("not valid JSON: {e}")))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("EchoslamError", m.py().get_type::<EchoslamError>())?;
    m.add_class::<world::PyWorld>()?;
    m.add_class::<world::PySensor>()?;
    m.add_class::<echo::PyEchoEngine>()?;
    m.add_class::<simulation::PyScenario>()?;
    m.add_class::<simulation::PySimulation>()?;
    m.add_function(wrap_pyfunction!(simulation::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulation::drift_odometry, m)?)?;
    m.add_class::<slam::PySlam>()?;
    m.add_function(wrap_pyfunction!(slam::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(slam::dead_reckoning, m)?)?;
    m.add_function(wrap_pyfunction!(slam::write_dataset, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
