//! Clearance fields of a voxel mask: per voxel, a lower bound of the
//! distance from its centre to the nearest *cube* of a set voxel, from an
//! exact Euclidean distance transform of the voxel centres (Felzenszwalb &
//! Huttenlocher, *Distance transforms of sampled functions*, 2012: the lower
//! envelope of parabolas, one axis at a time).
//!
//! The occluded kernels use it for exact early-outs of the visibility `V`
//! (docs/model.md §12): a segment shorter than the sum of its two end
//! points' clearances crosses no solid voxel, and a footprint farther than
//! its range from every solid or inactive voxel needs no visibility at all.
//! Only lower bounds are ever used, so a bound that is too small costs a
//! DDA, never a wrong `V`.

use rayon::prelude::*;

use super::Grid;
use crate::model::voxel_mask::VoxelMask;

/// Units of a [`Clearance`] value per voxel edge.
pub const CLEAR_UNITS: f64 = 8.0;

/// Per voxel, `⌊CLEAR_UNITS · max(0, d − √3/2)⌋` (saturating at `u16::MAX`)
/// with `d` the distance, in voxels, from its centre to the nearest centre
/// of a set voxel: a lower bound of the distance to the nearest point of a
/// set voxel's cube (the cube reaches `√3/2` voxel from its centre).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Clearance {
    n: [usize; 3],
    units: Vec<u16>,
}

impl Clearance {
    /// The clearance to the voxels set in `mask`.
    pub fn of(mask: &VoxelMask) -> Clearance {
        let n = mask.n();
        let d2 = squared_distances(mask);
        let half_diag = 0.75f64.sqrt();
        let units = d2
            .par_iter()
            .map(|&d| {
                if !d.is_finite() {
                    return u16::MAX;
                }
                let v = ((d.sqrt() - half_diag) * CLEAR_UNITS).floor();
                v.clamp(0.0, u16::MAX as f64) as u16
            })
            .collect();
        Clearance { n, units }
    }

    /// The lower bound at voxel `idx`, in voxels.
    #[inline]
    pub fn at(&self, idx: usize) -> f64 {
        self.units[idx] as f64 * (1.0 / CLEAR_UNITS)
    }

    /// The lower bound at voxel `idx`, in [`CLEAR_UNITS`].
    #[inline]
    pub fn units(&self, idx: usize) -> u16 {
        self.units[idx]
    }

    /// A lower bound, in voxels, of the distance from the point `x` (in
    /// voxel units from the grid's corner, inside the grid) to the nearest
    /// set voxel's cube: the bound of the voxel holding `x`, less the
    /// distance from `x` to that voxel's centre. May be negative.
    pub fn at_point(&self, x: [f64; 3]) -> f64 {
        let v = [0, 1, 2].map(|a| (x[a].floor().max(0.0) as usize).min(self.n[a] - 1));
        let off: f64 = (0..3)
            .map(|a| (x[a] - (v[a] as f64 + 0.5)).powi(2))
            .sum::<f64>()
            .sqrt();
        self.at((v[2] * self.n[1] + v[1]) * self.n[0] + v[0]) - off
    }
}

/// Squared distance, in voxels², from each voxel centre to the nearest
/// centre of a set voxel (`∞` when none is set): exact, separable.
pub fn squared_distances(mask: &VoxelMask) -> Vec<f64> {
    let [nx, ny, nz] = mask.n();
    let mut d: Vec<f64> = (0..mask.len())
        .map(|i| if mask.get(i) { 0.0 } else { f64::INFINITY })
        .collect();
    // Along x: contiguous lines.
    d.par_chunks_mut(nx)
        .for_each_init(Envelope::default, |env, line| {
            env.transform(line);
        });
    // Along y and z: gather each line, transform, scatter back.
    let plane = nx * ny;
    d.par_chunks_mut(plane).for_each_init(
        || (Envelope::default(), vec![0.0; ny]),
        |(env, buf), pl| {
            for i in 0..nx {
                for (j, b) in buf.iter_mut().enumerate() {
                    *b = pl[j * nx + i];
                }
                env.transform(buf);
                for (j, b) in buf.iter().enumerate() {
                    pl[j * nx + i] = *b;
                }
            }
        },
    );
    // Along z: columns of x-runs, a plane-sized block of lines at a time.
    let cols: Vec<Vec<f64>> = (0..plane)
        .into_par_iter()
        .with_min_len(256)
        .map_init(Envelope::default, |env, c| {
            let mut line: Vec<f64> = (0..nz).map(|k| d[k * plane + c]).collect();
            env.transform(&mut line);
            line
        })
        .collect();
    for (c, line) in cols.iter().enumerate() {
        for (k, &v) in line.iter().enumerate() {
            d[k * plane + c] = v;
        }
    }
    d
}

/// The 1-D transform's working arrays: the parabolas of the lower envelope
/// (their vertices `v` and left ends `z`).
#[derive(Default)]
struct Envelope {
    v: Vec<usize>,
    z: Vec<f64>,
    out: Vec<f64>,
}

impl Envelope {
    /// `f[p] ← min_q (p − q)² + f[q]` over the finite `f[q]`.
    fn transform(&mut self, f: &mut [f64]) {
        let (v, z) = (&mut self.v, &mut self.z);
        v.clear();
        z.clear();
        let key = |q: usize, fq: f64| fq + (q * q) as f64;
        for (q, &fq) in f.iter().enumerate() {
            if !fq.is_finite() {
                continue;
            }
            let mut s = f64::NEG_INFINITY;
            while let Some(&vk) = v.last() {
                s = (key(q, fq) - key(vk, f[vk])) / (2.0 * (q - vk) as f64);
                if s <= *z.last().expect("one z per v") {
                    v.pop();
                    z.pop();
                    s = f64::NEG_INFINITY;
                } else {
                    break;
                }
            }
            v.push(q);
            z.push(s);
        }
        if v.is_empty() {
            return; // every value stays ∞
        }
        self.out.clear();
        let mut k = 0;
        for p in 0..f.len() {
            while k + 1 < v.len() && z[k + 1] < p as f64 {
                k += 1;
            }
            let dq = p as f64 - v[k] as f64;
            self.out.push(dq * dq + f[v[k]]);
        }
        f.copy_from_slice(&self.out);
    }
}

/// Whether every voxel centre within `reach` voxels of the point `x`
/// (voxel units) is farther than `reach` from every set voxel's cube, by
/// the bound at `x`: then nothing set lies within `reach`.
#[inline]
pub fn clear_within(c: &Clearance, x: [f64; 3], reach: f64) -> bool {
    c.at_point(x) > reach
}

/// The grid position (voxel units from the corner) of a point in metres.
#[inline]
pub fn voxel_units(grid: &Grid, p: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|a| (p[a] - grid.min[a]) / grid.h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_transform_is_the_brute_force_minimum() {
        let n = [13, 9, 11];
        let mut s = 7u64;
        let mask = VoxelMask::from_fn(n, |_, _, _| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s.is_multiple_of(37)
        });
        let ones: Vec<[i64; 3]> = mask
            .ones()
            .map(|idx| {
                [
                    (idx % 13) as i64,
                    ((idx / 13) % 9) as i64,
                    (idx / 117) as i64,
                ]
            })
            .collect();
        assert!(ones.len() > 5);
        let d = squared_distances(&mask);
        let c = Clearance::of(&mask);
        for (idx, &d_idx) in d.iter().enumerate() {
            let v = [
                (idx % 13) as i64,
                ((idx / 13) % 9) as i64,
                (idx / 117) as i64,
            ];
            let want = ones
                .iter()
                .map(|o| (0..3).map(|a| (o[a] - v[a]).pow(2)).sum::<i64>())
                .min()
                .unwrap() as f64;
            assert_eq!(d_idx, want, "voxel {v:?}");
            // The bound never exceeds the distance to the nearest cube.
            let cube = ones
                .iter()
                .map(|o| {
                    (0..3)
                        .map(|a| ((o[a] - v[a]).abs() as f64 - 0.5).max(0.0).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .fold(f64::INFINITY, f64::min);
            assert!(c.at(idx) <= cube + 1e-12, "{} > {cube}", c.at(idx));
        }
        assert!(squared_distances(&VoxelMask::empty(n))
            .iter()
            .all(|v| v.is_infinite()));
        assert_eq!(Clearance::of(&VoxelMask::empty(n)).units(0), u16::MAX);
    }
}
