//! The by-parts quadrature (`model::quadrature`) on the CPU: the footprint
//! gather that computes `∇h'` at every footprint voxel by central
//! differences of the zero-extended `h'(C* − Q́_i)`, and the ghost-layer
//! terms at the faces of `D`. Same footprint, split and deposit lists as the
//! midpoint gather (`local_terms_one`); the twin of
//! `field::reference::local_terms_reference` with `Quadrature::ByParts`.

use super::{mark_augmented, prefetch, Footprint, Scratch, SubLookup, PREFETCH_ROWS};
use crate::field::batch_kernel::{Isa, IsaKind};
use crate::field::byparts_kernel::footprint_terms_by_parts;
use crate::field::footprint::{for_each_ball_row, front_of, Row};
use crate::field::{AgentView, Ball, Grid};
use crate::model::coverage::{penalty_prime, LocalIntegrals};
use crate::model::quadrature::{by_parts_terms, central_gradient};
use crate::model::sensing::{sensing_in, SensorFrame};

/// `h'(C* − Q)` of voxel `idx` at centre `x`, zero inside any of `balls`.
#[inline]
fn hp_at(q: &[f32], target: f64, balls: &[Ball], idx: usize, x: [f64; 3]) -> f64 {
    if !balls.is_empty() && balls.iter().any(|b| b.contains(x)) {
        0.0
    } else {
        penalty_prime(target - q[idx] as f64)
    }
}

/// `h'(C* − Q́_i)` on the x-lines around one slab of a footprint, each line
/// computed once however many rows read it (a row reads its own line and
/// its four neighbours'): zero outside the grid and inside the balls.
#[derive(Clone, Debug, Default)]
pub struct HpLines {
    /// First voxel index `i` of every line, and the line length.
    ib: i64,
    ni: usize,
    /// The `(j, k)` box of lines: origin and size.
    jb: i64,
    kb: i64,
    nj: usize,
    nk: usize,
    /// Per `(j, k)` cell of the box: the line's offset in `data` (or `NONE`).
    slot: Vec<u32>,
    /// Per cell: the voxels `i` the rows read (the rest of the line stays 0).
    need: Vec<(i64, i64)>,
    data: Vec<f64>,
    /// Balls near the current line.
    near: Vec<Ball>,
}

const NONE: u32 = u32::MAX;

/// `h'(w)` for a finite `w`, the same bits as `model::coverage::penalty_prime`
/// (whose `max` also handles NaN, which keeps it from vectorizing).
#[inline(always)]
fn h_prime_finite(w: f64) -> f64 {
    let m = if w > 0.0 { w } else { 0.0 };
    3.0 * m * m
}

impl HpLines {
    /// Lines for `rows` and their neighbour rows.
    #[inline(always)] // compiled with the gather's instruction set
    fn build(&mut self, grid: &Grid, q: &[f32], target: f64, balls: &[Ball], rows: &[Row]) {
        self.data.clear();
        let Some(first) = rows.first() else {
            return;
        };
        let (mut i_lo, mut i_hi) = (first.i0, first.i1);
        let (mut j_lo, mut j_hi, mut k_lo, mut k_hi) = (first.j, first.j, first.k, first.k);
        for r in rows {
            i_lo = i_lo.min(r.i0);
            i_hi = i_hi.max(r.i1);
            j_lo = j_lo.min(r.j);
            j_hi = j_hi.max(r.j);
            k_lo = k_lo.min(r.k);
            k_hi = k_hi.max(r.k);
        }
        self.ib = i_lo as i64 - 1;
        self.ni = i_hi - i_lo + 3;
        self.jb = j_lo as i64 - 1;
        self.kb = k_lo as i64 - 1;
        self.nj = j_hi - j_lo + 3;
        self.nk = k_hi - k_lo + 3;
        self.slot.clear();
        self.slot.resize(self.nj * self.nk, NONE);
        self.need.clear();
        self.need.resize(self.nj * self.nk, (i64::MAX, i64::MIN));
        let (nj, ni) = (self.nj, self.ni);
        for r in rows {
            let (cj, ck) = (
                (r.j as i64 - self.jb) as usize,
                (r.k as i64 - self.kb) as usize,
            );
            for (dj, dk, pad) in [(1, 1, 1), (0, 1, 0), (2, 1, 0), (1, 0, 0), (1, 2, 0)] {
                let c = (ck + dk - 1) * nj + cj + dj - 1;
                self.slot[c] = 0; // marked; assigned below
                let n = &mut self.need[c];
                n.0 = n.0.min(r.i0 as i64 - pad);
                n.1 = n.1.max(r.i1 as i64 + pad);
            }
        }
        let (nx, ny, nz) = (grid.n[0] as i64, grid.n[1] as i64, grid.n[2] as i64);
        let h = grid.h;
        let mut lines = 0usize;
        for sl in self.slot.iter_mut().filter(|sl| **sl != NONE) {
            *sl = (lines * ni) as u32;
            lines += 1;
        }
        self.data.resize(lines * ni, 0.0);
        for c in 0..self.slot.len() {
            if self.slot[c] == NONE {
                continue;
            }
            let off = self.slot[c] as usize;
            let (j, k) = (self.jb + (c % nj) as i64, self.kb + (c / nj) as i64);
            if j < 0 || j >= ny || k < 0 || k >= nz {
                continue;
            }
            let (a, b) = (self.need[c].0.max(0), self.need[c].1.min(nx - 1));
            let base = grid.index(0, j as usize, k as usize);
            let qs = &q[base + a as usize..=base + b as usize];
            let d0 = off + (a - self.ib) as usize;
            let dst = &mut self.data[d0..d0 + qs.len()];
            for (d, &v) in dst.iter_mut().zip(qs) {
                *d = h_prime_finite(target - v as f64);
            }
            let (y, z) = (
                grid.min[1] + (j as f64 + 0.5) * h,
                grid.min[2] + (k as f64 + 0.5) * h,
            );
            self.near.clear();
            self.near.extend(balls.iter().filter(|bl| {
                let (by, bz) = (y - bl.centre[1], z - bl.centre[2]);
                by * by + bz * bz <= bl.radius * bl.radius
            }));
            if !self.near.is_empty() {
                for (t, d) in dst.iter_mut().enumerate() {
                    let x = grid.min[0] + ((a + t as i64) as f64 + 0.5) * h;
                    if self.near.iter().any(|bl| bl.contains([x, y, z])) {
                        *d = 0.0;
                    }
                }
            }
        }
    }

    /// `h'` of voxels `i0 − pad ..` of line `(j, k)` (a line `build` made).
    #[inline]
    fn line(&self, j: i64, k: i64, i0: usize, pad: usize) -> &[f64] {
        let c = (k - self.kb) as usize * self.nj + (j - self.jb) as usize;
        let off = self.slot[c] as usize + (i0 as i64 - pad as i64 - self.ib) as usize;
        &self.data[off..]
    }
}

/// Kernel `local_terms` (by parts) for the slab `ks` of one agent's
/// footprint: the twin of `local_terms_one`, whose split and deposit lists
/// it fills the same way, except that a covered voxel next to an uncovered
/// one (`∇h' ≠ 0`) weighs in the terms too.
#[allow(clippy::too_many_arguments)]
pub fn local_terms_one_by_parts(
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
    match isa.kind() {
        // SAFETY: an `Isa` only comes from `Isa::detect` or
        // `Isa::available`, which check that the CPU has the feature.
        #[cfg(target_arch = "x86_64")]
        IsaKind::Avx2 => unsafe { gather_avx2(args, &fr, scratch, fp) },
        #[cfg(target_arch = "x86_64")]
        IsaKind::Avx512 => unsafe { gather_avx512(args, &fr, scratch, fp) },
        _ => gather(args, &fr, scratch, fp),
    }
    let Scratch {
        pts, cov, grads, ..
    } = scratch;
    let Footprint { s_u, s_c, .. } = fp;
    let mut terms = footprint_terms_by_parts(isa, &fr, pts, grads, s_u);
    crate::field::batch_kernel::footprint_s(isa, &fr, cov, s_c);
    terms.add(&face_terms(grid, q, target, view, &fr, ks));
    terms.scaled(grid.cell_volume())
}

/// What the gather reads: grid, field, target, agent, subdomain lookup, slab.
type GatherArgs<'a> = (
    &'a Grid,
    &'a [f32],
    f64,
    &'a AgentView,
    &'a SubLookup,
    (usize, usize),
);

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn gather_avx2(args: GatherArgs, fr: &SensorFrame, scratch: &mut Scratch, fp: &mut Footprint) {
    gather(args, fr, scratch, fp)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn gather_avx512(args: GatherArgs, fr: &SensorFrame, scratch: &mut Scratch, fp: &mut Footprint) {
    gather(args, fr, scratch, fp)
}

/// The footprint gather of one slab: points, gradients, split and deposit
/// lists (padded to whole chunks), into `scratch` and `fp`.
#[inline(always)]
fn gather(args: GatherArgs, fr: &SensorFrame, scratch: &mut Scratch, fp: &mut Footprint) {
    let (grid, q, target, view, lookup, ks) = args;
    let s = &view.sensor;
    let Scratch {
        rows,
        pts,
        cov,
        near,
        grads,
        hp,
    } = scratch;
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
    let far = 2.0 * s.range + h;
    let Footprint {
        idx_u,
        sub_u,
        idx_c,
        ..
    } = fp;
    pts.clear();
    grads.clear();
    cov.clear();
    let (mut nu, mut nc) = (0usize, 0usize); // entries of idx_u (and sub_u), idx_c
                                             // Away from the faces of D and from every ball, the six neighbours are
                                             // read straight from the field; elsewhere from lines that know both.
    let (nx, ny, nz) = (grid.n[0], grid.n[1], grid.n[2]);
    let direct = rows.iter().all(|r| {
        r.i0 >= 1 && r.i1 + 1 < nx && r.j >= 1 && r.j + 1 < ny && r.k >= 1 && r.k + 1 < nz
    }) && view.balls.iter().all(|b| {
        let d2: f64 = (0..3).map(|a| (b.centre[a] - s.p[a]).powi(2)).sum();
        let reach = b.radius + s.range + 2.0 * h;
        d2 > reach * reach
    });
    if !direct {
        hp.build(grid, q, target, &view.balls, rows);
    }
    let inv = 0.5 / h; // central_gradient's factor
    let plane = nx * ny;
    for (r, row) in rows.iter().enumerate() {
        if let Some(ahead) = rows.get(r + PREFETCH_ROWS) {
            // Rows jump through memory: ask for a later row and its
            // neighbour rows below and above now (large fields miss the cache).
            let c = ahead.base + ahead.i0;
            prefetch(&q[c]);
            if direct {
                prefetch(&q[c - plane]);
                prefetch(&q[c + plane]);
            }
        }
        near.clear();
        near.extend(view.balls.iter().filter(|b| {
            let (by, bz) = (row.y - b.centre[1], row.z - b.centre[2]);
            by * by + bz * bz <= b.radius * b.radius
        }));
        let (j, k) = (row.j as i64, row.k as i64);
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
        let (mut a, mut b) = (0usize, 0usize);
        {
            let [ux, uy, uz, uw] = pts.slots(m);
            let [gx, gy, gz, _] = grads.slots(m);
            let [cx, cy, cz, cc] = cov.slots(m);
            let (ux, uy, uz, uw) = (&mut ux[..m], &mut uy[..m], &mut uz[..m], &mut uw[..m]);
            let (gx, gy, gz) = (&mut gx[..m], &mut gy[..m], &mut gz[..m]);
            let (cx, cy, cz, cc) = (&mut cx[..m], &mut cy[..m], &mut cz[..m], &mut cc[..m]);
            let (iu, su) = (&mut idx_u[nu..nu + m], &mut sub_u[nu..nu + m]);
            let ic = &mut idx_c[nc..nc + m];
            // ∇h' (model::quadrature::central_gradient, same operations);
            // a voxel weighs if uncovered or next to an uncovered one.
            let keep =
                |w: f64, g: (f64, f64, f64)| (w > 0.0) | (g.0 != 0.0) | (g.1 != 0.0) | (g.2 != 0.0);
            if direct {
                let c0 = row.base + row.i0;
                let qx = &q[c0 - 1..c0 + m + 1];
                let (qym, qyp) = (&q[c0 - nx..c0 - nx + m], &q[c0 + nx..c0 + nx + m]);
                let (qzm, qzp) = (
                    &q[c0 - plane..c0 - plane + m],
                    &q[c0 + plane..c0 + plane + m],
                );
                let hq = |v: f32| h_prime_finite(target - v as f64);
                // Three element-wise passes, which vectorize.
                for (t, g) in gx.iter_mut().enumerate() {
                    *g = (hq(qx[t + 2]) - hq(qx[t])) * inv;
                }
                for (g, (&p, &n)) in gy.iter_mut().zip(qyp.iter().zip(qym)) {
                    *g = (hq(p) - hq(n)) * inv;
                }
                for (g, (&p, &n)) in gz.iter_mut().zip(qzp.iter().zip(qzm)) {
                    *g = (hq(p) - hq(n)) * inv;
                }
            } else {
                let hc = &hp.line(j, k, row.i0, 1)[..m + 2];
                let (hym, hyp) = (
                    &hp.line(j - 1, k, row.i0, 0)[..m],
                    &hp.line(j + 1, k, row.i0, 0)[..m],
                );
                let (hzm, hzp) = (
                    &hp.line(j, k - 1, row.i0, 0)[..m],
                    &hp.line(j, k + 1, row.i0, 0)[..m],
                );
                for (t, g) in gx.iter_mut().enumerate() {
                    *g = (hc[t + 2] - hc[t]) * inv;
                }
                for (g, (&p, &n)) in gy.iter_mut().zip(hyp.iter().zip(hym)) {
                    *g = (p - n) * inv;
                }
                for (g, (&p, &n)) in gz.iter_mut().zip(hzp.iter().zip(hzm)) {
                    *g = (p - n) * inv;
                }
            }
            let n_keep = (0..m)
                .map(|t| keep(target - qrow[t] as f64, (gx[t], gy[t], gz[t])) as u32)
                .sum::<u32>() as usize;
            let i0 = row.i0 as u32;
            let x_of = |t: usize| grid.min[0] + ((i0 + t as u32) as f64 + 0.5) * h - s.p[0];
            let (range2, yz2) = (fr.range2, dy * dy + dz * dz);
            if n_keep == m {
                // Every voxel weighs (early in a run): fill in bulk.
                for (t, v) in ux.iter_mut().enumerate() {
                    *v = x_of(t);
                }
                uy.fill(dy);
                uz.fill(dz);
                for (v, &qv) in uw.iter_mut().zip(qrow) {
                    *v = target - qv as f64;
                }
                for (t, v) in iu.iter_mut().enumerate() {
                    *v = base + t as u32;
                }
                for (v, &x) in su.iter_mut().zip(xsub) {
                    *v = sub_row + x;
                }
                a = m;
            } else if n_keep == 0 {
                for (t, (v, c)) in cx.iter_mut().zip(cc.iter_mut()).enumerate() {
                    let x = x_of(t);
                    *v = x as f32;
                    *c = (range2 - (x * x + yz2)) as f32;
                }
                cy.fill(dy as f32);
                cz.fill(dz as f32);
                for (t, v) in ic.iter_mut().enumerate() {
                    *v = base + t as u32;
                }
                b = m;
            } else {
                for t in 0..m {
                    let x = x_of(t);
                    let w = target - qrow[t] as f64;
                    let kt = keep(w, (gx[t], gy[t], gz[t]));
                    // Compacts in place: a ≤ t, so slot t is read before written.
                    ux[a] = x;
                    uy[a] = dy;
                    uz[a] = dz;
                    uw[a] = w;
                    (gx[a], gy[a], gz[a]) = (gx[t], gy[t], gz[t]);
                    iu[a] = base + t as u32;
                    su[a] = sub_row + xsub[t];
                    cx[b] = x as f32;
                    cy[b] = dy as f32;
                    cz[b] = dz as f32;
                    cc[b] = (range2 - (x * x + yz2)) as f32;
                    ic[b] = base + t as u32;
                    a += kt as usize;
                    b += !kt as usize;
                }
            }
            // (Their ∇h' already saw the balls.)
            mark_augmented(grid, row, base, near, &mut uw[..a], &iu[..a]);
        }
        pts.advance(a);
        grads.advance(a);
        cov.advance(b);
        nu += a;
        nc += b;
    }
    fp.n_u = nu;
    fp.n_c = nc;
    let Footprint { s_u, s_c, .. } = fp;
    pts.pad(far);
    grads.pad_with([0.0; 4]);
    cov.pad(far, fr.range2);
    s_u.resize(pts.len(), 0.0);
    s_c.resize(cov.len(), 0.0);
}

/// The ghost-layer voxels just outside `D` (not yet times `h³`): at a ghost
/// voxel across a face from the inner voxel `v`, `∇h'` of the zero-extended
/// field is `±h'(v)/2h` along the face normal (the boundary term
/// `−∮ h' S n dA` of the integration by parts). Ghost voxels are assigned to
/// the slab of their inner voxel's `k`.
pub(super) fn face_terms(
    grid: &Grid,
    q: &[f32],
    target: f64,
    view: &AgentView,
    fr: &SensorFrame,
    ks: (usize, usize),
) -> LocalIntegrals {
    let s = &view.sensor;
    let h = grid.h;
    let mut li = LocalIntegrals::default();
    for a in 0..3 {
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        for high in [false, true] {
            let inner_a = if high { grid.n[a] - 1 } else { 0 };
            let ghost_a = if high { grid.n[a] as f64 } else { -1.0 };
            let xa = grid.min[a] + (ghost_a + 0.5) * h;
            if (xa - s.p[a]).abs() > s.range {
                continue;
            }
            let (Some((b0, b1)), Some((c0, c1))) = (
                grid.span(b, s.p[b] - s.range, s.p[b] + s.range),
                grid.span(c, s.p[c] - s.range, s.p[c] + s.range),
            ) else {
                continue;
            };
            for ic in c0..=c1 {
                for ib in b0..=b1 {
                    let mut v = [0usize; 3];
                    v[a] = inner_a;
                    v[b] = ib;
                    v[c] = ic;
                    if v[2] < ks.0 || v[2] >= ks.1 {
                        continue;
                    }
                    let mut x = grid.centre(v[0], v[1], v[2]);
                    x[a] = xa;
                    let sv = sensing_in(fr, x);
                    if sv <= 0.0 {
                        continue;
                    }
                    let inner = grid.centre(v[0], v[1], v[2]);
                    let idx = grid.index(v[0], v[1], v[2]);
                    let hpv = hp_at(q, target, &view.balls, idx, inner);
                    if hpv == 0.0 {
                        continue;
                    }
                    let (mut minus, mut plus) = ([0.0; 3], [0.0; 3]);
                    if high {
                        minus[a] = hpv;
                    } else {
                        plus[a] = hpv;
                    }
                    let g = central_gradient(minus, plus, h);
                    let r = [x[0] - s.p[0], x[1] - s.p[1], x[2] - s.p[2]];
                    li.add_gradient(by_parts_terms(sv, g, r, fr.pitch));
                }
            }
        }
    }
    li
}
