//! Footprint traversal shared by the CPU kernels: the voxels whose centres lie
//! in the ball of radius `R` around an apex, row by row, so that work scales
//! with the footprint and not with the domain (SPEC §2).

use super::Grid;

/// Calls `f(index, centre)` for every voxel centre within distance `radius` of
/// `c` (closed ball), clipped to the grid. Rows along x are cut analytically.
#[inline]
pub fn for_each_in_ball(grid: &Grid, c: [f64; 3], radius: f64, mut f: impl FnMut(usize, [f64; 3])) {
    let r2 = radius * radius;
    let Some((k0, k1)) = grid.span(2, c[2] - radius, c[2] + radius) else {
        return;
    };
    let Some((j0, j1)) = grid.span(1, c[1] - radius, c[1] + radius) else {
        return;
    };
    let h = grid.h;
    for k in k0..=k1 {
        let z = grid.min[2] + (k as f64 + 0.5) * h;
        let dz2 = (z - c[2]) * (z - c[2]);
        if dz2 > r2 {
            continue;
        }
        for j in j0..=j1 {
            let y = grid.min[1] + (j as f64 + 0.5) * h;
            let rem = r2 - dz2 - (y - c[1]) * (y - c[1]);
            if rem < 0.0 {
                continue;
            }
            let half = rem.sqrt();
            let Some((i0, i1)) = grid.span(0, c[0] - half, c[0] + half) else {
                continue;
            };
            let base = grid.index(0, j, k);
            for i in i0..=i1 {
                let x = grid.min[0] + (i as f64 + 0.5) * h;
                f(base + i, [x, y, z]);
            }
        }
    }
}
