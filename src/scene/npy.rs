//! Reading `float32` `.npy` fields (through `npyz`): the initial fields of
//! scenes, and any `field.npy` a run wrote (`output::npy` writes them).

use std::path::Path;

/// Read a `float32` `.npy` in C order: `(shape, data)`; the message says what
/// is wrong otherwise.
///
/// Only regular files up to [`super::MAX_FIELD_BYTES`] (plus a header)
/// are read: a device such as `/dev/zero` or a huge file is refused before
/// anything is allocated, and so is a header whose shape the data cannot fill.
pub fn read_f32(path: &Path) -> Result<(Vec<usize>, Vec<f32>), String> {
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
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| format!("not a .npy file ({e})"))?;
    if npy.order() != npyz::Order::C {
        return Err("array is in Fortran order; C order is required".into());
    }
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    let fits = npy
        .shape()
        .iter()
        .try_fold(1u64, |a, &s| a.checked_mul(s))
        .is_some_and(|n| n.saturating_mul(4) <= bytes.len() as u64);
    if !fits {
        return Err(format!(
            "the header's shape {shape:?} needs more data than the file's {} bytes",
            bytes.len()
        ));
    }
    let data: Vec<f32> = npy
        .into_vec::<f32>()
        .map_err(|e| format!("not a float32 array ({e})"))?;
    Ok((shape, data))
}
