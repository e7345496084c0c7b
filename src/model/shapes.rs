//! Solid shapes of `[[obstacles]]` and their voxelization (docs/model.md §11):
//! a voxel is solid when its centre lies inside or on a shape.
//!
//! The analytic shapes are closed sets: a centre exactly on a box face, a
//! sphere or a cylinder's wall is inside. Meshes are voxelized by
//! [`super::mesh`]; occupancy files are solid voxels already.

use super::grid::Grid;
use super::voxel_mask::VoxelMask;

/// An analytic solid, in metres.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// The axis-aligned box `min ≤ x ≤ max`.
    Box {
        /// Lower corner.
        min: [f64; 3],
        /// Upper corner.
        max: [f64; 3],
    },
    /// The closed ball `‖x − centre‖ ≤ radius`.
    Sphere {
        /// Centre.
        centre: [f64; 3],
        /// Radius.
        radius: f64,
    },
    /// The vertical cylinder over the disc of `radius` about `base`, from
    /// `base[2]` up to `base[2] + height`.
    Cylinder {
        /// Centre of the bottom disc.
        base: [f64; 3],
        /// Radius.
        radius: f64,
        /// Height (along +z).
        height: f64,
    },
}

impl Shape {
    /// The shape's axis-aligned bounding box `(min, max)`.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        match *self {
            Shape::Box { min, max } => (min, max),
            Shape::Sphere { centre: c, radius } => (
                [c[0] - radius, c[1] - radius, c[2] - radius],
                [c[0] + radius, c[1] + radius, c[2] + radius],
            ),
            Shape::Cylinder {
                base: b,
                radius,
                height,
            } => (
                [b[0] - radius, b[1] - radius, b[2]],
                [b[0] + radius, b[1] + radius, b[2] + height],
            ),
        }
    }

    /// Whether the point `x` lies inside or on the shape.
    #[inline]
    pub fn contains(&self, x: [f64; 3]) -> bool {
        match *self {
            Shape::Box { min, max } => (0..3).all(|a| min[a] <= x[a] && x[a] <= max[a]),
            Shape::Sphere { centre: c, radius } => {
                let d = [x[0] - c[0], x[1] - c[1], x[2] - c[2]];
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= radius * radius
            }
            Shape::Cylinder {
                base: b,
                radius,
                height,
            } => {
                let (dx, dy) = (x[0] - b[0], x[1] - b[1]);
                dx * dx + dy * dy <= radius * radius && b[2] <= x[2] && x[2] <= b[2] + height
            }
        }
    }

    /// Set in `solid` every voxel of `grid` whose centre lies inside or on
    /// the shape; returns how many voxels the shape holds (set before or not).
    pub fn voxelize(&self, grid: &Grid, solid: &mut VoxelMask) -> usize {
        let (lo, hi) = self.bounds();
        let Some(range) = span3(grid, lo, hi) else {
            return 0;
        };
        let mut count = 0;
        for k in range[2].0..=range[2].1 {
            for j in range[1].0..=range[1].1 {
                for i in range[0].0..=range[0].1 {
                    if self.contains(grid.centre(i, j, k)) {
                        solid.set(grid.index(i, j, k), true);
                        count += 1;
                    }
                }
            }
        }
        count
    }
}

/// Whether the box `[lo, hi]` meets the closed domain of `grid` at all.
pub fn box_meets_domain(grid: &Grid, lo: [f64; 3], hi: [f64; 3]) -> bool {
    let top = grid.max();
    (0..3).all(|a| lo[a] <= top[a] && hi[a] >= grid.min[a])
}

/// Whether the box `[lo, hi]` lies inside the closed domain of `grid`.
pub fn box_inside_domain(grid: &Grid, lo: [f64; 3], hi: [f64; 3]) -> bool {
    let top = grid.max();
    (0..3).all(|a| lo[a] >= grid.min[a] && hi[a] <= top[a])
}

/// The voxel index ranges (inclusive, per axis) whose centres lie in
/// `[lo, hi]`; `None` when empty.
pub fn span3(grid: &Grid, lo: [f64; 3], hi: [f64; 3]) -> Option<[(usize, usize); 3]> {
    Some([
        grid.span(0, lo[0], hi[0])?,
        grid.span(1, lo[1], hi[1])?,
        grid.span(2, lo[2], hi[2])?,
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [20, 20, 10],
        }
    }

    #[test]
    fn centres_on_the_surface_are_inside() {
        let g = grid();
        let mut m = VoxelMask::empty(g.n);
        // x in [2.5, 4.5] holds the centres 2.5, 3.5, 4.5: three voxels.
        let b = Shape::Box {
            min: [2.5, 0.5, 0.5],
            max: [4.5, 0.5, 0.5],
        };
        assert_eq!(b.voxelize(&g, &mut m), 3);
        assert!(m.get3(2, 0, 0) && m.get3(4, 0, 0) && !m.get3(5, 0, 0));
        // A sphere of radius 1 about a centre: the centre and its 6 face
        // neighbours (distance exactly 1), not the 12 edge neighbours (√2).
        let mut m = VoxelMask::empty(g.n);
        let s = Shape::Sphere {
            centre: [10.5, 10.5, 5.5],
            radius: 1.0,
        };
        assert_eq!(s.voxelize(&g, &mut m), 7);
        // A cylinder of radius 1.5, height 2 from z = 0.5: the 3 × 3 square
        // but its corners (√2·1 = 1.41 ≤ 1.5: corners in too) at z = 0.5, 1.5, 2.5.
        let mut m = VoxelMask::empty(g.n);
        let c = Shape::Cylinder {
            base: [5.5, 5.5, 0.5],
            radius: 1.5,
            height: 2.0,
        };
        assert_eq!(c.voxelize(&g, &mut m), 27);
        let c = Shape::Cylinder {
            base: [5.5, 5.5, 0.5],
            radius: 1.4,
            height: 2.0,
        };
        let mut m = VoxelMask::empty(g.n);
        assert_eq!(c.voxelize(&g, &mut m), 15, "corners at 1.414 > 1.4 are out");
    }

    #[test]
    fn a_ball_holds_its_volume_and_clips_to_the_domain() {
        let g = Grid {
            min: [0.0; 3],
            h: 0.5,
            n: [40, 40, 40],
        };
        let mut m = VoxelMask::empty(g.n);
        let r = 6.0;
        let s = Shape::Sphere {
            centre: [10.0, 10.0, 10.0],
            radius: r,
        };
        let n = s.voxelize(&g, &mut m);
        let vol = n as f64 * g.cell_volume();
        let exact = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        assert!((vol / exact - 1.0).abs() < 0.02, "{vol} vs {exact}");
        // Half outside the domain: half the voxels.
        let mut m = VoxelMask::empty(g.n);
        let s = Shape::Sphere {
            centre: [0.0, 10.0, 10.0],
            radius: r,
        };
        let half = s.voxelize(&g, &mut m);
        assert!((half as f64 / n as f64 - 0.5).abs() < 0.03, "{half} of {n}");
        assert!(box_meets_domain(&g, s.bounds().0, s.bounds().1));
        assert!(!box_inside_domain(&g, s.bounds().0, s.bounds().1));
        assert!(!box_meets_domain(&g, [-9.0, 0.0, 0.0], [-0.1, 1.0, 1.0]));
    }
}
