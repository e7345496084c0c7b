//! The voxel boxes a kernel walks for an agent: the box of its sensing
//! ball, the box of its footprint (the ball cut to the cone), and both with
//! the ghost layer the by-parts quadrature visits. They bound the work of
//! `deposit`, `local_terms` and `orientation_scores` (shaders/common.wgsl's
//! `box_walk`); every voxel outside them has `S = 0`.

use crate::field::Grid;
use crate::model::sensing::{camera_axis, Sensor};

/// The voxel box `[b0, b0 + bn)` of the centres within `radius` of `c` along
/// each axis (the outer spans of the CPU's ball traversal); empty when `bn` has a 0.
pub fn ball_box(grid: &Grid, c: [f64; 3], radius: f64) -> ([u32; 3], [u32; 3]) {
    let mut b0 = [0u32; 3];
    let mut bn = [0u32; 3];
    for a in 0..3 {
        match grid.span(a, c[a] - radius, c[a] + radius) {
            Some((lo, hi)) => {
                b0[a] = lo as u32;
                bn[a] = (hi - lo + 1) as u32;
            }
            None => return ([0; 3], [0; 3]),
        }
    }
    (b0, bn)
}

/// The voxel box of the centres where the footprint of `s` (its ball cut
/// to its cone, eq. 3: `S > 0` only there and at the apex) may lie: per axis
/// `a`, the extremes of `u_a` over the unit directions `u` of the cone
/// (`1` where the axis `e_a` lies in the cone, else `cos(φ_a − α)` with `φ_a`
/// the angle between `e_a` and the camera axis), times `R`, with the apex,
/// padded by one voxel and cut to the [`ball_box`]. For a half-angle of 90°
/// and a level camera along `x` it is half the ball's box.
pub fn footprint_box(grid: &Grid, s: &Sensor) -> ([u32; 3], [u32; 3]) {
    reach_box(grid, s, &footprint_reach(grid.h, s))
}

/// Per axis, how far below and above the apex of `s` its footprint may
/// reach, padded by `h` and cut to `R`, m: the part of [`footprint_box`]
/// that depends on the pose only (the same on a grid and on the grid with
/// its ghost layer, whose voxels are as large).
pub fn footprint_reach(h: f64, s: &Sensor) -> [(f64, f64); 3] {
    let d = camera_axis(s.theta, s.psi);
    let alpha = s.half_angle;
    let reach = |cos_phi: f64| -> f64 {
        let phi = cos_phi.clamp(-1.0, 1.0).acos();
        if phi <= alpha {
            1.0
        } else {
            (phi - alpha).cos()
        }
    };
    std::array::from_fn(|a| {
        let hi = s.range * reach(d[a]).max(0.0) + h;
        let lo = s.range * reach(-d[a]).max(0.0) + h;
        (lo.min(s.range), hi.min(s.range))
    })
}

/// The voxel box of the centres within `reach` ([`footprint_reach`]) of the
/// apex of `s` along each axis; empty when `bn` has a 0.
pub(super) fn reach_box(grid: &Grid, s: &Sensor, reach: &[(f64, f64); 3]) -> ([u32; 3], [u32; 3]) {
    let mut b0 = [0u32; 3];
    let mut bn = [0u32; 3];
    for a in 0..3 {
        let (lo, hi) = reach[a];
        match grid.span(a, s.p[a] - lo, s.p[a] + hi) {
            Some((i0, i1)) => {
                b0[a] = i0 as u32;
                bn[a] = (i1 - i0 + 1) as u32;
            }
            None => return ([0; 3], [0; 3]),
        }
    }
    (b0, bn)
}

/// The voxel box of [`ball_box`] on `grid` with its ghost layer (the voxels
/// at coordinate −1 and `n` along an axis, which the by-parts quadrature
/// visits), in coordinates shifted by one: box voxel `u` is voxel `u − 1` of
/// `grid` (every coordinate of the box is then `≥ 0`). Empty when `bn` has a 0.
pub fn ghost_box(grid: &Grid, c: [f64; 3], radius: f64) -> ([u32; 3], [u32; 3]) {
    ball_box(&with_ghost_layer(grid), c, radius)
}

/// `grid` with one more voxel on each side along every axis.
pub(super) fn with_ghost_layer(grid: &Grid) -> Grid {
    Grid {
        min: std::array::from_fn(|a| grid.min[a] - grid.h),
        h: grid.h,
        n: std::array::from_fn(|a| grid.n[a] + 2),
    }
}

/// The [`footprint_box`] of `s` on `grid` with its ghost layer, shifted by
/// one as [`ghost_box`].
pub fn ghost_footprint_box(grid: &Grid, s: &Sensor) -> ([u32; 3], [u32; 3]) {
    footprint_box(&with_ghost_layer(grid), s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every voxel centre where `S > 0` (the f64 model, eq. 3) lies in the
    /// footprint box, which lies in the ball's box; a level camera along
    /// `x` with a half-angle of 90° keeps about half the ball's box.
    #[test]
    fn the_footprint_box_holds_every_voxel_the_sensor_reaches() {
        use crate::model::sensing::sensing;
        // Voxels fine against the ranges, so that the one-voxel pad is a
        // small part of the reach.
        let grid = Grid {
            min: [0.0; 3],
            h: 0.2,
            n: [60, 50, 40],
        };
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = |lo: f64, hi: f64| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            lo + (hi - lo) * ((state >> 11) as f64 / (1u64 << 53) as f64)
        };
        let (mut kept, mut all) = (0u64, 0u64);
        for _ in 0..300 {
            let s = Sensor {
                p: [uniform(-1.0, 13.0), uniform(-1.0, 11.0), uniform(-1.0, 9.0)],
                theta: uniform(-1.5, 1.5),
                psi: uniform(-3.2, 3.2),
                range: uniform(0.7, 4.0),
                half_angle: uniform(0.2, 2.0),
            };
            let (f0, fnn) = footprint_box(&grid, &s);
            let (b0, bn) = ball_box(&grid, s.p, s.range);
            kept += fnn.iter().map(|&n| n as u64).product::<u64>();
            all += bn.iter().map(|&n| n as u64).product::<u64>();
            let inside = |o: [u32; 3], n: [u32; 3], v: [usize; 3]| {
                (0..3).all(|a| v[a] as u32 >= o[a] && (v[a] as u32) < o[a] + n[a])
            };
            if !fnn.contains(&0) {
                for a in 0..3 {
                    assert!(f0[a] >= b0[a] && f0[a] + fnn[a] <= b0[a] + bn[a], "{s:?}");
                }
            }
            let span = |a: usize| b0[a] as usize..(b0[a] + bn[a]) as usize;
            for k in span(2) {
                for j in span(1) {
                    for i in span(0) {
                        if sensing(&s, grid.centre(i, j, k)) > 0.0 {
                            assert!(
                                inside(f0, fnn, [i, j, k]),
                                "voxel {:?} reached by {s:?} lies outside {f0:?} + {fnn:?}",
                                [i, j, k]
                            );
                        }
                    }
                }
            }
        }
        // Narrow and wide cones together: well under the ball's boxes.
        assert!(kept * 10 < all * 8, "{kept} of {all} voxels kept");
        let level = Sensor {
            p: [6.0, 5.0, 4.0],
            theta: 0.0,
            psi: 0.0,
            range: 3.0,
            half_angle: std::f64::consts::FRAC_PI_2,
        };
        let (_, fnn) = footprint_box(&grid, &level);
        let (_, bn) = ball_box(&grid, level.p, level.range);
        assert_eq!((fnn[1], fnn[2]), (bn[1], bn[2]));
        assert!(fnn[0] <= bn[0] / 2 + 3, "{fnn:?} of {bn:?}");
    }

    #[test]
    fn ghost_box_adds_the_ghost_layer() {
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [10, 10, 10],
        };
        // Inside D: the same box, shifted by one.
        let c = [5.2, 4.9, 5.5];
        let (b0, bn) = ball_box(&g, c, 2.0);
        assert_eq!(ghost_box(&g, c, 2.0), (b0.map(|x| x + 1), bn));
        // Across the face x = 0 (and y = 10): one more voxel on that side.
        let c = [0.7, 9.6, 5.0];
        let (b0, bn) = ball_box(&g, c, 2.0);
        let (e0, en) = ghost_box(&g, c, 2.0);
        assert_eq!((b0[0], e0[0], en[0]), (0, 0, bn[0] + 1));
        assert_eq!((e0[1], en[1]), (b0[1] + 1, bn[1] + 1));
        assert_eq!((e0[2], en[2]), (b0[2] + 1, bn[2]));
        // Apex just outside D: no voxel of D in range, one ghost voxel.
        let c = [-0.6, 5.5, 5.5];
        assert!(ball_box(&g, c, 0.8).1.contains(&0));
        assert_eq!(ghost_box(&g, c, 0.8), ([0, 6, 6], [1, 1, 1]));
    }
}
