//! Line of sight through the voxel grid (docs/model.md §11): the visibility
//! `V(p, p̃)` of a voxel centre `p̃` from a camera at `p`, by a 3-D DDA
//! (Amanatides & Woo, *A fast voxel traversal algorithm for ray tracing*,
//! Eurographics 1987) over the solid voxels.
//!
//! `V = 1` when the segment from `p` to the centre of the target voxel
//! crosses the interior of no solid voxel, the voxel holding `p` and the
//! target included (so a solid voxel is never visible), and `V = 0`
//! otherwise. A segment that only touches a solid voxel's edge or corner
//! (it passes exactly through an edge or a corner of the lattice) does not
//! cross it.
//!
//! **Exact arithmetic.** The traversal runs in integers, so that every
//! backend (the CPU twins, the WGSL kernels) finds the same `V` bit for bit:
//! the camera position is first rounded to a fixed-point grid position of
//! `1/2^FRAC_BITS` voxel ([`fixed_point`]; 1/256 voxel, 4 mm at `h = 1 m`),
//! voxel centres are exact in that unit, and the DDA compares the crossing
//! parameters of two axes by cross-multiplication. For a ray of at most
//! [`MAX_RAY_VOXELS`] voxels along each axis those products stay below
//! `2^32`, so a `u32` twin computes the same comparisons as the `i64`
//! reference here.

use super::grid::Grid;
use super::voxel_mask::VoxelMask;

/// Fraction bits of the fixed-point camera position.
pub const FRAC_BITS: u32 = 8;

/// The longest ray, in voxels along any axis, for which the `u32` twin of
/// the DDA is exact: `(L + 1)·L·2^(2·FRAC_BITS) < 2^32` for `L = 250`.
/// Footprint rays are at most `R/h + 2` voxels long (the by-parts stencil
/// reaches one voxel past the range), so scenes with obstacles need
/// `R/h ≤ 248`.
pub const MAX_RAY_VOXELS: i64 = 250;

const ONE: i64 = 1 << FRAC_BITS;

/// The camera position `p` (m) as a fixed-point grid position: each
/// coordinate `(p − min)/h` in units of `1/2^FRAC_BITS` voxel, rounded to
/// nearest (ties away from zero) and clamped to the domain `[0, n]`. This is
/// the position [`visible_fixed`] evaluates `V` at; the host computes it once
/// per pose and hands it to the kernels.
pub fn fixed_point(grid: &Grid, p: [f64; 3]) -> [i64; 3] {
    let mut f = [0i64; 3];
    for a in 0..3 {
        let u = (p[a] - grid.min[a]) / grid.h * ONE as f64;
        let hi = (grid.n[a] as i64) * ONE;
        f[a] = if u.is_finite() {
            (u.round() as i64).clamp(0, hi)
        } else {
            0
        };
    }
    f
}

/// `V`: whether the centre of voxel `target` is seen from the camera at `p`
/// (m) through the solid voxels `solid` of `grid` (see the module docs).
pub fn visible(grid: &Grid, solid: &VoxelMask, p: [f64; 3], target: [usize; 3]) -> bool {
    visible_fixed(solid, fixed_point(grid, p), target)
}

/// [`visible`] from a fixed-point camera position ([`fixed_point`]): the
/// walk of [`traverse`], by [`visible_fast`] when the ray is short enough
/// for its products (every `|d_a| < 2^20` fixed units, 4,096 voxels), which
/// gives exactly the same answers (tested), by [`traverse`] itself beyond.
#[inline]
pub fn visible_fixed(solid: &VoxelMask, apex: [i64; 3], target: [usize; 3]) -> bool {
    let short = (0..3).all(|a| {
        let c = (2 * target[a] as i64 + 1) * (ONE / 2);
        (c - apex[a]).abs() < FAST_SPAN
    });
    if short {
        visible_fast(solid, apex, target)
    } else {
        traverse(solid.n(), apex, target, |v| !solid.get3(v[0], v[1], v[2]))
    }
}

/// The longest `|d_a|` (fixed units) [`visible_fast`] takes: its `T_a`
/// stay below `2^61`.
const FAST_SPAN: i64 = 1 << 20;

/// [`traverse`]'s walk as a visibility test, written for speed, with exactly
/// its answers (tested). The same integer traversal, with the crossing
/// parameters of the three axes brought to one denominator: `m_a/|d_a|` is
/// kept as `T_a = m_a · Π_{b≠a} |d_b|` (over the axes that move), so that
/// a step compares three integers and adds a constant to those that tie,
/// without a multiplication or a branch (`T_a < 2^61` for `|d_a| < 2^20`). An axis that has reached the target leaves
/// the comparison (`T_a = i64::MAX`).
#[inline]
fn visible_fast(solid: &VoxelMask, apex: [i64; 3], target: [usize; 3]) -> bool {
    let n = solid.n();
    let words = solid.words();
    let stride = [1i64, n[0] as i64, (n[0] * n[1]) as i64];
    let one = ONE;
    let mut idx = 0i64;
    let mut ad = [0i64; 3];
    let mut m = [0i64; 3];
    let mut left = [0i64; 3];
    let mut step = [0i64; 3];
    for a in 0..3 {
        let t = target[a] as i64;
        let c = (2 * t + 1) * (one / 2);
        let d = c - apex[a];
        let start = if d < 0 { apex[a] - 1 } else { apex[a] };
        let v = (start >> FRAC_BITS).clamp(0, n[a] as i64 - 1);
        idx += v * stride[a];
        left[a] = (t - v).abs();
        ad[a] = d.abs();
        step[a] = d.signum() * stride[a];
        m[a] = if d > 0 {
            (v + 1) * one - apex[a]
        } else {
            apex[a] - v * one
        };
    }
    // Π over the moving axes of |d_b|, b ≠ a.
    let f = |b: usize| if ad[b] == 0 { 1 } else { ad[b] };
    let mult = [f(1) * f(2), f(0) * f(2), f(0) * f(1)];
    let mut t = [0i64; 3];
    let mut inc = [0i64; 3];
    for a in 0..3 {
        inc[a] = one * mult[a];
        t[a] = if left[a] == 0 {
            i64::MAX
        } else {
            m[a] * mult[a]
        };
    }
    let solid_at = |i: i64| (words[(i >> 6) as usize] >> (i & 63)) & 1 == 1;
    let mut rest = left[0] + left[1] + left[2];
    let ([mut t0, mut t1, mut t2], [i0, i1, i2]) = (t, inc);
    let ([s0, s1, s2], [mut l0, mut l1, mut l2]) = (step, left);
    loop {
        if solid_at(idx) {
            return false;
        }
        if rest == 0 {
            return true;
        }
        let tmin = t0.min(t1).min(t2);
        let (h0, h1, h2) = (t0 == tmin, t1 == tmin, t2 == tmin);
        idx += (h0 as i64) * s0 + (h1 as i64) * s1 + (h2 as i64) * s2;
        rest -= h0 as i64 + h1 as i64 + h2 as i64;
        l0 -= h0 as i64;
        l1 -= h1 as i64;
        l2 -= h2 as i64;
        t0 = if l0 == 0 {
            i64::MAX
        } else {
            t0 + (h0 as i64) * i0
        };
        t1 = if l1 == 0 {
            i64::MAX
        } else {
            t1 + (h1 as i64) * i1
        };
        t2 = if l2 == 0 {
            i64::MAX
        } else {
            t2 + (h2 as i64) * i2
        };
    }
}

/// Walk the voxels whose interiors the segment from `apex` (fixed point) to
/// the centre of `target` crosses, in order from the apex's voxel to
/// `target`, calling `visit` on each; stop early (returning `false`) when
/// `visit` does. Returns `true` when every voxel was visited.
pub fn traverse(
    n: [usize; 3],
    apex: [i64; 3],
    target: [usize; 3],
    mut visit: impl FnMut([usize; 3]) -> bool,
) -> bool {
    let mut v = [0i64; 3];
    let t = [target[0] as i64, target[1] as i64, target[2] as i64];
    // |d_a| and the step along each axis; m_a: the distance (fixed units,
    // along a) from the apex to the next boundary the segment crosses along a.
    let mut ad = [0i64; 3];
    let mut step = [0i64; 3];
    let mut m = [0i64; 3];
    for a in 0..3 {
        let c = (2 * t[a] + 1) * (ONE / 2);
        let d = c - apex[a];
        // The voxel the segment leaves the apex through: an apex on a
        // lattice plane, moving down that axis, starts below the plane.
        let start = if d < 0 { apex[a] - 1 } else { apex[a] };
        v[a] = (start >> FRAC_BITS).clamp(0, n[a] as i64 - 1);
        ad[a] = d.abs();
        step[a] = d.signum();
        m[a] = if d > 0 {
            (v[a] + 1) * ONE - apex[a]
        } else {
            apex[a] - v[a] * ONE
        };
    }
    loop {
        if !visit([v[0] as usize, v[1] as usize, v[2] as usize]) {
            return false;
        }
        if v == t {
            return true;
        }
        // The axis (or axes, at a tie) whose next crossing comes first:
        // compare m_a / |d_a| by cross-multiplying.
        let mut first: Option<usize> = None;
        for a in 0..3 {
            if ad[a] == 0 || v[a] == t[a] {
                continue;
            }
            first = match first {
                Some(b) if m[b] * ad[a] <= m[a] * ad[b] => Some(b),
                _ => Some(a),
            };
        }
        let Some(b) = first else {
            // Unreachable for a target inside the grid: some axis still
            // differs and moves towards it.
            return true;
        };
        let key = (m[b], ad[b]);
        for a in 0..3 {
            if ad[a] != 0 && v[a] != t[a] && m[a] * key.1 == key.0 * ad[a] {
                v[a] += step[a];
                m[a] += ONE;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fast_walk_is_the_walk() {
        let n = [23, 19, 17];
        let mut s = 31u64;
        let mut rnd = |m: u64| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s % m
        };
        let solid = VoxelMask::from_fn(n, |_, _, _| rnd(9) == 0);
        let one = 1u64 << FRAC_BITS;
        let mut hidden = 0;
        for trial in 0..50_000 {
            // Apexes anywhere, on lattice planes and at centres too.
            let apex = [0, 1, 2].map(|a| {
                let v = rnd(n[a] as u64 * one) as i64;
                match trial % 4 {
                    0 => v & !(one as i64 - 1),
                    1 => (v & !(one as i64 - 1)) + one as i64 / 2,
                    _ => v,
                }
            });
            let t = [0, 1, 2].map(|a| rnd(n[a] as u64) as usize);
            let want = traverse(n, apex, t, |v| !solid.get3(v[0], v[1], v[2]));
            assert_eq!(
                visible_fast(&solid, apex, t),
                want,
                "apex {apex:?} target {t:?}"
            );
            assert_eq!(visible_fixed(&solid, apex, t), want);
            hidden += !want as usize;
        }
        assert!(hidden > 10_000 && hidden < 45_000, "{hidden}");
    }

    /// The voxels the segment crosses, found without a DDA: every boundary
    /// crossing parameter of every axis as an exact fraction, and the voxel
    /// at the middle of each interval between distinct crossings.
    fn crossed(apex: [i64; 3], target: [usize; 3]) -> Vec<[usize; 3]> {
        let c: Vec<i64> = (0..3)
            .map(|a| (2 * target[a] as i64 + 1) * (ONE / 2))
            .collect();
        let d: Vec<i64> = (0..3).map(|a| c[a] - apex[a]).collect();
        // Parameters as (num, den) with den > 0, in [0, 1].
        let mut ts: Vec<(i128, i128)> = vec![(0, 1), (1, 1)];
        for a in 0..3 {
            if d[a] == 0 {
                continue;
            }
            let (lo, hi) = (apex[a].min(c[a]), apex[a].max(c[a]));
            let mut b = (lo / ONE) * ONE;
            while b <= hi {
                if b > lo && b < hi {
                    ts.push((
                        (b - apex[a]) as i128 * d[a].signum() as i128,
                        d[a].abs() as i128,
                    ));
                }
                b += ONE;
            }
        }
        ts.sort_by(|x, y| (x.0 * y.1).cmp(&(y.0 * x.1)));
        ts.dedup_by(|x, y| x.0 * y.1 == y.0 * x.1);
        let mut out = Vec::new();
        for w in ts.windows(2) {
            let mid = (w[0].0 as f64 / w[0].1 as f64 + w[1].0 as f64 / w[1].1 as f64) / 2.0;
            let v: Vec<usize> = (0..3)
                .map(|a| ((apex[a] as f64 + mid * d[a] as f64) / ONE as f64).floor() as usize)
                .collect();
            let v = [v[0], v[1], v[2]];
            if out.last() != Some(&v) {
                out.push(v);
            }
        }
        if out.is_empty() {
            out.push(target);
        }
        out
    }

    fn walk(n: [usize; 3], apex: [i64; 3], target: [usize; 3]) -> Vec<[usize; 3]> {
        let mut out = Vec::new();
        traverse(n, apex, target, |v| {
            out.push(v);
            true
        });
        out
    }

    #[test]
    fn dda_visits_exactly_the_voxels_the_segment_crosses() {
        let n = [40, 40, 40];
        let mut state = 12345u64;
        let mut rnd = |m: i64| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state % m as u64) as i64
        };
        for trial in 0..20_000 {
            let apex = [
                rnd(40 * ONE),
                rnd(40 * ONE),
                // Some apexes on lattice planes and at voxel centres.
                if trial % 5 == 0 {
                    rnd(40) * ONE
                } else if trial % 7 == 0 {
                    rnd(40) * ONE + ONE / 2
                } else {
                    rnd(40 * ONE)
                },
            ];
            let target = [rnd(40) as usize, rnd(40) as usize, rnd(40) as usize];
            assert_eq!(
                walk(n, apex, target),
                crossed(apex, target),
                "apex {apex:?} target {target:?}"
            );
        }
    }

    #[test]
    fn edges_and_corners_do_not_block() {
        let n = [6, 6, 6];
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n,
        };
        let idx = |i: usize, j: usize, k: usize| (k * 6 + j) * 6 + i;
        // From the centre of (0,0,0) to the centre of (2,2,0): the segment
        // runs through the lattice edges at (1,1) and (2,2).
        let mut solid = VoxelMask::empty(n);
        solid.set(idx(1, 0, 0), true);
        solid.set(idx(0, 1, 0), true);
        solid.set(idx(2, 1, 0), true);
        assert!(visible(&g, &solid, [0.5, 0.5, 0.5], [2, 2, 0]));
        solid.set(idx(1, 1, 0), true);
        assert!(!visible(&g, &solid, [0.5, 0.5, 0.5], [2, 2, 0]));
        // A body diagonal through a lattice corner.
        let mut solid = VoxelMask::empty(n);
        for (i, j, k) in [
            (1, 0, 0),
            (0, 1, 0),
            (0, 0, 1),
            (1, 1, 0),
            (0, 1, 1),
            (1, 0, 1),
        ] {
            solid.set(idx(i, j, k), true);
        }
        assert!(visible(&g, &solid, [0.5, 0.5, 0.5], [1, 1, 1]));
        assert_eq!(
            walk(n, [ONE / 2; 3], [2, 2, 2]),
            vec![[0, 0, 0], [1, 1, 1], [2, 2, 2]]
        );
    }

    #[test]
    fn a_wall_hides_what_is_behind_it_and_solids_are_never_visible() {
        let n = [20, 20, 20];
        let g = Grid {
            min: [-10.0, 0.0, 0.0],
            h: 0.5,
            n,
        };
        // A wall of solid voxels at i = 10 (x in [−5, −4.5)), j, k in 5..15.
        let solid = VoxelMask::from_fn(n, |i, j, k| {
            i == 10 && (5..15).contains(&j) && (5..15).contains(&k)
        });
        let p = [-8.0, 5.0, 5.0];
        assert!(visible(&g, &solid, p, [9, 10, 10]));
        assert!(
            !visible(&g, &solid, p, [10, 10, 10]),
            "a solid voxel is never visible"
        );
        assert!(!visible(&g, &solid, p, [11, 10, 10]));
        assert!(!visible(&g, &solid, p, [19, 9, 9]));
        // Above the wall's top (k ≥ 15) the line of sight is clear.
        assert!(visible(&g, &solid, p, [12, 10, 19]));
        assert!(!visible(&g, &solid, p, [19, 10, 19]));
        // Beside it too.
        assert!(visible(&g, &solid, p, [12, 0, 10]));
        // The same from the other side: V is a property of the segment.
        let q = fixed_point(&g, g.centre(19, 9, 9));
        assert!(!traverse(n, q, [4, 10, 10], |v| !solid.get3(v[0], v[1], v[2])));
        assert!(traverse(n, q, [4, 10, 19], |v| !solid.get3(v[0], v[1], v[2])));
    }

    #[test]
    fn the_products_fit_u32_for_the_longest_ray() {
        let l = MAX_RAY_VOXELS;
        let worst = (l * ONE + ONE) as u128 * (l * ONE) as u128;
        assert!(worst < 1u128 << 32, "{worst}");
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [4, 4, 4],
        };
        assert_eq!(fixed_point(&g, [1.5, 0.0, 4.0]), [384, 0, 1024]);
        assert_eq!(fixed_point(&g, [-3.0, 9.0, f64::NAN]), [0, 1024, 0]);
    }
}
