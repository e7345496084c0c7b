//! Agent kinematics (paper eq. 1–2): body-frame velocities and rates mapped to
//! world-frame position and 3-2-1 Euler-angle rates, integrated by explicit Euler.
//!
//! Attitude is `Ω = (Φ, Θ, Ψ)` (roll, pitch, yaw) in radians; inputs are the
//! body linear velocity `(u, v, w)` in m/s and body rates `(q, r, s)` in rad/s.

use std::f64::consts::PI;

/// The rotation `R1(Ω)` from body to world frame (eq. 1); orthonormal.
pub fn r1(att: [f64; 3]) -> [[f64; 3]; 3] {
    let (sf, cf) = att[0].sin_cos();
    let (st, ct) = att[1].sin_cos();
    let (sp, cp) = att[2].sin_cos();
    [
        [ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp],
        [ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp],
        [-st, sf * ct, cf * ct],
    ]
}

/// `R1 e_k`: the world direction of body axis `k` (0 = x, 1 = y, 2 = z).
pub fn body_axis(att: [f64; 3], k: usize) -> [f64; 3] {
    let m = r1(att);
    [m[0][k], m[1][k], m[2][k]]
}

/// `R2(Ω)`: body rates to Euler-angle rates (eq. 2); singular at `Θ = ±90°`.
pub fn r2(att: [f64; 3]) -> [[f64; 3]; 3] {
    let (sf, cf) = att[0].sin_cos();
    let (st, ct) = att[1].sin_cos();
    let tt = st / ct;
    [
        [1.0, sf * tt, cf * tt],
        [0.0, cf, -sf],
        [0.0, sf / ct, cf / ct],
    ]
}

/// `R2(Ω)⁻¹`: Euler-angle rates to body rates (used by eq. 37).
pub fn r2_inv(att: [f64; 3]) -> [[f64; 3]; 3] {
    let (sf, cf) = att[0].sin_cos();
    let (st, ct) = att[1].sin_cos();
    [[1.0, 0.0, -st], [0.0, cf, sf * ct], [0.0, -sf, cf * ct]]
}

/// Matrix–vector product.
pub fn mat_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// Transposed matrix–vector product `mᵀ v` (for `R1ᵀ`, the world-to-body map).
pub fn mat_t_vec(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

/// Wrap an angle to `(−π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    let mut w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w += 2.0 * PI;
    }
    w
}

/// Body-frame command of one agent: linear velocity and angular rates.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command {
    /// `(u, v, w)`, m/s, body frame.
    pub lin: [f64; 3],
    /// `(q, r, s)`, rad/s, body rates.
    pub rates: [f64; 3],
}

impl Command {
    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.lin
            .iter()
            .chain(self.rates.iter())
            .all(|x| x.is_finite())
    }
}

/// World-frame velocity `ṗ = R1(Ω) (u, v, w)` (eq. 1).
pub fn world_velocity(att: [f64; 3], cmd: &Command) -> [f64; 3] {
    mat_vec(&r1(att), cmd.lin)
}

/// One explicit-Euler step of the attitude (eq. 2): `Ω + dt R2(Ω)(q, r, s)`,
/// pitch limited to `±theta_max`, roll and yaw wrapped.
pub fn attitude_step(att: [f64; 3], cmd: &Command, dt: f64, theta_max: f64) -> [f64; 3] {
    let om = mat_vec(&r2(att), cmd.rates);
    [
        wrap_angle(att[0] + dt * om[0]),
        (att[1] + dt * om[1]).clamp(-theta_max, theta_max),
        wrap_angle(att[2] + dt * om[2]),
    ]
}

/// Clip a position to the box `[lo, hi]` (agents are confined to `D`).
pub fn clip_to_box(p: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> [f64; 3] {
    [
        p[0].clamp(lo[0], hi[0]),
        p[1].clamp(lo[1], hi[1]),
        p[2].clamp(lo[2], hi[2]),
    ]
}

/// One explicit-Euler step of eq. 1–2: the new position (clipped to the box
/// `[lo, hi]`) and attitude (see [`attitude_step`]).
pub fn integrate(
    p: [f64; 3],
    att: [f64; 3],
    cmd: &Command,
    dt: f64,
    theta_max: f64,
    lo: [f64; 3],
    hi: [f64; 3],
) -> ([f64; 3], [f64; 3]) {
    let v = world_velocity(att, cmd);
    let np = clip_to_box(
        [p[0] + dt * v[0], p[1] + dt * v[1], p[2] + dt * v[2]],
        lo,
        hi,
    );
    (np, attitude_step(att, cmd, dt, theta_max))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn r1_is_orthonormal_and_r2_inverts() {
        let att = [0.3, -0.7, 2.1];
        let m = r1(att);
        for i in 0..3 {
            for j in 0..3 {
                let d: f64 = (0..3).map(|k| m[k][i] * m[k][j]).sum();
                assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        let v = [0.2, -1.1, 0.5];
        let back = mat_vec(&r2_inv(att), mat_vec(&r2(att), v));
        for a in 0..3 {
            assert!((back[a] - v[a]).abs() < 1e-12);
        }
    }

    #[test]
    fn body_x_is_camera_axis() {
        let att = [0.4, 0.3, -1.2];
        let a = body_axis(att, 0);
        let c = crate::model::sensing::camera_axis(att[1], att[2]);
        for k in 0..3 {
            assert!((a[k] - c[k]).abs() < 1e-12);
        }
    }

    #[test]
    fn wrap_is_half_open() {
        assert!((wrap_angle(PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(0.1) - 0.1).abs() < 1e-15);
    }
}
