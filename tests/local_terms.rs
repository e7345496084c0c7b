//! The local-terms kernel on every backend: under the midpoint quadrature its
//! gradients are the exact derivatives of the discretized objective
//! `Σ h'(w) S h³` (finite differences of the kernel's own `∫ h' S` in the
//! agent's position, pitch and yaw), and map augmentation zeroes every term
//! once the neighbour's ball swallows the footprint (the limit of Theorem 1);
//! under by parts it leaves only the lattice's band at the ball's surface.
#![allow(clippy::needless_range_loop)] // index loops over x/y/z read like the math

use crate::common;

use covsim::field::{AgentView, Ball, Grid};
use covsim::model::quadrature::Quadrature;
use covsim::model::sensing::Sensor;

/// Covered (`Q = C*`) except a smooth dent `w = 0.3 (1 − (ρ/2)²)²` of radius
/// 2 m around `c`: `h'(w)` then vanishes smoothly before the footprint's
/// kinks (rim, cone edge), so the discrete objective is smooth in the pose.
fn dent(grid: &Grid, c: [f64; 3]) -> Vec<f32> {
    let mut q = vec![0.5f32; grid.len()];
    for k in 0..grid.n[2] {
        for j in 0..grid.n[1] {
            for i in 0..grid.n[0] {
                let x = grid.centre(i, j, k);
                let rho2 = (0..3).map(|a| (x[a] - c[a]).powi(2)).sum::<f64>() / 4.0;
                if rho2 < 1.0 {
                    q[grid.index(i, j, k)] = (0.5 - 0.3 * (1.0 - rho2).powi(2)) as f32;
                }
            }
        }
    }
    q
}

#[test]
fn gradients_are_derivatives_of_the_discrete_objective() {
    let grid = Grid {
        min: [0.0; 3],
        h: 0.5,
        n: [48, 44, 40],
    };
    let base = Sensor {
        p: [11.7, 10.9, 10.3],
        theta: 0.35,
        psi: 0.8,
        range: 6.0,
        half_angle: 1.2,
    };
    // The dent sits off the camera axis (3.2 m out, 1 m up): inside the cone
    // and the range, and lopsided, so every derivative is non-zero.
    let ax = base.axis();
    let c = [0, 1, 2].map(|a| base.p[a] + 3.2 * ax[a] + if a == 2 { 1.0 } else { 0.0 });
    for (name, mut f) in common::all_backends(&grid, 0.5, 4, Some(dent(&grid, c))) {
        f.set_quadrature(Quadrature::Midpoint);
        let mut h1s = |s: Sensor| -> (f64, covsim::model::coverage::LocalIntegrals) {
            let t = f
                .local_terms(&[AgentView {
                    sensor: s,
                    balls: vec![],
                }])
                .unwrap();
            (t.agents[0].h1_s, t.agents[0])
        };
        let (_, li) = h1s(base);
        // f64 on the CPU: tight; f32 on a GPU: a larger step against rounding.
        let (eps, tol) = if name == "cpu" {
            (1e-5, 1e-6)
        } else {
            (1e-2, 2e-2)
        };
        let scale = li.h1_s.abs();
        let mut check = |label: &str, analytic: f64, plus: Sensor, minus: Sensor| {
            let fd = (h1s(plus).0 - h1s(minus).0) / (2.0 * eps);
            assert!(
                (fd - analytic).abs() <= tol * scale,
                "{name}: {label}: analytic {analytic} vs finite difference {fd} (scale {scale})"
            );
        };
        for a in 0..3 {
            let (mut p, mut m) = (base, base);
            p.p[a] += eps;
            m.p[a] -= eps;
            check(&format!("∫h'∂S/∂p{a}"), li.grad_p[a], p, m);
        }
        check(
            "∫h'∂S/∂Θ",
            li.d_theta,
            Sensor {
                theta: base.theta + eps,
                ..base
            },
            Sensor {
                theta: base.theta - eps,
                ..base
            },
        );
        check(
            "∫h'∂S/∂Ψ",
            li.d_psi,
            Sensor {
                psi: base.psi + eps,
                ..base
            },
            Sensor {
                psi: base.psi - eps,
                ..base
            },
        );
        assert!(
            li.h1_s > 0.1 && li.a0 > 0.0,
            "{name}: terms too small to test: {li:?}"
        );
        assert!(
            li.grad_p.iter().any(|g| g.abs() > 0.01 * scale),
            "{name}: no gradient to test: {li:?}"
        );
    }
}

#[test]
fn augmentation_ball_over_the_footprint_zeroes_the_terms() {
    let grid = Grid {
        min: [0.0; 3],
        h: 1.0,
        n: [30, 30, 30],
    };
    let s = Sensor {
        p: [15.2, 14.8, 15.1],
        theta: -0.3,
        psi: 2.0,
        range: 6.0,
        half_angle: 1.5,
    };
    for (backend, mut f) in common::all_backends(&grid, 0.5, 5, None) {
        for quad in Quadrature::ALL {
            f.set_quadrature(quad);
            let name = format!("{backend} {quad}");
            let terms = |f: &mut Box<dyn covsim::field::CoverageField>, balls: Vec<Ball>| {
                f.local_terms(&[AgentView { sensor: s, balls }])
                    .unwrap()
                    .agents[0]
            };
            let free = terms(&mut f, vec![]);
            assert!(free.h1_s > 0.1, "{name}: {free:?}");
            // A neighbour 7 m away (r_i + r_j = 7): its ball of radius R + 7 = 13 covers the footprint.
            let ball = Ball {
                centre: [s.p[0] + 7.0, s.p[1], s.p[2]],
                radius: 13.0,
            };
            let hemmed = terms(&mut f, vec![ball]);
            assert_eq!(hemmed.h1_s, 0.0, "{name}: {hemmed:?}");
            match quad {
                Quadrature::Midpoint => assert_eq!(hemmed.grad_p, [0.0; 3], "{name}"),
                // By parts sees h' jump at the ball's surface within one voxel
                // of the footprint's rim (the lattice's central difference of
                // the objective, tests/quadrature.rs): the gradient points away
                // from the neighbour, towards uncovered space.
                Quadrature::ByParts => {
                    let g = hemmed.grad_p;
                    assert!(
                        g[0] < 0.0 && g[0].abs() >= g[1].abs() && g[0].abs() >= g[2].abs(),
                        "{name}: {g:?}"
                    );
                }
            }
            // A ball over the front of the footprint removes part of it, not all.
            let half = Ball {
                centre: [s.p[0] + 6.0, s.p[1], s.p[2]],
                radius: 6.0,
            };
            let part = terms(&mut f, vec![half]);
            assert!(
                part.h1_s > 0.0 && part.h1_s < free.h1_s,
                "{name}: {part:?} vs {free:?}"
            );
        }
    }
}
