//! Geodesic paths for the global mode (docs/model.md §13): a roadmap of
//! the free space inflated by the body radius, its connected components,
//! and A* on it.
//!
//! - **Nodes** are the voxels whose centre lies at least
//!   `r_plan = r + CONTACT_CLEARANCE + h√3/2` from every solid cube, so
//!   that every point of a node's cube keeps `r + CONTACT_CLEARANCE`.
//!   Two nodes are neighbours when their voxels share a face, an edge or a
//!   corner (26-connectivity): the segment between their centres stays in
//!   the closure of the two cubes, so in free space inflated by `r`.
//! - **A\*** from the agent's node to the goal's, moves costing their
//!   length, with the Euclidean distance as the (consistent) heuristic;
//!   ties go to the lower voxel index, so a path is a function of its ends.
//! - **Corners.** The node path is shortened by pulling the string: from
//!   each corner, the farthest later node reached by a segment that
//!   crosses node voxels only (the DDA of `model::visibility`) is the next
//!   corner.

use std::collections::{BinaryHeap, HashMap};
use std::hash::{BuildHasherDefault, Hasher};

use super::clearance::{Clearance, FAR};
use super::grid::Grid;
use super::visibility::{fixed_point, traverse};
use super::voxel_mask::VoxelMask;

/// The free space inflated by a body radius, as voxels, and its components.
#[derive(Clone, Debug, PartialEq)]
pub struct Roadmap {
    grid: Grid,
    nodes: VoxelMask,
    /// Component of every node, from 1; 0 off the roadmap.
    comp: Vec<u32>,
    r_plan: f64,
}

/// A multiplicative hash for voxel indices (std's SipHash is needlessly slow here).
#[derive(Default)]
struct IdHasher(u64);

impl Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
    fn write_u32(&mut self, v: u32) {
        self.0 = (v as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

type IdMap<V> = HashMap<u32, V, BuildHasherDefault<IdHasher>>;

/// The 26 neighbour offsets and their lengths in voxels.
fn neighbours() -> Vec<([i64; 3], f64)> {
    let mut out = Vec::with_capacity(26);
    for dz in -1..=1i64 {
        for dy in -1..=1i64 {
            for dx in -1..=1i64 {
                if (dx, dy, dz) != (0, 0, 0) {
                    out.push(([dx, dy, dz], ((dx * dx + dy * dy + dz * dz) as f64).sqrt()));
                }
            }
        }
    }
    out
}

impl Roadmap {
    /// The roadmap of the free space of `clearance` inflated by `r_plan`
    /// (m): nodes and their 26-connected components.
    pub fn new(clearance: &Clearance, r_plan: f64) -> Roadmap {
        let grid = clearance.grid().clone();
        let h = grid.h;
        let d2 = clearance.squared_transform();
        let (lo_gap, hi_gap) = (h / 2.0, h * 3f64.sqrt() / 2.0);
        let nodes = VoxelMask::from_fn(grid.n, |i, j, k| {
            let v = d2[grid.index(i, j, k)];
            if v == FAR {
                return true;
            }
            // The centre's distance to the cubes lies in [D − h√3/2, D − h/2].
            let d = (v as f64).sqrt() * h;
            if d - hi_gap >= r_plan {
                true
            } else if d - lo_gap < r_plan {
                false
            } else {
                clearance.at(grid.centre(i, j, k), r_plan + h).dist >= r_plan
            }
        });
        let comp = components(&grid, &nodes);
        Roadmap {
            grid,
            nodes,
            comp,
            r_plan,
        }
    }

    /// The inflation radius, m.
    pub fn r_plan(&self) -> f64 {
        self.r_plan
    }

    /// The node voxels.
    pub fn nodes(&self) -> &VoxelMask {
        &self.nodes
    }

    /// The component of voxel `idx` (from 1), 0 when it is no node.
    pub fn component(&self, idx: usize) -> u32 {
        self.comp[idx]
    }

    /// The flat index of the voxel holding `p`, clamped to the grid.
    pub fn voxel_index(&self, p: [f64; 3]) -> usize {
        let g = &self.grid;
        let v: Vec<usize> = (0..3)
            .map(|a| {
                let u = ((p[a] - g.min[a]) / g.h).floor();
                if u.is_finite() {
                    u.clamp(0.0, g.n[a] as f64 - 1.0) as usize
                } else {
                    0
                }
            })
            .collect();
        g.index(v[0], v[1], v[2])
    }

    fn coords(&self, idx: usize) -> [usize; 3] {
        let [nx, ny, _] = self.grid.n;
        [idx % nx, (idx / nx) % ny, idx / (nx * ny)]
    }

    /// The centre of voxel `idx`, m.
    pub fn centre(&self, idx: usize) -> [f64; 3] {
        let c = self.coords(idx);
        self.grid.centre(c[0], c[1], c[2])
    }

    /// Whether the segment from `a` (m) to the centre of voxel `to` crosses
    /// node voxels only (edges and corners of others may be touched).
    pub fn segment_on_nodes(&self, a: [f64; 3], to: usize) -> bool {
        traverse(
            self.grid.n,
            fixed_point(&self.grid, a),
            self.coords(to),
            |v| self.nodes.get3(v[0], v[1], v[2]),
        )
    }

    /// The node an agent at `p` (body radius `r`) joins the roadmap at: its
    /// own voxel when that is a node, else the nearest node within three
    /// voxels that a segment keeping `r` from the solids reaches; `None`
    /// when there is none.
    pub fn entry(&self, clearance: &Clearance, p: [f64; 3], r: f64) -> Option<usize> {
        let own = self.voxel_index(p);
        if self.nodes.get(own) {
            return Some(own);
        }
        let c = self.coords(own);
        let mut cand: Vec<(f64, usize)> = Vec::new();
        let n = self.grid.n;
        for dz in -3..=3i64 {
            for dy in -3..=3i64 {
                for dx in -3..=3i64 {
                    let v = [c[0] as i64 + dx, c[1] as i64 + dy, c[2] as i64 + dz];
                    if (0..3).any(|a| v[a] < 0 || v[a] >= n[a] as i64) {
                        continue;
                    }
                    let idx = self.grid.index(v[0] as usize, v[1] as usize, v[2] as usize);
                    if self.nodes.get(idx) {
                        let q = self.centre(idx);
                        let d2 = (0..3).map(|a| (q[a] - p[a]).powi(2)).sum::<f64>();
                        cand.push((d2, idx));
                    }
                }
            }
        }
        cand.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        cand.into_iter()
            .map(|(_, idx)| idx)
            .find(|&idx| clearance.segment_clear(p, self.centre(idx), r))
    }

    /// A* from node `start` to node `goal`: the node path, both ends
    /// included; `None` when they are in different components.
    pub fn astar(&self, start: usize, goal: usize) -> Option<Vec<usize>> {
        if self.comp[start] == 0 || self.comp[start] != self.comp[goal] {
            return None;
        }
        let n = self.grid.n;
        let gc = self.centre(goal);
        let h = self.grid.h;
        let heur = |idx: usize| {
            let c = self.centre(idx);
            ((c[0] - gc[0]).powi(2) + (c[1] - gc[1]).powi(2) + (c[2] - gc[2]).powi(2)).sqrt()
        };
        let nb = neighbours();
        // (−f bits, −index): BinaryHeap is a max-heap; f ≥ 0 orders as its bits.
        let mut open: BinaryHeap<(std::cmp::Reverse<u64>, std::cmp::Reverse<u32>)> =
            BinaryHeap::new();
        let mut best: IdMap<(f64, u32, bool)> = IdMap::default();
        best.insert(start as u32, (0.0, start as u32, false));
        open.push((
            std::cmp::Reverse(heur(start).to_bits()),
            std::cmp::Reverse(start as u32),
        ));
        while let Some((_, std::cmp::Reverse(u))) = open.pop() {
            let u = u as usize;
            let (gu, _, closed) = best[&(u as u32)];
            if closed {
                continue;
            }
            if let Some(e) = best.get_mut(&(u as u32)) {
                e.2 = true;
            }
            if u == goal {
                let mut path = vec![goal];
                let mut at = goal;
                while at != start {
                    at = best[&(at as u32)].1 as usize;
                    path.push(at);
                }
                path.reverse();
                return Some(path);
            }
            let c = self.coords(u);
            for (d, len) in &nb {
                let v = [c[0] as i64 + d[0], c[1] as i64 + d[1], c[2] as i64 + d[2]];
                if (0..3).any(|a| v[a] < 0 || v[a] >= n[a] as i64) {
                    continue;
                }
                let w = self.grid.index(v[0] as usize, v[1] as usize, v[2] as usize);
                if !self.nodes.get(w) {
                    continue;
                }
                let g = gu + len * h;
                let e = best
                    .entry(w as u32)
                    .or_insert((f64::INFINITY, u as u32, false));
                if !e.2 && g < e.0 {
                    *e = (g, u as u32, false);
                    open.push((
                        std::cmp::Reverse((g + heur(w)).to_bits()),
                        std::cmp::Reverse(w as u32),
                    ));
                }
            }
        }
        None
    }

    /// The corners of the string-pulled node path from the point `from`
    /// (in a node's cube, or joined to `path[0]` by a clear segment) along
    /// `path`: node centres, the last being `path`'s last node.
    pub fn corners(&self, from: [f64; 3], path: &[usize]) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        let Some(&last) = path.last() else {
            return out;
        };
        let mut anchor = from;
        let mut i = 0;
        // From a point off the roadmap, the entry node is the first corner.
        if !self.nodes.get(self.voxel_index(from)) {
            anchor = self.centre(path[0]);
            out.push(anchor);
        }
        while i + 1 < path.len() {
            let mut j = i + 1;
            while j + 1 < path.len() && self.segment_on_nodes(anchor, path[j + 1]) {
                j += 1;
            }
            if !self.segment_on_nodes(anchor, path[j]) {
                // Only the next node is certain (a neighbour): take it.
                j = i + 1;
            }
            anchor = self.centre(path[j]);
            out.push(anchor);
            i = j;
        }
        if out.last() != Some(&self.centre(last)) {
            out.push(self.centre(last));
        }
        out
    }

    /// The corners of a geodesic path for an agent at `p` (body radius
    /// `r`) to the point `goal`, which lies in the cube of node `goal_node`:
    /// straight when the segment to the goal node's centre crosses nodes
    /// only, else along A*; the goal last. `None` when the agent cannot
    /// join the roadmap or the goal is in another component.
    pub fn plan(
        &self,
        clearance: &Clearance,
        p: [f64; 3],
        r: f64,
        goal: [f64; 3],
        goal_node: usize,
    ) -> Option<Vec<[f64; 3]>> {
        let gc = self.centre(goal_node);
        let mut out = if self.nodes.get(self.voxel_index(p)) && self.segment_on_nodes(p, goal_node)
        {
            vec![gc]
        } else {
            let start = self.entry(clearance, p, r)?;
            let path = self.astar(start, goal_node)?;
            self.corners(p, &path)
        };
        if out.last() != Some(&goal) {
            out.push(goal);
        }
        Some(out)
    }
}

/// The 26-connected components of the set voxels, numbered from 1 in the
/// order of their lowest voxel; 0 elsewhere.
fn components(grid: &Grid, nodes: &VoxelMask) -> Vec<u32> {
    let n = grid.n;
    let mut comp = vec![0u32; grid.len()];
    let nb = neighbours();
    let mut next = 0u32;
    let mut stack: Vec<usize> = Vec::new();
    for s in nodes.ones() {
        if comp[s] != 0 {
            continue;
        }
        next += 1;
        comp[s] = next;
        stack.push(s);
        while let Some(u) = stack.pop() {
            let c = [u % n[0], (u / n[0]) % n[1], u / (n[0] * n[1])];
            for (d, _) in &nb {
                let v = [c[0] as i64 + d[0], c[1] as i64 + d[1], c[2] as i64 + d[2]];
                if (0..3).any(|a| v[a] < 0 || v[a] >= n[a] as i64) {
                    continue;
                }
                let w = grid.index(v[0] as usize, v[1] as usize, v[2] as usize);
                if comp[w] == 0 && nodes.get(w) {
                    comp[w] = next;
                    stack.push(w);
                }
            }
        }
    }
    comp
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 40 × 40 × 6 m box with a U of walls open towards −x around
    /// x ∈ [16, 26], y ∈ [12, 28] (one voxel thick, every z).
    fn u_world() -> (Grid, Clearance) {
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [40, 40, 6],
        };
        let solid = VoxelMask::from_fn(g.n, |i, j, _| {
            let back = i == 26 && (12..=28).contains(&j);
            let side = (j == 12 || j == 28) && (16..=26).contains(&i);
            back || side
        });
        let c = Clearance::new(g.clone(), solid);
        (g, c)
    }

    #[test]
    fn a_path_around_a_u_keeps_its_clearance_and_is_short() {
        let (g, c) = u_world();
        let r = 1.0;
        let rm = Roadmap::new(&c, r + 0.1 + 3f64.sqrt() / 2.0);
        // Every node centre keeps r_plan, checked exactly.
        for idx in rm.nodes().ones() {
            assert!(c.at(rm.centre(idx), 10.0).dist >= rm.r_plan() - 1e-12);
        }
        // From inside the U to behind it.
        let p = [20.5, 20.5, 2.5];
        let goal = [34.5, 20.5, 2.5];
        let gn = rm.voxel_index(goal);
        let path = rm.plan(&c, p, r, goal, gn).expect("a path");
        assert_eq!(*path.last().unwrap(), goal);
        let mut len = 0.0;
        let mut at = p;
        for q in &path {
            assert!(c.segment_clear(at, *q, r + 0.1 - 1e-9), "{at:?} → {q:?}");
            len +=
                ((q[0] - at[0]).powi(2) + (q[1] - at[1]).powi(2) + (q[2] - at[2]).powi(2)).sqrt();
            at = *q;
        }
        // Out of the U's mouth at x ≈ 16 and round its arm: about
        // 2 × 12 + 9 + 10 m; far less than a detour and more than the 14 m line.
        assert!(len > 30.0 && len < 50.0, "{len}");
        assert!(path.len() <= 6, "{path:?}");
        // In the open the path is straight.
        let q = [5.5, 5.5, 2.5];
        let s = rm.plan(&c, q, r, [5.5, 35.5, 2.5], rm.voxel_index([5.5, 35.5, 2.5]));
        assert_eq!(s.unwrap(), vec![[5.5, 35.5, 2.5]]);
        let _ = g;
    }

    #[test]
    fn separate_components_have_no_path() {
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [20, 10, 4],
        };
        // A wall across the whole box at x = 10.
        let solid = VoxelMask::from_fn(g.n, |i, _, _| i == 10);
        let c = Clearance::new(g, solid);
        let rm = Roadmap::new(&c, 1.0);
        let a = rm.voxel_index([3.5, 5.5, 1.5]);
        let b = rm.voxel_index([16.5, 5.5, 1.5]);
        assert!(rm.component(a) != 0 && rm.component(b) != 0);
        assert_ne!(rm.component(a), rm.component(b));
        assert!(rm.astar(a, b).is_none());
        let a2 = rm.voxel_index([3.5, 1.5, 2.5]);
        assert_eq!(rm.astar(a, a2).unwrap().first(), Some(&a));
    }
}
