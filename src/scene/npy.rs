//! Reading `.npy` files (through `npyz`): `float32` fields (the initial
//! fields of scenes, and any `field.npy` a run wrote; `output::npy` writes
//! them) and `bool`/`uint8` voxel masks (occupancy, region).

use std::path::Path;

/// Read a `float32` `.npy` in C order: `(shape, data)`; the message says what
/// is wrong otherwise.
///
/// Only regular files up to [`super::MAX_FIELD_BYTES`] (plus a header)
/// are read: a device such as `/dev/zero` or a huge file is refused before
/// anything is allocated, and so is a header whose shape the data cannot fill.
pub fn read_f32(path: &Path) -> Result<(Vec<usize>, Vec<f32>), String> {
    let bytes = read_bounded(path)?;
    let (npy, shape) = header(&bytes, 4)?;
    let data: Vec<f32> = npy
        .into_vec::<f32>()
        .map_err(|e| format!("not a float32 array ({})", one_line(&e)))?;
    Ok((shape, data))
}

/// Read a voxel mask `.npy` in C order, `bool` or `uint8` (nonzero = set):
/// `(shape, data)`; the message says what is wrong otherwise. The same
/// limits as [`read_f32`] apply.
pub fn read_mask(path: &Path) -> Result<(Vec<usize>, Vec<bool>), String> {
    let bytes = read_bounded(path)?;
    let (npy, shape) = header(&bytes, 1)?;
    let ts = match npy.dtype() {
        npyz::DType::Plain(ts) => ts.to_string(),
        other => return Err(format!("dtype {}: a mask is bool or uint8", other.descr())),
    };
    let data = match ts.as_str() {
        "|b1" => npy
            .into_vec::<bool>()
            .map_err(|e| format!("not a bool array ({})", one_line(&e)))?,
        "|u1" => npy
            .into_vec::<u8>()
            .map_err(|e| format!("not a uint8 array ({})", one_line(&e)))?
            .into_iter()
            .map(|v| v != 0)
            .collect(),
        other => {
            return Err(format!(
                "dtype {other}: a mask is bool (|b1) or uint8 (|u1)"
            ))
        }
    };
    Ok((shape, data))
}

/// Read a `uint8` `.npy` in C order: `(shape, data)` (a run directory's
/// `voxels.npy`, `output::voxels`); the same limits as [`read_f32`] apply.
pub fn read_u8(path: &Path) -> Result<(Vec<usize>, Vec<u8>), String> {
    let bytes = read_bounded(path)?;
    let (npy, shape) = header(&bytes, 1)?;
    match npy.dtype() {
        npyz::DType::Plain(ts) if ts.to_string() == "|u1" => {}
        other => return Err(format!("dtype {}: expected uint8 (|u1)", other.descr())),
    }
    let data = npy
        .into_vec::<u8>()
        .map_err(|e| format!("not a uint8 array ({})", one_line(&e)))?;
    Ok((shape, data))
}

/// The bytes of a regular file of at most a field's size plus a header.
fn read_bounded(path: &Path) -> Result<Vec<u8>, String> {
    let meta = std::fs::metadata(path).map_err(|e| e.to_string())?;
    if !meta.is_file() {
        return Err("not a regular file".into());
    }
    let limit = super::MAX_FIELD_BYTES + (1 << 20);
    if meta.len() > limit {
        return Err(format!(
            "{} bytes, more than a field may hold ({limit} bytes)",
            meta.len()
        ));
    }
    std::fs::read(path).map_err(|e| e.to_string())
}

/// The parsed header of `bytes` and its shape, checked for C order and for
/// data enough to fill the shape at `elem` bytes per element.
fn header(bytes: &[u8], elem: u64) -> Result<(npyz::NpyFile<&[u8]>, Vec<usize>), String> {
    let npy =
        npyz::NpyFile::new(bytes).map_err(|e| format!("not a .npy file ({})", one_line(&e)))?;
    if npy.order() != npyz::Order::C {
        return Err("array is in Fortran order; C order is required".into());
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let fits = npy
        .shape()
        .iter()
        .try_fold(1u64, |a, &s| a.checked_mul(s))
        .is_some_and(|n| n.saturating_mul(elem) <= bytes.len() as u64);
    if !fits {
        return Err(format!(
            "the header's shape {shape:?} needs more data than the file's {} bytes",
            bytes.len()
        ));
    }
    Ok((npy, shape))
}

/// An error's text on one line (npyz's parse errors span several).
fn one_line(e: &dyn std::fmt::Display) -> String {
    e.to_string()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}
