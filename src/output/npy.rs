//! Writing `float32` `.npy` fields and `uint8` voxel classes (through
//! `npyz`), atomically; reading
//! lives with the scenes that need it ([`crate::scene::npy`]).

pub use crate::scene::npy::read_f32;

use std::io::Write;
use std::path::Path;

use npyz::WriterBuilder;

use crate::atomic::write_atomic;
use crate::error::Error;

/// Write `field` (`(nz, ny, nx)`, C order) as a `float32` `.npy`, atomically,
/// after checking that the shape holds exactly its values.
pub fn write_npy(path: &Path, field: &[f32], shape_zyx: [usize; 3]) -> Result<(), Error> {
    let n = shape_zyx[0] * shape_zyx[1] * shape_zyx[2];
    if n != field.len() {
        return Err(Error::Other(format!(
            "{}: field has {} values, shape {:?} needs {n}",
            path.display(),
            field.len(),
            shape_zyx
        )));
    }
    write_f32(path, &shape_zyx, field)
}

/// Write `data` with `shape` (C order) as a `float32` `.npy`, atomically.
pub fn write_f32(path: &Path, shape: &[usize], data: &[f32]) -> Result<(), Error> {
    write_typed(path, shape, data)
}

/// Write `data` with `shape` (C order) as a `uint8` `.npy`, atomically.
pub fn write_u8(path: &Path, shape: &[usize], data: &[u8]) -> Result<(), Error> {
    write_typed(path, shape, data)
}

/// The one `.npy` writer: `data` with `shape` (C order), its dtype from `T`,
/// atomically.
fn write_typed<T: npyz::AutoSerialize + Copy>(
    path: &Path,
    shape: &[usize],
    data: &[T],
) -> Result<(), Error> {
    let shape: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
    write_atomic(path, |w| {
        let mut wr = npyz::WriteOptions::new()
            .default_dtype()
            .shape(&shape)
            .writer(&mut *w)
            .begin_nd()?;
        wr.extend(data.iter().copied())?;
        wr.finish()?;
        w.flush()
    })
}
