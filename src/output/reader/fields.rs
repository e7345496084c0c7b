//! The fields of a run directory: `field.npy` and the snapshots in
//! `snapshots/field_t<seconds>.npy`, read by the project's one npy reader
//! ([`crate::scene::npy`]).

use super::{check_dir, required_file};
use crate::error::Error;
use crate::output::summary::GridSummary;
use crate::scene::npy::read_f32;
use std::path::{Path, PathBuf};

pub use crate::output::snapshots::snapshot_name;

/// A field snapshot file and its time.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// Simulated time, s (from the file name).
    pub t: f64,
    /// The `.npy` file.
    pub path: PathBuf,
}

/// Read a `(nz, ny, nx)` float32 `.npy` in C order with the project's one
/// npy reader ([`crate::scene::npy::read_f32`]): the values and the shape.
/// Anything else is an input error naming the file.
pub fn read_npy_field(path: &Path) -> Result<(Vec<f32>, [usize; 3]), Error> {
    if !path.exists() {
        return Err(Error::input(path, "-", "missing"));
    }
    let (shape, values) = read_f32(path).map_err(|m| Error::input(path, "-", m))?;
    match shape[..] {
        [nz, ny, nx] if nz > 0 && ny > 0 && nx > 0 => Ok((values, [nz, ny, nx])),
        _ => Err(Error::input(
            path,
            "shape",
            format!("expected a non-empty 3-D array (nz, ny, nx), found shape {shape:?}"),
        )),
    }
}

/// Read `DIR/field.npy`, checking its shape against `grid` when given.
pub fn read_field(dir: &Path, grid: Option<&GridSummary>) -> Result<Vec<f32>, Error> {
    crate::output::verify::check_read(dir, "field.npy")?;
    let path = required_file(dir, "field.npy")?;
    let (values, shape) = read_npy_field(&path)?;
    if let Some(g) = grid {
        if shape != g.shape {
            return Err(Error::input(
                &path,
                "shape",
                format!(
                    "shape {shape:?} does not match summary.json grid.shape {:?}",
                    g.shape
                ),
            ));
        }
    }
    Ok(values)
}

/// The snapshots in `DIR/snapshots/`, sorted by time (empty when none).
pub fn list_snapshots(dir: &Path) -> Result<Vec<Snapshot>, Error> {
    check_dir(dir)?;
    let sdir = dir.join("snapshots");
    if !sdir.is_dir() {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    for entry in std::fs::read_dir(&sdir).map_err(|e| Error::io(&sdir, e))? {
        let entry = entry.map_err(|e| Error::io(&sdir, e))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(stem) = name
            .strip_prefix("field_t")
            .and_then(|s| s.strip_suffix(".npy"))
        else {
            continue;
        };
        match stem.parse::<f64>() {
            Ok(t) if t.is_finite() => out.push(Snapshot {
                t,
                path: entry.path(),
            }),
            _ => {
                return Err(Error::input(
                    entry.path(),
                    "-",
                    "snapshot name must be field_t<seconds>.npy",
                ))
            }
        }
    }
    out.sort_by(|a, b| a.t.total_cmp(&b.t));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshot_names() {
        assert_eq!(snapshot_name(12.5), "field_t00000012.5.npy");
        assert_eq!(snapshot_name(0.0), "field_t00000000.0.npy");
        assert_eq!(snapshot_name(27398.0), "field_t00027398.0.npy");
    }

    #[test]
    fn snapshot_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let field: Vec<f32> = (0..24).map(|i| i as f32 * 0.5).collect();
        crate::output::snapshots::write_snapshot(dir.path(), 12.5, &field, [2, 3, 4]).unwrap();
        let p = dir.path().join("snapshots/field_t00000012.5.npy");
        let (v, shape) = read_npy_field(&p).unwrap();
        assert_eq!(shape, [2, 3, 4]);
        assert_eq!(v, field);
        let snaps = list_snapshots(dir.path()).unwrap();
        assert_eq!(snaps.len(), 1);
        assert_eq!(snaps[0].t, 12.5);
    }

    #[test]
    fn fields_go_through_the_one_npy_reader() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.npy");
        crate::output::npy::write_f32(&p, &[2, 3, 4], &[0.5; 24]).unwrap();
        assert_eq!(read_npy_field(&p).unwrap(), (vec![0.5; 24], [2, 3, 4]));
        let msg = |p: &Path| read_npy_field(p).unwrap_err().to_string();
        crate::output::npy::write_f32(&p, &[6, 4], &[0.5; 24]).unwrap();
        assert!(msg(&p).contains("f.npy: shape: expected a non-empty 3-D array"));
        crate::output::npy::write_f32(&p, &[0, 3, 4], &[]).unwrap();
        assert!(msg(&p).contains("f.npy: shape:"));
        // The reader's own refusals: float64, a header the data cannot fill.
        let mut f64_npy = Vec::new();
        {
            use npyz::WriterBuilder;
            let mut w = npyz::WriteOptions::new()
                .default_dtype()
                .shape(&[2, 3, 4])
                .writer(&mut f64_npy)
                .begin_nd()
                .unwrap();
            w.extend([0.5f64; 24]).unwrap();
            w.finish().unwrap();
        }
        std::fs::write(&p, &f64_npy).unwrap();
        assert!(msg(&p).contains("float32"), "{}", msg(&p));
        crate::output::npy::write_f32(&p, &[2, 3, 4], &[0.5; 24]).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() - 8]).unwrap();
        assert!(
            msg(&p).starts_with(&format!("{}: -: ", p.display())),
            "{}",
            msg(&p)
        );
        assert!(msg(&dir.path().join("nope.npy")).ends_with("nope.npy: -: missing"));
    }
}
