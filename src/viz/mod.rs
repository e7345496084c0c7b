//! Seeing the coverage (issue 4): the paper's figures as plots, slice
//! renders, ParaView export and the reproduction report.
//!
//! - [`rundir`]: reading a run directory (docs/model.md §10) with input errors that name
//!   the file and key.
//! - [`plots`]: `covsim plot RUN_DIR` → `RUN_DIR/plots/{error,effort,separation,modes,trajectories}.png`.
//! - [`compare`]: `covsim compare RUN_DIR...` → one overlay figure and a markdown table.
//! - [`slice`](mod@slice) + [`colormap`]: `covsim render` → a slice of `Q` (a pure
//!   function of plain inputs, so a GPU twin can be compared with it).
//! - [`vti`]: VTK ImageData export (`covsim run --export vti`) and its reader.
//! - [`report`]: `covsim report` → `docs/reproduction.md` next to the paper's table.
//! - [`cli`]: the clap arguments and entry points of the four subcommands.
//! - [`font`]: the embedded DejaVu Sans; [`draw`]: shared drawing helpers.
//!
//! Called by the simulation: [`write_snapshot`] (`--snapshot-every`) and
//! [`write_vti`] (`--export vti`).

pub mod cli;
pub mod colormap;
pub mod compare;
pub mod draw;
pub mod font;
pub mod plots;
pub mod report;
pub mod rundir;
pub mod slice;
pub mod study;
pub mod vti;

pub use vti::write_vti;

use crate::error::Error;
use std::path::{Path, PathBuf};

/// Write `field` (`(nz, ny, nx)`, C order) as a float32 `.npy` file.
pub fn write_npy(path: &Path, field: &[f32], shape_zyx: [usize; 3]) -> Result<(), Error> {
    use npyz::WriterBuilder;
    use std::io::Write;
    let n = shape_zyx[0] * shape_zyx[1] * shape_zyx[2];
    if n != field.len() {
        return Err(Error::Other(format!(
            "{}: field has {} values, shape {:?} needs {n}",
            path.display(),
            field.len(),
            shape_zyx
        )));
    }
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut buf = std::io::BufWriter::new(file);
    let shape = [
        shape_zyx[0] as u64,
        shape_zyx[1] as u64,
        shape_zyx[2] as u64,
    ];
    let mut w = npyz::WriteOptions::<f32>::new()
        .default_dtype()
        .shape(&shape)
        .writer(&mut buf)
        .begin_nd()
        .map_err(|e| Error::io(path, e))?;
    w.extend(field.iter().copied())
        .map_err(|e| Error::io(path, e))?;
    w.finish().map_err(|e| Error::io(path, e))?;
    buf.flush().map_err(|e| Error::io(path, e))
}

/// The path of the snapshot of time `t` under `out_dir`:
/// `out_dir/snapshots/field_t{t:010.1}.npy`.
pub fn snapshot_path(out_dir: &Path, t: f64) -> PathBuf {
    out_dir.join("snapshots").join(rundir::snapshot_name(t))
}

/// Write a field snapshot for `covsim run --snapshot-every S`: the field at
/// simulated time `t` (s) as `out_dir/snapshots/field_t{t:010.1}.npy`, same
/// format as `field.npy` (`shape = (nz, ny, nx)`). Creates `snapshots/`.
pub fn write_snapshot(
    out_dir: &Path,
    t: f64,
    field: &[f32],
    shape: [usize; 3],
) -> Result<(), Error> {
    let dir = out_dir.join("snapshots");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    write_npy(&snapshot_path(out_dir, t), field, shape)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshot_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let field: Vec<f32> = (0..24).map(|i| i as f32 * 0.5).collect();
        write_snapshot(dir.path(), 12.5, &field, [2, 3, 4]).unwrap();
        let p = dir.path().join("snapshots/field_t00000012.5.npy");
        let (v, shape) = rundir::read_npy_field(&p).unwrap();
        assert_eq!(shape, [2, 3, 4]);
        assert_eq!(v, field);
        let snaps = rundir::list_snapshots(dir.path()).unwrap();
        assert_eq!(snaps.len(), 1);
        assert_eq!(snaps[0].t, 12.5);
    }
}
