//! Kernel `deposit` (eq. 6) on every backend and under both quadratures:
//! after `local_terms`, whose footprint split the deposit reuses, every voxel
//! gains `dt Σ S` of the agents' sensing functions, whether it was
//! uncovered, covered, inside a neighbour's ball, or next to a face of `D`.

use crate::common;

use covsim::field::{AgentView, Ball, Grid};
use covsim::model::quadrature::Quadrature;
use covsim::model::sensing::{sensing, Sensor};

/// A field with a wholly covered half (`Q = 0.7 ≥ C*`, so whole rows and
/// blocks of the footprint are covered) and a mixed half (covered and
/// uncovered voxels side by side).
fn half_covered(grid: &Grid) -> Vec<f32> {
    let mut q = vec![0.0f32; grid.len()];
    for k in 0..grid.n[2] {
        for j in 0..grid.n[1] {
            for i in 0..grid.n[0] {
                let v = if i < 18 {
                    0.7
                } else if (i + j + k) % 3 == 0 {
                    0.6
                } else {
                    0.1 * ((i + 2 * j + k) % 5) as f32
                };
                q[grid.index(i, j, k)] = v;
            }
        }
    }
    q
}

#[test]
fn the_deposit_adds_dt_s_at_every_voxel_covered_or_not() {
    let grid = Grid {
        min: [0.0; 3],
        h: 1.0,
        n: [44, 40, 32],
    };
    let q0 = half_covered(&grid);
    let dt = 0.1;
    let sensors = [
        // Interior, looking back into the covered half from its edge.
        Sensor {
            p: [19.3, 20.6, 16.2],
            theta: 0.3,
            psi: 2.8,
            range: 8.0,
            half_angle: std::f64::consts::FRAC_PI_2,
        },
        // Near the floor (its footprint crosses z = 0), looking down.
        Sensor {
            p: [26.7, 12.2, 3.4],
            theta: 0.6,
            psi: 2.1,
            range: 8.0,
            half_angle: 1.2,
        },
    ];
    let views: Vec<AgentView> = sensors
        .iter()
        .enumerate()
        .map(|(a, s)| AgentView {
            sensor: *s,
            // The second agent has a neighbour's ball over part of its footprint.
            balls: if a == 1 {
                vec![Ball {
                    centre: [30.0, 10.0, 2.0],
                    radius: 4.5,
                }]
            } else {
                vec![]
            },
        })
        .collect();
    let mut expected = q0.clone();
    let mut sensed = 0usize;
    let mut covered_sensed = 0usize;
    for k in 0..grid.n[2] {
        for j in 0..grid.n[1] {
            for i in 0..grid.n[0] {
                let idx = grid.index(i, j, k);
                let s: f64 = sensors
                    .iter()
                    .map(|s| sensing(s, grid.centre(i, j, k)))
                    .sum();
                if s > 0.0 {
                    sensed += 1;
                    covered_sensed += (q0[idx] >= 0.5) as usize;
                }
                expected[idx] = (q0[idx] as f64 + dt * s) as f32;
            }
        }
    }
    // Most of the first footprint lies deep in the covered half.
    assert!(
        sensed > 1000 && covered_sensed > 800,
        "{sensed} {covered_sensed}"
    );
    for quad in Quadrature::ALL {
        for (name, mut f) in common::all_backends(&grid, 0.5, 4, Some(q0.clone())) {
            f.set_quadrature(quad);
            f.local_terms(&views).unwrap();
            f.deposit(&sensors, dt).unwrap();
            let q1 = f.read_field().unwrap();
            let worst = q1
                .iter()
                .zip(&expected)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            // S in f32 on the covered voxels (and on the GPU): a few ulps.
            assert!(worst < 2e-6, "{name} {quad}: worst |ΔQ − dt S| = {worst}");
        }
    }
}
