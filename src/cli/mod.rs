//! The command line of the `covsim` binary: every clap argument struct,
//! turned into the library's plain options (`covsim::sweep::SweepOptions`,
//! `covsim::viz::RenderOptions`, `covsim::bench::BenchMode`, …) or calls, and
//! what each command prints. The library has no `clap` (ARCHITECTURE.md).

pub mod bench;
pub mod check;
pub mod run;
pub mod study;
pub mod sweep;
pub mod viz;

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use covsim::field::BackendKind;
use covsim::Error;

/// Which field backend to run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendArg {
    /// The CPU reference backend (rayon).
    Cpu,
    /// A wgpu adapter (hardware or software), chosen by WGPU_BACKEND / WGPU_ADAPTER_NAME.
    Gpu,
    /// A hardware GPU if there is one, else the CPU.
    Auto,
}

impl From<BackendArg> for BackendKind {
    fn from(b: BackendArg) -> BackendKind {
        match b {
            BackendArg::Cpu => BackendKind::Cpu,
            BackendArg::Gpu => BackendKind::Gpu,
            BackendArg::Auto => BackendKind::Auto,
        }
    }
}

/// `name` must be a positive number when given.
pub fn positive_arg(name: &str, v: Option<f64>) -> Result<(), Error> {
    match v {
        Some(x) if !(x.is_finite() && x > 0.0) => Err(Error::Argument {
            arg: name.into(),
            msg: format!("must be a positive number, got {x}"),
        }),
        _ => Ok(()),
    }
}

/// A flag raised by SIGINT, SIGTERM or SIGHUP, however many arrive: the run
/// (or every running sweep member) finishes its step, writes every output
/// and a checkpoint, and exits 130. A second signal changes nothing, since
/// GNU `timeout`, Slurm and CI runners signal the process and then its
/// group, so the second one is routine, not a user in a hurry (issue 32).
/// Only SIGKILL (or SIGQUIT, `Ctrl-\`) ends a run without its outputs; it
/// resumes from its last periodic checkpoint.
pub fn stop_flag() -> Result<Arc<AtomicBool>, Error> {
    let stop = Arc::new(AtomicBool::new(false));
    // Windows has no SIGHUP (signal-hook gives it SIGINT and SIGTERM only).
    #[cfg(unix)]
    let signals = [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ];
    #[cfg(not(unix))]
    let signals = [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM];
    for sig in signals {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| Error::Other(e.to_string()))?;
    }
    Ok(stop)
}
