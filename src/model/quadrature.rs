//! Quadratures of the gradient terms `a1..a5` (eq. 15–21).
//!
//! The paper's gradient integrals have `∇_p S`, `∂S/∂Θ`, `∂S/∂Ψ` under the
//! integral. `S` depends on the agent only through `p̃ − p` and the camera
//! axis, so (with `r⃗ = p̃ − p`, `ω_Θ = (−sΨ, cΨ, 0)` the pitch axis and
//! `ω_Ψ = ẑ` the yaw axis):
//!
//! ```text
//! ∇_p S = −∇_p̃ S        ∂S/∂Θ = −(ω_Θ × r⃗)·∇_p̃ S        ∂S/∂Ψ = −(ẑ × r⃗)·∇_p̃ S
//! ```
//!
//! and, since `∇·(ω × r⃗) = 0` and `S` vanishes outside the footprint, moving
//! the derivative onto the field (integration by parts over all space, with
//! `h'(w)` taken as zero outside `D`) gives
//!
//! ```text
//! ∫_D h' ∇_p S dp̃ = ∫ S ∇h' dp̃       ∫_D h' ∂S/∂Θ dp̃ = ∫ S (ω_Θ × r⃗)·∇h' dp̃ = ω_Θ·∫ S (r⃗ × ∇h') dp̃
//! ```
//!
//! (and the same with `ẑ` for Ψ). `∇h'` of the zero-extended field holds the
//! boundary term `−∮_∂D h' S n dA` as a jump at the faces of `D`.
//! [`Quadrature::ByParts`] evaluates these by central differences of the
//! voxel values of `h'` over the voxels of `D` and one ghost layer outside
//! it: there is no `1/d` singularity left, and a uniform field gives exactly
//! zero. [`Quadrature::Midpoint`] is the plain voxel sum of the analytic
//! derivatives (the exact gradient of the discretized objective, whose error
//! depends on where the apex sits inside its voxel).
//!
//! `ê`, `a0`, `E`, `Ĉ_j`, eq. 32 and the deposit hold no derivative of `S`
//! and keep the voxel sums under either quadrature.

use std::fmt;

/// How the gradient terms `a1..a5` are integrated over the voxels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Quadrature {
    /// Voxel sum of `h'(w)` times the analytic derivatives of `S` (eq.
    /// 15–21 as written); version 0.1's only quadrature, kept bit for bit.
    Midpoint,
    /// Derivatives moved onto the field by integration by parts, `∇h'` by
    /// central differences (zero outside `D`); converges to the continuous
    /// integrals as `h → 0`. The default.
    #[default]
    ByParts,
}

impl Quadrature {
    /// Every quadrature, default first.
    pub const ALL: [Quadrature; 2] = [Quadrature::ByParts, Quadrature::Midpoint];

    /// The scene-file spelling (`"byparts"`, `"midpoint"`).
    pub fn name(self) -> &'static str {
        match self {
            Quadrature::Midpoint => "midpoint",
            Quadrature::ByParts => "byparts",
        }
    }

    /// Parse the scene-file spelling.
    pub fn parse(s: &str) -> Option<Quadrature> {
        Quadrature::ALL.into_iter().find(|q| q.name() == s)
    }

    /// A stable small integer (checkpoints, GPU uniforms): 0 midpoint, 1 byparts.
    pub fn code(self) -> u32 {
        match self {
            Quadrature::Midpoint => 0,
            Quadrature::ByParts => 1,
        }
    }

    /// The inverse of [`Quadrature::code`].
    pub fn from_code(c: u32) -> Option<Quadrature> {
        match c {
            0 => Some(Quadrature::Midpoint),
            1 => Some(Quadrature::ByParts),
            _ => None,
        }
    }
}

impl fmt::Display for Quadrature {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The pitch axis `ω_Θ = (−sΨ, cΨ, 0)`: `∂x̂_B/∂Θ = ω_Θ × x̂_B`.
#[inline]
pub fn pitch_axis(psi: f64) -> [f64; 3] {
    let (sp, cp) = psi.sin_cos();
    [-sp, cp, 0.0]
}

/// `∇h'` at a voxel by central differences (eq. 15–21 by parts):
/// `(h'(x + h e_a) − h'(x − h e_a)) / 2h` for each axis `a`, from the values
/// of `h'` at the six neighbours (`minus[a]`, `plus[a]`; zero outside `D`).
#[inline]
pub fn central_gradient(minus: [f64; 3], plus: [f64; 3], h: f64) -> [f64; 3] {
    let inv = 0.5 / h;
    [
        (plus[0] - minus[0]) * inv,
        (plus[1] - minus[1]) * inv,
        (plus[2] - minus[2]) * inv,
    ]
}

/// One voxel's share of the gradient terms in the by-parts form (eq. 15–21):
/// with `S` at the voxel, `g = ∇h'` there and `r⃗ = p̃ − p`,
/// `(S g,  S ω_Θ·(r⃗ × g),  S ẑ·(r⃗ × g))`, the integrands of
/// `∫h'∇_pS`, `∫h'∂S/∂Θ` and `∫h'∂S/∂Ψ`.
#[inline]
pub fn by_parts_terms(s: f64, g: [f64; 3], r: [f64; 3], pitch: [f64; 3]) -> ([f64; 3], f64, f64) {
    let c = [
        r[1] * g[2] - r[2] * g[1],
        r[2] * g[0] - r[0] * g[2],
        r[0] * g[1] - r[1] * g[0],
    ];
    (
        [s * g[0], s * g[1], s * g[2]],
        s * (pitch[0] * c[0] + pitch[1] * c[1] + pitch[2] * c[2]),
        s * c[2],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for q in Quadrature::ALL {
            assert_eq!(Quadrature::parse(q.name()), Some(q));
            assert_eq!(Quadrature::from_code(q.code()), Some(q));
        }
        assert_eq!(Quadrature::parse("simpson"), None);
        assert_eq!(Quadrature::default(), Quadrature::ByParts);
    }

    #[test]
    fn by_parts_terms_of_a_radial_gradient_have_no_torque() {
        // g ∥ r: r × g = 0.
        let (gp, th, ps) = by_parts_terms(2.0, [0.2, 0.4, -0.6], [1.0, 2.0, -3.0], pitch_axis(0.3));
        assert_eq!(gp, [0.4, 0.8, -1.2]);
        assert!(th.abs() < 1e-15 && ps.abs() < 1e-15);
    }
}
