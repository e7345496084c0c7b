//! Triangle meshes as solids (docs/model.md §11): a voxel is solid when its
//! centre lies inside a closed mesh or within `h/2` of the mesh's surface.
//!
//! - **Closed or open.** A mesh is closed when, with vertices welded by
//!   exact position, every edge is shared by exactly two triangles. Only a
//!   closed mesh has an inside; an open one (a terrain sheet, a hull
//!   without a deck) is solid only in its surface shell, the voxels within
//!   `h/2` of a triangle.
//! - **Inside** is decided per row of voxel centres along `x` by ray parity:
//!   the line through the row's `(y, z)` crosses the surface at sorted `x`
//!   values, and a centre between the `2m`-th and `2m+1`-th crossing is
//!   inside. A line through a vertex or an edge of the projection would
//!   count a crossing twice or not at all, so each row casts three lines,
//!   each jittered off the row by a different irrational fraction of `h`
//!   (about `10⁻⁴ h`), and a centre is inside when at least two of them say
//!   so. A mesh whose vertices are at round coordinates cannot put one of
//!   those lines through an edge; one line at most can be unlucky.
//! - **Shell.** Every voxel centre within `h/2` of a triangle (closest
//!   point on the triangle, Ericson's *Real-Time Collision Detection* §5.1.5).

use super::grid::Grid;
use super::voxel_mask::VoxelMask;

/// A triangle mesh: vertex positions (m) and triangles as vertex indices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions, m.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles, three indices into `vertices` each.
    pub triangles: Vec<[u32; 3]>,
}

/// What voxelizing a mesh found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MeshVoxels {
    /// Whether the mesh is closed (see the module docs).
    pub closed: bool,
    /// Voxels within `h/2` of the surface.
    pub shell: usize,
    /// Voxels inside the closed mesh and not in the shell (0 when open).
    pub interior: usize,
}

impl TriMesh {
    /// The mesh scaled by `scale` about the origin, then moved by `offset`.
    pub fn transformed(&self, scale: f64, offset: [f64; 3]) -> TriMesh {
        TriMesh {
            vertices: self
                .vertices
                .iter()
                .map(|v| {
                    [
                        v[0] * scale + offset[0],
                        v[1] * scale + offset[1],
                        v[2] * scale + offset[2],
                    ]
                })
                .collect(),
            triangles: self.triangles.clone(),
        }
    }

    /// The bounding box of the vertices that triangles use, `(min, max)`;
    /// `None` without triangles.
    pub fn bounds(&self) -> Option<([f64; 3], [f64; 3])> {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for t in &self.triangles {
            for &v in t {
                let p = self.vertices[v as usize];
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
        }
        (!self.triangles.is_empty()).then_some((lo, hi))
    }

    /// Whether every edge, with vertices welded by exact position, is shared
    /// by exactly two triangles. Degenerate triangles (two equal corners)
    /// are left out.
    pub fn is_closed(&self) -> bool {
        use std::collections::HashMap;
        let mut id: HashMap<[u64; 3], u32> = HashMap::new();
        let weld: Vec<u32> = self
            .vertices
            .iter()
            .map(|v| {
                let key = [v[0].to_bits(), v[1].to_bits(), v[2].to_bits()];
                let n = id.len() as u32;
                *id.entry(key).or_insert(n)
            })
            .collect();
        let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &self.triangles {
            let w = t.map(|v| weld[v as usize]);
            if w[0] == w[1] || w[1] == w[2] || w[0] == w[2] {
                continue;
            }
            for (a, b) in [(w[0], w[1]), (w[1], w[2]), (w[2], w[0])] {
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        !edges.is_empty() && edges.values().all(|&c| c == 2)
    }

    fn corners(&self, t: &[u32; 3]) -> [[f64; 3]; 3] {
        t.map(|v| self.vertices[v as usize])
    }

    /// Set in `solid` the voxels of `grid` whose centres lie inside the
    /// mesh (if closed) or within `h/2` of its surface.
    pub fn voxelize(&self, grid: &Grid, solid: &mut VoxelMask) -> MeshVoxels {
        let closed = self.is_closed();
        let mut mine = VoxelMask::empty(grid.n);
        let shell = self.voxelize_shell(grid, &mut mine);
        let mut interior = 0;
        if closed {
            let mut inside = VoxelMask::empty(grid.n);
            self.voxelize_inside(grid, &mut inside);
            inside.and_not(&mine);
            interior = inside.count();
            mine.or_with(&inside);
        }
        solid.or_with(&mine);
        MeshVoxels {
            closed,
            shell,
            interior,
        }
    }

    /// The shell: voxel centres within `h/2` of a triangle. Returns their count.
    fn voxelize_shell(&self, grid: &Grid, out: &mut VoxelMask) -> usize {
        let eps = grid.h / 2.0;
        for t in &self.triangles {
            let c = self.corners(t);
            let mut lo = [0.0; 3];
            let mut hi = [0.0; 3];
            for a in 0..3 {
                lo[a] = c[0][a].min(c[1][a]).min(c[2][a]) - eps;
                hi[a] = c[0][a].max(c[1][a]).max(c[2][a]) + eps;
            }
            let Some(r) = super::shapes::span3(grid, lo, hi) else {
                continue;
            };
            for k in r[2].0..=r[2].1 {
                for j in r[1].0..=r[1].1 {
                    for i in r[0].0..=r[0].1 {
                        let p = grid.centre(i, j, k);
                        let q = closest_point_on_triangle(p, c[0], c[1], c[2]);
                        let d2 = (0..3).map(|a| (p[a] - q[a]).powi(2)).sum::<f64>();
                        if d2 <= eps * eps {
                            out.set(grid.index(i, j, k), true);
                        }
                    }
                }
            }
        }
        out.count()
    }

    /// Inside by jittered ray parity along `x`, two of three votes.
    fn voxelize_inside(&self, grid: &Grid, out: &mut VoxelMask) {
        let [nx, ny, nz] = grid.n;
        // Jitters (y, z) in units of h: small irrational fractions.
        const JITTER: [[f64; 2]; 3] = [
            [1.414_213_562e-4, 1.732_050_808e-4],
            [-2.236_067_977e-4, 0.707_106_781e-4],
            [0.577_350_269e-4, -2.645_751_311e-4],
        ];
        // Bin the triangles by the rows (j, k) their (y, z) box covers.
        let mut rows: Vec<Vec<u32>> = vec![Vec::new(); ny * nz];
        for (ti, t) in self.triangles.iter().enumerate() {
            let c = self.corners(t);
            let ylo = c[0][1].min(c[1][1]).min(c[2][1]) - 1e-3 * grid.h;
            let yhi = c[0][1].max(c[1][1]).max(c[2][1]) + 1e-3 * grid.h;
            let zlo = c[0][2].min(c[1][2]).min(c[2][2]) - 1e-3 * grid.h;
            let zhi = c[0][2].max(c[1][2]).max(c[2][2]) + 1e-3 * grid.h;
            let (Some(js), Some(ks)) = (grid.span(1, ylo, yhi), grid.span(2, zlo, zhi)) else {
                continue;
            };
            for k in ks.0..=ks.1 {
                for j in js.0..=js.1 {
                    rows[k * ny + j].push(ti as u32);
                }
            }
        }
        let mut xs: Vec<f64> = Vec::new();
        let mut votes = vec![0u8; nx];
        for k in 0..nz {
            for j in 0..ny {
                let tris = &rows[k * ny + j];
                if tris.is_empty() {
                    continue;
                }
                votes.iter_mut().for_each(|v| *v = 0);
                let c = grid.centre(0, j, k);
                for jit in JITTER {
                    let (y, z) = (c[1] + jit[0] * grid.h, c[2] + jit[1] * grid.h);
                    xs.clear();
                    for &ti in tris {
                        let t = self.corners(&self.triangles[ti as usize]);
                        if let Some(x) = line_x_crossing(y, z, t) {
                            xs.push(x);
                        }
                    }
                    xs.sort_by(f64::total_cmp);
                    for pair in xs.chunks_exact(2) {
                        let Some((a, b)) = grid.span(0, pair[0], pair[1]) else {
                            continue;
                        };
                        for v in &mut votes[a..=b] {
                            *v += 1;
                        }
                    }
                }
                for (i, &v) in votes.iter().enumerate() {
                    if v >= 2 {
                        out.set(grid.index(i, j, k), true);
                    }
                }
            }
        }
    }
}

/// Where the line `{(x, y, z) : x ∈ ℝ}` crosses triangle `t`, if it does
/// (inside its `(y, z)` projection, edges included; `None` for a triangle
/// seen edge-on).
fn line_x_crossing(y: f64, z: f64, t: [[f64; 3]; 3]) -> Option<f64> {
    // Barycentric coordinates of (y, z) in the projected triangle.
    let (y0, z0) = (t[0][1], t[0][2]);
    let (y1, z1) = (t[1][1] - y0, t[1][2] - z0);
    let (y2, z2) = (t[2][1] - y0, t[2][2] - z0);
    let det = y1 * z2 - y2 * z1;
    if det == 0.0 {
        return None;
    }
    let (py, pz) = (y - y0, z - z0);
    let u = (py * z2 - y2 * pz) / det;
    let v = (y1 * pz - py * z1) / det;
    if u < 0.0 || v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some(t[0][0] + u * (t[1][0] - t[0][0]) + v * (t[2][0] - t[0][0]))
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn along(a: [f64; 3], d: [f64; 3], t: f64) -> [f64; 3] {
    [a[0] + t * d[0], a[1] + t * d[1], a[2] + t * d[2]]
}

/// The point of triangle `abc` closest to `p` (Ericson, §5.1.5).
pub fn closest_point_on_triangle(p: [f64; 3], a: [f64; 3], b: [f64; 3], c: [f64; 3]) -> [f64; 3] {
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return along(a, ab, d1 / (d1 - d3));
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return along(a, ac, d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return along(b, sub(c, b), (d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    along(along(a, ab, v), ac, w)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The axis-aligned box `[lo, hi]` as 12 triangles, faces outward.
    pub(crate) fn box_mesh(lo: [f64; 3], hi: [f64; 3]) -> TriMesh {
        let mut vertices = Vec::new();
        for k in 0..8 {
            vertices.push([
                if k & 1 == 0 { lo[0] } else { hi[0] },
                if k & 2 == 0 { lo[1] } else { hi[1] },
                if k & 4 == 0 { lo[2] } else { hi[2] },
            ]);
        }
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let mut triangles = Vec::new();
        for q in quads {
            triangles.push([q[0], q[1], q[2]]);
            triangles.push([q[0], q[2], q[3]]);
        }
        TriMesh {
            vertices,
            triangles,
        }
    }

    /// A UV sphere of `n` bands, closed.
    fn sphere_mesh(c: [f64; 3], r: f64, n: usize) -> TriMesh {
        let mut vertices = vec![[c[0], c[1], c[2] + r], [c[0], c[1], c[2] - r]];
        for b in 1..n {
            let th = std::f64::consts::PI * b as f64 / n as f64;
            for s in 0..2 * n {
                let ph = std::f64::consts::PI * s as f64 / n as f64;
                vertices.push([
                    c[0] + r * th.sin() * ph.cos(),
                    c[1] + r * th.sin() * ph.sin(),
                    c[2] + r * th.cos(),
                ]);
            }
        }
        let ring = |b: usize, s: usize| (2 + (b - 1) * 2 * n + s % (2 * n)) as u32;
        let mut triangles = Vec::new();
        for s in 0..2 * n {
            triangles.push([0, ring(1, s), ring(1, s + 1)]);
            triangles.push([1, ring(n - 1, s + 1), ring(n - 1, s)]);
            for b in 1..n - 1 {
                triangles.push([ring(b, s), ring(b + 1, s), ring(b + 1, s + 1)]);
                triangles.push([ring(b, s), ring(b + 1, s + 1), ring(b, s + 1)]);
            }
        }
        TriMesh {
            vertices,
            triangles,
        }
    }

    #[test]
    fn a_box_mesh_fills_what_the_box_shape_fills() {
        // Faces at round coordinates, on voxel faces and through centres:
        // the worst case for a ray through an edge.
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [16, 16, 16],
        };
        let (lo, hi) = ([3.0, 2.5, 4.0], [11.5, 9.0, 12.0]);
        let m = box_mesh(lo, hi);
        assert!(m.is_closed());
        let mut got = VoxelMask::empty(g.n);
        let r = m.voxelize(&g, &mut got);
        assert!(r.closed && r.interior > 0);
        // Inside the box or within h/2 of it (Euclidean, so not the
        // corners of the box grown by h/2).
        let want = VoxelMask::from_fn(g.n, |i, j, k| {
            let p = g.centre(i, j, k);
            let d2: f64 = (0..3)
                .map(|a| (lo[a] - p[a]).max(p[a] - hi[a]).max(0.0).powi(2))
                .sum();
            d2 <= 0.25
        });
        assert_eq!(got, want);
        assert_eq!(r.shell + r.interior, want.count());
    }

    #[test]
    fn a_closed_sphere_is_filled_and_an_open_one_is_a_shell() {
        let g = Grid {
            min: [0.0; 3],
            h: 0.5,
            n: [40, 40, 40],
        };
        let mut m = sphere_mesh([10.0, 10.0, 10.0], 7.0, 24);
        assert!(m.is_closed());
        let mut got = VoxelMask::empty(g.n);
        m.voxelize(&g, &mut got);
        // Every centre inside the inscribed polyhedron (radius cos(π/24)·7 ≈
        // 6.94 at worst) is solid, and nothing beyond 7 + h/2.
        for k in 0..40 {
            for j in 0..40 {
                for i in 0..40 {
                    let p = g.centre(i, j, k);
                    let d = ((p[0] - 10.0).powi(2) + (p[1] - 10.0).powi(2) + (p[2] - 10.0).powi(2))
                        .sqrt();
                    if d < 6.8 {
                        assert!(got.get3(i, j, k), "inside at {p:?}");
                    }
                    if d > 7.0 + 0.25 + 1e-9 {
                        assert!(!got.get3(i, j, k), "outside at {p:?}");
                    }
                }
            }
        }
        // Drop the cap's triangles: open, only the shell remains.
        m.triangles.drain(0..4);
        assert!(!m.is_closed());
        let mut open = VoxelMask::empty(g.n);
        let r = m.voxelize(&g, &mut open);
        assert!(!r.closed && r.interior == 0);
        assert!(!open.get3(20, 20, 20), "the centre is not in the shell");
        assert!(open.count() < got.count() / 3);
    }

    #[test]
    fn closest_point_matches_brute_force() {
        let (a, b, c) = ([0.0, 0.0, 0.0], [4.0, 0.5, 0.0], [1.0, 3.0, 1.0]);
        let mut state = 7u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) * 10.0 - 3.0
        };
        for _ in 0..300 {
            let p = [rnd(), rnd(), rnd()];
            let q = closest_point_on_triangle(p, a, b, c);
            let dq = dot(sub(p, q), sub(p, q));
            let mut best = f64::INFINITY;
            for u in 0..=200 {
                for v in 0..=(200 - u) {
                    let (u, v) = (u as f64 / 200.0, v as f64 / 200.0);
                    let x = along(along(a, sub(b, a), u), sub(c, a), v);
                    best = best.min(dot(sub(p, x), sub(p, x)));
                }
            }
            assert!(dq <= best + 1e-12 && dq >= best - 0.05, "{dq} vs {best}");
        }
    }
}
