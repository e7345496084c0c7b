//! Lloyd's voxel assignment (docs/model.md §14.4) as a field query: every
//! voxel of need `φ = (C* − Q)+` goes to its nearest site (agent), and each
//! site gets the moments of its cell ([`CellMoments`]).
//!
//! Both backends run it the same way. [`plan`] lists the work on the host:
//! the subdomains with need (`Q < C*` somewhere) that the query covers
//! (those within reach of a site, or all of them for whole cells), and for
//! each the sites that can own one of its voxels (a site whose nearest
//! voxel centre of the cube is farther than another site's farthest cannot:
//! [`candidates`]). One item is a (subdomain, candidate) pair; the kernel
//! (`voronoi_moments` in `field/cpu/voronoi.rs` and
//! `shaders/voronoi_moments.wgsl`) walks the subdomain's voxels, gives each
//! to the nearest of its candidates, and sums the item's site's moments
//! relative to the subdomain's centre; [`reduce`] adds the items per site
//! in item order. [`voronoi_moments_reference`] is the plain definition:
//! every voxel, every site, `f64`.

use super::{Grid, Subdomains};
use crate::model::lloyd::{CellMoments, Site};

/// One item of a query: a subdomain and one of its candidate sites.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Item {
    /// The subdomain `j`.
    pub sub: u32,
    /// The site whose moments this item sums.
    pub site: u32,
    /// Its subdomain's candidates: `cands[start..start + count]`, ascending.
    pub cand_start: u32,
    /// How many candidates.
    pub cand_count: u32,
}

/// The work of one query.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Plan {
    /// Items, by subdomain then site.
    pub items: Vec<Item>,
    /// Candidate site indices, a run per listed subdomain.
    pub cands: Vec<u32>,
    /// Whether the listed subdomains are every one with need (whole cells).
    pub whole: bool,
}

/// One item's sums, relative to its subdomain's centre `o`, without `h³`:
/// `Σφ`, `Σφ (x − o)`, the same within `ρ` of the site, and `Σφ r̂` within
/// its view range (as the GPU's 12-float record, `MomentRec`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ItemSums {
    /// `Σ φ` over the item's cell part.
    pub mass: f64,
    /// `Σ φ (x − o)`.
    pub first: [f64; 3],
    /// `Σ φ` within `ρ` of the site.
    pub near_mass: f64,
    /// `Σ φ (x − o)` within `ρ`.
    pub near_first: [f64; 3],
    /// `Σ φ (x − p)/‖x − p‖` within the view range.
    pub view: [f64; 3],
    /// The item's voxel with need nearest to the site: squared distance
    /// (∞ when none) and linear index (the lower on ties).
    pub nearest: (f64, u32),
}

impl Default for ItemSums {
    fn default() -> ItemSums {
        ItemSums {
            mass: 0.0,
            first: [0.0; 3],
            near_mass: 0.0,
            near_first: [0.0; 3],
            view: [0.0; 3],
            nearest: (f64::INFINITY, u32::MAX),
        }
    }
}

/// Whether `(d2, idx)` comes before `best`: nearer, or as near with a lower index.
#[inline]
pub fn nearer(d2: f64, idx: u32, best: (f64, u32)) -> bool {
    d2 < best.0 || (d2 == best.0 && idx < best.1)
}

/// The box of voxel centres of subdomain `j`: `(lo, hi)`, m.
pub fn centre_box(grid: &Grid, subs: &Subdomains, j: usize) -> ([f64; 3], [f64; 3]) {
    let c = subs.centroid(grid, j);
    let half = (subs.side as f64 - 1.0) * grid.h / 2.0;
    (c.map(|v| v - half), c.map(|v| v + half))
}

/// Squared distance from `p` to the box `(lo, hi)` (0 inside) and to its
/// farthest corner.
fn box_distances(p: [f64; 3], b: &([f64; 3], [f64; 3])) -> (f64, f64) {
    let (mut dmin, mut dmax) = (0.0, 0.0);
    for ((&x, &l), &h) in p.iter().zip(&b.0).zip(&b.1) {
        let near = if x < l {
            l - x
        } else if x > h {
            x - h
        } else {
            0.0
        };
        let far = (x - l).abs().max((h - x).abs());
        dmin += near * near;
        dmax += far * far;
    }
    (dmin, dmax)
}

/// The sites that can own a voxel centre of the box `b`, ascending, and
/// the squared distance from the box to each site (to the nearest centre).
pub fn candidates(sites: &[Site], b: &([f64; 3], [f64; 3])) -> Vec<(u32, f64)> {
    let d: Vec<(f64, f64)> = sites.iter().map(|s| box_distances(s.p, b)).collect();
    let bound = d.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
    // A relative slack so that rounding never drops a site that ties.
    let slack = bound * 1e-9 + 1e-12;
    d.iter()
        .enumerate()
        .filter(|(_, x)| x.0 <= bound + slack)
        .map(|(i, x)| (i as u32, x.0))
        .collect()
}

/// The items of a query over `sites` on `grid`: the subdomains `j` with
/// `has_need(j)`, all of them when `whole`, else those within `ρ` or the
/// view range of one of their candidates.
pub fn plan(
    grid: &Grid,
    subs: &Subdomains,
    has_need: impl Fn(usize) -> bool,
    sites: &[Site],
    whole: bool,
) -> Plan {
    let mut out = Plan {
        whole,
        ..Plan::default()
    };
    if sites.is_empty() {
        return out;
    }
    for j in 0..subs.len() {
        if !has_need(j) {
            continue;
        }
        let b = centre_box(grid, subs, j);
        let c = candidates(sites, &b);
        let reached = |&(i, d2): &(u32, f64)| {
            let r = sites[i as usize].reach();
            d2 <= r * r
        };
        if !whole && !c.iter().any(reached) {
            continue;
        }
        let start = out.cands.len() as u32;
        out.cands.extend(c.iter().map(|x| x.0));
        for &(i, _) in &c {
            out.items.push(Item {
                sub: j as u32,
                site: i,
                cand_start: start,
                cand_count: c.len() as u32,
            });
        }
    }
    out
}

/// Each site's moments from the items' sums (in item order), times `h³`,
/// positions absolute; `mass` and `first` are zero unless the plan covered
/// whole cells, and `nearest` is the cell's voxel with need nearest to the
/// site (only within its reach, [`Site::reach`], unless whole).
pub fn reduce(
    grid: &Grid,
    subs: &Subdomains,
    plan: &Plan,
    sums: &[ItemSums],
    sites: &[Site],
) -> Vec<CellMoments> {
    let n_sites = sites.len();
    let v = grid.cell_volume();
    let mut out = vec![CellMoments::default(); n_sites];
    let mut best = vec![(f64::INFINITY, u32::MAX); n_sites];
    for (it, s) in plan.items.iter().zip(sums) {
        let reach = sites[it.site as usize].reach();
        let within = plan.whole || s.nearest.0 <= reach * reach;
        if within && nearer(s.nearest.0, s.nearest.1, best[it.site as usize]) {
            best[it.site as usize] = s.nearest;
        }
        let o = subs.centroid(grid, it.sub as usize);
        let m = &mut out[it.site as usize];
        let abs = |first: [f64; 3], mass: f64| [0, 1, 2].map(|a| (first[a] + mass * o[a]) * v);
        m.add(&CellMoments {
            mass: if plan.whole { s.mass * v } else { 0.0 },
            first: if plan.whole {
                abs(s.first, s.mass)
            } else {
                [0.0; 3]
            },
            near_mass: s.near_mass * v,
            near_first: abs(s.near_first, s.near_mass),
            view: s.view.map(|x| x * v),
            nearest: None,
        });
    }
    for (m, b) in out.iter_mut().zip(best) {
        m.nearest = (b.1 != u32::MAX).then(|| centre_of_index(grid, b.1 as usize));
    }
    out
}

/// The centre of the voxel of linear index `idx`.
pub fn centre_of_index(grid: &Grid, idx: usize) -> [f64; 3] {
    let i = idx % grid.n[0];
    let j = (idx / grid.n[0]) % grid.n[1];
    let k = idx / (grid.n[0] * grid.n[1]);
    grid.centre(i, j, k)
}

/// The plain definition: every voxel of `q` with need goes to its nearest
/// site (ties to the lower index), in `f64`, with absolute positions; the
/// whole cells' moments, those within `ρ`, the view direction within each
/// site's range, times `h³`, and each cell's voxel with need nearest to its
/// site.
pub fn voronoi_moments_reference(
    grid: &Grid,
    q: &[f32],
    target: f64,
    sites: &[Site],
) -> Vec<CellMoments> {
    let mut out = vec![CellMoments::default(); sites.len()];
    if sites.is_empty() {
        return out;
    }
    let v = grid.cell_volume();
    let mut nearest = vec![(f64::INFINITY, usize::MAX); sites.len()];
    for k in 0..grid.n[2] {
        for j in 0..grid.n[1] {
            for i in 0..grid.n[0] {
                let phi = target - q[grid.index(i, j, k)] as f64;
                if phi <= 0.0 {
                    continue;
                }
                let x = grid.centre(i, j, k);
                let d2 = |s: &Site| (0..3).map(|a| (x[a] - s.p[a]).powi(2)).sum::<f64>();
                let mut best = 0;
                for (s, site) in sites.iter().enumerate() {
                    if d2(site) < d2(&sites[best]) {
                        best = s;
                    }
                }
                let (s, m) = (&sites[best], &mut out[best]);
                let dd = d2(s);
                // Voxels come in index order: the first at a distance wins.
                if dd < nearest[best].0 {
                    nearest[best] = (dd, grid.index(i, j, k));
                }
                m.mass += phi * v;
                for (f, &xa) in m.first.iter_mut().zip(&x) {
                    *f += phi * xa * v;
                }
                if dd <= s.near * s.near {
                    m.near_mass += phi * v;
                    for (f, &xa) in m.near_first.iter_mut().zip(&x) {
                        *f += phi * xa * v;
                    }
                }
                if dd <= s.view * s.view && dd > 0.0 {
                    let d = dd.sqrt();
                    for ((g, &xa), &pa) in m.view.iter_mut().zip(&x).zip(&s.p) {
                        *g += phi * (xa - pa) / d * v;
                    }
                }
            }
        }
    }
    for (m, n) in out.iter_mut().zip(nearest) {
        m.nearest = (n.1 != usize::MAX).then(|| centre_of_index(grid, n.1));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candidates_keep_every_possible_owner_and_drop_the_hopeless() {
        let b = ([0.5, 0.5, 0.5], [9.5, 9.5, 9.5]);
        let site = |x: f64| Site {
            p: [x, 5.0, 5.0],
            near: 1.0,
            view: 1.0,
        };
        // Inside the box, just outside it, and far away.
        let c = candidates(&[site(5.0), site(12.0), site(80.0)], &b);
        assert_eq!(c.iter().map(|x| x.0).collect::<Vec<_>>(), vec![0, 1]);
        // Brute force: every site that owns some centre is a candidate.
        let sites = [site(-3.0), site(4.0), site(14.0), site(30.0)];
        let c: Vec<u32> = candidates(&sites, &b).iter().map(|x| x.0).collect();
        for k in 0..10 {
            for j in 0..10 {
                for i in 0..10 {
                    let x = [i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5];
                    let d = |s: &Site| (0..3).map(|a| (x[a] - s.p[a]).powi(2)).sum::<f64>();
                    let best = (0..4).min_by(|&a, &b| d(&sites[a]).total_cmp(&d(&sites[b])));
                    assert!(c.contains(&(best.unwrap() as u32)));
                }
            }
        }
    }
}
