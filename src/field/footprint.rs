//! Footprint traversal shared by the CPU kernels: the voxels whose centres lie
//! in the ball of radius `R` around an apex, row by row, so that work scales
//! with the footprint and not with the domain (docs/model.md §8). For a sector of
//! half-angle `α ≤ 90°` each row is also cut to the half-space in front of
//! the camera, which halves the work.

use super::Grid;
use crate::model::grid::{ceil_inline, floor_inline};

/// Calls `f(index, centre)` for every voxel centre within distance `radius` of
/// `c` (closed ball), clipped to the grid, and, when `front` is given as the
/// camera axis, with `(x − c)·axis ≥ 0`. Rows along x are cut analytically.
#[inline]
pub fn for_each_in_ball_front(
    grid: &Grid,
    c: [f64; 3],
    radius: f64,
    front: Option<[f64; 3]>,
    mut f: impl FnMut(usize, [f64; 3]),
) {
    for_each_in_ball_rows(
        grid,
        c,
        radius,
        front,
        (0, usize::MAX),
        |idx, _, _, _, x| f(idx, x),
    )
}

/// The slab `k ∈ [ks.0, ks.1)` of [`for_each_in_ball_front`], calling
/// `f(index, i, j, k, centre)`.
#[inline]
pub fn for_each_in_ball_rows(
    grid: &Grid,
    c: [f64; 3],
    radius: f64,
    front: Option<[f64; 3]>,
    ks: (usize, usize),
    mut f: impl FnMut(usize, usize, usize, usize, [f64; 3]),
) {
    let h = grid.h;
    for_each_ball_row(grid, c, radius, front, ks, |row| {
        for i in row.i0..=row.i1 {
            let x = grid.min[0] + (i as f64 + 0.5) * h;
            f(row.base + i, i, row.j, row.k, [x, row.y, row.z]);
        }
    })
}

/// One row of a footprint: voxels `i0..=i1` at `(j, k)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// Row index along y.
    pub j: usize,
    /// Row index along z.
    pub k: usize,
    /// Centre y of the row, m.
    pub y: f64,
    /// Centre z of the row, m.
    pub z: f64,
    /// First voxel along x.
    pub i0: usize,
    /// Last voxel along x (inclusive).
    pub i1: usize,
    /// Linear index of voxel `(0, j, k)`.
    pub base: usize,
}

/// Calls `f(row)` for every row of the slab `k ∈ [ks.0, ks.1)` of the ball
/// around `c` (cut to the front half-space when `front` is given).
///
/// The rows of one `k` are cut [`ROW_BLOCK`] at a time in straight-line
/// arithmetic (square roots, the front cut, the spans), which vectorizes in
/// the callers built for AVX-512 or AVX2; then the non-empty ones are
/// handed out in order. The operations are those of one row at a time with
/// [`Grid::span`], so the rows are the same.
#[inline(always)]
pub fn for_each_ball_row(
    grid: &Grid,
    c: [f64; 3],
    radius: f64,
    front: Option<[f64; 3]>,
    ks: (usize, usize),
    mut f: impl FnMut(Row),
) {
    let r2 = radius * radius;
    let Some((k0, k1)) = grid.span(2, c[2] - radius, c[2] + radius) else {
        return;
    };
    if ks.0 >= ks.1 {
        return; // an empty slab
    }
    let (k0, k1) = (k0.max(ks.0), k1.min(ks.1 - 1));
    if k0 > k1 {
        return;
    }
    let Some((j0, j1)) = grid.span(1, c[1] - radius, c[1] + radius) else {
        return;
    };
    let h = grid.h;
    // Slack so that rounding never drops a voxel the exact tests would keep.
    let slack = 1e-9 * (1.0 + radius);
    // The front cut a_x (x − c_x) ≥ −(a_y dy + a_z dz), by the sign of a_x:
    // 0 none, 1 a whole-row test (a_x ≈ 0), 2 a raised low end, 3 a lowered
    // high end; with 1/a_x (a multiplication per row, not a division).
    let (mode, a, inv_a0) = match front {
        None => (0, [0.0; 3], 0.0),
        Some(a) if a[0].abs() < 1e-12 => (1, a, 0.0),
        Some(a) if a[0] > 0.0 => (2, a, 1.0 / a[0]),
        Some(a) => (3, a, 1.0 / a[0]),
    };
    let (x_min, last_i) = (grid.min[0], grid.n[0] as f64 - 1.0);
    let mut y = [0.0f64; ROW_BLOCK];
    let mut lo_i = [0.0f64; ROW_BLOCK];
    let mut hi_i = [0.0f64; ROW_BLOCK];
    let mut keep = [false; ROW_BLOCK];
    for k in k0..=k1 {
        let z = grid.min[2] + (k as f64 + 0.5) * h;
        let dz = z - c[2];
        if dz * dz > r2 {
            continue;
        }
        let mut ja = j0;
        while ja <= j1 {
            let m = ROW_BLOCK.min(j1 + 1 - ja);
            // All the lanes, those past m too (their rows are not handed
            // out): a whole block vectorizes without a scalar tail.
            // u32 → f64 is one instruction, usize → f64 is not (voxel indices
            // are u32 throughout, so j is one).
            let ja32 = ja as u32;
            for t in 0..ROW_BLOCK {
                let yt = grid.min[1] + ((ja32 + t as u32) as f64 + 0.5) * h;
                let dy = yt - c[1];
                let rem = r2 - dz * dz - dy * dy;
                let half = (if rem < 0.0 { 0.0 } else { rem }).sqrt();
                let (mut lo, mut hi) = (c[0] - half, c[0] + half);
                let rhs = -(a[1] * dy + a[2] * dz);
                let cut = c[0] + rhs * inv_a0;
                // f64::max/min, as the one-row code (NaN-aware).
                lo = if mode == 2 { lo.max(cut - slack) } else { lo };
                hi = if mode == 3 { hi.min(cut + slack) } else { hi };
                // (A NaN rhs passes, as it did.)
                let dropped = (mode == 1) & (rhs > slack);
                // Grid::span along x, written out.
                let ia = ceil_inline((lo - x_min) / h - 0.5).max(0.0);
                let ib = floor_inline((hi - x_min) / h - 0.5).min(last_i);
                let empty = (ib < ia) | !ia.is_finite() | !ib.is_finite();
                y[t] = yt;
                lo_i[t] = ia;
                hi_i[t] = ib;
                keep[t] = (rem >= 0.0) & !dropped & !empty;
            }
            for t in 0..m {
                if keep[t] {
                    let j = ja + t;
                    f(Row {
                        j,
                        k,
                        y: y[t],
                        z,
                        i0: lo_i[t] as usize,
                        i1: hi_i[t] as usize,
                        base: grid.index(0, j, k),
                    });
                }
            }
            ja += m;
        }
    }
}

/// Rows of one `k` cut at once by [`for_each_ball_row`].
const ROW_BLOCK: usize = 24;

/// Calls `f(index, centre)` for every voxel centre in the closed ball.
#[inline]
pub fn for_each_in_ball(grid: &Grid, c: [f64; 3], radius: f64, f: impl FnMut(usize, [f64; 3])) {
    for_each_in_ball_front(grid, c, radius, None, f)
}

/// The camera axis to cut rows with, when the sector lies in front of the
/// camera (`α ≤ 90°`).
#[inline]
pub fn front_of(axis: [f64; 3], half_angle: f64) -> Option<[f64; 3]> {
    (half_angle <= std::f64::consts::FRAC_PI_2).then_some(axis)
}

/// The z-slabs `[k0, k1)` that split the ball around `c` into `parts` pieces.
pub fn ball_slabs(grid: &Grid, c: [f64; 3], radius: f64, parts: usize) -> Vec<(usize, usize)> {
    let Some((k0, k1)) = grid.span(2, c[2] - radius, c[2] + radius) else {
        return vec![(0, 0)];
    };
    let n = k1 + 1 - k0;
    let parts = parts.clamp(1, n);
    (0..parts)
        .map(|p| (k0 + n * p / parts, k0 + n * (p + 1) / parts))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::sensing::{sensing, Sensor};

    /// The rows as cut one at a time (the code before rows were cut in
    /// blocks): the reference of `for_each_ball_row`.
    fn rows_one_at_a_time(
        grid: &Grid,
        c: [f64; 3],
        radius: f64,
        front: Option<[f64; 3]>,
        ks: (usize, usize),
        mut f: impl FnMut(Row),
    ) {
        let r2 = radius * radius;
        let Some((k0, k1)) = grid.span(2, c[2] - radius, c[2] + radius) else {
            return;
        };
        if ks.0 >= ks.1 {
            return; // an empty slab
        }
        let (k0, k1) = (k0.max(ks.0), k1.min(ks.1 - 1));
        if k0 > k1 {
            return;
        }
        let Some((j0, j1)) = grid.span(1, c[1] - radius, c[1] + radius) else {
            return;
        };
        let h = grid.h;
        // Slack so that rounding never drops a voxel the exact tests would keep.
        let slack = 1e-9 * (1.0 + radius);
        // The camera axis and 1/a_x (a multiplication per row, not a division).
        let front = front.map(|a| (a, 1.0 / a[0]));
        for k in k0..=k1 {
            let z = grid.min[2] + (k as f64 + 0.5) * h;
            let dz = z - c[2];
            if dz * dz > r2 {
                continue;
            }
            for j in j0..=j1 {
                let y = grid.min[1] + (j as f64 + 0.5) * h;
                let dy = y - c[1];
                let rem = r2 - dz * dz - dy * dy;
                if rem < 0.0 {
                    continue;
                }
                let half = rem.sqrt();
                let (mut lo, mut hi) = (c[0] - half, c[0] + half);
                if let Some((a, inv_a0)) = front {
                    // a_x (x − c_x) ≥ −(a_y dy + a_z dz)
                    let rhs = -(a[1] * dy + a[2] * dz);
                    if a[0].abs() < 1e-12 {
                        if rhs > slack {
                            continue;
                        }
                    } else if a[0] > 0.0 {
                        lo = lo.max(c[0] + rhs * inv_a0 - slack);
                    } else {
                        hi = hi.min(c[0] + rhs * inv_a0 + slack);
                    }
                }
                let Some((i0, i1)) = grid.span(0, lo, hi) else {
                    continue;
                };
                f(Row {
                    j,
                    k,
                    y,
                    z,
                    i0,
                    i1,
                    base: grid.index(0, j, k),
                });
            }
        }
    }

    #[test]
    fn rows_cut_in_blocks_are_the_rows_cut_one_at_a_time() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let grids = [
            Grid {
                min: [0.0; 3],
                h: 1.0,
                n: [40, 70, 30],
            },
            Grid {
                min: [-3.1, 2.2, 0.4],
                h: 0.7,
                n: [50, 45, 40],
            },
        ];
        let mut rows = 0;
        for g in &grids {
            for trial in 0..400 {
                let ext = [0, 1, 2].map(|a| g.n[a] as f64 * g.h);
                // Apexes inside and outside the grid, ranges small and large.
                let c = [0, 1, 2].map(|a| g.min[a] + rng.random_range(-0.2..1.2) * ext[a]);
                let radius = rng.random_range(0.3..25.0);
                let front = match trial % 5 {
                    0 => None,
                    // a_x ≈ 0: whole rows kept or dropped.
                    1 => Some([0.0, 0.6, -0.8]),
                    _ => {
                        let (t, p): (f64, f64) =
                            (rng.random_range(-1.5..1.5), rng.random_range(-3.2..3.2));
                        Some([p.cos() * t.cos(), p.sin() * t.cos(), -t.sin()])
                    }
                };
                let k = rng.random_range(0..g.n[2]);
                let ks = if trial % 3 == 0 {
                    (0, usize::MAX)
                } else {
                    (k, k + rng.random_range(0..6))
                };
                let (mut a, mut b) = (Vec::new(), Vec::new());
                for_each_ball_row(g, c, radius, front, ks, |r| a.push(r));
                rows_one_at_a_time(g, c, radius, front, ks, |r| b.push(r));
                assert_eq!(a, b, "c {c:?} R {radius} front {front:?} ks {ks:?}");
                rows += a.len();
            }
        }
        assert!(rows > 50_000, "{rows} rows compared");
    }

    #[test]
    fn front_cut_keeps_every_sensed_voxel() {
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [30, 30, 30],
        };
        for (theta, psi, alpha) in [
            (0.0, 0.0, std::f64::consts::FRAC_PI_2),
            (0.7, -2.0, 1.2),
            (-1.5, 3.0, 0.5),
            (
                0.0,
                std::f64::consts::FRAC_PI_2,
                std::f64::consts::FRAC_PI_2,
            ),
        ] {
            let s = Sensor {
                p: [15.2, 14.9, 15.0],
                theta,
                psi,
                range: 10.0,
                half_angle: alpha,
            };
            let mut all = 0.0;
            for_each_in_ball(&g, s.p, s.range, |_, x| all += sensing(&s, x));
            let mut cut = 0.0;
            let mut n_cut = 0;
            for_each_in_ball_front(&g, s.p, s.range, front_of(s.axis(), alpha), |_, x| {
                cut += sensing(&s, x);
                n_cut += 1;
            });
            assert!(all > 0.0);
            assert_eq!(all, cut, "the cut lost sensed voxels at θ={theta} ψ={psi}");
            assert!(n_cut < 2500, "cut visits {n_cut} voxels");
        }
    }
}
