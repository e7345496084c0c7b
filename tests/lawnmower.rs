//! The lawnmower's swath design (docs/model.md §14.1) checked on the field
//! itself: one straight pass at the designed speed, deposited step by step
//! by the CPU backend, leaves `Q ≥ C*` on every voxel of the lane's cell
//! (the designed lane × layer rectangle around the lane), wherever the lane
//! sits in its voxels; and the design is tight: 10 % faster, some voxel of
//! the cell falls short.

use covsim::field::cpu::CpuField;
use covsim::field::{CoverageField, Grid};
use covsim::model::lawnmower::{design, Swath, SwathSensor};
use covsim::model::sensing::Sensor;

const LEN: usize = 70;
const W: usize = 26;

/// One pass along x at `speed` through `(y0, z0)` with the camera along
/// +x, time step `dt`, on a fresh field; the lowest `Q` over the voxels of
/// the cell `|y − y0| ≤ a/2, |z − z0| ≤ b/2` that lie at least `R` past the
/// lane's start (earlier ones are seen only from the start on).
fn lowest_in_cell(s: &SwathSensor, sw: &Swath, speed: f64, y0: f64, z0: f64, dt: f64) -> f64 {
    let g = Grid {
        min: [0.0; 3],
        h: 1.0,
        n: [LEN, W, W],
    };
    let mut f = CpuField::new(g.clone(), s.target, 1, None).unwrap();
    let mut x = 0.0;
    while x <= LEN as f64 {
        let sensor = Sensor {
            p: [x, y0, z0],
            theta: 0.0,
            psi: 0.0,
            range: s.range,
            half_angle: s.half_angle,
        };
        f.deposit(&[sensor], dt).unwrap();
        x += speed * dt;
    }
    let q = f.read_field().unwrap();
    let mut low = f64::INFINITY;
    let mut n = 0;
    for k in 0..W {
        for j in 0..W {
            for i in 0..LEN {
                let c = g.centre(i, j, k);
                if c[0] >= s.range
                    && (c[1] - y0).abs() <= sw.lane_spacing / 2.0
                    && (c[2] - z0).abs() <= sw.layer_spacing / 2.0
                {
                    low = low.min(q[g.index(i, j, k)] as f64);
                    n += 1;
                }
            }
        }
    }
    assert!(n > 1000, "the cell holds {n} voxels");
    low
}

#[test]
fn one_pass_at_the_designed_speed_reaches_the_target_on_the_whole_swath() {
    let s = SwathSensor {
        range: 10.0,
        half_angle: 90f64.to_radians(),
        target: 0.5,
        max_speed: 10.0,
        dt: 0.1,
    };
    let sw = design(&s, None, None, None);
    eprintln!("design: {sw:?}");
    assert!(sw.lane_spacing > 8.0 && sw.speed > 3.0, "{sw:?}");
    let mid = W as f64 / 2.0;
    // The lane on a voxel face, through voxel centres, in between, and where
    // a voxel centre sits on the cell's corner (the design's worst point).
    let cy = 18.5 - sw.lane_spacing / 2.0 + 1e-6;
    let cz = 18.5 - sw.layer_spacing / 2.0 + 1e-6;
    for (y0, z0) in [
        (mid, mid),
        (mid + 0.5, mid + 0.5),
        (mid + 0.27, mid - 0.41),
        (cy, cz),
    ] {
        for dt in [0.1, 0.05] {
            let s = SwathSensor { dt, ..s };
            let sw = design(&s, None, None, None);
            let low = lowest_in_cell(&s, &sw, sw.speed, y0, z0, dt);
            assert!(
                low >= s.target,
                "lane at ({y0}, {z0}), dt {dt}: lowest Q of the cell {low} < C* {}",
                s.target
            );
        }
    }
    // Tight: 10 % faster leaves some voxel of the cell short.
    let low = lowest_in_cell(&s, &sw, 1.1 * sw.speed, cy, cz, 0.1);
    assert!(low < s.target, "10 % faster still covers the cell ({low})");
}

#[test]
fn a_narrower_camera_and_a_given_speed_are_designed_the_same_way() {
    // α = 60°, R = 8: the swath narrows; a speed set by the scene widens
    // or narrows the cell to what it affords.
    let s = SwathSensor {
        range: 8.0,
        half_angle: 60f64.to_radians(),
        target: 0.5,
        max_speed: 10.0,
        dt: 0.1,
    };
    for speed in [None, Some(1.0)] {
        let sw = design(&s, None, None, speed);
        let low = lowest_in_cell(&s, &sw, sw.speed, 13.2, 12.7, 0.1);
        assert!(low >= s.target, "{speed:?}: {sw:?} leaves {low}");
    }
}
