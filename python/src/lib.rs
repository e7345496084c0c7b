//! `covsim._covsim`: the Python extension module of covsim (PyO3 +
//! rust-numpy). The Python package `covsim` (`python/covsim/`) re-exports
//! it and adds the PettingZoo environment (`covsim.env`).
//!
//! - [`scene`]: `Scene` (a scene document and its validated form, with
//!   dotted-key overrides).
//! - [`simulation`]: `Simulation` (stepping with the GIL released, numpy
//!   read-outs, the command hook of external controllers, slice renders).
//! - [`sweep`]: `run_sweep` (`covsim sweep` with the GIL released), `plot`
//!   (`covsim plot`) and `report_sweep` (`covsim report --sweep`).
//! - [`convert`]: Python ↔ TOML/JSON values, and covsim errors as Python
//!   exceptions.
//!
//! Nothing here panics on user input: every bad argument is an exception.

mod convert;
mod env;
mod pool;
mod scene;
mod simulation;
mod sweep;
mod views;

use pyo3::prelude::*;

pub use convert::{GpuError, InputError, SimulationError};

/// The extension module.
#[pymodule]
fn _covsim(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<scene::PyScene>()?;
    m.add_class::<simulation::PySimulation>()?;
    m.add_function(wrap_pyfunction!(simulation::_simulation_from_image, m)?)?;
    m.add_function(wrap_pyfunction!(scene::_scene_from_toml, m)?)?;
    m.add_class::<env::PyEnvCore>()?;
    m.add("CONTROLLERS", covsim::env::Controller::names())?;
    m.add_function(wrap_pyfunction!(sweep::run_sweep, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::plot, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::report_sweep, m)?)?;
    m.add("InputError", py.get_type::<InputError>())?;
    m.add("GpuError", py.get_type::<GpuError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add(
        "MODES",
        covsim::model::automaton::Mode::ALL
            .iter()
            .map(|m| m.name())
            .collect::<Vec<_>>(),
    )?;
    Ok(())
}
