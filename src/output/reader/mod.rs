//! Reading a run directory written by `covsim run` (docs/model.md §10) robustly.
//!
//! Every reader checks what it needs and reports a missing or malformed file
//! or key as [`Error::Input`] naming the file, the key (or `line N, column C`)
//! and what is wrong, so that the CLI exits 2 with one line and never panics.
//!
//! - [`read_summary`]: `summary.json` → [`Summary`], the type `covsim run`
//!   writes (`output::summary`), read with serde.
//! - [`read_metrics`]: `metrics.csv` → [`Metrics`] (columns by name, any order).
//! - [`read_trajectory`]: `trajectory.csv` → [`Trajectory`], one track per agent.
//! - [`read_npy_field`] / [`read_field`]: a `(nz, ny, nx)` float32 `.npy`,
//!   read by [`crate::scene::npy`], the one npy reader.
//! - [`list_snapshots`]: `snapshots/field_t*.npy`, sorted by time.
//!
//! The CSV files and `field.npy` are checked against the checksums
//! `summary.json` records before they are read (`output::verify`): a
//! corrupt file is an input error naming it and the way to recover.
//!
//! By file: the directory and `summary.json` here; `metrics.rs`,
//! `trajectory.rs` and the CSV reading they share (`csv.rs`); `fields.rs`
//! for `field.npy` and the snapshots.

mod csv;
mod fields;
mod metrics;
mod trajectory;

use crate::error::Error;
use std::path::{Path, PathBuf};

pub use crate::model::automaton::Mode;
pub use crate::output::summary::{AgentParamsSummary, AgentSummary, GridSummary, Summary};
pub use fields::{list_snapshots, read_field, read_npy_field, snapshot_name, Snapshot};
pub use metrics::{read_metrics, read_metrics_file, Metrics};
pub use trajectory::{
    read_commands_file, read_trajectory, read_trajectory_file, CommandRow, PairDistances, Track,
    Trajectory,
};

/// Check that `dir` is a directory (input error otherwise).
pub fn check_dir(dir: &Path) -> Result<(), Error> {
    if dir.is_dir() {
        Ok(())
    } else if dir.exists() {
        Err(Error::input(dir, "-", "not a directory"))
    } else {
        Err(Error::input(
            dir,
            "-",
            "no such run directory (make one with `covsim run SCENE --out DIR`)",
        ))
    }
}

/// `DIR/name`, which must be a file (an input error naming it otherwise).
fn required_file(dir: &Path, name: &str) -> Result<PathBuf, Error> {
    check_dir(dir)?;
    let p = dir.join(name);
    if p.is_file() {
        Ok(p)
    } else {
        Err(Error::input(
            &p,
            "-",
            "missing from the run directory (written by `covsim run`)",
        ))
    }
}

/// Read `DIR/summary.json` ([`Summary::read`]).
pub fn read_summary(dir: &Path) -> Result<Summary, Error> {
    Summary::read(&required_file(dir, "summary.json")?)
}

/// Check that `DIR/trajectory.csv` has as many agents as `DIR/summary.json`
/// lists (an input error naming `summary.json` and `agents_params` otherwise).
pub fn check_agent_count(dir: &Path, summary: &Summary, traj: &Trajectory) -> Result<(), Error> {
    let n = summary.agents_params.len();
    if n == traj.tracks.len() {
        return Ok(());
    }
    Err(Error::input(
        dir.join("summary.json"),
        "agents_params",
        format!("lists {n} agents, trajectory.csv has {}", traj.tracks.len()),
    ))
}
