//! `covsim._covsim.run_sweep`: `covsim sweep` from Python (the same library
//! function the CLI calls), with the GIL released while the members run. The
//! Python wrapper `covsim.sweep` reads the resulting `members.csv` into numpy
//! arrays.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use covsim::field::BackendKind;
use covsim::sweep::{sweep, SweepOptions};
use pyo3::prelude::*;

use crate::convert::{to_py, SimulationError};

/// Run the sweep file `path` into `out` (as `covsim sweep PATH --out OUT`);
/// returns the sweep's exit status (0 done; 1 some members failed; 130
/// interrupted). Bad input raises `InputError`.
// The arguments are the Python function's keywords.
#[allow(clippy::too_many_arguments)]
#[pyfunction]
#[pyo3(signature = (path, out, backend = "cpu", jobs = None, gpu_batch = 32, quiet = true, gpu_cohorts = 1))]
pub fn run_sweep(
    py: Python<'_>,
    path: PathBuf,
    out: PathBuf,
    backend: &str,
    jobs: Option<usize>,
    gpu_batch: usize,
    quiet: bool,
    gpu_cohorts: usize,
) -> PyResult<u8> {
    let Some(backend) = BackendKind::parse(backend) else {
        return Err(to_py(
            py,
            covsim::Error::Argument {
                arg: "backend".into(),
                msg: format!("unknown backend `{backend}` (cpu, gpu, auto)"),
            },
        ));
    };
    let opts = SweepOptions {
        out: Some(out),
        backend,
        jobs,
        gpu_batch,
        gpu_cohorts,
        quiet,
        ..SweepOptions::default()
    };
    let stop = AtomicBool::new(false);
    let r = crate::pool::run(py, || {
        std::panic::catch_unwind(|| sweep(&path, &opts, &stop))
    });
    match r {
        Ok(Ok(code)) => Ok(code),
        Ok(Err(e)) => Err(to_py(py, e)),
        Err(_) => Err(SimulationError::new_err("the sweep panicked")),
    }
}

/// Draw the figures of a run or sweep directory `dir` into `out` (default
/// `dir/plots`), as `covsim plot DIR` does; returns the files written.
#[pyfunction]
#[pyo3(signature = (dir, out = None))]
pub fn plot(py: Python<'_>, dir: PathBuf, out: Option<PathBuf>) -> PyResult<Vec<String>> {
    let out = out.unwrap_or_else(|| dir.join("plots"));
    let r = crate::pool::run(py, || covsim::viz::plot_dir(&dir, &out));
    r.map(|v| v.into_iter().map(|p| p.display().to_string()).collect())
        .map_err(|e| to_py(py, e))
}

/// Write the ensemble report of the sweep directory `dir` to `out`, its
/// figures to `out`'s folder `img/ensembles/`, as `covsim report --sweep`
/// does; returns the report's path.
#[pyfunction]
pub fn report_sweep(py: Python<'_>, dir: PathBuf, out: PathBuf) -> PyResult<String> {
    crate::pool::run(py, || {
        covsim::viz::ensemble::report::write_ensemble_report(&dir, &out)
    })
    .map(|r| r.report.display().to_string())
    .map_err(|e| to_py(py, e))
}
