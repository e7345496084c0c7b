//! The analytic derivatives of `S` (docs/model.md §2) against central finite
//! differences at thousands of random states and points, near the axis
//! (`φ → 0`) and near the rim included.
#![allow(clippy::needless_range_loop)] // index loops over x/y/z read like the math

use covsim::model::sensing::{sensing, sensing_grad, Sensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Central difference of `S` in one coordinate of the agent's state.
fn fd(s: &Sensor, x: [f64; 3], which: usize, h: f64) -> f64 {
    let mut a = *s;
    let mut b = *s;
    match which {
        0..=2 => {
            a.p[which] += h;
            b.p[which] -= h;
        }
        3 => {
            a.theta += h;
            b.theta -= h;
        }
        _ => {
            a.psi += h;
            b.psi -= h;
        }
    }
    (sensing(&a, x) - sensing(&b, x)) / (2.0 * h)
}

fn point_at(s: &Sensor, d: f64, phi: f64, around: f64) -> [f64; 3] {
    // A point at distance d and polar angle phi from the camera axis.
    let ax = s.axis();
    let helper = if ax[2].abs() < 0.9 {
        [0.0, 0.0, 1.0]
    } else {
        [1.0, 0.0, 0.0]
    };
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let n = |v: [f64; 3]| {
        let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        [v[0] / l, v[1] / l, v[2] / l]
    };
    let e1 = n(cross(ax, helper));
    let e2 = cross(ax, e1);
    let (sp, cp) = phi.sin_cos();
    let (sa, ca) = around.sin_cos();
    let dir = [0, 1, 2].map(|k| cp * ax[k] + sp * (ca * e1[k] + sa * e2[k]));
    [0, 1, 2].map(|k| s.p[k] + d * dir[k])
}

fn check(s: &Sensor, x: [f64; 3], h: f64, tol: f64) -> f64 {
    let g = sensing_grad(s, x);
    assert!(
        (g.s - sensing(s, x)).abs() < 1e-12,
        "S differs between sensing and sensing_grad"
    );
    let an = [g.dp[0], g.dp[1], g.dp[2], g.dtheta, g.dpsi];
    let mut worst: f64 = 0.0;
    for k in 0..5 {
        let f = fd(s, x, k, h);
        let err = (f - an[k]).abs() / (1.0 + an[k].abs());
        assert!(
            err < tol,
            "derivative {k} at {x:?} of {s:?}: analytic {} vs fd {f}",
            an[k]
        );
        worst = worst.max(err);
    }
    worst
}

fn random_sensor(rng: &mut ChaCha8Rng) -> Sensor {
    Sensor {
        p: [
            rng.random_range(-50.0..50.0),
            rng.random_range(-50.0..50.0),
            rng.random_range(0.0..50.0),
        ],
        theta: rng.random_range(-1.4..1.4),
        psi: rng.random_range(-3.1..3.1),
        range: rng.random_range(3.0..15.0),
        half_angle: rng.random_range(0.3..2.0),
    }
}

#[test]
fn gradient_matches_finite_differences_in_the_interior() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut worst: f64 = 0.0;
    for _ in 0..4000 {
        let s = random_sensor(&mut rng);
        // Stay away from the kinks (rim, cone boundary) by more than the step.
        let d = rng.random_range(0.2..0.95) * s.range;
        let phi = rng.random_range(0.02..0.95) * s.half_angle;
        let x = point_at(&s, d, phi, rng.random_range(0.0..std::f64::consts::TAU));
        worst = worst.max(check(&s, x, 1e-6, 1e-4));
    }
    eprintln!("worst relative error {worst:e}");
}

#[test]
fn gradient_near_the_axis_uses_the_finite_limit() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for _ in 0..1000 {
        let s = random_sensor(&mut rng);
        let d = rng.random_range(0.3..0.9) * s.range;
        // φ from 1e-9 up to 1e-3: both sides of the small-angle switch.
        let phi = 10f64.powf(rng.random_range(-9.0..-3.0));
        let x = point_at(&s, d, phi, rng.random_range(0.0..std::f64::consts::TAU));
        let g = sensing_grad(&s, x);
        assert!(g.dp.iter().all(|v| v.is_finite()) && g.dtheta.is_finite() && g.dpsi.is_finite());
        // The step must stay well inside the cone: h ≪ d α.
        check(&s, x, 1e-7, 2e-3);
    }
}

#[test]
fn gradient_near_the_rim() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for _ in 0..1000 {
        let s = random_sensor(&mut rng);
        // Within 1 mm to 10 cm of the range sphere, inside.
        let d = s.range - 10f64.powf(rng.random_range(-3.0..-1.0));
        let phi = rng.random_range(0.05..0.9) * s.half_angle;
        let x = point_at(&s, d, phi, rng.random_range(0.0..std::f64::consts::TAU));
        check(&s, x, 1e-8, 1e-3);
        // And at the cone boundary, inside by a little.
        let x2 = point_at(
            &s,
            0.5 * s.range,
            s.half_angle - 1e-3,
            rng.random_range(0.0..std::f64::consts::TAU),
        );
        check(&s, x2, 1e-9, 1e-3);
    }
}

#[test]
fn sensing_is_zero_outside_and_independent_of_roll() {
    let s = Sensor {
        p: [0.0; 3],
        theta: 0.3,
        psi: 1.0,
        range: 10.0,
        half_angle: 1.0,
    };
    assert_eq!(sensing(&s, point_at(&s, 10.5, 0.2, 0.0)), 0.0);
    assert_eq!(sensing(&s, point_at(&s, 5.0, 1.05, 0.0)), 0.0);
    // S = C1C2C3/(C2C3 + C1C3 + C1C2) at a known point: d = 5, φ = 0.5.
    let x = point_at(&s, 5.0, 0.5, 2.0);
    let (c1, c2, c3): (f64, f64, f64) = (75.0, 0.5, 1.5);
    let want = c1 * c2 * c3 / (c2 * c3 + c1 * c3 + c1 * c2);
    assert!((sensing(&s, x) - want).abs() < 1e-9);
}
