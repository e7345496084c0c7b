//! `voxels.npy`: what each voxel of a run's grid is, among obstacles
//! (docs/model.md §11), for the readers that draw or export a run
//! (`covsim render`, `animate`, `field.vti`) without building the scene's
//! world again.
//!
//! A `uint8` `.npy` of shape `(nz, ny, nx)`, C order like `field.npy`, one
//! [`VoxelClass`] per voxel:
//!
//! | value | class |
//! |---|---|
//! | 0 | free, outside the region of interest (carries no error) |
//! | 1 | solid (blocks sight, holds `Q = 0`) |
//! | 2 | in the region but uncoverable (no reachable viewpoint sees it; `uncoverable_voxels`) |
//! | 3 | in the region and coverable (carries the error `E`) |
//!
//! So in numpy: `solid = v == 1`, `region = v >= 2`, `coverable = v == 3`.
//! A run writes it at its start (and again on resume) when its scene has
//! obstacles or a region; a scene with neither writes none (every voxel is
//! free, in the region and coverable). `summary.json` records its checksum
//! with the other outputs, and [`read`] checks it first.

use std::path::Path;

use crate::error::Error;
use crate::model::grid::Grid;
use crate::scene::world::World;

/// The file's name in the run directory.
pub const FILE: &str = super::verify::VOXELS_NPY;

/// What a voxel is (its byte in `voxels.npy`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum VoxelClass {
    /// Free, outside the region of interest.
    Outside = 0,
    /// Solid.
    Solid = 1,
    /// In the region, uncoverable.
    Uncoverable = 2,
    /// In the region, coverable.
    Coverable = 3,
}

impl VoxelClass {
    /// The class of byte `b` (`None` for a byte no class has).
    pub fn of_byte(b: u8) -> Option<VoxelClass> {
        Some(match b {
            0 => VoxelClass::Outside,
            1 => VoxelClass::Solid,
            2 => VoxelClass::Uncoverable,
            3 => VoxelClass::Coverable,
            _ => return None,
        })
    }

    /// Whether it is solid.
    pub fn is_solid(self) -> bool {
        self == VoxelClass::Solid
    }

    /// Whether it lies in the region of interest.
    pub fn in_region(self) -> bool {
        matches!(self, VoxelClass::Uncoverable | VoxelClass::Coverable)
    }
}

/// The classes of a run's voxels, `(nz, ny, nx)` C order (the field's).
#[derive(Clone, Debug, PartialEq)]
pub struct VoxelClasses {
    /// `(nz, ny, nx)`.
    pub shape: [usize; 3],
    /// One byte per voxel ([`VoxelClass`] as `u8`).
    pub bytes: Vec<u8>,
}

impl VoxelClasses {
    /// The classes of `world`'s grid.
    pub fn of_world(world: &World) -> VoxelClasses {
        let g: &Grid = world.grid();
        let (solid, region, active) = (world.solid(), world.region(), world.clutter().active());
        let bytes = (0..g.len())
            .map(|i| {
                let c = if solid.get(i) {
                    VoxelClass::Solid
                } else if active.get(i) {
                    VoxelClass::Coverable
                } else if region.get(i) {
                    VoxelClass::Uncoverable
                } else {
                    VoxelClass::Outside
                };
                c as u8
            })
            .collect();
        VoxelClasses {
            shape: [g.n[2], g.n[1], g.n[0]],
            bytes,
        }
    }

    /// The class of flat voxel `i`.
    #[inline]
    pub fn class(&self, i: usize) -> VoxelClass {
        VoxelClass::of_byte(self.bytes[i]).unwrap_or(VoxelClass::Outside)
    }

    /// Whether flat voxel `i` is solid.
    #[inline]
    pub fn solid(&self, i: usize) -> bool {
        self.bytes[i] == VoxelClass::Solid as u8
    }

    /// Whether flat voxel `i` carries error (coverable).
    #[inline]
    pub fn coverable(&self, i: usize) -> bool {
        self.bytes[i] == VoxelClass::Coverable as u8
    }

    /// `solid` and `region` as 0/1 bytes (`field.vti`'s cell arrays).
    pub fn vti_masks(&self) -> [(&'static str, Vec<u8>); 2] {
        let m = |f: fn(VoxelClass) -> bool| -> Vec<u8> {
            self.bytes
                .iter()
                .map(|&b| u8::from(VoxelClass::of_byte(b).is_some_and(f)))
                .collect()
        };
        [
            ("solid", m(VoxelClass::is_solid)),
            ("region", m(VoxelClass::in_region)),
        ]
    }

    /// Voxels of class `c`.
    pub fn count(&self, c: VoxelClass) -> usize {
        self.bytes.iter().filter(|&&b| b == c as u8).count()
    }

    /// Write them as `dir/voxels.npy`, atomically.
    pub fn write(&self, dir: &Path) -> Result<(), Error> {
        super::npy::write_u8(&dir.join(FILE), &self.shape, &self.bytes)
    }
}

/// Read `dir/voxels.npy` after checking it against `summary.json`'s
/// checksum ([`super::verify::check_read`]): `None` when the run wrote none
/// (a scene without obstacles and region). A file of another shape than
/// `shape`, another dtype, or with a byte no class has is an input error
/// naming it.
pub fn read(dir: &Path, shape: [usize; 3]) -> Result<Option<VoxelClasses>, Error> {
    let path = dir.join(FILE);
    // Missing: fine unless summary.json lists it.
    super::verify::check_read(dir, FILE)?;
    if !path.exists() {
        return Ok(None);
    }
    let (got, bytes) =
        crate::scene::npy::read_u8(&path).map_err(|m| Error::input(&path, "-", m))?;
    if got[..] != shape[..] {
        return Err(Error::input(
            &path,
            "shape",
            format!("{got:?} does not match summary.json grid.shape {shape:?}"),
        ));
    }
    if let Some(b) = bytes.iter().find(|&&b| VoxelClass::of_byte(b).is_none()) {
        return Err(Error::input(
            &path,
            "-",
            format!("holds the value {b}; a voxel class is 0, 1, 2 or 3"),
        ));
    }
    Ok(Some(VoxelClasses { shape, bytes }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_refusals() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(read(dir.path(), [1, 2, 2]).unwrap(), None);
        let v = VoxelClasses {
            shape: [1, 2, 2],
            bytes: vec![0, 1, 2, 3],
        };
        v.write(dir.path()).unwrap();
        let back = read(dir.path(), [1, 2, 2]).unwrap().unwrap();
        assert_eq!(back, v);
        assert_eq!(
            (0..4).map(|i| back.class(i)).collect::<Vec<_>>(),
            [
                VoxelClass::Outside,
                VoxelClass::Solid,
                VoxelClass::Uncoverable,
                VoxelClass::Coverable
            ]
        );
        assert!(back.solid(1) && !back.solid(3) && back.coverable(3) && !back.coverable(2));
        assert!(back.class(2).in_region() && !back.class(0).in_region());
        let e = read(dir.path(), [2, 2, 1]).unwrap_err().to_string();
        assert!(
            e.contains("voxels.npy: shape: [1, 2, 2] does not match"),
            "{e}"
        );
        VoxelClasses {
            shape: [1, 2, 2],
            bytes: vec![0, 1, 7, 3],
        }
        .write(dir.path())
        .unwrap();
        let e = read(dir.path(), [1, 2, 2]).unwrap_err().to_string();
        assert!(e.contains("holds the value 7"), "{e}");
        crate::output::npy::write_f32(&dir.path().join(FILE), &[1, 2, 2], &[0.0; 4]).unwrap();
        let e = read(dir.path(), [1, 2, 2]).unwrap_err().to_string();
        assert!(e.contains("expected uint8"), "{e}");
    }
}
