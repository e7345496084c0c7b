//! Agent kinematics (paper eq. 1–2): body-frame velocities and rates mapped to
//! world-frame position and 3-2-1 Euler-angle rates, integrated by explicit Euler.
//!
//! Attitude is `Ω = (Φ, Θ, Ψ)` (roll, pitch, yaw) in radians; inputs are the
//! body linear velocity `(u, v, w)` in m/s and body rates `(q, r, s)` in rad/s.

use std::f64::consts::PI;

use glam::{DMat3, DVec3};

/// The rotation `R1(Ω)` from body to world frame (eq. 1); orthonormal.
pub fn r1(att: [f64; 3]) -> DMat3 {
    let (sf, cf) = att[0].sin_cos();
    let (st, ct) = att[1].sin_cos();
    let (sp, cp) = att[2].sin_cos();
    DMat3::from_cols(
        DVec3::new(ct * cp, ct * sp, -st),
        DVec3::new(sf * st * cp - cf * sp, sf * st * sp + cf * cp, sf * ct),
        DVec3::new(cf * st * cp + sf * sp, cf * st * sp - sf * cp, cf * ct),
    )
}

/// `R1 e_k`: the world direction of body axis `k` (0 = x, 1 = y, 2 = z).
pub fn body_axis(att: [f64; 3], k: usize) -> DVec3 {
    r1(att).col(k)
}

/// `R2(Ω)`: body rates to Euler-angle rates (eq. 2); singular at `Θ = ±90°`.
pub fn r2(att: [f64; 3]) -> DMat3 {
    let (sf, cf) = att[0].sin_cos();
    let (st, ct) = att[1].sin_cos();
    let tt = st / ct;
    DMat3::from_cols(
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(sf * tt, cf, sf / ct),
        DVec3::new(cf * tt, -sf, cf / ct),
    )
}

/// `R2(Ω)⁻¹`: Euler-angle rates to body rates (used by eq. 37).
pub fn r2_inv(att: [f64; 3]) -> DMat3 {
    let (sf, cf) = att[0].sin_cos();
    let (st, ct) = att[1].sin_cos();
    DMat3::from_cols(
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(0.0, cf, -sf),
        DVec3::new(-st, sf * ct, cf * ct),
    )
}

/// Euclidean distance between two points, m (the one home of it: scene
/// checks, perturbed starts, neighbours and separation all use it).
pub fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    DVec3::from(a).distance(DVec3::from(b))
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
pub fn world_velocity(att: [f64; 3], cmd: &Command) -> DVec3 {
    r1(att) * DVec3::from(cmd.lin)
}

/// One explicit-Euler step of the attitude (eq. 2): `Ω + dt R2(Ω)(q, r, s)`,
/// pitch limited to `±theta_max`, roll and yaw wrapped.
pub fn attitude_step(att: [f64; 3], cmd: &Command, dt: f64, theta_max: f64) -> [f64; 3] {
    let om = r2(att) * DVec3::from(cmd.rates);
    [
        wrap_angle(att[0] + dt * om[0]),
        (att[1] + dt * om[1]).clamp(-theta_max, theta_max),
        wrap_angle(att[2] + dt * om[2]),
    ]
}

/// Clip a position to the box `[lo, hi]` (agents are confined to `D`).
pub fn clip_to_box(p: DVec3, lo: DVec3, hi: DVec3) -> DVec3 {
    p.clamp(lo, hi)
}

/// One explicit-Euler step of eq. 1–2: the new position (clipped to the box
/// `[lo, hi]`) and attitude (see [`attitude_step`]).
pub fn integrate(
    p: DVec3,
    att: [f64; 3],
    cmd: &Command,
    dt: f64,
    theta_max: f64,
    lo: DVec3,
    hi: DVec3,
) -> (DVec3, [f64; 3]) {
    let v = world_velocity(att, cmd);
    (
        clip_to_box(p + dt * v, lo, hi),
        attitude_step(att, cmd, dt, theta_max),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn r1_is_orthonormal_and_r2_inverts() {
        let att = [0.3, -0.7, 2.1];
        let m = r1(att);
        assert!((m.transpose() * m).abs_diff_eq(DMat3::IDENTITY, 1e-12));
        assert!((m.determinant() - 1.0).abs() < 1e-12);
        let v = DVec3::new(0.2, -1.1, 0.5);
        assert!((r2_inv(att) * (r2(att) * v)).abs_diff_eq(v, 1e-12));
        // R1 = Rz(Ψ) Ry(Θ) Rx(Φ), the 3-2-1 convention of eq. 1.
        let zyx = DMat3::from_rotation_z(att[2])
            * DMat3::from_rotation_y(att[1])
            * DMat3::from_rotation_x(att[0]);
        assert!(m.abs_diff_eq(zyx, 1e-12));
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
