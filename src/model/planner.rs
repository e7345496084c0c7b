//! Global-mode planning: the energy-aware waypoint choice (eq. 31) and the
//! orientation search (eq. 32) over a grid of candidate attitudes.

use super::coverage::SubdomainSum;

/// Energy-aware waypoint choice (eq. 31):
/// `j̃ = argmin_j (Λ0 + Γ_i) ‖p_i − W_j‖ + Λ1 Ĉ_j` over the subdomains that are
/// not full (`Ĉ_j = ∞` is never chosen) and that `allowed` admits (every
/// one in the open box; among obstacles, those whose viewpoint the agent
/// can reach, with the viewpoints as `centroids`). `None` when none is
/// left. Ties go to the lowest index.
pub fn choose_waypoint(
    p: [f64; 3],
    centroids: &[[f64; 3]],
    sums: &[SubdomainSum],
    lambda0: f64,
    lambda1: f64,
    gamma_acc: f64,
    allowed: impl Fn(usize) -> bool,
) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (j, (w, s)) in centroids.iter().zip(sums).enumerate() {
        if s.full || !allowed(j) {
            continue;
        }
        let d = ((p[0] - w[0]).powi(2) + (p[1] - w[1]).powi(2) + (p[2] - w[2]).powi(2)).sqrt();
        let cost = (lambda0 + gamma_acc) * d + lambda1 * s.covered;
        if best.is_none_or(|(_, c)| cost < c) {
            best = Some((j, cost));
        }
    }
    best.map(|(j, _)| j)
}

/// Candidate orientations `(Θ, Ψ)` for eq. 32: `n_theta` pitches evenly over
/// `[−theta_max, theta_max]` (0 alone when `n_theta = 1`), outer, times
/// `n_psi` yaws `−π + 2πk/n_psi` over `[−π, π)`, inner.
pub fn orientation_candidates(n_theta: usize, n_psi: usize, theta_max: f64) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(n_theta * n_psi);
    for a in 0..n_theta {
        let theta = if n_theta == 1 {
            0.0
        } else {
            -theta_max + 2.0 * theta_max * a as f64 / (n_theta - 1) as f64
        };
        for b in 0..n_psi {
            let psi = -std::f64::consts::PI + 2.0 * std::f64::consts::PI * b as f64 / n_psi as f64;
            out.push((theta, psi));
        }
    }
    out
}

/// `Ω* = (0, Θ, Ψ)` of the best-scoring candidate (eq. 32), ties to the first.
pub fn best_orientation(candidates: &[(f64, f64)], scores: &[f64]) -> [f64; 3] {
    let mut best = 0;
    for (k, s) in scores.iter().enumerate() {
        if *s > scores[best] {
            best = k;
        }
    }
    let (theta, psi) = candidates[best];
    [0.0, theta, psi]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn waypoint_skips_full_and_weighs_distance() {
        let w = [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [100.0, 0.0, 0.0]];
        let s = |c: f64, full: bool| SubdomainSum { covered: c, full };
        let sums = [s(500.0, true), s(300.0, false), s(0.0, false)];
        // Λ0 = 0.5: costs 5 + 300 vs 50 + 0 → the far empty one.
        assert_eq!(
            choose_waypoint([0.0; 3], &w, &sums, 0.5, 1.0, 0.0, |_| true),
            Some(2)
        );
        // Not allowed: the next best.
        assert_eq!(
            choose_waypoint([0.0; 3], &w, &sums, 0.5, 1.0, 0.0, |j| j != 2),
            Some(1)
        );
        // Γ = 10 makes distance expensive: 105 + 300 vs 1050.
        assert_eq!(
            choose_waypoint([0.0; 3], &w, &sums, 0.5, 1.0, 10.0, |_| true),
            Some(1)
        );
        let all_full = [s(1.0, true), s(1.0, true), s(1.0, true)];
        assert_eq!(
            choose_waypoint([0.0; 3], &w, &all_full, 0.5, 1.0, 0.0, |_| true),
            None
        );
    }

    #[test]
    fn candidates_cover_the_grid() {
        let c = orientation_candidates(19, 36, 89f64.to_radians());
        assert_eq!(c.len(), 684);
        assert!((c[0].0 + 89f64.to_radians()).abs() < 1e-12);
        assert!((c[683].0 - 89f64.to_radians()).abs() < 1e-12);
        assert!((c[0].1 + std::f64::consts::PI).abs() < 1e-12);
        assert!(c.iter().all(|x| x.1 < std::f64::consts::PI));
        assert_eq!(
            best_orientation(&c[..3], &[1.0, 2.0, 2.0]),
            [0.0, c[1].0, c[1].1]
        );
    }
}
