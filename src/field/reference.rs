//! Plain, unoptimized definitions of the local terms under each quadrature
//! (`model::quadrature`): one scalar loop over the voxels around the apex,
//! written straight from the equations. The fast CPU path (`cpu`,
//! `byparts`, `batch_kernel`) and the GPU kernel (`shaders/local_terms.wgsl`)
//! are tested against these.

use super::{AgentView, Ball, Grid};
use crate::model::coverage::{penalty_prime, penalty_second, LocalIntegrals};
use crate::model::quadrature::{by_parts_terms, central_gradient, Quadrature};
use crate::model::sensing::{sensing_grad_in, sensing_in, SensorFrame};

/// Centre of voxel `(i, j, k)`, which may lie outside the grid (ghost voxels).
#[inline]
pub fn centre_of(grid: &Grid, v: [i64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|a| grid.min[a] + (v[a] as f64 + 0.5) * grid.h)
}

/// Whether voxel `v` lies in the grid.
#[inline]
pub fn in_grid(grid: &Grid, v: [i64; 3]) -> bool {
    (0..3).all(|a| v[a] >= 0 && (v[a] as usize) < grid.n[a])
}

/// `w = C* − Q́_i` at voxel `v` of the grid: `−1` (no weight) inside an
/// augmentation ball (eq. 24–26: `Q́ = Q + C*` there).
#[inline]
pub fn deficit(grid: &Grid, q: &[f32], target: f64, balls: &[Ball], v: [i64; 3]) -> f64 {
    let x = centre_of(grid, v);
    if balls.iter().any(|b| b.contains(x)) {
        return -1.0;
    }
    let idx = grid.index(v[0] as usize, v[1] as usize, v[2] as usize);
    target - q[idx] as f64
}

/// `h'(C* − Q́_i)` at voxel `v`, zero outside `D` (the zero extension the
/// by-parts form integrates against).
#[inline]
pub fn h_prime_ext(grid: &Grid, q: &[f32], target: f64, balls: &[Ball], v: [i64; 3]) -> f64 {
    if !in_grid(grid, v) {
        return 0.0;
    }
    penalty_prime(deficit(grid, q, target, balls, v))
}

/// `∇h'` at voxel `v` by central differences of [`h_prime_ext`].
pub fn grad_h_prime(grid: &Grid, q: &[f32], target: f64, balls: &[Ball], v: [i64; 3]) -> [f64; 3] {
    let mut minus = [0.0; 3];
    let mut plus = [0.0; 3];
    for a in 0..3 {
        let (mut m, mut p) = (v, v);
        m[a] -= 1;
        p[a] += 1;
        minus[a] = h_prime_ext(grid, q, target, balls, m);
        plus[a] = h_prime_ext(grid, q, target, balls, p);
    }
    central_gradient(minus, plus, grid.h)
}

/// The local terms of one agent (eq. 12, 15–21 with augmentation eq.
/// 24–26), already times `h³`, by a plain loop over every voxel within the
/// range of the apex: those of `D` and, for [`Quadrature::ByParts`], the
/// ghost layer just outside it.
pub fn local_terms_reference(
    grid: &Grid,
    q: &[f32],
    target: f64,
    view: &AgentView,
    quadrature: Quadrature,
) -> LocalIntegrals {
    let s = &view.sensor;
    let f = SensorFrame::new(s);
    let h = grid.h;
    let lo = |a: usize| ((s.p[a] - s.range - grid.min[a]) / h).floor() as i64 - 1;
    let hi = |a: usize| ((s.p[a] + s.range - grid.min[a]) / h).ceil() as i64 + 1;
    let ghost = quadrature == Quadrature::ByParts;
    let clamp = |a: usize, v: i64| {
        let (l, u) = if ghost {
            (-1, grid.n[a] as i64)
        } else {
            (0, grid.n[a] as i64 - 1)
        };
        v.clamp(l, u)
    };
    let mut li = LocalIntegrals::default();
    for k in clamp(2, lo(2))..=clamp(2, hi(2)) {
        for j in clamp(1, lo(1))..=clamp(1, hi(1)) {
            for i in clamp(0, lo(0))..=clamp(0, hi(0)) {
                let v = [i, j, k];
                let x = centre_of(grid, v);
                let inside = in_grid(grid, v);
                let w = if inside {
                    deficit(grid, q, target, &view.balls, v)
                } else {
                    -1.0
                };
                match quadrature {
                    Quadrature::Midpoint => {
                        if w <= 0.0 {
                            continue;
                        }
                        let sg = sensing_grad_in(&f, x);
                        let h1 = penalty_prime(w);
                        for a in 0..3 {
                            li.grad_p[a] += h1 * sg.dp[a];
                        }
                        li.d_theta += h1 * sg.dtheta;
                        li.d_psi += h1 * sg.dpsi;
                        li.a0 += penalty_second(w) * sg.s * sg.s;
                        li.h1_s += h1 * sg.s;
                    }
                    Quadrature::ByParts => {
                        let sv = sensing_in(&f, x);
                        if sv <= 0.0 {
                            continue;
                        }
                        if w > 0.0 {
                            li.a0 += penalty_second(w) * sv * sv;
                            li.h1_s += penalty_prime(w) * sv;
                        }
                        let g = grad_h_prime(grid, q, target, &view.balls, v);
                        let r = [x[0] - s.p[0], x[1] - s.p[1], x[2] - s.p[2]];
                        li.add_gradient(by_parts_terms(sv, g, r, f.pitch));
                    }
                }
            }
        }
    }
    li.scaled(grid.cell_volume())
}
