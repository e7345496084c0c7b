//! Occlusion in the field kernels (issue 27 item 3, docs/model.md §12): the
//! CPU backend given a `Clutter` against the plain reference loops of
//! `field::reference` (local terms under both quadratures, deposit, error,
//! subdomain sums, orientation scores), exact zeros in solid voxels and in
//! voxels no pose sees; every backend takes a clutter (the GPU's twin is
//! tested in tests/gpu_occlusion.rs).
#![allow(clippy::needless_range_loop)] // index loops over x/y/z read like the math

use crate::common;

use std::sync::Arc;

use covsim::field::batch_kernel::Isa;
use covsim::field::cpu::CpuField;
use covsim::field::reference::{
    deposit_reference, error_reference, local_terms_reference_in, orientation_scores_reference,
    subdomain_sums_reference,
};
use covsim::field::{AgentView, Ball, CoverageField, Grid};
use covsim::model::clutter::Clutter;
use covsim::model::coverage::LocalIntegrals;
use covsim::model::planner::orientation_candidates;
use covsim::model::quadrature::Quadrature;
use covsim::model::sensing::Sensor;
use covsim::model::voxel_mask::VoxelMask;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;

fn grid() -> Grid {
    Grid {
        min: [-3.0, 2.0, 0.0],
        h: 1.0,
        n: [30, 28, 24],
    }
}

/// Two boxes, a thin wall and scattered voxels; a region that leaves out a
/// slab of free voxels (non-active but seen) and the solids.
fn clutter(g: &Grid) -> Clutter {
    let mut s = 4242u64;
    let solid = VoxelMask::from_fn(g.n, |i, j, k| {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (8..12).contains(&i) && (6..14).contains(&j) && k < 15
            || (18..27).contains(&i) && j == 17 && (4..20).contains(&k)
            || (3..6).contains(&i) && (20..25).contains(&j) && (10..14).contains(&k)
            || s.is_multiple_of(41) && k >= 12
    });
    let mut active = solid.complement();
    active.and_not(&VoxelMask::from_fn(g.n, |_, j, k| j < 3 && k > 12));
    Clutter::new(solid, active).unwrap()
}

/// A field with covered and uncovered voxels mixed (so covered voxels next
/// to uncovered ones, ∇u ≠ 0, are exercised), solids at 0.
fn start_field(g: &Grid, c: &Clutter) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    (0..g.len())
        .map(|i| {
            let v = if rng.random_bool(0.3) {
                0.6
            } else {
                rng.random_range(0.0..0.5)
            };
            if c.solid().get(i) {
                0.0
            } else {
                v
            }
        })
        .collect()
}

/// Agents near the faces of D, behind and beside the obstacles, one far
/// from every solid and inactive voxel (the open path runs for it), some
/// with augmentation balls.
fn views() -> Vec<AgentView> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    (0..7)
        .map(|a| {
            let s = Sensor {
                p: [
                    -3.0 + [1.2, 14.7, 26.9, 20.1, 2.0, 6.6, 21.5][a],
                    2.0 + [13.3, 0.4, 14.2, 21.5, 26.0, 10.2, 8.5][a],
                    [12.1, 11.7, 0.3, 10.6, 12.0, 17.4, 2.5][a],
                ],
                theta: rng.random_range(-1.0..1.0),
                // Agent 3 looks at the wall y = 19..20 m.
                psi: if a == 3 {
                    -1.5
                } else {
                    rng.random_range(-3.1..3.1)
                },
                range: [8.0, 6.5, 9.0, 7.0, 5.0, 6.0, 3.0][a],
                half_angle: [HALF_PI, 1.1, 2.2, 0.7, HALF_PI, 1.4, HALF_PI][a],
            };
            let balls = if a % 2 == 0 && a < 5 {
                vec![Ball {
                    centre: [s.p[0] + 3.0, s.p[1] - 1.0, s.p[2]],
                    radius: 4.0,
                }]
            } else {
                vec![]
            };
            AgentView { sensor: s, balls }
        })
        .collect()
}

fn cluttered_field(g: &Grid, c: &Arc<Clutter>, q: &[f32], side: usize) -> CpuField {
    let mut f = CpuField::new(g.clone(), 0.5, side, Some(q.to_vec())).unwrap();
    f.set_clutter(Some(c.clone())).unwrap();
    f
}

fn close(a: f64, b: f64, scale: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * scale.max(1.0)
}

#[test]
fn local_terms_match_the_reference_loop() {
    let g = grid();
    let c = Arc::new(clutter(&g));
    let q = start_field(&g, &c);
    let views = views();
    for quad in Quadrature::ALL {
        let want: Vec<[f64; 7]> = views
            .iter()
            .map(|v| local_terms_reference_in(&g, &q, 0.5, v, quad, Some(&c)).to_array())
            .collect();
        // The clutter matters for every agent but the open one.
        let open: Vec<[f64; 7]> = views
            .iter()
            .map(|v| local_terms_reference_in(&g, &q, 0.5, v, quad, None).to_array())
            .collect();
        let occ = covsim::field::occlusion::Occluder::new(&g, c.clone());
        for (a, v) in views.iter().enumerate() {
            // Agent 6 runs on the open box's path (and must agree all the same).
            let open = occ.open_around(&g, v.sensor.p, v.sensor.range / g.h + 2.0);
            assert_eq!(open, a == 6, "agent {a}");
        }
        for a in 0..views.len() {
            let differs = (0..7).any(|k| !close(want[a][k], open[a][k], want[a][k].abs(), 1e-6));
            assert_eq!(
                differs,
                a != 6,
                "{quad}: agent {a} {:?} {:?}",
                want[a],
                open[a]
            );
        }
        let mut bits = Vec::new();
        for isa in Isa::available() {
            // One agent (8 slabs each) and the whole team (2 slabs each).
            for team in [1, views.len()] {
                let mut f = cluttered_field(&g, &c, &q, 2);
                f.set_isa(isa);
                f.set_quadrature(quad);
                let got = f.local_terms(&views[..team]).unwrap();
                for (a, li) in got.agents.iter().enumerate() {
                    let (cv, w) = (li.to_array(), want[a]);
                    let scale = w.iter().map(|x| x.abs()).fold(1.0, f64::max);
                    for k in 0..7 {
                        assert!(
                            close(cv[k], w[k], scale, 1e-11),
                            "{quad} {isa:?} agent {a} component {k}: fast {} vs reference {}",
                            cv[k],
                            w[k]
                        );
                    }
                }
                if team == 1 {
                    bits.push(format!("{:?}", got.agents[0]));
                }
                // Agents that need only ê and a0 get those, and zero gradients.
                let need: Vec<bool> = (0..team).map(|a| a % 2 == 0).collect();
                let part = f.local_terms_where(&views[..team], &need).unwrap();
                for (a, li) in part.agents.iter().enumerate() {
                    let w = want[a];
                    assert!(close(li.a0, w[5], w[5].abs(), 1e-11));
                    assert!(close(li.h1_s, w[6], w[6].abs(), 1e-11));
                    if !need[a] && quad == Quadrature::ByParts {
                        assert_eq!((li.grad_p, li.d_theta, li.d_psi), ([0.0; 3], 0.0, 0.0));
                    }
                }
            }
        }
        assert!(bits.windows(2).all(|w| w[0] == w[1]), "{quad}: ISAs differ");
    }
}

#[test]
fn deposit_error_sums_and_scores_match_the_reference() {
    let g = grid();
    let c = Arc::new(clutter(&g));
    let q0 = start_field(&g, &c);
    let views = views();
    let sensors: Vec<Sensor> = views.iter().map(|v| v.sensor).collect();
    let mut f = cluttered_field(&g, &c, &q0, 2);
    let mut want = q0.clone();
    let (dt, side) = (0.7, 2);
    let v = g.cell_volume();
    for step in 0..6 {
        let t = f.local_terms(&views).unwrap();
        let e = error_reference(&g, &want, 0.5, Some(&c));
        assert!(
            close(t.error, e, e, 1e-9),
            "step {step}: E {} vs {e}",
            t.error
        );
        // Every other step the deposit sees poses other than the terms'.
        let mut s = sensors.clone();
        if step % 2 == 1 {
            s.iter_mut().for_each(|x| x.p[2] += 0.3);
        }
        f.deposit(&s, dt).unwrap();
        deposit_reference(&g, &mut want, &s, dt, Some(&c));
        let got = f.read_field().unwrap();
        for i in 0..g.len() {
            assert!(
                (got[i] - want[i]).abs() <= 1e-5,
                "step {step} voxel {i}: {} vs {}",
                got[i],
                want[i]
            );
            if c.solid().get(i) {
                assert_eq!(got[i].to_bits(), 0, "solid voxel {i}");
            }
        }
    }
    let e = f.recompute_error().unwrap();
    let e_ref = error_reference(&g, &want, 0.5, Some(&c));
    assert!(close(e, e_ref, e_ref, 1e-9), "{e} vs {e_ref}");
    let q = f.read_field().unwrap();
    for (b, balls) in [vec![], views[0].balls.clone()].iter().enumerate() {
        let got = f.subdomain_sums(balls).unwrap();
        let want = subdomain_sums_reference(&g, &q, 0.5, side, balls, Some(&c));
        assert_eq!(got.len(), want.len());
        for (j, (a, w)) in got.iter().zip(&want).enumerate() {
            assert_eq!(a.full, w.full, "balls {b} subdomain {j}");
            assert!(close(a.covered, w.covered, 8.0 * v, 1e-6), "{a:?} {w:?}");
        }
        assert!(want.iter().any(|w| w.full) && want.iter().any(|w| !w.full));
    }
    let cand = orientation_candidates(7, 12, 1.4);
    for view in &views {
        let got = f
            .orientation_scores(&view.sensor, &view.balls, &cand)
            .unwrap();
        let want =
            orientation_scores_reference(&g, &q, 0.5, &view.sensor, &view.balls, &cand, Some(&c));
        let scale = want.iter().cloned().fold(0.0, f64::max);
        assert!(scale > 0.0);
        for (a, w) in got.iter().zip(&want) {
            // S in f32 (eq. 32 only ranks candidates).
            assert!((a - w).abs() <= 1e-5 * scale, "{a} vs {w}");
        }
    }
}

#[test]
fn solids_and_unseen_voxels_hold_exact_zeros() {
    // A wall x ∈ [10, 12) m across the whole domain: agents on its low side
    // see nothing beyond it, so the voxels there keep exactly 0, as the
    // wall's own voxels do, after many steps of every agent.
    let g = Grid {
        min: [0.0; 3],
        h: 1.0,
        n: [24, 20, 16],
    };
    let solid = VoxelMask::from_fn(g.n, |i, _, _| (10..12).contains(&i));
    let c = Arc::new(Clutter::new(solid.clone(), solid.complement()).unwrap());
    // A start field with values in the wall: they are set to 0.
    let q0: Vec<f32> = (0..g.len())
        .map(|i| if solid.get(i) { 0.1 } else { 0.0 })
        .collect();
    let mut f = CpuField::new(g.clone(), 0.5, 4, Some(q0)).unwrap();
    f.set_clutter(Some(c.clone())).unwrap();
    let e0 = f.local_terms(&[]).unwrap().error;
    let active = c.active().count() as f64;
    assert!(close(e0, active * 0.5f64.powi(3), e0, 1e-9), "E(0) {e0}");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for quad in Quadrature::ALL {
        f.set_quadrature(quad);
        for _ in 0..200 {
            let views: Vec<AgentView> = (0..3)
                .map(|_| AgentView {
                    sensor: Sensor {
                        p: [
                            rng.random_range(0.5..9.5),
                            rng.random_range(0.0..20.0),
                            rng.random_range(0.0..16.0),
                        ],
                        theta: rng.random_range(-0.5..0.5),
                        psi: rng.random_range(-0.6..0.6),
                        range: 10.0,
                        half_angle: HALF_PI,
                    },
                    balls: vec![],
                })
                .collect();
            let t = f.local_terms(&views).unwrap();
            assert!(t.agents.iter().all(LocalIntegrals::is_finite));
            let s: Vec<Sensor> = views.iter().map(|v| v.sensor).collect();
            f.deposit(&s, 0.5).unwrap();
        }
    }
    let q = f.read_field().unwrap();
    let mut seen = 0;
    for k in 0..16 {
        for j in 0..20 {
            for i in 0..24 {
                let v = q[g.index(i, j, k)];
                if i >= 10 {
                    assert_eq!(v.to_bits(), 0, "({i},{j},{k}) holds {v}");
                } else {
                    seen += (v > 0.0) as usize;
                }
            }
        }
    }
    assert!(seen > 1500, "only {seen} voxels gained coverage");
}

#[test]
fn every_backend_takes_a_clutter() {
    // The CPU and GPU backends both see obstacles (the GPU's twin:
    // tests/gpu_occlusion.rs); a backend without occlusion would refuse
    // with the trait's default, a one-line input error.
    let g = Grid {
        min: [0.0; 3],
        h: 1.0,
        n: [8, 8, 8],
    };
    let solid = VoxelMask::from_fn(g.n, |i, _, _| i == 0);
    let c = Arc::new(Clutter::new(solid.clone(), solid.complement()).unwrap());
    for (name, mut f) in common::all_backends(&g, 0.5, 4, Some(vec![0.25; g.len()])) {
        assert!(f.set_clutter(None).is_ok());
        f.set_clutter(Some(c.clone())).unwrap();
        // E(0) over the active voxels, the solid ones set to 0.
        let e = f.recompute_error().unwrap();
        assert!(close(e, 448.0 * 0.25f64.powi(3), e, 1e-6), "{name}: {e}");
        assert_eq!(f.read_field().unwrap()[0].to_bits(), 0, "{name}");
    }
    if let Ok(mut f) = covsim::field::open_backend_with(
        covsim::field::BackendKind::Gpu,
        g.clone(),
        0.5,
        4,
        Some(vec![0.25; g.len()]),
        Some(c.clone()),
    ) {
        assert_eq!(f.read_field().unwrap()[8].to_bits(), 0);
        assert_eq!(f.read_field().unwrap()[9], 0.25);
    }
    let e = covsim::field::no_clutter_here();
    assert!(e.is_input());
    assert_eq!(
        e.to_string(),
        "argument --backend: obstacles need --backend cpu for now"
    );
}

#[test]
fn by_parts_is_the_central_difference_of_the_frozen_visibility_objective() {
    // With u = V A h' frozen at the pose p (V seen from p), the by-parts
    // translational terms are exactly (F(p + h e_a) − F(p − h e_a)) / 2h,
    // F(p') = Σ_j u_j S(x_j; p') h³: the shadow and solid faces are faces
    // of u like any other, and no ghost layer is needed for them.
    use covsim::field::reference::{weight_ext, Sight};
    use covsim::model::sensing::sensing;
    let g = grid();
    let c = clutter(&g);
    let q = start_field(&g, &c);
    let cf = Arc::new(c.clone());
    for view in views().iter().take(6) {
        let s = view.sensor;
        let sight = Sight::new(&g, &c, s.p);
        let objective = |p: [f64; 3]| {
            let moved = Sensor { p, ..s };
            let mut sum = 0.0;
            for k in 0..g.n[2] {
                for j in 0..g.n[1] {
                    for i in 0..g.n[0] {
                        let v = [i as i64, j as i64, k as i64];
                        let u = weight_ext(&g, &q, 0.5, &view.balls, Some(&sight), v);
                        if u > 0.0 {
                            sum += u * sensing(&moved, g.centre(i, j, k));
                        }
                    }
                }
            }
            sum * g.cell_volume()
        };
        let mut f = cluttered_field(&g, &cf, &q, 2);
        let bp = f.local_terms(std::slice::from_ref(view)).unwrap().agents[0];
        let scale = bp.grad_p.iter().map(|x| x.abs()).fold(0.0, f64::max);
        assert!(scale > 0.1, "no gradient to test at {:?}: {bp:?}", s.p);
        for a in 0..3 {
            let (mut pp, mut pm) = (s.p, s.p);
            pp[a] += g.h;
            pm[a] -= g.h;
            let fd = (objective(pp) - objective(pm)) / (2.0 * g.h);
            assert!(
                (bp.grad_p[a] - fd).abs() <= 1e-10 * scale,
                "{:?} axis {a}: by parts {} vs central difference {fd}",
                s.p,
                bp.grad_p[a]
            );
        }
    }
}
