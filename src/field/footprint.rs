//! Footprint traversal shared by the CPU kernels: the voxels whose centres lie
//! in the ball of radius `R` around an apex, row by row, so that work scales
//! with the footprint and not with the domain (docs/model.md §8). For a sector of
//! half-angle `α ≤ 90°` each row is also cut to the half-space in front of
//! the camera, which halves the work.

use super::Grid;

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
#[inline]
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
