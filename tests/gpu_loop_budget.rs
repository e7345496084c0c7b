//! Kernels whose invocations loop over many voxels still sum all of them.
//!
//! lavapipe (gallivm) ends every loop of an invocation once their iterations
//! together reach 65,535, silently. A CPU adapter gets few workgroups per item
//! and sums small subdomains in one invocation each (`WorkgroupSpread`), so an
//! invocation can walk tens of thousands of voxels; `wg_for` and `serial_fits`
//! keep each invocation within `LOOP_BUDGET`. Each case here would exceed the
//! limit without them (a 40³ subdomain in one invocation; a 2.5-million-voxel
//! box over 4 workgroups per agent or 1 per candidate, with 24 balls tested
//! at every voxel of the sensing sector) and is checked against the CPU twin
//! under both spreads.
//!
//! Without an adapter the tests print why they skip; with
//! `COVSIM_REQUIRE_GPU=1` they fail.

use covsim::field::cpu::CpuField;
use covsim::field::gpu::{test_adapter_or_skip, GpuField, GpuOptions, WorkgroupSpread};
use covsim::field::{AgentView, Ball, CoverageField, Grid};
use covsim::model::quadrature::Quadrature;
use covsim::model::sensing::Sensor;

const SPREADS: [(&str, WorkgroupSpread); 2] = [
    ("hardware spread", WorkgroupSpread::HARDWARE),
    ("CPU-adapter spread", WorkgroupSpread::CPU_ADAPTER),
];

fn gpu(g: &Grid, side: usize, q: &[f32], spread: WorkgroupSpread) -> Option<GpuField> {
    let sel = test_adapter_or_skip()?;
    let opts = GpuOptions {
        spread: Some(spread),
        ..GpuOptions::default()
    };
    Some(GpuField::with_options(g.clone(), 0.5, side, Some(q.to_vec()), &sel, &opts).unwrap())
}

/// Q in [0, 0.4): every voxel under C* = 0.5, varied so that sums are not
/// multiples of one value.
fn field(g: &Grid) -> Vec<f32> {
    (0..g.len())
        .map(|i| 0.4 * ((i * 7919 % 1000) as f32 / 1000.0))
        .collect()
}

#[test]
fn subdomains_of_40_cubed_voxels_are_summed_whole() {
    // One invocation summing 64,000 voxels would stop short of them.
    let g = Grid {
        min: [0.0; 3],
        h: 1.0,
        n: [80, 80, 80],
    };
    let q = field(&g);
    let mut cpu = CpuField::new(g.clone(), 0.5, 40, Some(q.clone())).unwrap();
    let e_cpu = cpu.recompute_error().unwrap();
    // Balls off the grid: tested at every voxel, covering none.
    let balls: Vec<Ball> = (0..3)
        .map(|k| Ball {
            centre: [-50.0 - 10.0 * k as f64, 40.0, 40.0],
            radius: 5.0,
        })
        .collect();
    let s_cpu = cpu.subdomain_sums(&balls).unwrap();
    for (what, spread) in SPREADS {
        let Some(mut f) = gpu(&g, 40, &q, spread) else {
            return;
        };
        let e = f.recompute_error().unwrap();
        assert!(
            (e - e_cpu).abs() <= 1e-6 * e_cpu,
            "{what}: E gpu {e} cpu {e_cpu}"
        );
        let s = f.subdomain_sums(&balls).unwrap();
        for (j, (a, b)) in s.iter().zip(&s_cpu).enumerate() {
            assert!(
                (a.covered - b.covered).abs() <= 2e-6 * b.covered && a.full == b.full,
                "{what}: subdomain {j}: gpu {a:?} cpu {b:?}"
            );
        }
    }
}

#[test]
fn a_box_of_two_million_voxels_is_summed_whole() {
    let g = Grid {
        min: [0.0; 3],
        h: 1.0,
        n: [136, 136, 136],
    };
    let q = field(&g);
    let sensor = Sensor {
        p: [68.3, 67.6, 68.1],
        theta: 0.2,
        psi: 0.7,
        range: 67.0,
        half_angle: 90f64.to_radians(),
    };
    // Balls far off the grid: every voxel in the sensing sector tests all of
    // them, by parts at 7 voxels (about 26 % of the box is in the sector).
    let balls: Vec<Ball> = (0..24)
        .map(|k| Ball {
            centre: [-300.0 - 20.0 * k as f64, 0.0, 0.0],
            radius: 3.0,
        })
        .collect();
    let views = [AgentView {
        sensor,
        balls: balls.clone(),
    }];
    let cands: Vec<(f64, f64)> = (0..8)
        .map(|k| (0.1 * k as f64 - 0.3, 0.8 * k as f64 - 3.0))
        .collect();
    let mut cpu = CpuField::new(g.clone(), 0.5, 8, Some(q.clone())).unwrap();
    cpu.set_quadrature(Quadrature::ByParts);
    let t_cpu = cpu.local_terms(&views).unwrap().agents[0];
    let o_cpu = cpu.orientation_scores(&sensor, &balls, &cands).unwrap();
    let top = o_cpu.iter().cloned().fold(0.0, f64::max);
    for (what, spread) in SPREADS {
        let Some(mut f) = gpu(&g, 8, &q, spread) else {
            return;
        };
        f.set_quadrature(Quadrature::ByParts);
        let t = f.local_terms(&views).unwrap().agents[0];
        for (name, a, b) in [("a0", t.a0, t_cpu.a0), ("h1_s", t.h1_s, t_cpu.h1_s)] {
            assert!(
                (a - b).abs() <= 1e-5 * b.abs(),
                "{what}: {name} gpu {a} cpu {b}"
            );
        }
        let o = f.orientation_scores(&sensor, &balls, &cands).unwrap();
        for (k, (a, b)) in o.iter().zip(&o_cpu).enumerate() {
            assert!(
                (a - b).abs() <= 1e-5 * top,
                "{what}: candidate {k}: gpu {a} cpu {b}"
            );
        }
    }
}
