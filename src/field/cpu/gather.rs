//! The midpoint gather of the CPU backend (`Quadrature::Midpoint`, and the
//! agents whose gradient terms are not needed by parts): the footprint rows
//! of one slab into flat arrays, split into uncovered and covered voxels,
//! and the fused kernel over them (`batch_kernel`). On AVX-512 and AVX2,
//! away from every ball, each row is laid out and split in one pass
//! (`cpu/direct512.rs` by compresses in registers stored whole,
//! `cpu/direct256.rs` by a left-pack); the row loop here is its portable
//! form.

use super::split::PACK_SLACK;
use super::{mark_augmented, prefetch, Footprint, Scratch, SubLookup, PREFETCH_ROWS};
use crate::field::batch_kernel::{footprint_s, footprint_terms, CoveredPoints, Isa, Points};
use crate::field::footprint::{for_each_ball_row, front_of, Row};
use crate::field::isa::isa_dispatch;
use crate::field::{AgentView, Ball, Grid};
use crate::model::coverage::LocalIntegrals;
use crate::model::sensing::SensorFrame;

/// Kernel `local_terms` for one slab `ks` of one agent's footprint: the
/// reductions of eq. 12, 15–21 with `w = C* − Q́_i`, and the sensed values
/// for the deposit, left in `fp`. The agent's terms are the sum over its
/// slabs; each slab is summed in a fixed order (deterministic).
#[allow(clippy::too_many_arguments)]
pub fn local_terms_one(
    grid: &Grid,
    q: &[f32],
    target: f64,
    view: &AgentView,
    lookup: &SubLookup,
    ks: (usize, usize),
    isa: Isa,
    scratch: &mut Scratch,
    fp: &mut Footprint,
) -> LocalIntegrals {
    let fr = SensorFrame::new(&view.sensor);
    fp.sensor = Some(view.sensor);
    let args = (grid, q, target, view, lookup, ks);
    let fr = &fr;
    isa_dispatch!(isa, fn(args: GatherArgs, fr: &SensorFrame, scratch: &mut Scratch, fp: &mut Footprint) =>
        gather::<false, false>, gather::<false, true>, gather::<true, false>);
    let Scratch { pts, cov, .. } = scratch;
    let Footprint { s_u, s_c, .. } = fp;
    let terms = footprint_terms(isa, fr, pts, s_u);
    footprint_s(isa, fr, cov, s_c);
    terms.scaled(grid.cell_volume())
}

/// What a gather reads: grid, field, target, agent, subdomain lookup, slab.
pub(super) type GatherArgs<'a> = (
    &'a Grid,
    &'a [f32],
    f64,
    &'a AgentView,
    &'a SubLookup,
    (usize, usize),
);

/// Whether every ball of `view` lies farther from the sensor than its range
/// and two voxels: then no footprint voxel or neighbour of one is in a ball.
pub(super) fn balls_far(grid: &Grid, view: &AgentView) -> bool {
    let s = &view.sensor;
    view.balls.iter().all(|b| {
        let d2: f64 = (0..3).map(|a| (b.centre[a] - s.p[a]).powi(2)).sum();
        let reach = b.radius + s.range + 2.0 * grid.h;
        d2 > reach * reach
    })
}

/// The midpoint gather of one slab: the split and deposit lists (padded to
/// whole chunks), into `scratch` and `fp`. With `COMPRESS` (only in an
/// AVX-512 build) or `PACK` (only in an AVX2 build) and every ball far,
/// each row goes through in one pass (`cpu/direct512.rs`,
/// `cpu/direct256.rs`); `split_rows` is its portable form.
#[inline(always)]
fn gather<const COMPRESS: bool, const PACK: bool>(
    args: GatherArgs,
    fr: &SensorFrame,
    scratch: &mut Scratch,
    fp: &mut Footprint,
) {
    let (grid, q, target, view, lookup, ks) = args;
    let s = &view.sensor;
    let Scratch {
        rows,
        pts,
        cov,
        near,
        ..
    } = scratch;
    // Pass 1: the rows of the slab; pass 2 fills the flat arrays row by row
    // into buffers sized once (short rows make per-row overhead count).
    rows.clear();
    for_each_ball_row(
        grid,
        s.p,
        s.range,
        front_of(fr.axis, s.half_angle),
        ks,
        |row| rows.push(row),
    );
    let h = grid.h;
    let far = 2.0 * s.range + h; // beyond the range: S = 0 for padding
    let Footprint {
        idx_u,
        sub_u,
        idx_c,
        ..
    } = fp;
    // Split the voxels: uncovered ones weigh in the terms (f64, with the
    // gradient); covered ones (Q ≥ C*) only take the deposit (S in f32).
    pts.clear();
    cov.clear();
    let one_pass = (COMPRESS || PACK)
        && cfg!(target_arch = "x86_64")
        && grid.n[0] <= i32::MAX as usize
        && balls_far(grid, view);
    let (nu, nc) = if one_pass {
        let n: usize = rows.iter().map(|r| r.i1 + 1 - r.i0).sum::<usize>() + PACK_SLACK;
        for v in [&mut *idx_u, &mut *sub_u, &mut *idx_c] {
            if v.len() < n {
                v.resize(n, 0);
            }
        }
        let [ux, uy, uz, uw] = pts.slots(n);
        let [cx, cy, cz, cc] = cov.slots(n);
        // SAFETY: COMPRESS only in gather_avx512, whose CPU has AVX-512F,
        // PACK only in gather_avx2, whose CPU has AVX2.
        #[cfg(target_arch = "x86_64")]
        let (a, b) = unsafe {
            use super::direct512::{rows_direct, Columns, Frame};
            let frame = Frame {
                p: s.p,
                target,
                range2: fr.range2,
            };
            let out = Columns {
                u: [ux, uy, uz, uw],
                g: [&mut [], &mut [], &mut []],
                ids: [&mut idx_u[..n], &mut sub_u[..n]],
                c: [cx, cy, cz, cc],
                ic: &mut idx_c[..n],
            };
            if COMPRESS {
                rows_direct::<false>(grid, q, lookup, rows, frame, out)
            } else {
                super::direct256::rows_direct_avx2::<false>(grid, q, lookup, rows, frame, out)
            }
        };
        #[cfg(not(target_arch = "x86_64"))]
        let (a, b) = unreachable!("COMPRESS only on x86_64");
        pts.advance(a);
        cov.advance(b);
        (a, b)
    } else {
        split_rows(args, fr, rows, pts, cov, near, (idx_u, sub_u, idx_c))
    };
    fp.n_u = nu;
    fp.n_c = nc;
    let Footprint { s_u, s_c, .. } = fp;
    pts.pad(far);
    cov.pad(far, fr.range2);
    s_u.resize(pts.len(), 0.0);
    s_c.resize(cov.len(), 0.0);
}

/// The portable split of the rows of one slab into `pts` and `cov` (each
/// cleared) and the entries `ids` (index and subdomain of each uncovered
/// point, index of each covered one); returns how many of each.
#[inline(always)]
fn split_rows(
    args: GatherArgs,
    fr: &SensorFrame,
    rows: &[Row],
    pts: &mut Points,
    cov: &mut CoveredPoints,
    near: &mut Vec<Ball>,
    ids: (&mut Vec<u32>, &mut Vec<u32>, &mut Vec<u32>),
) -> (usize, usize) {
    let (grid, q, target, view, lookup, _) = args;
    let (idx_u, sub_u, idx_c) = ids;
    let (s, h) = (&view.sensor, grid.h);
    let (mut nu, mut nc) = (0usize, 0usize); // entries of idx_u (and sub_u), idx_c
    for (r, row) in rows.iter().enumerate() {
        if let Some(ahead) = rows.get(r + PREFETCH_ROWS) {
            // Rows jump through memory: ask for a later row's first line
            // now, so that its start does not stall (large fields miss the cache).
            prefetch(&q[ahead.base + ahead.i0]);
        }
        let (dy, dz) = (row.y - s.p[1], row.z - s.p[2]);
        let qrow = &q[row.base + row.i0..=row.base + row.i1];
        let m = qrow.len();
        for v in [&mut *idx_u, &mut *sub_u, &mut *idx_c] {
            if v.len() < nu.max(nc) + m {
                v.resize(nu.max(nc) + m, 0);
            }
        }
        let base = (row.base + row.i0) as u32;
        let sub_row = lookup.row(row.j, row.k);
        let xsub = &lookup.x[row.i0..=row.i1];
        // Branch-free split: write each voxel to both sets, keep it in one.
        let (mut a, mut b) = (0usize, 0usize);
        {
            let [ux, uy, uz, uw] = pts.slots(m);
            let [cx, cy, cz, cc] = cov.slots(m);
            let (iu, su) = (&mut idx_u[nu..nu + m], &mut sub_u[nu..nu + m]);
            let ic = &mut idx_c[nc..nc + m];
            let (dy32, dz32) = (dy as f32, dz as f32);
            let i0 = row.i0 as u32; // u32 → f64 is one instruction, usize → f64 is not
            let (ux, uy, uz, uw) = (&mut ux[..m], &mut uy[..m], &mut uz[..m], &mut uw[..m]);
            let (cx, cy, cz, cc) = (&mut cx[..m], &mut cy[..m], &mut cz[..m], &mut cc[..m]);
            // C1 = R² − d² in f64 for covered points (f32 would cancel).
            let (range2, yz2) = (fr.range2, dy * dy + dz * dz);
            let x_of = |k: usize| grid.min[0] + ((i0 + k as u32) as f64 + 0.5) * h - s.p[0];
            // Most rows are all covered or all uncovered: fill those in bulk
            // (vectorized); split the mixed ones voxel by voxel.
            let n_cov = qrow.iter().filter(|&&v| target - v as f64 <= 0.0).count();
            if n_cov == 0 {
                for (k, v) in ux.iter_mut().enumerate() {
                    *v = x_of(k);
                }
                uy.fill(dy);
                uz.fill(dz);
                for (v, &qv) in uw.iter_mut().zip(qrow) {
                    *v = target - qv as f64;
                }
                for (k, v) in iu.iter_mut().enumerate() {
                    *v = base + k as u32;
                }
                for (v, &x) in su.iter_mut().zip(xsub) {
                    *v = sub_row + x;
                }
                a = m;
            } else if n_cov == m {
                for (k, (v, c)) in cx.iter_mut().zip(cc.iter_mut()).enumerate() {
                    let x = x_of(k);
                    *v = x as f32;
                    *c = (range2 - (x * x + yz2)) as f32;
                }
                cy.fill(dy32);
                cz.fill(dz32);
                for (k, v) in ic.iter_mut().enumerate() {
                    *v = base + k as u32;
                }
                b = m;
            }
            let mixed = n_cov != 0 && n_cov != m;
            for (k, &qv) in qrow.iter().enumerate().take(if mixed { m } else { 0 }) {
                let x = x_of(k);
                let w = target - qv as f64;
                let covered = w <= 0.0;
                let idx = base + k as u32;
                let sub = sub_row + xsub[k];
                debug_assert!(a <= k && b <= k && k < m);
                // SAFETY: a, b ≤ k < m, and every slice here is m long.
                unsafe {
                    *ux.get_unchecked_mut(a) = x;
                    *uy.get_unchecked_mut(a) = dy;
                    *uz.get_unchecked_mut(a) = dz;
                    *uw.get_unchecked_mut(a) = w;
                    *iu.get_unchecked_mut(a) = idx;
                    *su.get_unchecked_mut(a) = sub;
                    *cx.get_unchecked_mut(b) = x as f32;
                    *cy.get_unchecked_mut(b) = dy32;
                    *cz.get_unchecked_mut(b) = dz32;
                    *cc.get_unchecked_mut(b) = (range2 - (x * x + yz2)) as f32;
                    *ic.get_unchecked_mut(b) = idx;
                }
                a += !covered as usize;
                b += covered as usize;
            }
            // The balls that can hold a voxel of this row (exact: a ball
            // holds a voxel only if it holds the row's foot (c_x, y, z)).
            near.clear();
            near.extend(view.balls.iter().filter(|b| {
                let (by, bz) = (row.y - b.centre[1], row.z - b.centre[2]);
                by * by + bz * bz <= b.radius * b.radius
            }));
            mark_augmented(grid, row, base, near, &mut uw[..a], &iu[..a]);
        }
        pts.advance(a);
        cov.advance(b);
        nu += a;
        nc += b;
    }
    (nu, nc)
}
