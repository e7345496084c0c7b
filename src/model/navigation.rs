//! Global-mode navigation: the recentered-barrier Lyapunov function with the
//! C² bump (eq. 33–36) and the velocity it induces.

use glam::DVec3;

/// Lower guard on `c4` when a waypoint lies inside a neighbour's collision ball.
pub const C4_MIN: f64 = 1e-9;

/// Another agent as an obstacle: position and body radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Obstacle {
    /// Position `p_j`, m.
    pub p: DVec3,
    /// Body radius `r_j`, m.
    pub r: f64,
    /// `R_z` for this pair, m.
    pub rz: f64,
}

/// The C² bump `σ(d)` and `dσ/dd` (eq. 35): 1 up to `R_z`, a cubic between
/// `R_z` and `R_i`, 0 beyond.
pub fn bump(d: f64, rz: f64, ri: f64) -> (f64, f64) {
    if d <= rz {
        (1.0, 0.0)
    } else if d >= ri {
        (0.0, 0.0)
    } else {
        let k = (rz - ri).powi(3);
        let a = -2.0 / k;
        let b = 3.0 * (rz + ri) / k;
        let c = -6.0 * rz * ri / k;
        let dd = ri * ri * (3.0 * rz - ri) / k;
        (
            a * d * d * d + b * d * d + c * d + dd,
            3.0 * a * d * d + 2.0 * b * d + c,
        )
    }
}

/// `c4_ij = ‖p − p_j‖² − (r_i + r_j)²`, guarded below by [`C4_MIN`] (eq. 33).
fn c4(p: DVec3, o: &Obstacle, ri: f64) -> f64 {
    ((p - o.p).length_squared() - (ri + o.r).powi(2)).max(C4_MIN)
}

/// `ν = V0 + Σ_j σ_ij q_ij²` and its gradient in `p` (eq. 33–34), for agent
/// `i` at `p` with body radius `ri` and range `range` heading to `target`.
pub fn nu_and_grad(
    p: DVec3,
    target: DVec3,
    ri: f64,
    range: f64,
    obstacles: &[Obstacle],
) -> (f64, DVec3) {
    let e = p - target;
    let mut nu = e.length_squared();
    let mut g = 2.0 * e;
    for o in obstacles {
        let rel = p - o.p;
        let d = rel.length();
        let (sigma, dsigma) = bump(d, o.rz, range);
        if sigma == 0.0 && dsigma == 0.0 {
            continue;
        }
        let c_now = c4(p, o, ri);
        let guarded = c_now <= C4_MIN; // inside the collision ball: b is held constant
        let q = -c_now.ln() + c4(target, o, ri).ln(); // b(p) − b(p*)
        nu += sigma * q * q;
        // ∇b = −∇c4 / c4, held at 0 inside the ball.
        let dq = if guarded {
            DVec3::ZERO
        } else {
            -2.0 * rel / c_now
        };
        let dd = if d > 0.0 { rel / d } else { DVec3::ZERO };
        g += dsigma * dd * q * q + 2.0 * sigma * q * dq;
    }
    (nu, g)
}

/// The solids as one barrier term of `ν` (docs/model.md §13): the
/// recentered barrier `b(d) = −ln(d² − r_i²)` of the distance `d(p)` from
/// the agent's centre to the nearest point of a solid cube, weighed by the
/// bump `σ(d)` of eq. 35 with knots `R_z < R_out`:
/// `σ(d(p)) (b(d(p)) − b(d(p*)))²`. With `R_out` the roadmap's inflation,
/// it vanishes all along a planned path and acts only where an agent is
/// closer to a solid than a path would take it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SolidTerm {
    /// The nearest point of the solids to `p`, m.
    pub near: DVec3,
    /// `d(p*)`: the target's distance to the solids, m.
    pub target_dist: f64,
    /// Inner knot `R_z` of the bump, m.
    pub rz: f64,
    /// Outer knot: the bump is 0 from here on, m.
    pub r_out: f64,
}

impl SolidTerm {
    /// `σ q²` and its gradient in `p` for an agent at `p` of body radius `ri`.
    pub fn nu_and_grad(&self, p: DVec3, ri: f64) -> (f64, DVec3) {
        let rel = p - self.near;
        let d = rel.length();
        let (sigma, dsigma) = bump(d, self.rz, self.r_out);
        if (sigma == 0.0 && dsigma == 0.0) || d == 0.0 {
            return (0.0, DVec3::ZERO);
        }
        let c = |x: f64| (x * x - ri * ri).max(C4_MIN);
        let c_now = c(d);
        let q = -c_now.ln() + c(self.target_dist).ln();
        // db/dd = −2d / c4, held at 0 inside the body's ball.
        let db = if c_now <= C4_MIN {
            0.0
        } else {
            -2.0 * d / c_now
        };
        let dd = rel / d;
        (sigma * q * q, dd * (dsigma * q * q + 2.0 * sigma * q * db))
    }
}

/// `V = ν / (1 + ν)` (eq. 36).
pub fn lyapunov(nu: f64) -> f64 {
    nu / (1.0 + nu)
}

/// World-frame navigation velocity `−U ∇V/‖∇V‖` with `U = min(U_max, ‖p − p*‖/dt)`.
/// A deadlock leader follows `V0` alone (`leader = true`).
/// Among obstacles, `solid` adds the solids' term to `ν` (for leaders too:
/// the deadlock is between agents, not with walls).
#[allow(clippy::too_many_arguments)] // the law's inputs, each with its unit
pub fn navigation_velocity(
    p: DVec3,
    target: DVec3,
    ri: f64,
    range: f64,
    obstacles: &[Obstacle],
    u_max: f64,
    dt: f64,
    leader: bool,
    solid: Option<&SolidTerm>,
) -> DVec3 {
    let dist = (p - target).length();
    let u = u_max.min(dist / dt);
    let obs: &[Obstacle] = if leader { &[] } else { obstacles };
    let (_, mut g) = nu_and_grad(p, target, ri, range, obs);
    if let Some(s) = solid {
        g += s.nu_and_grad(p, ri).1;
    }
    // ∇V = ∇ν / (1 + ν)²: same direction as ∇ν.
    let n = g.length();
    if n == 0.0 || !n.is_finite() || u == 0.0 {
        return DVec3::ZERO;
    }
    -u * g / n
}

/// Clearance the contact filter keeps beyond `r_i + r_j`, m.
pub const CONTACT_CLEARANCE: f64 = 0.1;

/// The contact filter, a last line of defence that the paper's laws do not
/// need in continuous time but explicit Euler does: a world displacement `dp`
/// of an agent at `p` (body radius `ri`) that would bring it within
/// `r_i + r_j + CONTACT_CLEARANCE` of an obstacle while closing in loses its
/// component towards that obstacle. Removing only radial components means no
/// pair can close in, whatever the others do in the same step. Returns the
/// filtered displacement and whether it changed.
pub fn contact_filter(p: DVec3, dp: DVec3, ri: f64, obstacles: &[Obstacle]) -> (DVec3, bool) {
    let mut out = dp;
    let mut changed = false;
    // A few sweeps: projecting out one neighbour may point at another.
    for _ in 0..4 {
        let mut any = false;
        for o in obstacles {
            let x = p - o.p;
            let d = x.length();
            if d == 0.0 {
                continue;
            }
            let nd = (p + out - o.p).length();
            let limit = ri + o.r + CONTACT_CLEARANCE;
            let radial = out.dot(x) / d;
            if nd < limit && radial < 0.0 {
                out -= radial * x / d;
                any = true;
            }
        }
        if !any {
            break;
        }
        changed = true;
    }
    // Still closing in on someone inside the limit: stay put.
    let closing = obstacles.iter().any(|o| {
        let d = (p - o.p).length();
        let nd = (p + out - o.p).length();
        nd < ri + o.r + CONTACT_CLEARANCE && nd < d - 1e-12
    });
    if closing {
        return (DVec3::ZERO, true);
    }
    (out, changed)
}

/// Rate `γ` of [`solid_safety`], 1/s: the gap to the safe distance may
/// shrink by at most this fraction per second.
pub const SAFETY_RATE: f64 = 1.0;

/// The solids' barrier in local mode (docs/model.md §13): a control barrier
/// function on the clearance (Ames et al., *Control barrier function based
/// quadratic programs for safety critical systems*, IEEE TAC 2017). The
/// world velocity `v` of an agent at clearance `d` keeps
/// `ḋ = v·n ≥ −γ max(0, d − d_safe)` (`n` the direction of `grad`, the
/// gradient of the clearance, `γ` = [`SAFETY_RATE`]): the least change of
/// `v` that does, adding only a component along `n`. The gap to `d_safe`
/// then decays at most exponentially, so the agent slows down well before
/// the contact filter's limit; closer than `d_safe` (a start there, a
/// passage narrower than `2 d_safe`) it may not close in, but is not pushed
/// out either, which would make it bounce between two walls. Returns the
/// velocity and whether it changed.
pub fn solid_safety(v: DVec3, d: f64, grad: DVec3, d_safe: f64) -> (DVec3, bool) {
    let l = grad.length();
    if !d.is_finite() || l == 0.0 || !l.is_finite() {
        return (v, false);
    }
    let n = grad / l;
    let lo = -SAFETY_RATE * (d - d_safe).max(0.0);
    let vn = v.dot(n);
    if vn >= lo {
        return (v, false);
    }
    (v + (lo - vn) * n, true)
}

/// The contact filter against the solids (docs/model.md §13): a world
/// displacement `dp` of an agent at `p` (body radius `ri`) that would bring
/// its clearance (`near(x)`: the distance from `x` to the solids and the
/// nearest point) below `r_i + CONTACT_CLEARANCE` while closing in loses its
/// component towards the nearest solid point, a few times over (corners);
/// if it still closes in, the agent stays put. So the clearance never drops
/// below the smaller of its value before and `r_i + CONTACT_CLEARANCE`.
/// Returns the filtered displacement and whether it changed.
pub fn solid_contact_filter(
    p: DVec3,
    dp: DVec3,
    ri: f64,
    near: impl Fn(DVec3) -> (f64, DVec3),
) -> (DVec3, bool) {
    let limit = ri + CONTACT_CLEARANCE;
    let before = near(p).0;
    let mut out = dp;
    let mut changed = false;
    for _ in 0..4 {
        let x = p + out;
        let (d, q) = near(x);
        if d >= limit || d >= before {
            break;
        }
        let n = x - q;
        let n = if n.length() > 0.0 {
            n / n.length()
        } else {
            break;
        };
        let radial = out.dot(n);
        if radial >= 0.0 {
            break;
        }
        out -= radial * n;
        changed = true;
    }
    let d = near(p + out).0;
    if d < limit && d < before - 1e-12 {
        return (DVec3::ZERO, true);
    }
    (out, changed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_solid_term_vanishes_beyond_its_band_and_matches_finite_differences() {
        let t = SolidTerm {
            near: DVec3::new(0.0, 0.0, 0.0),
            target_dist: 4.0,
            rz: 1.5,
            r_out: 2.5,
        };
        // The nearest point fixed: d = |p|, a smooth function of p.
        let p = DVec3::new(1.2, 0.9, 0.4);
        let (_, g) = t.nu_and_grad(p, 1.0);
        for a in 0..3 {
            let mut pp = p;
            let mut pm = p;
            pp[a] += 1e-6;
            pm[a] -= 1e-6;
            let fd = (t.nu_and_grad(pp, 1.0).0 - t.nu_and_grad(pm, 1.0).0) / 2e-6;
            assert!(
                (fd - g[a]).abs() < 1e-4 * (1.0 + g[a].abs()),
                "{a}: {fd} vs {}",
                g[a]
            );
        }
        // Pointing away from the solid, and zero past r_out.
        assert!(g.dot(p) < 0.0, "−∇ν pushes off the solid");
        assert_eq!(
            t.nu_and_grad(DVec3::new(2.6, 0.0, 0.0), 1.0),
            (0.0, DVec3::ZERO)
        );
    }

    #[test]
    fn the_local_barrier_bounds_the_approach_rate_only() {
        // A wall at x = 0, the agent at x = -4 (d = 4, ∇d = −x̂), safe at 2.5.
        let g = DVec3::new(-1.0, 0.0, 0.0);
        // Slow enough: untouched.
        let v = DVec3::new(1.0, 0.7, 0.0);
        assert_eq!(solid_safety(v, 4.0, g, 2.5), (v, false));
        // Too fast towards the wall: the approach is γ (d − d_safe), the
        // tangential part kept (the gradient's length does not matter).
        let (w, ch) = solid_safety(DVec3::new(3.0, 0.7, -0.2), 4.0, 0.5 * g, 2.5);
        assert!(ch);
        assert!((w.x - SAFETY_RATE * 1.5).abs() < 1e-12 && w.y == 0.7 && w.z == -0.2);
        // Inside the safe distance: no closing in, no push out.
        assert_eq!(solid_safety(DVec3::ZERO, 2.0, g, 2.5), (DVec3::ZERO, false));
        let (w, ch) = solid_safety(DVec3::new(0.4, -0.3, 0.0), 2.0, g, 2.5);
        assert!(ch && w.x == 0.0 && w.y == -0.3);
        let v = DVec3::new(-0.4, 0.0, 0.0);
        assert_eq!(solid_safety(v, 2.0, g, 2.5), (v, false));
        // Nothing in reach, or no gradient: untouched.
        assert!(!solid_safety(v, f64::INFINITY, g, 2.5).1);
        assert!(!solid_safety(v, 2.0, DVec3::ZERO, 2.5).1);
    }

    #[test]
    fn the_solid_filter_never_closes_in_below_the_limit() {
        // A wall: the half-space x ≥ 0.
        let near = |x: DVec3| {
            let d = (-x.x).max(0.0);
            (d, DVec3::new(x.x.max(0.0), x.y, x.z))
        };
        let p = DVec3::new(-1.3, 0.0, 0.0);
        // Straight at the wall: stopped at the limit (1.1 from the wall),
        // sliding along it is kept.
        let (dp, ch) = solid_contact_filter(p, DVec3::new(0.5, 0.3, 0.0), 1.0, near);
        assert!(ch);
        assert!(near(p + dp).0 >= 1.1 - 1e-12 || near(p + dp).0 >= near(p).0);
        assert!((dp.y - 0.3).abs() < 1e-12);
        // Away from the wall: untouched.
        let (dp, ch) = solid_contact_filter(p, DVec3::new(-0.5, 0.0, 0.0), 1.0, near);
        assert!(!ch && dp.x == -0.5);
    }

    #[test]
    fn bump_is_c1_at_its_knots() {
        let (rz, ri) = (8.5, 10.0);
        let (s0, d0) = bump(rz + 1e-9, rz, ri);
        assert!((s0 - 1.0).abs() < 1e-7 && d0.abs() < 1e-6);
        let (s1, d1) = bump(ri - 1e-9, rz, ri);
        assert!(s1.abs() < 1e-7 && d1.abs() < 1e-6);
        // derivative matches finite differences in the middle
        let d = 9.2;
        let fd = (bump(d + 1e-6, rz, ri).0 - bump(d - 1e-6, rz, ri).0) / 2e-6;
        assert!((fd - bump(d, rz, ri).1).abs() < 1e-6);
    }

    #[test]
    fn nu_gradient_matches_finite_differences() {
        let obs = [
            Obstacle {
                p: DVec3::new(3.0, 8.0, 1.0),
                r: 3.5,
                rz: 8.5,
            },
            Obstacle {
                p: DVec3::new(-6.0, 1.0, 2.0),
                r: 3.5,
                rz: 8.5,
            },
        ];
        let p = DVec3::new(0.5, 1.2, -0.3);
        let t = DVec3::new(20.0, 5.0, 3.0);
        let (_, g) = nu_and_grad(p, t, 3.5, 10.0, &obs);
        for a in 0..3 {
            let mut pp = p;
            let mut pm = p;
            pp[a] += 1e-6;
            pm[a] -= 1e-6;
            let fd = (nu_and_grad(pp, t, 3.5, 10.0, &obs).0
                - nu_and_grad(pm, t, 3.5, 10.0, &obs).0)
                / 2e-6;
            assert!(
                (fd - g[a]).abs() < 1e-4 * (1.0 + g[a].abs()),
                "axis {a}: fd {fd} vs {}",
                g[a]
            );
        }
    }
}
