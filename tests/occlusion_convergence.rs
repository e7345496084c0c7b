//! The frozen-visibility by-parts gradient converges (issue 27 item 4,
//! docs/model.md §12, docs/convergence.md): the first command of an agent
//! on an empty field (`Q = 0`, so every command comes from the occlusion)
//! at poses where one box hides 10–60 % of the footprint, against the
//! voxel-free reference with analytic visibility (`continuum::boxed`):
//! linear part within 5 % at h = 1 m, angular within 10 % at h = 0.5 m, and
//! the observed order of both at least 1.5. About 8 minutes of one core.
#![allow(clippy::needless_range_loop)] // index loops over x/y/z read like the math

use crate::continuum;

use std::sync::Arc;

use continuum::boxed::{continuum_terms_boxed, AaBox};
use covsim::field::cpu::CpuField;
use covsim::field::{AgentView, CoverageField, Grid};
use covsim::model::clutter::Clutter;
use covsim::model::control::local_command;
use covsim::model::coverage::{command_coefficients, LocalIntegrals};
use covsim::model::sensing::Sensor;
use covsim::model::voxel_mask::VoxelMask;

/// The paper's gains `k_u k_v k_w k_r k_s`.
const GAINS: [f64; 5] = [0.07, 0.07, 0.07, 0.015, 0.015];
const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;

/// The first local command `(u, v, w, r, s)` of an agent with these terms (roll 0).
fn command(li: &LocalIntegrals, s: &Sensor) -> [f64; 5] {
    let c = local_command(&command_coefficients(li, [0.0, s.theta, s.psi]), &GAINS);
    [c.lin[0], c.lin[1], c.lin[2], c.rates[1], c.rates[2]]
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Relative errors of the linear `(u, v, w)` and angular `(r, s)` parts.
fn rel_errors(c: [f64; 5], r: [f64; 5]) -> (f64, f64) {
    let d: Vec<f64> = (0..5).map(|k| c[k] - r[k]).collect();
    (norm(&d[..3]) / norm(&r[..3]), norm(&d[3..]) / norm(&r[3..]))
}

/// `[0, 40] × [0, 40] × [0, 30]` m at voxel `h`.
fn box_grid(h: f64) -> Grid {
    let n = |l: f64| (l / h).round() as usize;
    Grid {
        min: [0.0; 3],
        h,
        n: [n(40.0), n(40.0), n(30.0)],
    }
}

/// The solid voxels of `b` (centre inside or on it) and the free ones active.
fn clutter_of(g: &Grid, b: &AaBox) -> Arc<Clutter> {
    let solid = VoxelMask::from_fn(g.n, |i, j, k| {
        let x = g.centre(i, j, k);
        (0..3).all(|a| b.lo[a] <= x[a] && x[a] <= b.hi[a])
    });
    Arc::new(Clutter::new(solid.clone(), solid.complement()).unwrap())
}

/// Poses with the box in front: apexes on the 1/256-voxel lattice of every
/// grid (so that `V`'s rounded camera is the camera itself), but on no
/// voxel's centre or face plane (where ties make the errors erratic).
pub fn cases() -> Vec<(&'static str, Sensor, AaBox)> {
    let s = |p: [f64; 3], theta: f64, psi: f64| Sensor {
        p,
        theta,
        psi,
        range: 10.0,
        half_angle: HALF_PI,
    };
    vec![
        (
            "ahead",
            s([12.359375, 20.421875, 15.203125], 0.0625, 0.125),
            AaBox {
                lo: [17.0, 17.0, 12.0],
                hi: [20.0, 24.0, 19.0],
            },
        ),
        (
            "low side",
            s([20.296875, 19.703125, 15.265625], 0.35, -0.6),
            AaBox {
                lo: [22.0, 10.0, 5.0],
                hi: [28.0, 17.0, 13.0],
            },
        ),
        (
            "below",
            s([15.140625, 14.859375, 20.078125], 0.9, 0.3),
            AaBox {
                lo: [14.0, 12.0, 9.0],
                hi: [22.0, 20.0, 16.0],
            },
        ),
        (
            "close",
            s([15.078125, 20.109375, 15.046875], -0.15, 0.2),
            AaBox {
                lo: [18.0, 14.0, 12.0],
                hi: [21.0, 22.0, 17.0],
            },
        ),
        (
            "corner",
            s([10.109375, 10.265625, 12.046875], 0.05, 0.7),
            AaBox {
                lo: [13.0, 13.0, 5.0],
                hi: [20.0, 20.0, 20.0],
            },
        ),
        (
            "wall",
            s([10.359375, 20.296875, 15.140625], 0.1, -0.05),
            AaBox {
                lo: [13.0, 15.0, 11.0],
                hi: [16.0, 25.0, 19.0],
            },
        ),
        (
            "edge near",
            s([20.046875, 20.203125, 18.140625], 0.4, 1.9),
            AaBox {
                lo: [17.0, 22.0, 10.0],
                hi: [24.0, 25.0, 17.0],
            },
        ),
    ]
}

fn field_terms(h: f64, s: &Sensor, b: &AaBox) -> LocalIntegrals {
    let g = box_grid(h);
    let mut f = CpuField::new(g.clone(), 0.5, 1, None).unwrap();
    f.set_clutter(Some(clutter_of(&g, b))).unwrap();
    let v = AgentView {
        sensor: *s,
        balls: vec![],
    };
    f.local_terms(std::slice::from_ref(&v)).unwrap().agents[0]
}

#[test]
fn the_reference_is_converged() {
    let g = box_grid(1.0);
    for (name, s, b) in cases() {
        let a = command(
            &continuum_terms_boxed(&g, &s, 0.5, &|_| 0.0, &b, [12, 4]),
            &s,
        );
        let c = command(
            &continuum_terms_boxed(&g, &s, 0.5, &|_| 0.0, &b, [12, 3]),
            &s,
        );
        let (el, ea) = rel_errors(a, c);
        eprintln!("{name}: reference {c:?}, self-convergence {el:.1e} {ea:.1e}");
        assert!(el < 1e-5 && ea < 1e-5, "{name}: {el} {ea}");
    }
}

#[test]
fn the_frozen_visibility_gradient_converges_to_the_continuum() {
    let g = box_grid(1.0);
    let zero = |_: [f64; 3]| 0.0;
    // The footprint, as far as any box lies: the same pose with the box
    // moved out of range.
    let away = AaBox {
        lo: [38.0, 38.0, 28.0],
        hi: [39.0, 39.0, 29.0],
    };
    let n = cases().len() as f64;
    // Per grid (h = 1, 0.5, 0.25 m): mean log error, linear and angular.
    let mut log_err = [[0.0f64; 2]; 3];
    for (name, s, b) in cases() {
        let li = continuum_terms_boxed(&g, &s, 0.5, &zero, &b, [12, 3]);
        let open = continuum_terms_boxed(&g, &s, 0.5, &zero, &away, [12, 2]);
        let hidden = 1.0 - li.h1_s / open.h1_s;
        let reference = command(&li, &s);
        eprintln!(
            "{name}: box hides {:.0} % of ∫S; reference {reference:?}",
            100.0 * hidden
        );
        let mut errs = Vec::new();
        for h in [1.0, 0.5, 0.25] {
            let c = command(&field_terms(h, &s, &b), &s);
            let (el, ea) = rel_errors(c, reference);
            eprintln!(
                "{name}: h = {h} m: linear {:.2} %, angular {:.2} %  {c:?}",
                100.0 * el,
                100.0 * ea
            );
            errs.push((el, ea));
        }
        let order = |a: f64, b: f64| (a / b).log2();
        eprintln!(
            "{name}: orders linear {:.2} {:.2}, angular {:.2} {:.2}",
            order(errs[0].0, errs[1].0),
            order(errs[1].0, errs[2].0),
            order(errs[0].1, errs[1].1),
            order(errs[1].1, errs[2].1)
        );
        // The targets, pose by pose (docs/convergence.md).
        if name != "wall" {
            assert!((0.10..=0.60).contains(&hidden), "{name}: hides {hidden}");
        }
        assert!(errs[0].0 <= 0.05, "{name}: linear {} at h = 1 m", errs[0].0);
        assert!(
            errs[1].1 <= 0.10,
            "{name}: angular {} at h = 0.5 m",
            errs[1].1
        );
        for (k, e) in errs.iter().enumerate() {
            log_err[k][0] += e.0.ln() / n;
            log_err[k][1] += e.1.ln() / n;
        }
    }
    // The observed order of the errors' geometric mean over the poses:
    // pose by pose the errors wander with where the shadow edges cut the
    // lattice, the mean does not.
    let order = |a: usize, b: usize, c: usize| (log_err[a][c] - log_err[b][c]) / 2f64.ln();
    let (lin, ang) = (order(1, 2, 0), order(1, 2, 1));
    eprintln!(
        "geometric means: linear {:.2} / {:.2} / {:.2} %, angular {:.2} / {:.2} / {:.2} %; \
         orders h 1 → 0.5 {:.2} {:.2}, 0.5 → 0.25 {lin:.2} {ang:.2}, 1 → 0.25 {:.2} {:.2}",
        100.0 * log_err[0][0].exp(),
        100.0 * log_err[1][0].exp(),
        100.0 * log_err[2][0].exp(),
        100.0 * log_err[0][1].exp(),
        100.0 * log_err[1][1].exp(),
        100.0 * log_err[2][1].exp(),
        order(0, 1, 0),
        order(0, 1, 1),
        order(0, 2, 0) / 2.0,
        order(0, 2, 1) / 2.0,
    );
    assert!(lin >= 1.5 && ang >= 1.5, "orders {lin} {ang}");
}

#[test]
#[ignore]
fn explore() {
    let g = box_grid(1.0);
    let zero = |_: [f64; 3]| 0.0;
    let name = std::env::var("POSE").unwrap_or("corner".into());
    let (_, s, b) = cases().into_iter().find(|c| c.0 == name).unwrap();
    let r3 = command(&continuum_terms_boxed(&g, &s, 0.5, &zero, &b, [12, 3]), &s);
    let r4 = command(&continuum_terms_boxed(&g, &s, 0.5, &zero, &b, [16, 4]), &s);
    eprintln!("{name}: ref3 {r3:?}\n ref4 {r4:?} {:?}", rel_errors(r3, r4));
    for h in [0.5, 0.25, 0.125] {
        let c = command(&field_terms(h, &s, &b), &s);
        let (el, ea) = rel_errors(c, r4);
        eprintln!("h = {h}: {:.3} % {:.3} % {c:?}", 100.0 * el, 100.0 * ea);
    }
}

/// The pull of a camera that has stayed still in front of a wall
/// (docs/convergence.md, "A still camera against a wall"): `Q = T S V`
/// deposited at the pose itself, then the first command, on the grid and
/// in the continuum (`q(x) = T S(x)`, the rays cut at the wall). Prints the
/// command's component into the wall as `T` grows.
#[test]
#[ignore]
fn a_still_camera_against_a_wall() {
    let wall = AaBox {
        lo: [20.0, 5.0, 2.0],
        hi: [24.0, 35.0, 28.0],
    };
    let away = AaBox {
        lo: [38.0, 38.0, 28.0],
        hi: [39.0, 39.0, 29.0],
    };
    for (name, b) in [("wall", wall), ("open", away)] {
        for (theta, psi) in [(0.0, 0.0), (0.0, 0.6)] {
            let s = Sensor {
                p: [18.3984375, 20.3046875, 15.2109375],
                theta,
                psi,
                range: 10.0,
                half_angle: HALF_PI,
            };
            for t in [0.0, 2.0, 10.0, 50.0] {
                let q = |x: [f64; 3]| t * covsim::model::sensing::sensing(&s, x);
                let li = continuum_terms_boxed(&box_grid(1.0), &s, 0.5, &q, &b, [12, 3]);
                let c = command(&li, &s);
                // The world-frame x velocity (into the wall), pitch 0.
                let ux = |c: &[f64; 5]| psi.cos() * c[0] - psi.sin() * c[1];
                let mut line = format!(
                    "{name} psi {psi}: T = {t:4}: continuum u_x {:+.4} |lin| {:.4} e {:.3}",
                    ux(&c),
                    norm(&c[..3]),
                    li.h1_s
                );
                for h in [1.0, 0.5] {
                    let g = box_grid(h);
                    let mut f = CpuField::new(g.clone(), 0.5, 1, None).unwrap();
                    f.set_clutter(Some(clutter_of(&g, &b))).unwrap();
                    if t > 0.0 {
                        f.deposit(std::slice::from_ref(&s), t).unwrap();
                    }
                    let v = AgentView {
                        sensor: s,
                        balls: vec![],
                    };
                    let li = f.local_terms(std::slice::from_ref(&v)).unwrap().agents[0];
                    let c = command(&li, &s);
                    line += &format!(
                        " | h {h}: u_x {:+.4} |lin| {:.4} e {:.3}",
                        ux(&c),
                        norm(&c[..3]),
                        li.h1_s
                    );
                }
                eprintln!("{line}");
            }
        }
    }
}
