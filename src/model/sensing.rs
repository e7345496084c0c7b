//! The spherical-sector sensing function `S` (paper eq. 3–5) and its analytic
//! derivatives with respect to the agent's position, pitch and yaw.
//!
//! Mirrored line by line by `shaders/sensing.wgsl`; keep the two in sync.
//! All quantities are SI (metres, radians). `S` does not depend on roll.

/// Below this polar angle φ (rad) the factor `(1/C3² − 1/C2²)/sin φ` is
/// replaced by its limit `−4/α³` (docs/model.md §2).
pub const PHI_SMALL: f64 = 1e-4;

/// Below this distance (m) from the apex the direction to a point is
/// undefined; such a point is taken to lie on the camera axis (`φ = 0`), so
/// `S = 1/(1/R² + 2/α)` there and the derivatives vanish (see [`apex_value`]).
/// This matters: an agent parked on a waypoint that is a voxel centre (odd
/// `ℓ/h`) must still cover that voxel, or full coverage is never reached.
pub const D_MIN: f64 = 1e-9;

/// `S` at the apex itself: the limit along the camera axis, `S(φ = 0, d = 0)`.
#[inline]
pub fn apex_value(range: f64, half_angle: f64) -> f64 {
    sector_combine(range * range, half_angle, half_angle)
}

/// A sensor pose and its cone, the `q_i` of the paper restricted to what `S` needs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensor {
    /// Apex position `p`, m.
    pub p: [f64; 3],
    /// Pitch Θ, rad.
    pub theta: f64,
    /// Yaw Ψ, rad.
    pub psi: f64,
    /// Range `R`, m.
    pub range: f64,
    /// Half-angle `α` of the spherical sector, rad.
    pub half_angle: f64,
}

/// `S` and its derivatives with respect to the agent's state at one point.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SensingGrad {
    /// `S(q, p̃)`.
    pub s: f64,
    /// `∇_p S`, the gradient in the agent's position.
    pub dp: [f64; 3],
    /// `∂S/∂Θ`.
    pub dtheta: f64,
    /// `∂S/∂Ψ`.
    pub dpsi: f64,
}

impl Sensor {
    /// Camera axis `x̂_B = (cΨcΘ, sΨcΘ, −sΘ)` (eq. 4).
    #[inline]
    pub fn axis(&self) -> [f64; 3] {
        camera_axis(self.theta, self.psi)
    }
}

/// Camera axis `x̂_B = (cΨcΘ, sΨcΘ, −sΘ)` for pitch `theta` and yaw `psi` (eq. 4).
#[inline]
pub fn camera_axis(theta: f64, psi: f64) -> [f64; 3] {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    [cp * ct, sp * ct, -st]
}

/// `∂x̂_B/∂Θ = (−cΨsΘ, −sΨsΘ, −cΘ)`.
#[inline]
fn axis_dtheta(theta: f64, psi: f64) -> [f64; 3] {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = psi.sin_cos();
    [-cp * st, -sp * st, -ct]
}

/// `∂x̂_B/∂Ψ = (−sΨcΘ, cΨcΘ, 0)`.
#[inline]
fn axis_dpsi(theta: f64, psi: f64) -> [f64; 3] {
    let ct = theta.cos();
    let (sp, cp) = psi.sin_cos();
    [-sp * ct, cp * ct, 0.0]
}

#[inline]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Combine the three clipped terms: `S = C1C2C3 / (C2C3 + C1C3 + C1C2)` (eq. 5),
/// written as `1 / (1/C1 + 1/C2 + 1/C3)`; zero when any `Ck` is zero.
#[inline]
pub fn sector_combine(c1: f64, c2: f64, c3: f64) -> f64 {
    if c1 <= 0.0 || c2 <= 0.0 || c3 <= 0.0 {
        0.0
    } else {
        c1 * c2 * c3 / (c2 * c3 + c1 * c3 + c1 * c2)
    }
}

/// What `S` needs of a sensor, precomputed once per pose: the camera axis and
/// its derivatives, `cos α` and `R²`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorFrame {
    /// Apex `p`, m.
    pub p: [f64; 3],
    /// `x̂_B`.
    pub axis: [f64; 3],
    /// `∂x̂_B/∂Θ`.
    pub axis_dtheta: [f64; 3],
    /// `∂x̂_B/∂Ψ`.
    pub axis_dpsi: [f64; 3],
    /// The pitch axis `ω_Θ = (−sΨ, cΨ, 0)` (`∂x̂_B/∂Θ = ω_Θ × x̂_B`), for the
    /// by-parts quadrature (`model::quadrature`).
    pub pitch: [f64; 3],
    /// `R²`, m².
    pub range2: f64,
    /// `α`, rad.
    pub alpha: f64,
    /// `cos α`.
    pub cos_alpha: f64,
}

impl SensorFrame {
    /// The frame of `sensor`.
    #[inline]
    pub fn new(sensor: &Sensor) -> SensorFrame {
        SensorFrame {
            p: sensor.p,
            axis: camera_axis(sensor.theta, sensor.psi),
            axis_dtheta: axis_dtheta(sensor.theta, sensor.psi),
            axis_dpsi: axis_dpsi(sensor.theta, sensor.psi),
            pitch: crate::model::quadrature::pitch_axis(sensor.psi),
            range2: sensor.range * sensor.range,
            alpha: sensor.half_angle,
            cos_alpha: sensor.half_angle.cos(),
        }
    }
}

/// The sensing function `S(q, p̃)` (eq. 3–5) at point `x`.
#[inline]
pub fn sensing(sensor: &Sensor, x: [f64; 3]) -> f64 {
    sensing_in(&SensorFrame::new(sensor), x)
}

/// [`sensing`] with a precomputed frame.
#[inline]
pub fn sensing_in(f: &SensorFrame, x: [f64; 3]) -> f64 {
    let r = [x[0] - f.p[0], x[1] - f.p[1], x[2] - f.p[2]];
    let d2 = dot(r, r);
    let c1 = f.range2 - d2;
    if c1 <= 0.0 {
        return 0.0;
    }
    if d2 < D_MIN * D_MIN {
        return sector_combine(f.range2, f.alpha, f.alpha);
    }
    let d = d2.sqrt();
    let mu = (dot(r, f.axis) / d).clamp(-1.0, 1.0);
    // Reject by the dot product before any acos: φ < α ⇔ μ > cos α.
    if mu <= f.cos_alpha {
        return 0.0;
    }
    let phi = mu.acos();
    sector_combine(c1, f.alpha - phi, f.alpha + phi)
}

/// `S` and its analytic derivatives in the agent's position, pitch and yaw at `x`.
///
/// With `r⃗ = p̃ − p`, `r̂ = r⃗/d`, `μ = r̂·x̂_B = cos φ` (docs/model.md §2):
/// `∂S/∂Ck = S²/Ck²`, `∂c1/∂p = 2r⃗`, `∂μ/∂p = −(x̂_B − μr̂)/d`,
/// `∂φ/∂(·) = −∂μ/∂(·) / sin φ`, `∂S/∂φ = S²(1/C3² − 1/C2²)`.
#[inline]
pub fn sensing_grad(sensor: &Sensor, x: [f64; 3]) -> SensingGrad {
    sensing_grad_in(&SensorFrame::new(sensor), x)
}

/// [`sensing_grad`] with a precomputed frame.
#[inline]
pub fn sensing_grad_in(f: &SensorFrame, x: [f64; 3]) -> SensingGrad {
    let r = [x[0] - f.p[0], x[1] - f.p[1], x[2] - f.p[2]];
    let d2 = dot(r, r);
    if f.range2 - d2 <= 0.0 {
        return SensingGrad::default();
    }
    if d2 < D_MIN * D_MIN {
        return SensingGrad {
            s: sector_combine(f.range2, f.alpha, f.alpha),
            ..SensingGrad::default()
        };
    }
    let d = d2.sqrt();
    let mu = (dot(r, f.axis) / d).clamp(-1.0, 1.0);
    if mu <= f.cos_alpha {
        return SensingGrad::default();
    }
    sensing_grad_parts(f, r, d2, d, mu)
}

/// `S` from the offset `r⃗ = p̃ − p`, `d² = ‖r⃗‖²`, `d` and `μ = cos φ` of a
/// point already known to lie inside the range (`d² < R²`) and the cone
/// (`μ > cos α`): the shared tail of [`sensing_in`] for kernels that computed
/// those numbers for their own culling.
#[inline]
pub fn sensing_parts(f: &SensorFrame, d2: f64, mu: f64) -> f64 {
    let phi = mu.acos();
    sector_combine(f.range2 - d2, f.alpha - phi, f.alpha + phi)
}

/// [`sensing_grad_in`] from precomputed parts (see [`sensing_parts`]).
#[inline]
pub fn sensing_grad_parts(f: &SensorFrame, r: [f64; 3], d2: f64, d: f64, mu: f64) -> SensingGrad {
    let c1 = f.range2 - d2;
    let alpha = f.alpha;
    let phi = mu.acos();
    let c2 = alpha - phi;
    let c3 = alpha + phi;
    if c1 <= 0.0 || c2 <= 0.0 {
        return SensingGrad::default();
    }
    // S = 1/(1/C1 + 1/C2 + 1/C3); ∂S/∂Ck = S²/Ck².
    let (i1, i2, i3) = (1.0 / c1, 1.0 / c2, 1.0 / c3);
    let s = 1.0 / (i1 + i2 + i3);
    let s2 = s * s;
    let ds_dc1 = s2 * i1 * i1;
    // k = (1/C3² − 1/C2²) / sin φ, finite as φ → 0 (sin φ = √(1 − μ²)).
    let k = if phi < PHI_SMALL {
        -4.0 / (alpha * alpha * alpha)
    } else {
        (i3 * i3 - i2 * i2) / (1.0 - mu * mu).sqrt()
    };
    // ∂S/∂(·) = ∂S/∂φ · ∂φ/∂(·) = −S² k ∂μ/∂(·).
    let axis = f.axis;
    let inv_d = 1.0 / d;
    let rhat = [r[0] * inv_d, r[1] * inv_d, r[2] * inv_d];
    let sk = s2 * k;
    let mut dp = [0.0; 3];
    for a in 0..3 {
        // ∂c1/∂p = 2 r⃗ ; ∂μ/∂p = −(x̂ − μ r̂)/d
        let dmu_dp = -(axis[a] - mu * rhat[a]) * inv_d;
        dp[a] = ds_dc1 * 2.0 * r[a] - sk * dmu_dp;
    }
    SensingGrad {
        s,
        dp,
        dtheta: -sk * dot(rhat, f.axis_dtheta),
        dpsi: -sk * dot(rhat, f.axis_dpsi),
    }
}

/// `∫ S dV` of one footprint, the continuum integral (used by `covsim check`
/// and the efficiency bound of docs/model.md §9): in spherical coordinates
/// about the camera axis, `2π R³ ∫₀¹ ∫₀^min(α,π) S(Ru, φ) u² sin φ dφ du`,
/// by a 64 × 64-point Gauss–Legendre product rule. Its cost does not depend
/// on `R` or on the voxels (a voxel sum over a ball of `R = 1000 m` at 1 m
/// would take 4·10⁹ evaluations); against the midpoint voxel sum at
/// `h = R/40` it agrees to 0.1 % (`tests` below).
pub fn footprint_integral(range: f64, half_angle: f64) -> f64 {
    let (x, w) = gauss_legendre(64);
    let phi_max = half_angle.min(std::f64::consts::PI);
    let r2 = range * range;
    let mut sum = 0.0;
    for (xu, wu) in x.iter().zip(&w) {
        let u = 0.5 * (xu + 1.0);
        let c1 = r2 * (1.0 - u * u);
        for (xp, wp) in x.iter().zip(&w) {
            let phi = 0.5 * phi_max * (xp + 1.0);
            let s = sector_combine(c1, half_angle - phi, half_angle + phi);
            sum += wu * wp * s * u * u * phi.sin();
        }
    }
    // The two half-interval Jacobians: ½ for u, ½ φ_max for φ.
    2.0 * std::f64::consts::PI * range.powi(3) * sum * 0.25 * phi_max
}

/// Nodes and weights of the `n`-point Gauss–Legendre rule on `[−1, 1]`
/// (Newton's iteration on `P_n` from Chebyshev starting points).
fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let (mut x, mut w) = (vec![0.0; n], vec![0.0; n]);
    for i in 0..n {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, z);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
                (p0, p1) = (p1, p2);
            }
            dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
            let dz = p1 / dp;
            z -= dz;
            if dz.abs() < 1e-15 {
                break;
            }
        }
        x[i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

#[cfg(test)]
mod footprint_tests {
    use super::*;

    /// The midpoint voxel sum of `S` over a grid of edge `h` about the apex.
    fn voxel_sum(range: f64, half_angle: f64, h: f64) -> f64 {
        let sensor = Sensor {
            p: [0.0; 3],
            theta: 0.0,
            psi: 0.0,
            range,
            half_angle,
        };
        let n = (range / h).ceil() as i64 + 1;
        let mut sum = 0.0;
        for k in -n..n {
            for j in -n..n {
                for i in -n..n {
                    let x = [i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5].map(|c| c * h);
                    sum += sensing(&sensor, x);
                }
            }
        }
        sum * h * h * h
    }

    #[test]
    fn the_continuum_integral_is_the_limit_of_the_voxel_sums() {
        for deg in [45.0f64, 90.0, 180.0] {
            let a = deg.to_radians();
            let exact = footprint_integral(10.0, a);
            let fine = voxel_sum(10.0, a, 0.25);
            assert!(
                (exact - fine).abs() < 1e-3 * exact,
                "{deg}°: {exact} vs {fine}"
            );
        }
        // Scale: S(d, φ) with R² − d² = R²(1 − u²) grows like R² near the
        // apex, so ∫S dV grows like R⁵ when 1/C1 dominates.
        let big = footprint_integral(1e9, std::f64::consts::FRAC_PI_2);
        assert!(big.is_finite() && big > 0.0);
    }
}
