//! Occlusion and regions of interest in the field kernels (docs/model.md
//! §12): what a backend does with a [`Clutter`]. These are the CPU
//! semantics every backend mirrors; `field::reference` writes each kernel
//! out with them as a plain loop.
//!
//! With `V(p, j)` the visibility of voxel `j`'s centre from the camera at
//! `p` (`model::visibility::visible`, the one home of `V`: an exact integer
//! DDA from the camera rounded to 1/256 voxel), `A(j)` whether voxel `j` is
//! active (carries error), and `w_j = C* − Q́_j` (augmentation balls as
//! always):
//!
//! - **deposit** (eq. 6): `Q_j += dt Σ_i S_i(j) V_i(j)`. A solid voxel is
//!   never visible, so it never gains coverage and holds exactly 0 (a
//!   start field's values there are set to 0 when the clutter is given); a
//!   voxel no pose sees holds exactly what it started with.
//! - **error** (eq. 8): `E = Σ_{A(j)} h(C* − Q_j) h³`; non-active voxels
//!   count as covered (`E(0)` too).
//! - **the weight** of voxel `j` for agent `i`: `u_j = V_i(j) A(j) h'(w_j)`
//!   (zero outside `D`). `ê = −Σ u_j S_j h³`, `a0 = Σ V A h''(w_j) S_j² h³`.
//! - **gradient terms, by parts** (eq. 15–21, frozen visibility): `g_j` is
//!   the central difference of `u` (so of the product `V·h'`), and every
//!   footprint voxel with `S_j > 0`, visible or not, solid or not, adds
//!   `(S_j g_j, S_j ω_Θ·(r⃗_j × g_j), S_j ẑ·(r⃗_j × g_j)) h³`; ghost voxels
//!   outside `D` as before, from `u` of their inner voxel. The stencil reads
//!   `V` one voxel beyond the footprint.
//! - **gradient terms, midpoint**: `Σ u_j ∇S(j) h³` (and `∂S/∂Θ`, `∂S/∂Ψ`).
//! - **subdomain sums** (eq. 29): a non-active voxel contributes `C*` to
//!   `Ĉ_j` and never keeps `D_j` from being full.
//! - **orientation scores** (eq. 32): `Σ_j V(p*, j) A(j) h'(w_j) S(Ω, j) h³`;
//!   `V` depends on the position only, so one table serves every candidate.
//!
//! [`Occluder`] holds a field's clutter and two [`Clearance`] fields;
//! [`VisTable`] is `V` of one pose over the voxels around it, filled once per
//! pose and shared by the local terms and the deposit. Both give exactly
//! the DDA's `V` (tested): their early-outs are exact.

use std::sync::Arc;

use super::clearance::Clearance;
use super::Grid;
use crate::model::clutter::Clutter;
use crate::model::visibility::{fixed_point, visible_fixed, FRAC_BITS};

/// A field's clutter with what its kernels precompute from it once.
#[derive(Clone, Debug)]
pub struct Occluder {
    clutter: Arc<Clutter>,
    n: [usize; 3],
    /// Exact distances to the solid cubes (for the camera).
    solid_exact: crate::model::clearance::Clearance,
    /// Clearance to the solid voxels (for the voxels).
    solid_clear: Clearance,
    /// Clearance to the voxels that are not active (solid ones included).
    inactive_clear: Clearance,
}

/// The fixed-point unit, as `f64`.
const ONE: f64 = (1u64 << FRAC_BITS) as f64;

impl Occluder {
    /// The occluder of `clutter` on `grid` (masks of the grid's size).
    pub fn new(grid: &Grid, clutter: Arc<Clutter>) -> Occluder {
        let solid_exact =
            crate::model::clearance::Clearance::new(grid.clone(), clutter.solid().clone());
        let n = clutter.solid().n();
        let solid_clear = Clearance::from_squared(n, solid_exact.squared_transform());
        let inactive_clear = Clearance::of(&clutter.active().complement());
        Occluder {
            n,
            clutter,
            solid_exact,
            solid_clear,
            inactive_clear,
        }
    }

    /// The clutter.
    pub fn clutter(&self) -> &Arc<Clutter> {
        &self.clutter
    }

    /// Whether voxel `idx` is active (carries error).
    #[inline]
    pub fn active(&self, idx: usize) -> bool {
        self.clutter.active().get(idx)
    }

    /// Hint that voxel `idx`'s clearance and mask bits will be read soon
    /// (no effect on results).
    #[inline]
    pub fn prefetch(&self, idx: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            let c = self.solid_clear.units_slice();
            if idx < c.len() {
                // SAFETY: a prefetch never faults and reads nothing.
                unsafe { _mm_prefetch::<_MM_HINT_T0>(c.as_ptr().add(idx) as *const i8) };
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = idx;
    }

    /// Whether voxel `idx` is solid.
    #[inline]
    pub fn solid(&self, idx: usize) -> bool {
        self.clutter.solid().get(idx)
    }

    /// Whether every voxel within `reach` voxels of the camera at `p` (m) is
    /// active and free: then `V = A = 1` on all of them, and the kernels of
    /// the open box are exact for a footprint of range `reach − 2` voxels.
    pub fn open_around(&self, grid: &Grid, p: [f64; 3], reach: f64) -> bool {
        let x = fixed_point(grid, p).map(|v| v as f64 / ONE);
        self.inactive_clear.at_point(x) > reach
    }

    /// The camera at `p` (m) as [`visible_fixed`] sees it, with its
    /// distance to the solid cubes (voxels; exact up to `cap` voxels, a
    /// lower bound beyond).
    pub fn apex(&self, grid: &Grid, p: [f64; 3], cap: f64) -> Apex {
        let fixed = fixed_point(grid, p);
        let x = fixed.map(|v| v as f64 / ONE);
        let pm = [0, 1, 2].map(|a| grid.min[a] + x[a] * grid.h);
        let near = self.solid_exact.at(pm, cap * grid.h);
        // Less a hair for the rounding of metres and back.
        Apex {
            fixed,
            x,
            clear: near.dist / grid.h * (1.0 - 1e-12) - 1e-9,
        }
    }

    /// `V` of voxel `v` from `apex`: exactly [`visible_fixed`], which runs
    /// only when the clearances cannot prove the segment clear (a segment
    /// shorter than its two end points' clearances crosses no solid cube).
    #[inline]
    pub fn visible(&self, apex: &Apex, v: [usize; 3]) -> bool {
        let idx = (v[2] * self.n[1] + v[1]) * self.n[0] + v[0];
        let d2: f64 = (0..3)
            .map(|a| (v[a] as f64 + 0.5 - apex.x[a]).powi(2))
            .sum();
        let reach = apex.clear + self.solid_clear.at(idx);
        if reach > 0.0 && reach * reach > d2 * (1.0 + 1e-9) + 1e-9 {
            return true;
        }
        visible_fixed(self.clutter.solid(), apex.fixed, v)
    }
}

/// A camera position as the visibility kernels use it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Apex {
    /// The fixed-point position ([`fixed_point`]) `V` is evaluated from.
    pub fixed: [i64; 3],
    /// The same in voxel units.
    pub x: [f64; 3],
    /// A lower bound of its distance to the nearest solid cube, voxels.
    pub clear: f64,
}

/// `V` of one camera position over a box of voxels around it: each entry
/// unknown, visible or hidden, filled on demand and kept while the
/// fixed-point position stays the same (`V` depends on nothing else, so
/// reuse is exact).
#[derive(Clone, Debug, Default)]
pub struct VisTable {
    apex: Option<Apex>,
    /// Whether every voxel of the box is visible (no solid within reach).
    all: bool,
    lo: [usize; 3],
    n: [usize; 3],
    data: Vec<u8>,
}

const UNKNOWN: u8 = 0;
const SEEN: u8 = 1;
const HIDDEN: u8 = 2;

impl VisTable {
    /// Make the table that of the camera at `p` (m) over the box of voxels
    /// `lo .. lo + n` of `grid`: kept as it is when the fixed-point position
    /// and the box are those of the last call. `reach` (voxels) bounds the
    /// distance from the camera to any voxel of the box that will be asked.
    pub fn prepare(
        &mut self,
        occ: &Occluder,
        grid: &Grid,
        p: [f64; 3],
        (lo, n): ([usize; 3], [usize; 3]),
        reach: f64,
    ) {
        let fixed = fixed_point(grid, p);
        if self.apex.map(|a| a.fixed) == Some(fixed) && self.lo == lo && self.n == n {
            return;
        }
        let apex = occ.apex(grid, p, reach + 2.0);
        self.apex = Some(apex);
        self.all = apex.clear > reach + 1.0;
        self.lo = lo;
        self.n = n;
        self.data.clear();
        if !self.all {
            self.data.resize(n[0] * n[1] * n[2], UNKNOWN);
        }
    }

    /// The box of voxels around `p` (m) whose centres lie within `reach`
    /// (m) of it along each axis, clipped to the grid: `(lo, n)`.
    pub fn box_around(grid: &Grid, p: [f64; 3], reach: f64) -> ([usize; 3], [usize; 3]) {
        let mut lo = [0; 3];
        let mut n = [0; 3];
        for a in 0..3 {
            if let Some((l, u)) = grid.span(a, p[a] - reach, p[a] + reach) {
                lo[a] = l;
                n[a] = u + 1 - l;
            }
        }
        (lo, n)
    }

    /// The camera position the table holds.
    pub fn apex(&self) -> Option<&Apex> {
        self.apex.as_ref()
    }

    /// Whether every voxel of the box is visible.
    pub fn all_visible(&self) -> bool {
        self.all
    }

    #[inline]
    fn slot(&self, v: [usize; 3]) -> Option<usize> {
        let r = [0, 1, 2].map(|a| v[a].wrapping_sub(self.lo[a]));
        (r[0] < self.n[0] && r[1] < self.n[1] && r[2] < self.n[2])
            .then(|| (r[2] * self.n[1] + r[1]) * self.n[0] + r[0])
    }

    /// Fill the unknown entries of voxels `i0..=i1` of line `(j, k)` (those
    /// inside the box), and call `f(i, V)` for each of them.
    #[inline]
    pub fn fill_line_with(
        &mut self,
        occ: &Occluder,
        (i0, i1, j, k): (usize, usize, usize, usize),
        mut f: impl FnMut(usize, bool),
    ) {
        let (rj, rk) = (j.wrapping_sub(self.lo[1]), k.wrapping_sub(self.lo[2]));
        if rj >= self.n[1] || rk >= self.n[2] || self.n[0] == 0 {
            return;
        }
        let a = i0.max(self.lo[0]);
        let b = i1.min(self.lo[0] + self.n[0] - 1);
        if self.all {
            (a..=b).for_each(|i| f(i, true));
            return;
        }
        let Some(apex) = self.apex else { return };
        let line = (rk * self.n[1] + rj) * self.n[0];
        let base = (k * occ.n[1] + j) * occ.n[0];
        for i in a..=b {
            let s = line + i - self.lo[0];
            let mut e = self.data[s];
            if e == UNKNOWN {
                let seen = !occ.solid(base + i) && occ.visible(&apex, [i, j, k]);
                e = if seen { SEEN } else { HIDDEN };
                self.data[s] = e;
            }
            f(i, e == SEEN);
        }
    }

    /// Fill the unknown entries of voxels `i0..=i1` of line `(j, k)` (those
    /// inside the box).
    pub fn fill_line(&mut self, occ: &Occluder, i0: usize, i1: usize, j: usize, k: usize) {
        if self.all {
            return;
        }
        let Some(apex) = self.apex else { return };
        let (rj, rk) = (j.wrapping_sub(self.lo[1]), k.wrapping_sub(self.lo[2]));
        if rj >= self.n[1] || rk >= self.n[2] {
            return;
        }
        let a = i0.max(self.lo[0]);
        let b = i1.min(self.lo[0] + self.n[0] - 1);
        let line = (rk * self.n[1] + rj) * self.n[0];
        for i in a..=b {
            let s = line + i - self.lo[0];
            if self.data[s] == UNKNOWN {
                self.data[s] = if occ.visible(&apex, [i, j, k]) {
                    SEEN
                } else {
                    HIDDEN
                };
            }
        }
    }

    /// [`VisTable::get`] of voxel `v` whose place in the table's box (C
    /// order, as a window over the same box indexes it) is `slot`.
    #[inline]
    pub fn get_slot(&self, occ: &Occluder, slot: usize, v: [usize; 3]) -> bool {
        if self.all {
            return true;
        }
        debug_assert_eq!(self.slot(v), Some(slot));
        match self.data.get(slot) {
            Some(&SEEN) => true,
            Some(&HIDDEN) => false,
            _ => occ.visible(self.apex.as_ref().expect("a prepared table"), v),
        }
    }

    /// `V` of voxel `v` (in the grid): from the table when known, else
    /// from `occ` (not stored).
    #[inline]
    pub fn get(&self, occ: &Occluder, v: [usize; 3]) -> bool {
        if self.all {
            return true;
        }
        let apex = self.apex.as_ref().expect("a prepared table");
        match self.slot(v).map(|s| self.data[s]) {
            Some(SEEN) => true,
            Some(HIDDEN) => false,
            _ => occ.visible(apex, v),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::visibility::visible;
    use crate::model::voxel_mask::VoxelMask;

    #[test]
    fn the_early_outs_give_the_dda_s_visibility() {
        let grid = Grid {
            min: [-2.0, 1.0, 0.5],
            h: 0.5,
            n: [40, 36, 30],
        };
        let n = grid.n;
        // Boxes and scattered voxels.
        let mut s = 99u64;
        let solid = VoxelMask::from_fn(n, |i, j, k| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (10..14).contains(&i) && (5..30).contains(&j) && k < 20
                || (25..27).contains(&j) && (20..38).contains(&i)
                || s.is_multiple_of(97)
        });
        let active = solid.complement();
        let occ = Occluder::new(
            &grid,
            Arc::new(Clutter::new(solid.clone(), active).unwrap()),
        );
        let mut checked = (0, 0);
        let top = grid.max();
        for t in 0..46 {
            let mut p = [
                -2.0 + 0.37 * t as f64 % 20.0,
                1.0 + (1.3 * t as f64) % 18.0,
                0.5 + (0.77 * t as f64) % 15.0,
            ];
            // On the domain's upper faces and corner too (the boxes are
            // clipped there).
            if t >= 40 {
                for (a, x) in p.iter_mut().enumerate() {
                    if (t + a) % 3 != 0 {
                        *x = top[a];
                    }
                }
            }
            let mut tab = VisTable::default();
            let bx = VisTable::box_around(&grid, p, 4.0);
            tab.prepare(&occ, &grid, p, bx, 8.0 / grid.h + 2.0);
            let ap = occ.apex(&grid, p, 30.0);
            for k in 0..n[2] {
                for j in 0..n[1] {
                    if t % 2 == 0 {
                        tab.fill_line(&occ, 0, n[0] - 1, j, k);
                    }
                    // (Voxels outside the box are asked too: computed, not stored.)
                    for i in 0..n[0] {
                        let want = visible(&grid, &solid, p, [i, j, k]);
                        assert_eq!(occ.visible(&ap, [i, j, k]), want, "{p:?} {i} {j} {k}");
                        assert_eq!(tab.get(&occ, [i, j, k]), want);
                        checked.0 += want as usize;
                        checked.1 += 1;
                    }
                }
            }
        }
        assert!(checked.0 > checked.1 / 10 && checked.0 < checked.1 * 9 / 10);
    }
}
