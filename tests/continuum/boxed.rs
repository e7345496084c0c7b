//! The voxel-free reference with one box obstacle and analytic visibility
//! (issue 27 item 4): the continuous local terms of eq. 12, 15–21 with `V`
//! frozen at the pose, `∫_{seen} h' ∇_p S dp̃` and the rest, in the sensor's
//! spherical coordinates about its axis, each ray integrated up to where it
//! enters the box (or leaves `D`, or reaches the range).
//!
//! The integrand is discontinuous across the box's silhouette and has kinks
//! where the entered face changes or the entry point crosses the range
//! sphere. In every case the break, seen on a circle of constant polar
//! angle φ, lies where the direction `u(β)` crosses a plane `u·n = K`
//! (`n` a box or `D` edge's plane through the apex with `K = 0`, or a face
//! normal with `K` = the face's distance over `R`): a root of
//! `a cos β + b sin β = c`. The azimuth is split at all those roots, and the
//! polar angle at every φ where the set of roots changes (circles tangent
//! to those planes' circles, vertex directions, edge points at the range),
//! so that each piece is smooth and Gauss–Legendre converges fast.
#![allow(dead_code)]

use super::gauss_legendre;
use covsim::field::Grid;
use covsim::model::coverage::{penalty_prime, penalty_second, LocalIntegrals};
use covsim::model::sensing::{sensing_grad, Sensor};

/// An axis-aligned box, m.
#[derive(Clone, Copy, Debug)]
pub struct AaBox {
    /// Lower corner.
    pub lo: [f64; 3],
    /// Upper corner.
    pub hi: [f64; 3],
}

impl AaBox {
    fn vertices(&self) -> Vec<[f64; 3]> {
        (0..8)
            .map(|m| {
                [0, 1, 2].map(|a| {
                    if m >> a & 1 == 1 {
                        self.hi[a]
                    } else {
                        self.lo[a]
                    }
                })
            })
            .collect()
    }

    fn edges(&self) -> Vec<([f64; 3], [f64; 3])> {
        let v = self.vertices();
        let mut e = Vec::new();
        for m in 0..8usize {
            for a in 0..3 {
                if m >> a & 1 == 0 {
                    e.push((v[m], v[m | 1 << a]));
                }
            }
        }
        e
    }

    /// Where the ray `p + t u` (`p` outside) enters the box, if it does.
    pub fn entry(&self, p: [f64; 3], u: [f64; 3]) -> Option<f64> {
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for a in 0..3 {
            if u[a].abs() < 1e-300 {
                if p[a] < self.lo[a] || p[a] > self.hi[a] {
                    return None;
                }
                continue;
            }
            let (ta, tb) = ((self.lo[a] - p[a]) / u[a], (self.hi[a] - p[a]) / u[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        (t0 <= t1).then_some(t0)
    }

    /// Distance from `p` (inside) along `u` to the surface.
    pub fn exit(&self, p: [f64; 3], u: [f64; 3]) -> f64 {
        let mut t = f64::INFINITY;
        for a in 0..3 {
            if u[a] > 1e-300 {
                t = t.min((self.hi[a] - p[a]) / u[a]);
            } else if u[a] < -1e-300 {
                t = t.min((self.lo[a] - p[a]) / u[a]);
            }
        }
        t
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}
fn angle(a: [f64; 3], b: [f64; 3]) -> f64 {
    (dot(a, b) / (norm(a) * norm(b))).clamp(-1.0, 1.0).acos()
}

/// Tanh-sinh (double-exponential) nodes and weights on `[a, b]`, step
/// `2^−level`: robust at algebraic end-point singularities, which the
/// integrand has at the critical polar angles and at the rim.
pub fn tanh_sinh(a: f64, b: f64, level: u32) -> Vec<(f64, f64)> {
    let step = 0.5f64.powi(level as i32);
    let half = std::f64::consts::FRAC_PI_2;
    let (c, r) = (0.5 * (a + b), 0.5 * (b - a));
    let mut out = Vec::new();
    let kmax = (3.2 / step) as i64;
    for k in -kmax..=kmax {
        let t = k as f64 * step;
        let u = half * t.sinh();
        let ch = u.cosh();
        let w = step * half * t.cosh() / (ch * ch);
        // 1 − |x| without cancellation: 1/(e^|u| cosh u).
        let gap = 1.0 / (u.abs().exp() * ch);
        if w * r < 1e-300 || gap * r <= 0.0 {
            continue;
        }
        let x = if t < 0.0 { a + r * gap } else { b - r * gap };
        out.push((if k == 0 { c } else { x }, w * r));
    }
    out
}

/// The planes `u·n = K` whose crossings break the integrand (see the module
/// docs), of the obstacle and of `D` when the footprint reaches its faces.
fn break_planes(p: [f64; 3], range: f64, boxes: &[&AaBox]) -> Vec<([f64; 3], f64)> {
    let mut planes = Vec::new();
    for &b in boxes {
        for (a, e) in b.edges() {
            let n = cross(sub(a, p), sub(e, p));
            let l = norm(n);
            if l > 1e-12 {
                planes.push((n.map(|c| c / l), 0.0));
            }
        }
        for a in 0..3 {
            for c in [b.lo[a], b.hi[a]] {
                let k = (c - p[a]) / range;
                if k.abs() < 1.0 {
                    let mut n = [0.0; 3];
                    n[a] = 1.0;
                    planes.push((n, k));
                }
            }
        }
    }
    planes
}

/// Polar angles in `(0, α)` where the azimuthal breaks change.
fn critical_phis(
    p: [f64; 3],
    axis: [f64; 3],
    range: f64,
    alpha: f64,
    planes: &[([f64; 3], f64)],
    boxes: &[&AaBox],
) -> Vec<f64> {
    let mut out = Vec::new();
    for &(n, k) in planes {
        let gamma = angle(axis, n);
        let theta = k.clamp(-1.0, 1.0).acos();
        let tau = 2.0 * std::f64::consts::PI;
        out.extend([(gamma - theta).abs(), gamma + theta, tau - gamma - theta]);
    }
    for &b in boxes {
        for v in b.vertices() {
            if norm(sub(v, p)) > 1e-12 {
                out.push(angle(axis, sub(v, p)));
            }
        }
        // Edge points at the range: |a + s(e − a) − p| = R.
        for (a, e) in b.edges() {
            let (d, f) = (sub(e, a), sub(a, p));
            let (qa, qb, qc) = (dot(d, d), 2.0 * dot(d, f), dot(f, f) - range * range);
            let disc = qb * qb - 4.0 * qa * qc;
            if disc >= 0.0 {
                for s in [
                    (-qb - disc.sqrt()) / (2.0 * qa),
                    (-qb + disc.sqrt()) / (2.0 * qa),
                ] {
                    if (0.0..=1.0).contains(&s) {
                        let x = [0, 1, 2].map(|c| a[c] + s * d[c]);
                        out.push(angle(axis, sub(x, p)));
                    }
                }
            }
        }
    }
    out.retain(|&f| f > 1e-12 && f < alpha - 1e-12);
    out.push(0.0);
    out.push(alpha);
    out.sort_by(f64::total_cmp);
    out.dedup_by(|a, b| (*a - *b).abs() < 1e-13);
    out
}

/// The continuous local terms of `sensor` over `D` (the box `domain`
/// spans) with the box `obstacle` (not containing the apex) hiding what lies
/// behind it, for the field `q(x)` with target `C*` (no augmentation
/// balls); `nodes = [Gauss points per azimuthal piece, tanh-sinh level]`.
pub fn continuum_terms_boxed(
    domain: &Grid,
    sensor: &Sensor,
    target: f64,
    q: &dyn Fn([f64; 3]) -> f64,
    obstacle: &AaBox,
    nodes: [usize; 2],
) -> LocalIntegrals {
    let dom = AaBox {
        lo: domain.min,
        hi: domain.max(),
    };
    let (p, ax, range, alpha) = (sensor.p, sensor.axis(), sensor.range, sensor.half_angle);
    let helper = if ax[2].abs() < 0.9 {
        [0.0, 0.0, 1.0]
    } else {
        [1.0, 0.0, 0.0]
    };
    let e1 = {
        let c = cross(ax, helper);
        c.map(|x| x / norm(c))
    };
    let e2 = cross(ax, e1);
    let per = gauss_legendre(nodes[0]);
    let inside = (0..3).all(|a| dom.lo[a] <= p[a] - range && p[a] + range <= dom.hi[a]);
    let boxes: Vec<&AaBox> = if inside {
        vec![obstacle]
    } else {
        vec![obstacle, &dom]
    };
    let planes = break_planes(p, range, &boxes);
    let phis = critical_phis(p, ax, range, alpha, &planes, &boxes);
    let level = nodes[1] as u32;
    let tau = 2.0 * std::f64::consts::PI;
    let mut li = LocalIntegrals::default();
    for w in phis.windows(2) {
        for (phi, wphi) in tanh_sinh(w[0], w[1], level) {
            let (sp, cp) = phi.sin_cos();
            // Azimuthal breaks: roots of u(β)·n = K.
            let mut betas = vec![0.0, tau];
            for &(n, k) in &planes {
                let (a, b) = (sp * dot(e1, n), sp * dot(e2, n));
                let c = k - cp * dot(ax, n);
                let r = a.hypot(b);
                if r > 1e-300 && c.abs() <= r {
                    let base = b.atan2(a);
                    let d = (c / r).acos();
                    for beta in [base + d, base - d] {
                        betas.push(beta.rem_euclid(tau));
                    }
                }
            }
            betas.sort_by(f64::total_cmp);
            betas.dedup_by(|a, b| (*a - *b).abs() < 1e-14);
            for bw in betas.windows(2) {
                let (b0, b1) = (bw[0], bw[1]);
                for &(x, wx) in &per {
                    let beta = b0 + 0.5 * (b1 - b0) * (x + 1.0);
                    let wb = 0.5 * (b1 - b0) * wx;
                    let (sb, cb) = beta.sin_cos();
                    let u = [0, 1, 2].map(|c| cp * ax[c] + sp * (cb * e1[c] + sb * e2[c]));
                    let mut len = range.min(dom.exit(p, u));
                    if let Some(t) = obstacle.entry(p, u).filter(|&t| t < len) {
                        len = t;
                    }
                    let radial = tanh_sinh(0.0, len, level);
                    for (rho, w_rho) in radial {
                        let x = [0, 1, 2].map(|c| p[c] + rho * u[c]);
                        let wv = target - q(x);
                        if wv <= 0.0 {
                            continue;
                        }
                        let g = sensing_grad(sensor, x);
                        let dv = wb * wphi * w_rho * rho * rho * sp;
                        let h1 = penalty_prime(wv) * dv;
                        for a in 0..3 {
                            li.grad_p[a] += h1 * g.dp[a];
                        }
                        li.d_theta += h1 * g.dtheta;
                        li.d_psi += h1 * g.dpsi;
                        li.a0 += penalty_second(wv) * g.s * g.s * dv;
                        li.h1_s += h1 * g.s;
                    }
                }
            }
        }
    }
    li
}
