//! Plain, unoptimized definitions of the field kernels, written straight
//! from the equations: the local terms under each quadrature
//! (`model::quadrature`), one scalar loop over the voxels around the apex,
//! and, with a [`Clutter`] (obstacles and a region of interest,
//! docs/model.md §12, `field::occlusion`), the deposit, the error, the
//! subdomain sums and the orientation scores. The fast CPU path (`cpu`,
//! `byparts`, `batch_kernel`, `cpu/occluded.rs`) and the GPU kernels
//! (`shaders/*.wgsl`) are tested against these.

use super::{AgentView, Ball, Grid, SubdomainSum, Subdomains};
use crate::model::clutter::Clutter;
use crate::model::coverage::{penalty, penalty_prime, penalty_second, LocalIntegrals};
use crate::model::quadrature::{by_parts_terms, central_gradient, Quadrature};
use crate::model::sensing::{sensing_grad_in, sensing_in, Sensor, SensorFrame};
use crate::model::visibility::{fixed_point, visible_fixed};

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
    grad_weight(grid, q, target, balls, None, v)
}

/// The clutter as one camera sees it: `V` from the camera's fixed-point
/// position (`model::visibility`) and `A`.
#[derive(Clone, Copy, Debug)]
pub struct Sight<'a> {
    /// The solid and active voxels.
    pub clutter: &'a Clutter,
    /// The camera, as `model::visibility::fixed_point` rounds it.
    pub apex: [i64; 3],
}

impl<'a> Sight<'a> {
    /// The clutter seen from the camera at `p` (m).
    pub fn new(grid: &Grid, clutter: &'a Clutter, p: [f64; 3]) -> Sight<'a> {
        Sight {
            clutter,
            apex: fixed_point(grid, p),
        }
    }

    /// `V(p, v) A(v)` for voxel `v` of the grid: whether it is seen and carries error.
    pub fn counts(&self, grid: &Grid, v: [usize; 3]) -> bool {
        self.clutter.active().get(grid.index(v[0], v[1], v[2]))
            && visible_fixed(self.clutter.solid(), self.apex, v)
    }

    /// `V(p, v)`.
    pub fn visible(&self, v: [usize; 3]) -> bool {
        visible_fixed(self.clutter.solid(), self.apex, v)
    }
}

/// The weight `u = V A h'(C* − Q́_i)` at voxel `v` (docs/model.md §12),
/// zero outside `D`; with no clutter, [`h_prime_ext`].
pub fn weight_ext(
    grid: &Grid,
    q: &[f32],
    target: f64,
    balls: &[Ball],
    sight: Option<&Sight>,
    v: [i64; 3],
) -> f64 {
    if !in_grid(grid, v) {
        return 0.0;
    }
    if let Some(s) = sight {
        if !s.counts(grid, v.map(|c| c as usize)) {
            return 0.0;
        }
    }
    penalty_prime(deficit(grid, q, target, balls, v))
}

/// `∇u` at voxel `v` by central differences of [`weight_ext`] (the
/// frozen-visibility by-parts stencil: the product `V·h'`).
pub fn grad_weight(
    grid: &Grid,
    q: &[f32],
    target: f64,
    balls: &[Ball],
    sight: Option<&Sight>,
    v: [i64; 3],
) -> [f64; 3] {
    let mut minus = [0.0; 3];
    let mut plus = [0.0; 3];
    for a in 0..3 {
        let (mut m, mut p) = (v, v);
        m[a] -= 1;
        p[a] += 1;
        minus[a] = weight_ext(grid, q, target, balls, sight, m);
        plus[a] = weight_ext(grid, q, target, balls, sight, p);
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
    local_terms_reference_in(grid, q, target, view, quadrature, None)
}

/// [`local_terms_reference`] among obstacles (docs/model.md §12): every
/// voxel weighs with `u = V A h'`; by parts, `g` is the central difference
/// of `u` and every footprint voxel with `S > 0`, seen or not, adds `S g`.
pub fn local_terms_reference_in(
    grid: &Grid,
    q: &[f32],
    target: f64,
    view: &AgentView,
    quadrature: Quadrature,
    clutter: Option<&Clutter>,
) -> LocalIntegrals {
    let s = &view.sensor;
    let f = SensorFrame::new(s);
    let sight = clutter.map(|c| Sight::new(grid, c, s.p));
    let sight = sight.as_ref();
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
                let counts =
                    inside && sight.is_none_or(|si| si.counts(grid, v.map(|c| c as usize)));
                let w = if counts {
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
                        let g = grad_weight(grid, q, target, &view.balls, sight, v);
                        let r = [x[0] - s.p[0], x[1] - s.p[1], x[2] - s.p[2]];
                        li.add_gradient(by_parts_terms(sv, g, r, f.pitch));
                    }
                }
            }
        }
    }
    li.scaled(grid.cell_volume())
}

/// Every voxel of the grid within `range` of `p` (closed ball), with its
/// centre: the loops below.
fn ball_voxels(grid: &Grid, p: [f64; 3], range: f64) -> Vec<([usize; 3], [f64; 3])> {
    let span = |a: usize| grid.span(a, p[a] - range, p[a] + range);
    let (Some(sx), Some(sy), Some(sz)) = (span(0), span(1), span(2)) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for k in sz.0..=sz.1 {
        for j in sy.0..=sy.1 {
            for i in sx.0..=sx.1 {
                let x = grid.centre(i, j, k);
                let d2: f64 = (0..3).map(|a| (x[a] - p[a]).powi(2)).sum();
                if d2 <= range * range {
                    out.push(([i, j, k], x));
                }
            }
        }
    }
    out
}

/// Kernel `deposit` (eq. 6) among obstacles: `Q_j += dt Σ_i S_i(j) V_i(j)`,
/// agent by agent (`S V` in `f64`, added in `f32`).
pub fn deposit_reference(
    grid: &Grid,
    q: &mut [f32],
    sensors: &[Sensor],
    dt: f64,
    clutter: Option<&Clutter>,
) {
    for s in sensors {
        let f = SensorFrame::new(s);
        let sight = clutter.map(|c| Sight::new(grid, c, s.p));
        for (v, x) in ball_voxels(grid, s.p, s.range) {
            let sv = sensing_in(&f, x);
            if sv > 0.0 && sight.is_none_or(|si| si.visible(v)) {
                q[grid.index(v[0], v[1], v[2])] += (dt * sv) as f32;
            }
        }
    }
}

/// Kernel `error_full` (eq. 8) over the active voxels: `Σ_{A} h(C* − Q) h³`.
pub fn error_reference(grid: &Grid, q: &[f32], target: f64, clutter: Option<&Clutter>) -> f64 {
    let s: f64 = (0..grid.len())
        .filter(|&i| clutter.is_none_or(|c| c.active().get(i)))
        .map(|i| penalty(target - q[i] as f64))
        .sum();
    s * grid.cell_volume()
}

/// Kernel `subdomain_sums` (eq. 29) among obstacles: a non-active voxel
/// adds `C*` and never keeps its subdomain from being full.
pub fn subdomain_sums_reference(
    grid: &Grid,
    q: &[f32],
    target: f64,
    side: usize,
    balls: &[Ball],
    clutter: Option<&Clutter>,
) -> Vec<SubdomainSum> {
    let subs = Subdomains::new(grid, side);
    let mut out = vec![
        SubdomainSum {
            covered: 0.0,
            full: true
        };
        subs.len()
    ];
    for k in 0..grid.n[2] {
        for j in 0..grid.n[1] {
            for i in 0..grid.n[0] {
                let idx = grid.index(i, j, k);
                let o = &mut out[subs.of_voxel(i, j, k)];
                let active = clutter.is_none_or(|c| c.active().get(idx));
                let aug = balls.iter().any(|b| b.contains(grid.centre(i, j, k)));
                let qv = q[idx] as f64;
                if !active || aug {
                    o.covered += target;
                } else {
                    o.covered += target.min(qv);
                    o.full &= qv >= target;
                }
            }
        }
    }
    let v = grid.cell_volume();
    out.iter_mut().for_each(|o| o.covered *= v);
    out
}

/// Kernel `orientation_scores` (eq. 32) among obstacles: for each candidate
/// `(Θ, Ψ)`, `Σ V(p, j) A(j) h'(C* − Q́_j) S((p, Θ, Ψ), j) h³` over the ball.
pub fn orientation_scores_reference(
    grid: &Grid,
    q: &[f32],
    target: f64,
    sensor: &Sensor,
    balls: &[Ball],
    candidates: &[(f64, f64)],
    clutter: Option<&Clutter>,
) -> Vec<f64> {
    let sight = clutter.map(|c| Sight::new(grid, c, sensor.p));
    let weights: Vec<(f64, [f64; 3])> = ball_voxels(grid, sensor.p, sensor.range)
        .into_iter()
        .filter(|(v, _)| sight.is_none_or(|si| si.counts(grid, *v)))
        .map(|(v, x)| {
            let vi = v.map(|c| c as i64);
            (penalty_prime(deficit(grid, q, target, balls, vi)), x)
        })
        .filter(|(w, _)| *w > 0.0)
        .collect();
    candidates
        .iter()
        .map(|&(theta, psi)| {
            let f = SensorFrame::new(&Sensor {
                theta,
                psi,
                ..*sensor
            });
            weights
                .iter()
                .map(|(w, x)| w * sensing_in(&f, *x))
                .sum::<f64>()
                * grid.cell_volume()
        })
        .collect()
}
