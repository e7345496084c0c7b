//! Field snapshots of `covsim run --snapshot-every S`: the field at simulated
//! time `t` as `OUT/snapshots/field_t{t:010.1}.npy`, in the format of
//! `field.npy` (`shape = (nz, ny, nx)`).

use std::path::{Path, PathBuf};

use crate::error::Error;

/// The file name of the snapshot of time `t`: `field_t{t:010.1}.npy`.
pub fn snapshot_name(t: f64) -> String {
    format!("field_t{t:010.1}.npy")
}

/// The path of the snapshot of time `t` under `out_dir`.
pub fn snapshot_path(out_dir: &Path, t: f64) -> PathBuf {
    out_dir.join("snapshots").join(snapshot_name(t))
}

/// Write the snapshot of `field` at time `t` (creates `snapshots/`).
pub fn write_snapshot(
    out_dir: &Path,
    t: f64,
    field: &[f32],
    shape: [usize; 3],
) -> Result<(), Error> {
    let dir = out_dir.join("snapshots");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    super::npy::write_npy(&snapshot_path(out_dir, t), field, shape)
}
