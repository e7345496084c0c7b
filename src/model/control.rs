//! Control laws: local coverage (eq. 23/27), attitude (eq. 37), and the
//! airframe's speed and rate caps applied to every command.

use glam::DVec3;

use super::kinematics::{r1, r2_inv, wrap_angle, Command};

/// The local coverage law (eq. 23, with the augmented terms of eq. 27):
/// `(u, v, w, q, r, s) = (k_u a1, k_v a2, k_w a3, 0, k_r a4, k_s a5)`.
pub fn local_command(a: &[f64; 6], gains: &[f64; 5]) -> Command {
    Command {
        lin: [gains[0] * a[1], gains[1] * a[2], gains[2] * a[3]],
        rates: [0.0, gains[3] * a[4], gains[4] * a[5]],
    }
}

/// Wrapped attitude error `Ω* − Ω`, each angle in `(−π, π]`.
pub fn attitude_error(target: [f64; 3], att: [f64; 3]) -> [f64; 3] {
    [
        wrap_angle(target[0] - att[0]),
        wrap_angle(target[1] - att[1]),
        wrap_angle(target[2] - att[2]),
    ]
}

/// Attitude control (eq. 37): body rates `(q, r, s) = R2⁻¹(Ω) (Ω* − Ω)`,
/// with the angle errors wrapped.
pub fn attitude_rates(target: [f64; 3], att: [f64; 3]) -> [f64; 3] {
    (r2_inv(att) * DVec3::from(attitude_error(target, att))).to_array()
}

/// Body-frame linear velocity for a world-frame velocity: `R1ᵀ v`.
pub fn world_to_body(att: [f64; 3], v: DVec3) -> DVec3 {
    r1(att).transpose() * v
}

/// Caps: `‖(u, v, w)‖ ≤ max_speed` (scaled, direction kept) and
/// `|q|, |r|, |s| ≤ max_rate` (each clamped).
pub fn cap(cmd: Command, max_speed: f64, max_rate: f64) -> Command {
    let n = (cmd.lin[0].powi(2) + cmd.lin[1].powi(2) + cmd.lin[2].powi(2)).sqrt();
    let f = if n > max_speed { max_speed / n } else { 1.0 };
    Command {
        lin: [cmd.lin[0] * f, cmd.lin[1] * f, cmd.lin[2] * f],
        rates: [
            cmd.rates[0].clamp(-max_rate, max_rate),
            cmd.rates[1].clamp(-max_rate, max_rate),
            cmd.rates[2].clamp(-max_rate, max_rate),
        ],
    }
}

/// Actuation effort rate `|u| + |v| + |w| + |r| + |s|` (docs/model.md §9).
pub fn effort_rate(cmd: &Command) -> f64 {
    cmd.lin[0].abs() + cmd.lin[1].abs() + cmd.lin[2].abs() + cmd.rates[1].abs() + cmd.rates[2].abs()
}

/// Weighted effort rate `γ1|u| + γ2|v| + γ3|w| + γ4|r| + γ5|s|`, the integrand of `Γ_i` (eq. 30).
pub fn weighted_effort_rate(cmd: &Command, gamma: &[f64; 5]) -> f64 {
    gamma[0] * cmd.lin[0].abs()
        + gamma[1] * cmd.lin[1].abs()
        + gamma[2] * cmd.lin[2].abs()
        + gamma[3] * cmd.rates[1].abs()
        + gamma[4] * cmd.rates[2].abs()
}
