//! Clearance fields of a voxel mask: per voxel, a lower bound of the
//! distance from its centre to the nearest *cube* of a set voxel, from the
//! exact Euclidean distance transform of the voxel centres
//! (`model::clearance::squared_edt`).
//!
//! The occluded kernels use it for exact early-outs of the visibility `V`
//! (docs/model.md §12): a segment shorter than the sum of its two end
//! points' clearances crosses no solid voxel, and a footprint farther than
//! its range from every solid or inactive voxel needs no visibility at all.
//! Only lower bounds are ever used, so a bound that is too small costs a
//! DDA, never a wrong `V`.

use rayon::prelude::*;

use crate::model::clearance::{squared_edt, FAR};
use crate::model::voxel_mask::VoxelMask;

/// Units of a [`Clearance`] value per voxel edge.
pub const CLEAR_UNITS: f64 = 8.0;

/// Per voxel, `⌊CLEAR_UNITS · f(d²)⌋` (saturating at `u16::MAX`) with `d²`
/// the squared distance, in voxels², from its centre to the nearest centre
/// of a set voxel and `f` ([`cube_bound`]) the least distance to a voxel's
/// cube whose centre lies at least `d` away: a lower bound of the distance
/// to the nearest point of a set voxel's cube.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Clearance {
    n: [usize; 3],
    units: Vec<u16>,
}

impl Clearance {
    /// The clearance to the voxels set in `mask`.
    pub fn of(mask: &VoxelMask) -> Clearance {
        Clearance::from_squared(mask.n(), &squared_edt(mask))
    }

    /// The clearance from a squared distance transform of the centres
    /// (`model::clearance::squared_edt`) of a grid of `n` voxels.
    pub fn from_squared(n: [usize; 3], d2: &[u32]) -> Clearance {
        let units = d2
            .par_iter()
            .map(|&d| {
                if d == FAR {
                    return u16::MAX;
                }
                let v = (cube_bound(d) * CLEAR_UNITS).floor();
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

    /// The values, in [`CLEAR_UNITS`], in the grid's order.
    pub fn units_slice(&self) -> &[u16] {
        &self.units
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

/// The largest `d²` [`cube_bound`] tabulates.
const TABLE_D2: u32 = 4096;

/// `f(d²)`: the least distance, in voxels, from a voxel's centre to the cube
/// of a voxel whose centre lies at least `d` away (integer offsets `Δ` with
/// `|Δ|² ≥ d²`, cube distance `√Σ max(0, |Δ_a| − ½)²`). Tabulated up to
/// `d² = 4096`; beyond, `d − √3/2`.
pub fn cube_bound(d2: u32) -> f64 {
    static TABLE: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    let t = TABLE.get_or_init(|| {
        let top = (TABLE_D2 as f64).sqrt() as i64 + 1;
        let mut best = vec![f64::INFINITY; TABLE_D2 as usize + 1];
        for a in 0..=top {
            for b in 0..=a {
                for c in 0..=b {
                    let s = (a * a + b * b + c * c) as usize;
                    if s > TABLE_D2 as usize {
                        continue;
                    }
                    let g = |x: i64| (x as f64 - 0.5).max(0.0).powi(2);
                    let cube = (g(a) + g(b) + g(c)).sqrt();
                    best[s] = best[s].min(cube);
                }
            }
        }
        // Offsets beyond the table are at least this far.
        let mut run = ((TABLE_D2 + 1) as f64).sqrt() - 0.75f64.sqrt();
        for v in best.iter_mut().rev() {
            run = run.min(*v);
            *v = run;
        }
        best
    });
    match t.get(d2 as usize) {
        Some(&v) => v,
        None => (d2 as f64).sqrt() - 0.75f64.sqrt(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bound_never_exceeds_the_distance_to_the_nearest_cube() {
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
        let c = Clearance::of(&mask);
        for idx in 0..mask.len() {
            let v = [
                (idx % 13) as i64,
                ((idx / 13) % 9) as i64,
                (idx / 117) as i64,
            ];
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
        assert_eq!(Clearance::of(&VoxelMask::empty(n)).units(0), u16::MAX);
        assert_eq!(cube_bound(0), 0.0);
        assert_eq!(cube_bound(1), 0.5);
        assert_eq!(cube_bound(2), 0.5f64.sqrt());
        assert_eq!(cube_bound(4), 1.5);
        assert!((1..5000).all(|d| cube_bound(d) <= cube_bound(d + 1)));
    }
}
