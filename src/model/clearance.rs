//! Distance to the solids (docs/model.md §13): the exact Euclidean distance
//! transform of the solid voxels, computed once at load, and the exact
//! distance from any point to the nearest point of a solid voxel's cube.
//!
//! - [`squared_edt`]: for every voxel, the squared distance (in voxel
//!   units) from its centre to the nearest solid voxel's centre, by the
//!   separable lower-envelope algorithm of Felzenszwalb & Huttenlocher,
//!   *Distance transforms of sampled functions* (Theory of Computing 8,
//!   2012), one pass per axis. Exact: squared distances are integers and
//!   the envelope's breakpoints are compared in `f64`, exact for these sizes.
//! - [`Clearance::at`]: the distance from a point `p` to the union of the
//!   solid cubes, and the nearest point on them. The transform bounds it
//!   (`D − |p − c| − h√3/2 ≤ d ≤ D + |p − c|` for the voxel of centre `c`
//!   holding `p`, `D` its transform), and an exact search then looks at the
//!   rows of voxels along `x` within that bound: in a row, only the nearest
//!   solid voxel on either side of `p` can be closest, and the mask's words
//!   find them 64 voxels at a time.

use super::grid::Grid;
use super::voxel_mask::VoxelMask;

/// Squared distance of a voxel with no solid voxel anywhere.
pub const FAR: u32 = u32::MAX;

/// For every voxel (C order), the squared distance in voxel units from its
/// centre to the nearest solid voxel's centre; 0 on solid voxels, [`FAR`]
/// everywhere when nothing is solid.
pub fn squared_edt(solid: &VoxelMask) -> Vec<u32> {
    let [nx, ny, nz] = solid.n();
    let len = nx * ny * nz;
    const INF: f64 = 1e18;
    let mut f: Vec<f64> = (0..len)
        .map(|i| if solid.get(i) { 0.0 } else { INF })
        .collect();
    if solid.none() {
        return vec![FAR; len];
    }
    let longest = nx.max(ny).max(nz);
    let mut line = vec![0.0; longest];
    let mut out = vec![0.0; longest];
    let mut v = vec![0usize; longest];
    let mut z = vec![0.0; longest + 1];
    // Along x (stride 1), then y (stride nx), then z (stride nx·ny).
    let strides = [(nx, 1usize), (ny, nx), (nz, nx * ny)];
    for (axis, &(n, stride)) in strides.iter().enumerate() {
        let lines: Vec<usize> = (0..len)
            .filter(|&i| match axis {
                0 => i % nx == 0,
                1 => (i / nx) % ny == 0,
                _ => i / (nx * ny) == 0,
            })
            .collect();
        for start in lines {
            for q in 0..n {
                line[q] = f[start + q * stride];
            }
            envelope_1d(&line[..n], &mut out[..n], &mut v, &mut z);
            for q in 0..n {
                f[start + q * stride] = out[q];
            }
        }
    }
    f.into_iter()
        .map(|d| if d >= INF { FAR } else { d as u32 })
        .collect()
}

/// The 1-D squared distance transform `d(p) = min_q (p − q)² + f(q)` by the
/// lower envelope of parabolas (Felzenszwalb & Huttenlocher, Algorithm 1).
fn envelope_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    const INF: f64 = 1e18;
    let n = f.len();
    let mut k: usize = 0;
    let mut started = false;
    for q in 0..n {
        if f[q] >= INF {
            continue;
        }
        if !started {
            v[0] = q;
            z[0] = f64::NEG_INFINITY;
            z[1] = f64::INFINITY;
            started = true;
            continue;
        }
        let qf = q as f64;
        loop {
            let r = v[k] as f64;
            let s = ((f[q] + qf * qf) - (f[v[k]] + r * r)) / (2.0 * qf - 2.0 * r);
            // z[0] = −∞, so k never goes below 0.
            if s <= z[k] {
                k -= 1;
                continue;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    if !started {
        d.iter_mut().for_each(|x| *x = INF);
        return;
    }
    let mut k = 0;
    for (q, dq) in d.iter_mut().enumerate() {
        let qf = q as f64;
        while z[k + 1] < qf {
            k += 1;
        }
        let r = v[k] as f64;
        *dq = (qf - r) * (qf - r) + f[v[k]];
    }
}

/// The distance from a point to the solids, as [`Clearance::at`] finds it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Near {
    /// Distance from the point to the nearest point of a solid cube, m
    /// (exact when `nearest` is `Some`; otherwise a lower bound above the
    /// query's cap, or `∞` with no solid voxel at all).
    pub dist: f64,
    /// The nearest point of the solids, when the distance is exact.
    pub nearest: Option<[f64; 3]>,
}

/// The solids of a grid with their distance transform: distance queries.
#[derive(Clone, Debug, PartialEq)]
pub struct Clearance {
    grid: Grid,
    solid: VoxelMask,
    d2: Vec<u32>,
}

impl Clearance {
    /// The transform of `solid` on `grid` (computed here, once).
    pub fn new(grid: Grid, solid: VoxelMask) -> Clearance {
        let d2 = squared_edt(&solid);
        Clearance { grid, solid, d2 }
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The solid voxels.
    pub fn solid(&self) -> &VoxelMask {
        &self.solid
    }

    /// The squared centre-to-centre distance transform (voxel units²).
    pub fn squared_transform(&self) -> &[u32] {
        &self.d2
    }

    /// The voxel holding `p`, clamped to the grid.
    pub fn voxel_of(&self, p: [f64; 3]) -> [usize; 3] {
        let g = &self.grid;
        let mut v = [0usize; 3];
        for a in 0..3 {
            let u = ((p[a] - g.min[a]) / g.h).floor();
            v[a] = if u.is_finite() {
                u.clamp(0.0, g.n[a] as f64 - 1.0) as usize
            } else {
                0
            };
        }
        v
    }

    /// The exact distance from `p` to the nearest point of a solid voxel's
    /// cube, with that point, when it is at most `cap` (m); beyond, a lower
    /// bound above `cap` and no point. Inside a solid cube the distance is 0
    /// and the point is `p`.
    pub fn at(&self, p: [f64; 3], cap: f64) -> Near {
        let g = &self.grid;
        let [nx, ny, nz] = g.n;
        let v = self.voxel_of(p);
        let dv2 = self.d2[g.index(v[0], v[1], v[2])];
        if dv2 == FAR {
            return Near {
                dist: f64::INFINITY,
                nearest: None,
            };
        }
        let h = g.h;
        let c = g.centre(v[0], v[1], v[2]);
        let off = ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2)).sqrt();
        let dv = (dv2 as f64).sqrt() * h;
        let lb = dv - off - h * 3f64.sqrt() / 2.0;
        if lb > cap {
            return Near {
                dist: lb,
                nearest: None,
            };
        }
        // The nearest solid centre to c is within dv of c, so within
        // dv + off of p: its cube is no farther. Any closer cube has its
        // voxel within ub/h + 1 voxels of p's along every axis.
        let ub = dv + off;
        let half = (ub / h).ceil() as i64 + 1;
        let lo = |a: usize| (v[a] as i64 - half).max(0) as usize;
        let hi = |a: usize, n: usize| ((v[a] as i64 + half) as usize).min(n - 1);
        // Per-axis distance from p to the slab of voxel index i.
        let axis = |a: usize, i: usize| {
            let ci = g.min[a] + (i as f64 + 0.5) * h;
            ((p[a] - ci).abs() - h / 2.0).max(0.0)
        };
        // The nearest cube is no farther than `ub`: starting the search
        // there (a hair above, for rounding) skips only rows and voxels
        // farther than the nearest, so the same voxel is found first.
        let mut best = ub * ub * (1.0 + 1e-9) + 1e-12 * h * h;
        let mut found = false;
        let mut at = [0usize; 3];
        let words = self.solid.words();
        for k in lo(2)..=hi(2, nz) {
            let dz = axis(2, k);
            let dz2 = dz * dz;
            if dz2 >= best {
                continue;
            }
            for j in lo(1)..=hi(1, ny) {
                let dy = axis(1, j);
                let dyz = dy * dy + dz2;
                if dyz >= best {
                    continue;
                }
                let row = (k * ny + j) * nx;
                let (a, b) = (row + lo(0), row + hi(0, nx));
                let mid = row + v[0];
                for i in [last_set(words, a, mid), first_set(words, mid, b)]
                    .into_iter()
                    .flatten()
                {
                    let dx = axis(0, i - row);
                    let d2 = dx * dx + dyz;
                    if d2 < best {
                        best = d2;
                        found = true;
                        at = [i - row, j, k];
                    }
                }
            }
        }
        if !found {
            // Unreachable: the transform's own voxel lies inside the box.
            return Near {
                dist: lb.max(0.0),
                nearest: None,
            };
        }
        let q = {
            let cs = g.centre(at[0], at[1], at[2]);
            let mut q = [0.0; 3];
            for a in 0..3 {
                q[a] = p[a].clamp(cs[a] - h / 2.0, cs[a] + h / 2.0);
            }
            q
        };
        Near {
            dist: best.sqrt(),
            nearest: Some(q),
        }
    }

    /// Whether the segment from `a` to `b` keeps a distance of at least
    /// `r` from the solids, checked by sphere tracing (the distance is
    /// 1-Lipschitz, so a step of `d − r` cannot pass a solid). Steps below
    /// `h/100` count as blocked.
    pub fn segment_clear(&self, a: [f64; 3], b: [f64; 3], r: f64) -> bool {
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let min_step = self.grid.h / 100.0;
        let mut t = 0.0;
        loop {
            let s = if len > 0.0 { (t / len).min(1.0) } else { 1.0 };
            let x = [a[0] + s * d[0], a[1] + s * d[1], a[2] + s * d[2]];
            let near = self.at(x, r + len - t + self.grid.h);
            if near.dist < r {
                return false;
            }
            if t >= len {
                return true;
            }
            let step = near.dist - r;
            if step < min_step {
                // Within h/100 of the limit: blocked, unless already at b.
                return false;
            }
            t = (t + step).min(len);
        }
    }
}

/// The highest set bit index in `[a, b]` of the mask words, if any.
fn last_set(words: &[u64], a: usize, b: usize) -> Option<usize> {
    if a > b {
        return None;
    }
    let (wa, wb) = (a / 64, b / 64);
    let mut w = wb;
    loop {
        let mut word = words[w];
        if w == wb {
            let top = b % 64;
            word &= if top == 63 {
                !0
            } else {
                (1u64 << (top + 1)) - 1
            };
        }
        if w == wa {
            word &= !0u64 << (a % 64);
        }
        if word != 0 {
            return Some(w * 64 + 63 - word.leading_zeros() as usize);
        }
        if w == wa {
            return None;
        }
        w -= 1;
    }
}

/// The lowest set bit index in `[a, b]` of the mask words, if any.
fn first_set(words: &[u64], a: usize, b: usize) -> Option<usize> {
    if a > b {
        return None;
    }
    let (wa, wb) = (a / 64, b / 64);
    for (w, &full) in words.iter().enumerate().take(wb + 1).skip(wa) {
        let mut word = full;
        if w == wa {
            word &= !0u64 << (a % 64);
        }
        if w == wb {
            let top = b % 64;
            word &= if top == 63 {
                !0
            } else {
                (1u64 << (top + 1)) - 1
            };
        }
        if word != 0 {
            return Some(w * 64 + word.trailing_zeros() as usize);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rnd(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    fn scattered(n: [usize; 3], share: f64, seed: u64) -> VoxelMask {
        let mut s = seed;
        VoxelMask::from_fn(n, |_, _, _| rnd(&mut s) < share)
    }

    #[test]
    fn the_transform_is_exact_against_brute_force() {
        let n = [13, 9, 7];
        for (share, seed) in [(0.02, 1), (0.2, 2), (0.001, 3)] {
            let solid = scattered(n, share, seed);
            let d2 = squared_edt(&solid);
            let ones: Vec<[i64; 3]> = solid
                .ones()
                .map(|i| {
                    [
                        (i % n[0]) as i64,
                        ((i / n[0]) % n[1]) as i64,
                        (i / (n[0] * n[1])) as i64,
                    ]
                })
                .collect();
            for (idx, &got) in d2.iter().enumerate() {
                let p = [
                    (idx % n[0]) as i64,
                    ((idx / n[0]) % n[1]) as i64,
                    (idx / (n[0] * n[1])) as i64,
                ];
                let want = ones
                    .iter()
                    .map(|s| (0..3).map(|a| (s[a] - p[a]).pow(2)).sum::<i64>())
                    .min()
                    .map_or(FAR, |d| d as u32);
                assert_eq!(got, want, "voxel {p:?}, share {share}");
            }
        }
        assert!(squared_edt(&VoxelMask::empty(n)).iter().all(|&d| d == FAR));
    }

    #[test]
    fn the_distance_to_the_cubes_is_exact_against_brute_force() {
        let g = Grid {
            min: [-3.0, 1.0, 0.0],
            h: 0.5,
            n: [70, 21, 13],
        };
        let solid = scattered(g.n, 0.004, 9);
        let c = Clearance::new(g.clone(), solid.clone());
        let mut s = 77u64;
        for _ in 0..400 {
            let mx = g.max();
            let p = [
                g.min[0] + rnd(&mut s) * (mx[0] - g.min[0]),
                g.min[1] + rnd(&mut s) * (mx[1] - g.min[1]),
                g.min[2] + rnd(&mut s) * (mx[2] - g.min[2]),
            ];
            let mut want = f64::INFINITY;
            for i in solid.ones() {
                let v = [i % g.n[0], (i / g.n[0]) % g.n[1], i / (g.n[0] * g.n[1])];
                let cs = g.centre(v[0], v[1], v[2]);
                let d2: f64 = (0..3)
                    .map(|a| ((p[a] - cs[a]).abs() - g.h / 2.0).max(0.0).powi(2))
                    .sum();
                want = want.min(d2.sqrt());
            }
            let got = c.at(p, 1e9);
            assert!(
                (got.dist - want).abs() < 1e-12,
                "{p:?}: {} vs {want}",
                got.dist
            );
            let q = got.nearest.unwrap();
            let dq = (0..3).map(|a| (p[a] - q[a]).powi(2)).sum::<f64>().sqrt();
            assert!((dq - want).abs() < 1e-12);
            // A cap below the distance gives a lower bound above the cap.
            let capped = c.at(p, want / 4.0);
            assert!(capped.dist <= want + 1e-12);
            assert!(capped.nearest.is_some() || capped.dist > want / 4.0);
        }
    }

    #[test]
    fn segments_past_a_wall_are_blocked_and_beside_it_clear() {
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [30, 30, 10],
        };
        // A wall x in [14, 16), y in [0, 20), every z.
        let solid = VoxelMask::from_fn(g.n, |i, j, _| (14..16).contains(&i) && j < 20);
        let c = Clearance::new(g, solid);
        assert!(!c.segment_clear([5.0, 10.0, 5.0], [25.0, 10.0, 5.0], 1.0));
        assert!(c.segment_clear([5.0, 25.0, 5.0], [25.0, 25.0, 5.0], 1.0));
        // 5 m past the wall's end at y = 20: clear with r = 4, not with r = 6.
        assert!(c.segment_clear([5.0, 25.0, 5.0], [25.0, 25.0, 5.0], 4.9));
        assert!(!c.segment_clear([5.0, 25.0, 5.0], [25.0, 25.0, 5.0], 5.1));
        let n = c.at([15.0, 25.0, 5.0], 100.0);
        assert_eq!(n.dist, 5.0);
        assert_eq!(n.nearest, Some([15.0, 20.0, 5.0]));
    }
}
