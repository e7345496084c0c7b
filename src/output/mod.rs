//! Run outputs (docs/model.md §10): `summary.json`, `metrics.csv`, `trajectory.csv`,
//! `field.npy` (and, among obstacles, `voxels.npy`), written into the run directory,
//! and [`reader`], which reads them back for `viz`.

pub use crate::atomic;
mod ckwriter;
pub mod columns;
pub mod lock;
pub mod npy;
pub mod progress;
pub mod reader;
pub mod records;
pub mod rows;
pub mod run;
pub mod rundir;
pub mod snapshots;
pub mod summary;
pub mod verify;
pub mod voxels;
pub mod vti;
