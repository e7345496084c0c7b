//! The voxel grid of the domain `D` and its partition into subdomains `D_j`
//! (docs/model.md §8 and §6). Layout is `(nz, ny, nx)` in C order: x varies fastest.

/// A uniform voxel grid: cubes of edge `h`, centres at `min + (i + ½) h`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Lower corner of the domain, m.
    pub min: [f64; 3],
    /// Voxel edge `h`, m.
    pub h: f64,
    /// Voxel counts `(nx, ny, nz)`.
    pub n: [usize; 3],
}

impl Grid {
    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }

    /// Whether the grid has no voxels (never, for a validated scene).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Voxel volume `h³`, m³.
    pub fn cell_volume(&self) -> f64 {
        self.h * self.h * self.h
    }

    /// Domain volume `V_D`, m³.
    pub fn volume(&self) -> f64 {
        self.len() as f64 * self.cell_volume()
    }

    /// Upper corner of the domain, m.
    pub fn max(&self) -> [f64; 3] {
        [
            self.min[0] + self.n[0] as f64 * self.h,
            self.min[1] + self.n[1] as f64 * self.h,
            self.min[2] + self.n[2] as f64 * self.h,
        ]
    }

    /// Linear index of voxel `(i, j, k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.n[1] + j) * self.n[0] + i
    }

    /// Centre of voxel `(i, j, k)`, m.
    #[inline]
    pub fn centre(&self, i: usize, j: usize, k: usize) -> [f64; 3] {
        [
            self.min[0] + (i as f64 + 0.5) * self.h,
            self.min[1] + (j as f64 + 0.5) * self.h,
            self.min[2] + (k as f64 + 0.5) * self.h,
        ]
    }

    /// Inclusive voxel index range along `axis` whose centres lie within
    /// `[lo, hi]` (m); `None` when empty.
    #[inline]
    pub fn span(&self, axis: usize, lo: f64, hi: f64) -> Option<(usize, usize)> {
        let a = ceil_inline((lo - self.min[axis]) / self.h - 0.5).max(0.0);
        let b = floor_inline((hi - self.min[axis]) / self.h - 0.5).min(self.n[axis] as f64 - 1.0);
        if b < a || !a.is_finite() || !b.is_finite() {
            None
        } else {
            Some((a as usize, b as usize))
        }
    }
}

/// `x.floor()` without a libm call or a rounding instruction (plain x86-64
/// has none; footprint traversal calls this for every row), in arithmetic
/// that vectorizes: adding and taking away `±2⁵²` rounds `|x| < 2⁵²` to an
/// integer exactly, one less where that overshoots; larger `|x|` are
/// integers already, and a NaN stays one. Exact (`−0.0` gives `+0.0`).
#[inline(always)]
pub(crate) fn floor_inline(x: f64) -> f64 {
    const TWO52: f64 = 4_503_599_627_370_496.0;
    let m = TWO52.copysign(x);
    let t = (x + m) - m;
    let f = t - if t > x { 1.0 } else { 0.0 };
    if x.abs() < TWO52 {
        f
    } else {
        x
    }
}

/// `x.ceil()` without a libm call; exact.
#[inline(always)]
pub(crate) fn ceil_inline(x: f64) -> f64 {
    -floor_inline(-x)
}

/// The partition of `D` into cubes of side `ℓ` with centroids `W_j` (docs/model.md §6).
/// Subdomain `j = (sz·msy + sy)·msx + sx`.
#[derive(Clone, Debug, PartialEq)]
pub struct Subdomains {
    /// Voxels along one edge of a subdomain (`ℓ / h`).
    pub side: usize,
    /// Subdomain counts `(msx, msy, msz)`.
    pub m: [usize; 3],
}

impl Subdomains {
    /// The partition of `grid` into cubes of `side` voxels (must divide the counts).
    pub fn new(grid: &Grid, side: usize) -> Subdomains {
        Subdomains {
            side,
            m: [grid.n[0] / side, grid.n[1] / side, grid.n[2] / side],
        }
    }

    /// Number of subdomains.
    pub fn len(&self) -> usize {
        self.m[0] * self.m[1] * self.m[2]
    }

    /// Whether there are none (never, for a validated scene).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Subdomain of voxel `(i, j, k)`.
    #[inline]
    pub fn of_voxel(&self, i: usize, j: usize, k: usize) -> usize {
        let (sx, sy, sz) = (i / self.side, j / self.side, k / self.side);
        (sz * self.m[1] + sy) * self.m[0] + sx
    }

    /// Centroid `W_j` of subdomain `j`, m.
    pub fn centroid(&self, grid: &Grid, j: usize) -> [f64; 3] {
        let sx = j % self.m[0];
        let sy = (j / self.m[0]) % self.m[1];
        let sz = j / (self.m[0] * self.m[1]);
        let l = self.side as f64 * grid.h;
        [
            grid.min[0] + (sx as f64 + 0.5) * l,
            grid.min[1] + (sy as f64 + 0.5) * l,
            grid.min[2] + (sz as f64 + 0.5) * l,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inline_rounding_matches_libm() {
        for k in -2000..2000 {
            for x in [
                k as f64 * 0.37,
                k as f64,
                k as f64 + 0.5,
                k as f64 * 1e12,
                k as f64 * 1e13 + 0.5,
                k as f64 * 2.5e12 - 0.5,
                k as f64 * 1e300,
                -0.0,
            ] {
                assert_eq!(floor_inline(x), x.floor(), "floor {x}");
                assert_eq!(ceil_inline(x) + 0.0, x.ceil() + 0.0, "ceil {x}");
            }
        }
        for x in [
            2f64.powi(51) + 0.5,
            -(2f64.powi(51) + 0.5),
            2f64.powi(52) - 0.5,
        ] {
            assert_eq!(floor_inline(x), x.floor(), "floor {x}");
            assert_eq!(ceil_inline(x), x.ceil(), "ceil {x}");
        }
        assert!(floor_inline(f64::NAN).is_nan());
        assert_eq!(ceil_inline(f64::INFINITY), f64::INFINITY);
    }

    #[test]
    fn span_picks_centres_inside() {
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [10, 10, 10],
        };
        assert_eq!(g.span(0, 2.5, 4.5), Some((2, 4)));
        assert_eq!(g.span(0, 2.6, 4.4), Some((3, 3)));
        assert_eq!(g.span(0, -5.0, 0.2), None);
        assert_eq!(g.span(0, -5.0, 100.0), Some((0, 9)));
        let s = Subdomains::new(&g, 5);
        assert_eq!(s.len(), 8);
        assert_eq!(s.of_voxel(7, 2, 9), 5);
        assert_eq!(s.centroid(&g, 5), [7.5, 2.5, 7.5]);
    }
}
