//! A voxel-free reference for the local terms: the continuous integrals of
//! eq. 12, 15–21 over `D` for a field given as a smooth function, by
//! Gauss–Legendre quadrature in spherical coordinates about the camera axis.
//! The `1/d` of `∇S` is cancelled by the `ρ²` of the volume element, and each
//! ray is cut where it leaves `D`, so the integrand is smooth along it.
#![allow(dead_code)]

pub mod boxed;

use covsim::field::Grid;
use covsim::model::coverage::{penalty_prime, penalty_second, LocalIntegrals};
use covsim::model::sensing::{sensing_grad, Sensor};

/// `n` Gauss–Legendre nodes and weights on `[-1, 1]` (Newton on `P_n`).
pub fn gauss_legendre(n: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, x);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * x * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (x * p1 - p0) / (x * x - 1.0);
            let dx = p1 / dp;
            x -= dx;
            if dx.abs() < 1e-16 {
                break;
            }
        }
        out.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
    }
    out
}

/// Gauss–Legendre nodes on `[0, len]` graded towards `len`: panels
/// `[len(1 − 2⁻ᵏ), len(1 − 2⁻ᵏ⁻¹)]`, `k = 0..levels`, and the last one up to
/// `len`, `per` nodes each. The sector's rim corner (`C1 → 0` and `C2 → 0`
/// together) makes `∇S` discontinuous there; grading keeps the error small.
pub fn graded(len: f64, levels: usize, per: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut a = 0.0;
    for k in 0..=levels {
        let b = if k == levels {
            len
        } else {
            len * (1.0 - 0.5f64.powi(k as i32 + 1))
        };
        for &(x, w) in per {
            out.push((a + 0.5 * (b - a) * (x + 1.0), 0.5 * (b - a) * w));
        }
        a = b;
    }
    out
}

/// Distance from `p` (inside the box) along the unit vector `u` to the box's surface.
fn exit_distance(lo: [f64; 3], hi: [f64; 3], p: [f64; 3], u: [f64; 3]) -> f64 {
    let mut t = f64::INFINITY;
    for a in 0..3 {
        if u[a] > 1e-300 {
            t = t.min((hi[a] - p[a]) / u[a]);
        } else if u[a] < -1e-300 {
            t = t.min((lo[a] - p[a]) / u[a]);
        }
    }
    t
}

/// The continuous local terms of `sensor` over the box `grid` spans, for
/// the field `q(x)` with target `C*` (no augmentation balls). The integrand
/// must be smooth in the azimuth about the camera axis and, between the
/// polar angles `phi_cuts`, in the polar angle: true inside `D`, and for a
/// camera looking straight at a face of `D` (the ray leaves through the face
/// below `φ_c = acos(distance/R)`, at the range above it).
pub fn continuum_terms(
    grid: &Grid,
    sensor: &Sensor,
    target: f64,
    q: &dyn Fn([f64; 3]) -> f64,
    phi_cuts: &[f64],
    nodes: [usize; 3],
) -> LocalIntegrals {
    // nodes = [Gauss points per panel, grading levels, azimuth samples].
    let (lo, hi) = (grid.min, grid.max());
    let ax = sensor.axis();
    let helper = if ax[2].abs() < 0.9 {
        [0.0, 0.0, 1.0]
    } else {
        [1.0, 0.0, 0.0]
    };
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let e1 = {
        let c = cross(ax, helper);
        let l = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        [c[0] / l, c[1] / l, c[2] / l]
    };
    let e2 = cross(ax, e1);
    let per = gauss_legendre(nodes[0]);
    let nb = nodes[2];
    let tau = 2.0 * std::f64::consts::PI;
    // Polar panels: [0, c1], [c1, c2], …, [c_last, α], each graded to its end.
    let mut ends: Vec<f64> = phi_cuts.to_vec();
    ends.push(sensor.half_angle);
    let mut gp = Vec::new();
    let mut start = 0.0;
    for &e in &ends {
        gp.extend(
            graded(e - start, nodes[1], &per)
                .into_iter()
                .map(|(x, w)| (start + x, w)),
        );
        start = e;
    }
    let mut li = LocalIntegrals::default();
    for &(phi, wphi) in &gp {
        let (sp, cp) = phi.sin_cos();
        for ib in 0..nb {
            // Uniform in the azimuth: exact for smooth periodic integrands.
            let beta = tau * (ib as f64 + 0.5) / nb as f64;
            let wb = tau / nb as f64;
            let (sb, cb) = beta.sin_cos();
            let u = [0, 1, 2].map(|k| cp * ax[k] + sp * (cb * e1[k] + sb * e2[k]));
            let rmax = sensor.range.min(exit_distance(lo, hi, sensor.p, u));
            for &(rho, w_rho) in &graded(rmax, nodes[1], &per) {
                let x = [0, 1, 2].map(|k| sensor.p[k] + rho * u[k]);
                let w = target - q(x);
                if w <= 0.0 {
                    continue;
                }
                let g = sensing_grad(sensor, x);
                let dv = wb * wphi * w_rho * rho * rho * sp;
                let h1 = penalty_prime(w) * dv;
                for a in 0..3 {
                    li.grad_p[a] += h1 * g.dp[a];
                }
                li.d_theta += h1 * g.dtheta;
                li.d_psi += h1 * g.dpsi;
                li.a0 += penalty_second(w) * g.s * g.s * dv;
                li.h1_s += h1 * g.s;
            }
        }
    }
    li
}

/// The field `q(x)` sampled at the voxel centres of `grid`, `f32`.
pub fn sample(grid: &Grid, q: &dyn Fn([f64; 3]) -> f64) -> Vec<f32> {
    let mut v = vec![0f32; grid.len()];
    for k in 0..grid.n[2] {
        for j in 0..grid.n[1] {
            for i in 0..grid.n[0] {
                v[grid.index(i, j, k)] = q(grid.centre(i, j, k)) as f32;
            }
        }
    }
    v
}
