//! The CPU twin of kernel `voronoi_moments` (shaders/voronoi_moments.wgsl):
//! for each item of a [`Plan`] (a subdomain and a candidate site), the sums
//! of the need `φ = (C* − Q)+` over the subdomain's voxels whose nearest
//! candidate is the item's site, relative to the subdomain's centre
//! (docs/model.md §14.4). Among obstacles only the active voxels (the
//! clutter's mask: free and in the region of interest) have need, as in
//! the kernel's occluded variant. `f64` throughout; items in parallel when there
//! are many, each summed alone, so the result never depends on threads.

use rayon::prelude::*;

use crate::field::voronoi::{nearer, Item, ItemSums, Plan};
use crate::field::{Grid, Subdomains};
use crate::model::lloyd::Site;
use crate::model::voxel_mask::VoxelMask;

/// Kernel `voronoi_moments`: one [`ItemSums`] per item of `plan`, in order,
/// over the voxels of `active` (every voxel when `None`).
#[allow(clippy::too_many_arguments)] // the kernel's inputs
pub fn voronoi_moments(
    grid: &Grid,
    subs: &Subdomains,
    q: &[f32],
    target: f64,
    sites: &[Site],
    plan: &Plan,
    active: Option<&VoxelMask>,
    parallel: bool,
) -> Vec<ItemSums> {
    let one = |it: &Item| {
        let ask = Ask {
            q,
            target,
            sites,
            cands: &plan.cands,
            active,
            whole: plan.whole,
        };
        item_sums(grid, subs, &ask, it)
    };
    if parallel && plan.items.len() > 64 {
        plan.items.par_iter().map(one).collect()
    } else {
        plan.items.iter().map(one).collect()
    }
}

/// What every item of one call reads.
struct Ask<'a> {
    q: &'a [f32],
    target: f64,
    sites: &'a [Site],
    cands: &'a [u32],
    active: Option<&'a VoxelMask>,
    whole: bool,
}

/// The sums of one item. Without `whole`, only what a limited query
/// reports (the sums within `ρ` and the view range, the nearest voxel with
/// need within reach), over just the voxels within reach of the site.
fn item_sums(grid: &Grid, subs: &Subdomains, ask: &Ask, it: &Item) -> ItemSums {
    let Ask {
        q,
        target,
        sites,
        cands,
        active,
        whole,
    } = *ask;
    let j = it.sub as usize;
    let side = subs.side;
    let (sx, sy, sz) = (
        j % subs.m[0],
        (j / subs.m[0]) % subs.m[1],
        j / (subs.m[0] * subs.m[1]),
    );
    let (i0, j0, k0) = (sx * side, sy * side, sz * side);
    let o = subs.centroid(grid, j);
    let h = grid.h;
    // Offset of voxel t of the cube (along one axis) from the cube's centre.
    let off = |t: usize| (t as f64 - (side as f64 - 1.0) / 2.0) * h;
    let s = &sites[it.site as usize];
    let cs = &cands[it.cand_start as usize..(it.cand_start + it.cand_count) as usize];
    let lone = cs.len() == 1;
    // The site relative to the centre, and whether the cube lies beyond
    // both of its radii (then only the cell sums matter).
    let ps = [s.p[0] - o[0], s.p[1] - o[1], s.p[2] - o[2]];
    let half = (side as f64 - 1.0) * h / 2.0;
    let gap2: f64 = ps.iter().map(|&c| (c.abs() - half).max(0.0).powi(2)).sum();
    let reach = s.near.max(s.view);
    let far = gap2 > reach * reach;
    let (near2, view2) = (s.near * s.near, s.view * s.view);
    let pc: Vec<[f64; 3]> = cs
        .iter()
        .map(|&c| {
            let p = sites[c as usize].p;
            [p[0] - o[0], p[1] - o[1], p[2] - o[2]]
        })
        .collect();
    let mut out = ItemSums::default();
    if !whole && far {
        return out;
    }
    let reach2 = reach * reach;
    for kk in 0..side {
        let z = off(kk);
        for jj in 0..side {
            let y = off(jj);
            // Limited: only the row's voxels within reach of the site.
            let (a, b) = if whole {
                (0, side)
            } else {
                let rem = reach2 - (y - ps[1]).powi(2) - (z - ps[2]).powi(2);
                if rem < 0.0 {
                    continue;
                }
                let r = rem.sqrt();
                let t = |x: f64| x / h + (side as f64 - 1.0) / 2.0;
                let a = t(ps[0] - r).ceil().max(0.0) as usize;
                let b = (t(ps[0] + r).floor() + 1.0).clamp(0.0, side as f64) as usize;
                (a.min(side), b)
            };
            let base = grid.index(i0, j0 + jj, k0 + kk);
            let row = &q[base + a..base + b];
            for (ii, &qv) in (a..b).zip(row) {
                let phi = target - qv as f64;
                if phi <= 0.0 || active.is_some_and(|m| !m.get(base + ii)) {
                    continue;
                }
                let x = off(ii);
                if !lone {
                    // The nearest candidate, ties to the lower index.
                    let mut best = 0;
                    let mut bd = f64::INFINITY;
                    for (c, p) in pc.iter().enumerate() {
                        let d = (x - p[0]).powi(2) + (y - p[1]).powi(2) + (z - p[2]).powi(2);
                        if d < bd {
                            bd = d;
                            best = c;
                        }
                    }
                    if cs[best] != it.site {
                        continue;
                    }
                }
                let r = [x - ps[0], y - ps[1], z - ps[2]];
                let dd = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
                let idx = (base + ii) as u32;
                if (whole || dd <= reach2) && nearer(dd, idx, out.nearest) {
                    out.nearest = (dd, idx);
                }
                out.mass += phi;
                out.first[0] += phi * x;
                out.first[1] += phi * y;
                out.first[2] += phi * z;
                if far {
                    continue;
                }
                if dd <= near2 {
                    out.near_mass += phi;
                    out.near_first[0] += phi * x;
                    out.near_first[1] += phi * y;
                    out.near_first[2] += phi * z;
                }
                if dd <= view2 && dd > 0.0 {
                    let w = phi / dd.sqrt();
                    out.view[0] += w * r[0];
                    out.view[1] += w * r[1];
                    out.view[2] += w * r[2];
                }
            }
        }
    }
    out
}
