//! The midpoint gather of the CPU backend (`Quadrature::Midpoint`): the
//! footprint rows of one slab into flat arrays, split into uncovered and
//! covered voxels, and the fused kernel over them (`batch_kernel`).

use super::{mark_augmented, prefetch, Footprint, Scratch, SubLookup, PREFETCH_ROWS};
use crate::field::batch_kernel::{footprint_s, footprint_terms, Isa};
use crate::field::footprint::{for_each_ball_row, front_of};
use crate::field::{AgentView, Grid};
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
    let s = &view.sensor;
    let fr = SensorFrame::new(s);
    fp.sensor = Some(*s);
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
    fp.n_u = nu;
    fp.n_c = nc;
    let Footprint { s_u, s_c, .. } = fp;
    pts.pad(far);
    cov.pad(far, fr.range2);
    s_u.resize(pts.len(), 0.0);
    s_c.resize(cov.len(), 0.0);
    let terms = footprint_terms(isa, &fr, pts, s_u);
    footprint_s(isa, &fr, cov, s_c);
    terms.scaled(grid.cell_volume())
}
