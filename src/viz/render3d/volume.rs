//! The field as the 3-D view's shader reads it: one byte per voxel, bricks of
//! voxels for skipping covered space, and host-side downsampling of fields too
//! large for a binding.
//!
//! A voxel's byte is its *level* ([`level`]): `255` when `Q ≥ C*` (covered),
//! else `⌊255 Q/C*⌋` clamped to `0..=254`, so the covered/uncovered split is
//! exact and the uncovered range keeps 255 steps of `Q/C*`. Bytes are packed
//! four to a `u32`, x fastest, then y, then z (the field's C order).
//!
//! A field with more voxels than the budget is downsampled by the smallest
//! whole factor `k` that fits: render voxel `r` along an axis of `n` voxels
//! covers the source voxels `⌊r n/m⌋ .. ⌊(r+1) n/m⌋` with `m = ⌈n/k⌉`, so the
//! domain box is kept exactly, and takes the **lowest** level of its block:
//! an uncovered pocket never disappears, it may only look larger.
//!
//! Bricks are blocks of [`BRICK`]³ render voxels holding their lowest and
//! highest level (`lowest | highest << 8` in one `u32` each); the shader
//! crosses a brick of one level (wholly covered, or never seen) in one step.
//!
//! Among obstacles ([`prepare_with`] given the run's `voxels.npy`,
//! `output::voxels`) a render voxel is *solid* when at least half of its
//! source voxels are (one bit each, [`RenderVolume::solid`]); a brick
//! holding a solid voxel has [`SOLID_BRICK`] set and is never crossed in
//! one step. Levels then come from the coverable voxels only: solid voxels
//! (which hold 0) and free voxels that carry no error (outside the region,
//! or uncoverable) count as covered (255), as they do in `E`.

use crate::error::Error;
use crate::output::voxels::VoxelClasses;

/// Edge of a brick, render voxels (keep in sync with `BRICK` in `shaders/render3d.wgsl`).
pub const BRICK: usize = 8;

/// The flag of a brick holding a solid voxel (keep in sync with
/// `SOLID_BRICK` in `shaders/render3d.wgsl`).
pub const SOLID_BRICK: u32 = 1 << 16;

/// The level (0..=255) of coverage `q` against the target `C*`.
#[inline]
pub fn level(q: f32, target: f32) -> u8 {
    if q >= target {
        255
    } else if q > 0.0 {
        ((q / target * 255.0) as u32).min(254) as u8
    } else {
        0 // also NaN
    }
}

/// The field prepared for the shader.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderVolume {
    /// Render voxels along x, y, z.
    pub n: [usize; 3],
    /// Edge of a render voxel along x, y, z, m.
    pub voxel: [f64; 3],
    /// Lower corner of the domain, m.
    pub min: [f64; 3],
    /// The downsampling factor (1: the field's own voxels).
    pub factor: usize,
    /// Levels, x fastest; `n[0] n[1] n[2]` of them.
    pub levels: Vec<u8>,
    /// Bricks along x, y, z.
    pub bricks_n: [usize; 3],
    /// Lowest and highest level of each brick (`lowest | highest << 8`), x fastest.
    pub bricks: Vec<u32>,
    /// Share of the field's own voxels with `Q < C*` (coverable ones only,
    /// among obstacles).
    pub uncovered_fraction: f64,
    /// Solid render voxels, one bit each (bit `i % 32` of word `i / 32`, x
    /// fastest); empty when nothing is solid.
    pub solid: Vec<u32>,
}

impl RenderVolume {
    /// Upper corner of the domain, m.
    pub fn max(&self) -> [f64; 3] {
        std::array::from_fn(|a| self.min[a] + self.n[a] as f64 * self.voxel[a])
    }

    /// Level of render voxel `(i, j, k)`.
    pub fn at(&self, i: usize, j: usize, k: usize) -> u8 {
        self.levels[(k * self.n[1] + j) * self.n[0] + i]
    }

    /// The levels packed four to a `u32` (little end first), padded with 255.
    pub fn packed_levels(&self) -> Vec<u32> {
        pack(&self.levels)
    }

    /// Whether render voxel `(i, j, k)` is solid.
    pub fn is_solid(&self, i: usize, j: usize, k: usize) -> bool {
        let idx = (k * self.n[1] + j) * self.n[0] + i;
        self.solid
            .get(idx / 32)
            .is_some_and(|w| w >> (idx % 32) & 1 == 1)
    }
}

fn pack(bytes: &[u8]) -> Vec<u32> {
    bytes
        .chunks(4)
        .map(|c| {
            let mut w = [255u8; 4];
            w[..c.len()].copy_from_slice(c);
            u32::from_le_bytes(w)
        })
        .collect()
}

/// Prepare `field` (`shape = (nz, ny, nx)`, C order) on the domain with lower
/// corner `min` and voxel edge `voxel`, against `C*` = `target`, keeping at
/// most `max_voxels` render voxels (at least 1).
pub fn prepare(
    field: &[f32],
    shape: [usize; 3],
    min: [f64; 3],
    voxel: f64,
    target: f64,
    max_voxels: usize,
) -> Result<RenderVolume, Error> {
    prepare_with(field, shape, min, voxel, target, max_voxels, None)
}

/// [`prepare`] with the run's voxel classes (`voxels.npy`, same shape), when
/// it has obstacles or a region: solids marked, levels from coverable voxels.
pub fn prepare_with(
    field: &[f32],
    shape: [usize; 3],
    min: [f64; 3],
    voxel: f64,
    target: f64,
    max_voxels: usize,
    classes: Option<&VoxelClasses>,
) -> Result<RenderVolume, Error> {
    let [nz, ny, nx] = shape;
    if let Some(c) = classes {
        if c.shape != shape || c.bytes.len() != field.len() {
            return Err(Error::Other(format!(
                "voxel classes of shape {:?} for a field of shape {shape:?}",
                c.shape
            )));
        }
    }
    let src = [nx, ny, nz];
    if field.len() != nx * ny * nz || field.is_empty() {
        return Err(Error::Other(format!(
            "field has {} values but the grid {shape:?} needs {}",
            field.len(),
            nx * ny * nz
        )));
    }
    if !(target > 0.0 && target.is_finite()) {
        return Err(Error::Other(format!("C* must be positive, got {target}")));
    }
    let t = target as f32;
    let max_voxels = max_voxels.max(1);
    let mut factor = 1usize;
    let dims = |k: usize| -> [usize; 3] { src.map(|n| n.div_ceil(k)) };
    while dims(factor).iter().product::<usize>() > max_voxels {
        factor += 1;
    }
    let n = dims(factor);
    // The level of source voxel i: covered (255) unless it carries error.
    let lv = |i: usize, q: f32| -> u8 {
        match classes {
            Some(c) if !c.coverable(i) => 255,
            _ => level(q, t),
        }
    };
    let uncovered = field
        .iter()
        .enumerate()
        .filter(|&(i, &q)| lv(i, q) < 255)
        .count();
    let mut solid_count = vec![
        0u32;
        if classes.is_some() {
            n[0] * n[1] * n[2]
        } else {
            0
        }
    ];
    let levels = if factor == 1 {
        if let Some(c) = classes {
            for (i, s) in solid_count.iter_mut().enumerate() {
                *s = u32::from(c.solid(i));
            }
        }
        field.iter().enumerate().map(|(i, &q)| lv(i, q)).collect()
    } else {
        // Block bounds of each render voxel along each axis.
        let bounds = |a: usize| -> Vec<(usize, usize)> {
            (0..n[a])
                .map(|r| (r * src[a] / n[a], (r + 1) * src[a] / n[a]))
                .collect()
        };
        let (bx, by, bz) = (bounds(0), bounds(1), bounds(2));
        let mut out = vec![255u8; n[0] * n[1] * n[2]];
        for (k, &(z0, z1)) in bz.iter().enumerate() {
            for z in z0..z1 {
                for (j, &(y0, y1)) in by.iter().enumerate() {
                    for y in y0..y1 {
                        let r0 = (z * ny + y) * nx;
                        let row = &field[r0..r0 + nx];
                        let d0 = (k * n[1] + j) * n[0];
                        for (i, &(x0, x1)) in bx.iter().enumerate() {
                            let lo = (x0..x1).map(|x| lv(r0 + x, row[x])).min().unwrap_or(255);
                            out[d0 + i] = out[d0 + i].min(lo);
                            if let Some(c) = classes {
                                solid_count[d0 + i] +=
                                    (x0..x1).filter(|&x| c.solid(r0 + x)).count() as u32;
                            }
                        }
                    }
                }
            }
        }
        out
    };
    // Solid where at least half of the block is (the block of a render
    // voxel along each axis has ⌊(r+1) n/m⌋ − ⌊r n/m⌋ source voxels).
    let block = |a: usize, r: usize| (r + 1) * src[a] / n[a] - r * src[a] / n[a];
    let mut solid = Vec::new();
    if solid_count.iter().any(|&c| c > 0) {
        solid = vec![0u32; (n[0] * n[1] * n[2]).div_ceil(32)];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let idx = (k * n[1] + j) * n[0] + i;
                    let size = block(0, i) * block(1, j) * block(2, k);
                    if 2 * solid_count[idx] as usize >= size && solid_count[idx] > 0 {
                        solid[idx / 32] |= 1 << (idx % 32);
                    }
                }
            }
        }
    }
    let bricks_n = n.map(|m| m.div_ceil(BRICK));
    let mut lo_hi = vec![(255u8, 0u8, false); bricks_n.iter().product()];
    for k in 0..n[2] {
        for j in 0..n[1] {
            let r0 = (k * n[1] + j) * n[0];
            let row = &levels[r0..r0 + n[0]];
            let b0 = ((k / BRICK) * bricks_n[1] + j / BRICK) * bricks_n[0];
            for (i, &l) in row.iter().enumerate() {
                let idx = r0 + i;
                let s = solid
                    .get(idx / 32)
                    .is_some_and(|w| w >> (idx % 32) & 1 == 1);
                let b = &mut lo_hi[b0 + i / BRICK];
                *b = (b.0.min(l), b.1.max(l), b.2 || s);
            }
        }
    }
    let bricks = lo_hi
        .into_iter()
        .map(|(l, h, s)| l as u32 | (h as u32) << 8 | if s { SOLID_BRICK } else { 0 })
        .collect();
    Ok(RenderVolume {
        n,
        voxel: std::array::from_fn(|a| src[a] as f64 * voxel / n[a] as f64),
        min,
        factor,
        levels,
        bricks_n,
        bricks,
        uncovered_fraction: uncovered as f64 / field.len() as f64,
        solid,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels() {
        assert_eq!(level(0.5, 0.5), 255);
        assert_eq!(level(7.0, 0.5), 255);
        assert_eq!(level(0.49999, 0.5), 254);
        assert_eq!(level(0.25, 0.5), 127);
        assert_eq!(level(0.0, 0.5), 0);
        assert_eq!(level(-1.0, 0.5), 0);
        assert_eq!(level(f32::NAN, 0.5), 0);
    }

    #[test]
    fn full_resolution_and_bricks() {
        // 10 × 3 × 2 (x, y, z): all covered but voxel (9, 1, 1).
        let shape = [2, 3, 10];
        let mut f = vec![1.0f32; 60];
        f[(3 + 1) * 10 + 9] = 0.1;
        let v = prepare(&f, shape, [0.0; 3], 2.0, 0.5, 1000).unwrap();
        assert_eq!((v.n, v.factor, v.voxel), ([10, 3, 2], 1, [2.0; 3]));
        assert_eq!(v.at(9, 1, 1), 51);
        assert_eq!(v.at(8, 1, 1), 255);
        assert_eq!(v.bricks_n, [2, 1, 1]);
        assert_eq!(v.bricks, vec![255 | 255 << 8, 51 | 255 << 8]);
        assert_eq!(v.max(), [20.0, 6.0, 4.0]);
        assert!((v.uncovered_fraction - 1.0 / 60.0).abs() < 1e-12);
        let p = v.packed_levels();
        assert_eq!(p.len(), 15);
        // Voxel 49 is byte 1 of word 12.
        assert_eq!(p[12] >> 8 & 255, 51);
    }

    #[test]
    fn downsampling_keeps_the_box_and_the_pockets() {
        // 9 × 4 × 5 (x, y, z) voxels of 1 m, budget 40 → factor 2: 5 × 2 × 3.
        let shape = [5, 4, 9];
        let mut f = vec![0.6f32; 180];
        // One uncovered voxel at (8, 3, 4): the last render voxel on each axis.
        f[(4 * 4 + 3) * 9 + 8] = 0.0;
        let v = prepare(&f, shape, [1.0, 2.0, 3.0], 1.0, 0.5, 40).unwrap();
        assert_eq!((v.n, v.factor), ([5, 2, 3], 2));
        assert_eq!(v.voxel, [9.0 / 5.0, 2.0, 5.0 / 3.0]);
        assert_eq!(v.max(), [10.0, 6.0, 8.0]);
        assert_eq!(v.at(4, 1, 2), 0, "the pocket survives");
        let uncovered = v.levels.iter().filter(|&&l| l < 255).count();
        assert_eq!(uncovered, 1);
        assert!(v.levels.len() <= 40);
        // A budget of one voxel: everything in one render voxel, its lowest level.
        let v = prepare(&f, shape, [0.0; 3], 1.0, 0.5, 1).unwrap();
        assert_eq!((v.n, v.levels.clone()), ([1, 1, 1], vec![0]));
    }

    #[test]
    fn bad_input() {
        assert!(prepare(&[0.0; 5], [1, 2, 3], [0.0; 3], 1.0, 0.5, 10).is_err());
        assert!(prepare(&[0.0; 6], [1, 2, 3], [0.0; 3], 1.0, 0.0, 10).is_err());
    }
}
