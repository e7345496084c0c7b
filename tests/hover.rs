//! The hover identity: with zero gains an agent stays put, and after `T`
//! seconds the field is `Q = T·S(q0, ·)` at every voxel, on every backend.
#![allow(clippy::needless_range_loop)] // index loops over x/y/z read like the math

use crate::common;

use covsim::field::{AgentView, Grid};
use covsim::model::sensing::{sensing, Sensor};

#[test]
fn zero_command_for_t_seconds_gives_t_times_s() {
    let grid = Grid {
        min: [0.0; 3],
        h: 1.0,
        n: [30, 24, 20],
    };
    let sensors = [
        Sensor {
            p: [10.3, 12.1, 9.7],
            theta: 0.4,
            psi: -0.8,
            range: 8.0,
            half_angle: 1.2,
        },
        // Overlapping footprint, another attitude and range, apex on a voxel centre.
        Sensor {
            p: [16.5, 11.5, 11.5],
            theta: -0.2,
            psi: 2.5,
            range: 6.5,
            half_angle: 1.57,
        },
    ];
    let (dt, steps) = (0.1, 50);
    let t = dt * steps as f64;
    for (name, mut f) in common::all_backends(&grid, 0.5, 2, None) {
        let views: Vec<AgentView> = sensors
            .iter()
            .map(|s| AgentView {
                sensor: *s,
                balls: vec![],
            })
            .collect();
        for _ in 0..steps {
            f.local_terms(&views).unwrap();
            f.deposit(&sensors, dt).unwrap();
        }
        let q = f.read_field().unwrap();
        let mut worst: f64 = 0.0;
        let mut nonzero = 0;
        for k in 0..grid.n[2] {
            for j in 0..grid.n[1] {
                for i in 0..grid.n[0] {
                    let x = grid.centre(i, j, k);
                    let want: f64 = sensors.iter().map(|s| t * sensing(s, x)).sum();
                    let got = q[grid.index(i, j, k)] as f64;
                    if want > 0.0 {
                        nonzero += 1;
                    }
                    worst = worst.max((got - want).abs() / (1.0 + want));
                }
            }
        }
        assert!(
            nonzero > 1000,
            "{name}: footprints too small to test ({nonzero} voxels)"
        );
        assert!(
            worst < 2e-5,
            "{name}: Q differs from T·S by {worst:e} (relative)"
        );
    }
}
