//! Occlusion in the GPU batch (issue 27 item 7, `field::gpu::batch`): the
//! members of one batch may have different clutters or none, given before
//! they are served (`GpuField::set_clutter_now`) or after, as a simulation
//! gives it (`CoverageField::set_clutter` on the batched field: the member
//! moves into a group of its clutter). Each member answers every query,
//! local terms under both quadratures, `E`, subdomain sums, orientation
//! scores, and ends with the field it ends with alone, bit for bit.
//!
//! Without an adapter the test prints why it skips; with
//! `COVSIM_REQUIRE_GPU=1` it fails.

use std::f64::consts::FRAC_PI_2;
use std::sync::Arc;

use covsim::field::gpu::batch::{drive_collect, serve_cohorts};
use covsim::field::gpu::{test_adapter_or_skip, AdapterSelector, GpuContext, GpuField, GpuOptions};
use covsim::field::{AgentView, Ball, CoverageField, Grid};
use covsim::model::clutter::Clutter;
use covsim::model::quadrature::Quadrature;
use covsim::model::sensing::Sensor;
use covsim::model::voxel_mask::VoxelMask;

fn grid() -> Grid {
    Grid {
        min: [0.0, 0.0, 0.0],
        h: 1.0,
        n: [24, 20, 16],
    }
}

/// A wall with a door (`door`: its position along y) and a pillar.
fn clutter(door: usize) -> Arc<Clutter> {
    let g = grid();
    let solid = VoxelMask::from_fn(g.n, |i, j, k| {
        i == 12 && !(door..door + 4).contains(&j) && k < 12
            || (4..6).contains(&i) && (14..16).contains(&j)
    });
    let mut active = solid.complement();
    active.and_not(&VoxelMask::from_fn(g.n, |_, _, k| k >= 14));
    Arc::new(Clutter::new(solid, active).unwrap())
}

/// One member: its clutter, whether it is given after serving, its
/// quadrature, and where its agents start.
#[derive(Clone)]
struct Spec {
    clutter: Option<Arc<Clutter>>,
    late: bool,
    quadrature: Quadrature,
    shift: f64,
}

/// Steps of terms, deposits and, now and then, sums and scores; every
/// answer's bits and the final field's.
fn script(spec: Spec, f: &mut dyn CoverageField) -> Vec<u64> {
    if spec.late {
        f.set_clutter(spec.clutter.clone()).unwrap();
        // Again: the same clutter changes nothing.
        f.set_clutter(spec.clutter.clone()).unwrap();
    }
    f.set_quadrature(spec.quadrature);
    let mut out = Vec::new();
    let mut views: Vec<AgentView> = (0..3)
        .map(|a| AgentView {
            sensor: Sensor {
                p: [3.0 + 7.0 * a as f64, 4.0 + spec.shift + 5.0 * a as f64, 6.0],
                theta: 0.2 - 0.15 * a as f64,
                psi: 0.4 * a as f64,
                range: 7.0,
                half_angle: [FRAC_PI_2, 1.2, 2.0][a],
            },
            balls: if a == 1 {
                vec![Ball {
                    centre: [12.0, 9.0, 6.0],
                    radius: 3.0,
                }]
            } else {
                vec![]
            },
        })
        .collect();
    let cands: Vec<(f64, f64)> = (0..24)
        .map(|c| (0.1 * (c % 6) as f64 - 0.3, 0.5 * c as f64))
        .collect();
    for step in 0..30 {
        let t = f.local_terms(&views).unwrap();
        out.extend(t.agents.iter().flat_map(|a| a.to_array().map(f64::to_bits)));
        out.push(t.error.to_bits());
        if step % 7 == 3 {
            for s in f.subdomain_sums(&views[1].balls).unwrap() {
                out.push(s.covered.to_bits());
                out.push(s.full as u64);
            }
            let v = &views[step % 3];
            let scores = f.orientation_scores(&v.sensor, &v.balls, &cands).unwrap();
            out.extend(scores.iter().map(|x| x.to_bits()));
        }
        let sensors: Vec<Sensor> = views.iter().map(|v| v.sensor).collect();
        f.deposit(&sensors, 0.3).unwrap();
        for (a, v) in views.iter_mut().enumerate() {
            v.sensor.p[0] = (v.sensor.p[0] + 0.45 + 0.1 * a as f64).rem_euclid(24.0);
            v.sensor.p[1] = (v.sensor.p[1] + 0.3).rem_euclid(20.0);
            v.sensor.psi += 0.11;
        }
    }
    out.push(f.recompute_error().unwrap().to_bits());
    out.extend(f.read_field().unwrap().iter().map(|x| x.to_bits() as u64));
    out
}

fn field_on(ctx: &Arc<GpuContext>, spec: &Spec) -> GpuField {
    let g = grid();
    let q: Vec<f32> = (0..g.len()).map(|i| (i % 7) as f32 * 0.05).collect();
    let mut f = GpuField::on(ctx.clone(), g, 0.5, 4, Some(q), &GpuOptions::default()).unwrap();
    if !spec.late {
        f.set_clutter_now(spec.clutter.clone()).unwrap();
    }
    f
}

fn solo(spec: &Spec, sel: &AdapterSelector) -> Vec<u64> {
    let ctx = GpuContext::new(sel).unwrap();
    let mut f = field_on(&ctx, spec);
    script(spec.clone(), &mut f)
}

#[test]
fn members_with_different_clutters_equal_their_solo_runs() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let (a, b) = (clutter(3), clutter(11));
    let spec = |clutter: &Option<Arc<Clutter>>, late, quadrature, shift| Spec {
        clutter: clutter.clone(),
        late,
        quadrature,
        shift,
    };
    let (a, b, none) = (Some(a), Some(b), None);
    let specs = vec![
        spec(&a, false, Quadrature::ByParts, 0.0),
        spec(&a, true, Quadrature::ByParts, 1.5),
        spec(&b, false, Quadrature::ByParts, 0.5),
        spec(&none, false, Quadrature::ByParts, 0.0),
        spec(&a, true, Quadrature::Midpoint, 2.5),
        spec(&b, true, Quadrature::ByParts, 3.0),
        // The same masks in another Arc: the same group as member 0.
        spec(&Some(clutter(3)), false, Quadrature::ByParts, 1.0),
    ];
    let alone: Vec<Vec<u64>> = specs.iter().map(|s| solo(s, &sel)).collect();
    // The clutter makes a difference: member 0 with and without it.
    let open = solo(&spec(&none, false, Quadrature::ByParts, 0.0), &sel);
    assert_ne!(alone[0], open, "the clutter changed nothing");
    assert_ne!(alone[0], alone[2], "the two clutters gave the same");
    for cohorts in [1, 2] {
        let ctx = GpuContext::new(&sel).unwrap();
        let fields: Vec<GpuField> = specs.iter().map(|s| field_on(&ctx, s)).collect();
        let (proxies, server) = serve_cohorts(ctx.clone(), fields, cohorts).unwrap();
        let together = drive_collect(proxies, specs.clone(), 2, script).expect("every member ran");
        let stats = server.join().unwrap();
        for (k, (x, y)) in alone.iter().zip(&together).enumerate() {
            assert!(
                x == y,
                "member {k} in {cohorts} cohort(s) differs from its solo run"
            );
        }
        eprintln!(
            "{cohorts} cohort(s): {} rounds, {:.2} queries each",
            stats.rounds,
            stats.mean_batch()
        );
        assert!(stats.mean_batch() > 2.0, "{:.2}", stats.mean_batch());
    }
}
