//! Lloyd's centroidal law on the need (docs/model.md §14.4), after Cortés,
//! Martínez, Karataş & Bullo, *Coverage control for mobile sensing
//! networks* (IEEE T-RA 2004) and its limited-range form (Cortés, Martínez
//! & Bullo, *Spatially-distributed coverage optimization and control with
//! limited-range interactions*, ESAIM: COCV 2005), as CoverageControl's
//! CVT baselines use it.
//!
//! With the need `φ(x) = (C* − Q(x))+` and agent `i`'s Voronoi cell `V_i`
//! (the points nearer to `p_i` than to any other agent):
//!
//! ```text
//! m_i = ∫_{V_i ∩ B(p_i, ρ)} φ dx,   c_i = (1/m_i) ∫_{V_i ∩ B(p_i, ρ)} φ x dx
//! ṗ_i = k_p (c_i − p_i)
//! ```
//!
//! (`ρ` defaults to the agent's range `R_i`). When `V_i ∩ B(p_i, ρ)` holds
//! no need, the target is the voxel of `V_i` with need nearest to `p_i`: the
//! whole cell's centroid is no safe fallback, since it can lie amid covered
//! space, where the law then rests for good (docs/model.md §14.4). The camera turns towards the need-weighted mean direction in view,
//! `g_i = ∫_{V_i ∩ B(p_i, R_i)} φ (x − p_i)/‖x − p_i‖ dx`, or along `c_i − p_i`
//! when nothing in view needs coverage. The voxel assignment and the
//! moments are a field query (`CoverageField::voronoi_moments`).

use super::lawnmower::heading;

/// One agent (a Voronoi site) of a Lloyd query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Site {
    /// Position `p_i`, m.
    pub p: [f64; 3],
    /// Radius `ρ` of the limited-range cell, m.
    pub near: f64,
    /// Range `R_i` of the view direction, m.
    pub view: f64,
}

impl Site {
    /// How far a limited query looks from the site: `max(ρ, R_i)`.
    pub fn reach(&self) -> f64 {
        self.near.max(self.view)
    }
}

/// The moments of the need over one agent's cell (integrals, m³ times `Q`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CellMoments {
    /// `∫_{V_i} φ` (0 when the query did not cover the whole cells).
    pub mass: f64,
    /// `∫_{V_i} φ x`.
    pub first: [f64; 3],
    /// `∫_{V_i ∩ B(p_i, ρ)} φ`.
    pub near_mass: f64,
    /// `∫_{V_i ∩ B(p_i, ρ)} φ x`.
    pub near_first: [f64; 3],
    /// `∫_{V_i ∩ B(p_i, R_i)} φ (x − p_i)/‖x − p_i‖`.
    pub view: [f64; 3],
    /// The centre of the voxel of `V_i` with need nearest to `p_i` (`None`
    /// when the cell holds none; a limited query looks only within
    /// [`Site::reach`]).
    pub nearest: Option<[f64; 3]>,
}

impl CellMoments {
    /// Add `o` (in this order: reductions add items in a fixed order).
    pub fn add(&mut self, o: &CellMoments) {
        self.mass += o.mass;
        self.near_mass += o.near_mass;
        for a in 0..3 {
            self.first[a] += o.first[a];
            self.near_first[a] += o.near_first[a];
            self.view[a] += o.view[a];
        }
    }

    /// Every number finite.
    pub fn is_finite(&self) -> bool {
        [self.mass, self.near_mass]
            .iter()
            .chain(&self.first)
            .chain(&self.near_first)
            .chain(&self.view)
            .all(|v| v.is_finite())
    }

    /// The centroid of the limited-range cell, `None` when it holds no need.
    pub fn near_centroid(&self) -> Option<[f64; 3]> {
        (self.near_mass > 0.0).then(|| self.near_first.map(|v| v / self.near_mass))
    }

    /// The centroid of the whole cell, `None` when it holds no need (or
    /// was not computed).
    pub fn centroid(&self) -> Option<[f64; 3]> {
        (self.mass > 0.0).then(|| self.first.map(|v| v / self.mass))
    }
}

/// The camera attitude `(0, Θ, Ψ)` towards the need in view, else along
/// `target − p`, else `current` (nothing to look at).
pub fn look(
    p: [f64; 3],
    target: [f64; 3],
    m: &CellMoments,
    current: [f64; 3],
    theta_max: f64,
) -> [f64; 3] {
    let norm = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let to = [target[0] - p[0], target[1] - p[1], target[2] - p[2]];
    if norm(m.view) > 0.0 {
        heading(m.view, theta_max)
    } else if norm(to) > 1e-9 {
        heading(to, theta_max)
    } else {
        current
    }
}

/// Lloyd's speed `k_p ‖c − p‖` towards the centroid `c` (the direction is
/// the navigation law's).
pub fn speed(p: [f64; 3], c: [f64; 3], gain: f64) -> f64 {
    let d = [c[0] - p[0], c[1] - p[1], c[2] - p[2]];
    gain * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centroids_and_the_view_fall_back_in_order() {
        let mut m = CellMoments {
            mass: 2.0,
            first: [2.0, 4.0, 6.0],
            ..CellMoments::default()
        };
        assert_eq!(m.centroid(), Some([1.0, 2.0, 3.0]));
        assert_eq!(m.near_centroid(), None);
        let cur = [0.0, 0.1, 0.2];
        // Nothing in view: look along the way to the target.
        let a = look([0.0; 3], [0.0, 5.0, 0.0], &m, cur, 1.5);
        assert!((a[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && a[1] == 0.0);
        // At the target with nothing in view: keep the attitude.
        assert_eq!(look([0.0; 3], [0.0; 3], &m, cur, 1.5), cur);
        // Need in view below: pitch down (Θ > 0 looks down).
        m.view = [1.0, 0.0, -1.0];
        let a = look([0.0; 3], [0.0, 5.0, 0.0], &m, cur, 1.5);
        assert!((a[1] - std::f64::consts::FRAC_PI_4).abs() < 1e-12 && a[2] == 0.0);
        assert_eq!(speed([0.0; 3], [3.0, 4.0, 0.0], 0.5), 2.5);
    }
}
