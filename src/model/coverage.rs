//! The coverage error penalty (the paper's `h`, eq. 7–8, 12; named
//! [`penalty`] here so that it does not collide with the voxel edge `h` of
//! [`Grid`](super::grid::Grid)) and its derivatives, and the combination of
//! the backend's reductions into the command coefficients `a0..a5` (eq. 15–21).

use glam::DVec3;

use super::kinematics::body_axis;

/// `penalty(w) = max(0, w)³` (eq. 7).
#[inline]
pub fn penalty(w: f64) -> f64 {
    let m = w.max(0.0);
    m * m * m
}

/// `h'(w) = 3 max(0, w)²`.
#[inline]
pub fn penalty_prime(w: f64) -> f64 {
    let m = w.max(0.0);
    3.0 * m * m
}

/// `h''(w) = 6 max(0, w)`.
#[inline]
pub fn penalty_second(w: f64) -> f64 {
    6.0 * w.max(0.0)
}

/// One subdomain's anticipated coverage (eq. 29) for one agent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SubdomainSum {
    /// `∫_{D_j} min(C*, Q́_i) dp̃`, m³ (finite even when full).
    pub covered: f64,
    /// Every voxel of `D_j` has `Q́_i ≥ C*` (then `Ĉ_j = ∞`).
    pub full: bool,
}

/// The raw per-agent reductions a field backend computes over the footprint,
/// with `w = C* − Q́_i` (map augmentation applied), each already times `h³`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LocalIntegrals {
    /// `∫ h'(w) ∇_p S dp̃` (world frame).
    pub grad_p: [f64; 3],
    /// `∫ h'(w) ∂S/∂Θ dp̃`.
    pub d_theta: f64,
    /// `∫ h'(w) ∂S/∂Ψ dp̃`.
    pub d_psi: f64,
    /// `a0 = ∫ h''(w) S² dp̃`.
    pub a0: f64,
    /// `∫ h'(w) S dp̃ = −ê_i` (eq. 12).
    pub h1_s: f64,
}

impl LocalIntegrals {
    /// The number of components.
    pub const LEN: usize = 7;

    /// The components in their one packed order, `[∫h'∇_pS (x, y, z),
    /// ∫h'∂S/∂Θ, ∫h'∂S/∂Ψ, a0, ∫h'S]`: the order of the CPU kernels' lane
    /// sums and of the GPU's per-workgroup partials (`local_terms.wgsl`, keep
    /// in sync).
    pub fn from_array(v: [f64; 7]) -> LocalIntegrals {
        LocalIntegrals {
            grad_p: [v[0], v[1], v[2]],
            d_theta: v[3],
            d_psi: v[4],
            a0: v[5],
            h1_s: v[6],
        }
    }

    /// The components in the order of [`LocalIntegrals::from_array`].
    pub fn to_array(&self) -> [f64; 7] {
        let g = self.grad_p;
        [
            g[0],
            g[1],
            g[2],
            self.d_theta,
            self.d_psi,
            self.a0,
            self.h1_s,
        ]
    }

    /// `ê_i = −∫ h'(C* − Q́_i) S dp̃` (eq. 12), never positive.
    pub fn e_hat(&self) -> f64 {
        -self.h1_s
    }

    /// Component-wise sum (for partial reductions).
    pub fn add(&mut self, o: &LocalIntegrals) {
        let mut v = self.to_array();
        for (a, b) in v.iter_mut().zip(o.to_array()) {
            *a += b;
        }
        *self = LocalIntegrals::from_array(v);
    }

    /// Add a share of the gradient terms: `grad_p += gp`, `d_theta += th`,
    /// `d_psi += ps` (e.g. one voxel's `model::quadrature::by_parts_terms`).
    pub fn add_gradient(&mut self, (gp, th, ps): ([f64; 3], f64, f64)) {
        for (a, g) in self.grad_p.iter_mut().zip(gp) {
            *a += g;
        }
        self.d_theta += th;
        self.d_psi += ps;
    }

    /// Scale every component (the voxel volume `h³`).
    pub fn scaled(self, f: f64) -> LocalIntegrals {
        LocalIntegrals::from_array(self.to_array().map(|x| x * f))
    }

    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|x| x.is_finite())
    }
}

/// `a0..a5` of eq. 15–21 from the reductions and the agent's attitude:
/// `a_k = ∫h' ∇_pS · R1 e_k` for k = 1..3,
/// `a4 = ∫h'(∂S/∂Ψ sΦ/cΘ + ∂S/∂Θ cΦ)`, `a5 = ∫h'(∂S/∂Ψ cΦ/cΘ − ∂S/∂Θ sΦ)`.
pub fn command_coefficients(li: &LocalIntegrals, att: [f64; 3]) -> [f64; 6] {
    let (sf, cf) = att[0].sin_cos();
    let ct = att[1].cos();
    let mut a = [0.0; 6];
    a[0] = li.a0;
    for k in 0..3 {
        a[k + 1] = DVec3::from(li.grad_p).dot(body_axis(att, k));
    }
    a[4] = li.d_psi * sf / ct + li.d_theta * cf;
    a[5] = li.d_psi * cf / ct - li.d_theta * sf;
    a
}
