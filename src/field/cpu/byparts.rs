//! The by-parts quadrature (`model::quadrature`) on the CPU: the footprint
//! gather that computes `∇h'` at every footprint voxel by central
//! differences of the zero-extended `h'(C* − Q́_i)`, and the ghost-layer
//! terms at the faces of `D`. Same footprint, split and deposit lists as the
//! midpoint gather (`local_terms_one`); the twin of
//! `field::reference::local_terms_reference` with `Quadrature::ByParts`.
//!
//! A slab's rows are a few voxels long, so the gather lays the whole slab
//! out first (one fused loop per row) and runs the gradients and the split
//! over it in long loops; the split moves whole blocks of eight points when
//! they all weigh or all do not. On AVX-512 the split runs by compress
//! stores (`cpu/split.rs`); away from every ball each row goes through all
//! three steps in one pass, on AVX-512 (`cpu/direct512.rs`) and AVX2
//! (`cpu/direct256.rs`), at the faces of `D` too; these passes are their
//! portable form.

use super::gather::{balls_far, GatherArgs};
use super::split::{keep, split, PACK_SLACK};
use super::{prefetch, Footprint, Scratch, SubLookup, PREFETCH_ROWS};
use crate::field::batch_kernel::Isa;
use crate::field::byparts_kernel::footprint_terms_by_parts;
use crate::field::footprint::{for_each_ball_row, front_of, Row};
use crate::field::isa::isa_dispatch;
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
/// its four neighbours'): zero outside the grid and inside the balls. The
/// lines sit in a dense box, so the neighbours of a value are at fixed
/// strides (`1`, [`HpLines::sy`], [`HpLines::sz`]); only the voxels the rows
/// read are written.
#[derive(Clone, Debug, Default)]
pub struct HpLines {
    /// The box's origin `(i, j, k)` and size.
    ib: i64,
    jb: i64,
    kb: i64,
    ni: usize,
    nj: usize,
    nk: usize,
    /// Per `(j, k)` line of the box: the voxels `i` the rows read (empty
    /// when none).
    need: Vec<(i64, i64)>,
    data: Vec<f64>,
    /// Balls near the current line.
    near: Vec<Ball>,
}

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
        self.need.clear();
        self.need.resize(self.nj * self.nk, (i64::MAX, i64::MIN));
        let nj = self.nj;
        for r in rows {
            let (cj, ck) = (
                (r.j as i64 - self.jb) as usize,
                (r.k as i64 - self.kb) as usize,
            );
            for (dj, dk, pad) in [(1, 1, 1), (0, 1, 0), (2, 1, 0), (1, 0, 0), (1, 2, 0)] {
                let n = &mut self.need[(ck + dk - 1) * nj + cj + dj - 1];
                n.0 = n.0.min(r.i0 as i64 - pad);
                n.1 = n.1.max(r.i1 as i64 + pad);
            }
        }
        // Only the read voxels are written, so the box is never cleared.
        let len = self.ni * self.nj * self.nk;
        if self.data.len() < len {
            self.data.resize(len, 0.0);
        }
        let (nx, ny, nz) = (grid.n[0] as i64, grid.n[1] as i64, grid.n[2] as i64);
        let h = grid.h;
        for c in 0..self.need.len() {
            let (lo, hi) = self.need[c];
            if lo > hi {
                continue;
            }
            let (j, k) = (self.jb + (c % nj) as i64, self.kb + (c / nj) as i64);
            let line = c * self.ni;
            let dst =
                &mut self.data[line + (lo - self.ib) as usize..=line + (hi - self.ib) as usize];
            if j < 0 || j >= ny || k < 0 || k >= nz {
                dst.fill(0.0);
                continue;
            }
            // Voxels lo..=hi, of which a..=b lie in the grid.
            let (a, b) = (lo.max(0), hi.min(nx - 1));
            let (pre, rest) = dst.split_at_mut((a - lo) as usize);
            pre.fill(0.0);
            let (mid, post) = rest.split_at_mut((b + 1 - a) as usize);
            post.fill(0.0);
            let base = grid.index(0, j as usize, k as usize);
            let qs = &q[base + a as usize..=base + b as usize];
            for (d, &v) in mid.iter_mut().zip(qs) {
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
                for (t, d) in mid.iter_mut().enumerate() {
                    let x = grid.min[0] + ((a + t as i64) as f64 + 0.5) * h;
                    if self.near.iter().any(|bl| bl.contains([x, y, z])) {
                        *d = 0.0;
                    }
                }
            }
        }
    }

    /// Position of voxel `(i, j, k)` (inside the box) in [`HpLines::values`].
    #[inline]
    fn index(&self, i: usize, j: usize, k: usize) -> usize {
        let (i, j, k) = (i as i64 - self.ib, j as i64 - self.jb, k as i64 - self.kb);
        ((k as usize * self.nj) + j as usize) * self.ni + i as usize
    }

    /// The box's values (those the rows read are set).
    #[inline]
    fn values(&self) -> &[f64] {
        &self.data
    }

    /// Stride between lines `j` and `j + 1`.
    #[inline]
    fn sy(&self) -> usize {
        self.ni
    }

    /// Stride between lines `k` and `k + 1`.
    #[inline]
    fn sz(&self) -> usize {
        self.ni * self.nj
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
    let fr = &fr;
    isa_dispatch!(isa, fn(args: GatherArgs, fr: &SensorFrame, scratch: &mut Scratch, fp: &mut Footprint) =>
        gather::<false, false>, gather::<false, true>, gather::<true, false>);
    let Scratch {
        pts, cov, grads, ..
    } = scratch;
    let Footprint { s_u, s_c, .. } = fp;
    let mut terms = footprint_terms_by_parts(isa, fr, pts, grads, s_u);
    crate::field::batch_kernel::footprint_s(isa, fr, cov, s_c);
    terms.add(&face_terms(grid, q, target, view, fr, ks));
    terms.scaled(grid.cell_volume())
}

/// The footprint gather of one slab: points, gradients, split and deposit
/// lists (padded to whole chunks), into `scratch` and `fp`.
///
/// Rows are short (a few voxels each), so only one fused loop runs per row:
/// it lays every voxel of the slab out as a candidate point. The
/// gradients and the split then run once over the whole slab, reading the
/// six neighbours of each point at fixed strides: from the field itself
/// away from the faces of `D` and from every ball, and from [`HpLines`]
/// elsewhere. With `COMPRESS` (only in an AVX-512 build) the split runs by
/// compress stores; with `COMPRESS` or `PACK` (only in an AVX2 build), away
/// from every ball, the one pass replaces all three steps.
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
        grads,
        hp,
        src,
        aug,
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
    // Away from the faces of D and from every ball, the six neighbours are
    // read straight from the field; elsewhere from lines that know both.
    // On AVX-512 and AVX2, away from every ball, the one pass reads them
    // straight from the field at the faces too (zero outside D).
    let (nx, ny, nz) = (grid.n[0], grid.n[1], grid.n[2]);
    let balls_far = balls_far(grid, view);
    let one_pass =
        (COMPRESS || PACK) && balls_far && cfg!(target_arch = "x86_64") && nx <= i32::MAX as usize;
    let direct = balls_far
        && rows.iter().all(|r| {
            r.i0 >= 1 && r.i1 + 1 < nx && r.j >= 1 && r.j + 1 < ny && r.k >= 1 && r.k + 1 < nz
        });
    if !direct && !one_pass {
        hp.build(grid, q, target, &view.balls, rows);
    }
    let n: usize = rows.iter().map(|r| r.i1 + 1 - r.i0).sum();
    let len = n + if one_pass { PACK_SLACK } else { 0 };
    for v in [&mut *idx_u, &mut *sub_u, &mut *idx_c, &mut *src] {
        if v.len() < len {
            v.resize(len, 0);
        }
    }
    let marks = !direct && !one_pass && !view.balls.is_empty();
    if marks {
        aug.clear();
        aug.resize(n, false);
    }
    let [ux, uy, uz, uw] = pts.slots(len);
    let [gx, gy, gz, _] = grads.slots(len);
    let [cx, cy, cz, cc] = cov.slots(len);
    let (iu, su, ic, src) = (
        &mut idx_u[..len],
        &mut sub_u[..len],
        &mut idx_c[..len],
        &mut src[..len],
    );
    let (a, b) = if one_pass {
        // One pass per row, straight into the columns (cpu/direct512.rs,
        // cpu/direct256.rs).
        // SAFETY: COMPRESS only in gather_avx512, whose CPU has AVX-512F,
        // PACK only in gather_avx2, whose CPU has AVX2.
        #[cfg(target_arch = "x86_64")]
        unsafe {
            use super::direct512::{rows_direct, Columns, Frame};
            let frame = Frame {
                p: s.p,
                target,
                range2: fr.range2,
            };
            let out = Columns {
                u: [ux, uy, uz, uw],
                g: [gx, gy, gz],
                ids: [iu, su],
                c: [cx, cy, cz, cc],
                ic,
            };
            if COMPRESS {
                rows_direct::<true>(grid, q, lookup, rows, frame, out)
            } else {
                super::direct256::rows_direct_avx2::<true>(grid, q, lookup, rows, frame, out)
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        unreachable!("COMPRESS only on x86_64")
    } else {
        let (ux, uy, uz, uw) = (&mut ux[..n], &mut uy[..n], &mut uz[..n], &mut uw[..n]);
        let (gx, gy, gz) = (&mut gx[..n], &mut gy[..n], &mut gz[..n]);
        let (cx, cy, cz, cc) = (&mut cx[..n], &mut cy[..n], &mut cz[..n], &mut cc[..n]);
        let (iu, su, ic, src) = (&mut iu[..n], &mut su[..n], &mut ic[..n], &mut src[..n]);
        // Pass 1, per row: every voxel as a candidate point (offset from the
        // apex, raw weight, index, subdomain, where its h' neighbours are).
        let plane = nx * ny;
        let mut o = 0;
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
            let m = row.i1 + 1 - row.i0;
            let (dy, dz) = (row.y - s.p[1], row.z - s.p[2]);
            let qrow = &q[row.base + row.i0..=row.base + row.i1];
            let base = (row.base + row.i0) as u32;
            // Where the row's h' neighbours are read: the field itself (at the
            // voxel's index) when direct, else the lines' box.
            let from = if direct {
                base
            } else {
                hp.index(row.i0, row.j, row.k) as u32
            };
            let sub_row = lookup.row(row.j, row.k);
            let xsub = &lookup.x[row.i0..=row.i1];
            let i0 = row.i0 as u32; // u32 → f64 is one instruction, usize → f64 is not
            let r = o..o + m;
            let ids = [&mut iu[r.clone()], &mut su[r.clone()], &mut src[r.clone()]];
            let consts = RowConsts {
                x_min: grid.min[0],
                px: s.p[0],
                h,
                i0,
                dy,
                dz,
                target,
                base,
                sub_row,
                from,
            };
            let pts = [
                &mut ux[r.clone()],
                &mut uy[r.clone()],
                &mut uz[r.clone()],
                &mut uw[r.clone()],
            ];
            if direct {
                fill_row::<false>(pts, ids, qrow, xsub, consts);
            } else {
                fill_row::<true>(pts, ids, qrow, xsub, consts);
            }
            if marks {
                // Augmented voxels (inside a ball that reaches the row): their
                // weight becomes −1 once the split has seen the raw one.
                near.clear();
                near.extend(view.balls.iter().filter(|b| {
                    let (by, bz) = (row.y - b.centre[1], row.z - b.centre[2]);
                    by * by + bz * bz <= b.radius * b.radius
                }));
                if !near.is_empty() {
                    for (t, f) in aug[r].iter_mut().enumerate() {
                        let xc = grid.min[0] + ((row.i0 + t) as f64 + 0.5) * h;
                        *f = near.iter().any(|b| b.contains([xc, row.y, row.z]));
                    }
                }
            }
            o += m;
        }
        // Pass 2, over the slab: ∇h' (model::quadrature::central_gradient, same
        // operations) from the neighbours at strides 1, sy, sz.
        let inv = 0.5 / h; // central_gradient's factor
        let (gx, gy, gz) = (&mut gx[..n], &mut gy[..n], &mut gz[..n]);
        if direct {
            assert!(iu
                .iter()
                .all(|&c| c as usize >= plane && c as usize + plane < q.len()));
            // SAFETY: checked just above.
            unsafe {
                grads_at(
                    q,
                    iu,
                    [1, nx, plane],
                    inv,
                    |v| h_prime_finite(target - v as f64),
                    [gx, gy, gz],
                )
            };
        } else {
            let (v, sy, sz) = (hp.values(), hp.sy(), hp.sz());
            assert!(src
                .iter()
                .all(|&c| c as usize >= sz && c as usize + sz < v.len()));
            // SAFETY: checked just above.
            unsafe { grads_at(v, src, [1, sy, sz], inv, |v| v, [gx, gy, gz]) };
        }
        // Pass 3, over the slab: a voxel weighs if uncovered or next to an
        // uncovered one; the others only take the deposit.
        let range2 = fr.range2;
        let (a, b) = if COMPRESS && !marks && cfg!(target_arch = "x86_64") {
            // SAFETY: COMPRESS only in gather_avx512, whose CPU has AVX-512F.
            #[cfg(target_arch = "x86_64")]
            unsafe {
                super::split::split_compress(
                    [&mut ux[..n], &mut uy[..n], &mut uz[..n], &mut uw[..n]],
                    [gx, gy, gz],
                    [&mut iu[..n], &mut su[..n]],
                    [&mut cx[..n], &mut cy[..n], &mut cz[..n], &mut cc[..n]],
                    &mut ic[..n],
                    range2,
                )
            }
            #[cfg(not(target_arch = "x86_64"))]
            unreachable!("COMPRESS only on x86_64")
        } else {
            let n_keep = (0..n)
                .map(|t| keep(uw[t], gx[t], gy[t], gz[t]) as u32)
                .sum::<u32>() as usize;
            if n_keep == n {
                // Every voxel weighs (early in a run).
                (n, 0)
            } else {
                let aug = if marks { Some(&mut aug[..n]) } else { None };
                split(
                    [&mut ux[..n], &mut uy[..n], &mut uz[..n], &mut uw[..n]],
                    [gx, gy, gz],
                    [&mut iu[..n], &mut su[..n]],
                    aug,
                    [&mut cx[..n], &mut cy[..n], &mut cz[..n], &mut cc[..n]],
                    &mut ic[..n],
                    range2,
                )
            }
        };
        (a, b)
    };
    if marks {
        // (Their ∇h' already saw the balls.)
        for (w, &f) in uw[..a].iter_mut().zip(&aug[..a]) {
            if f {
                *w = -1.0;
            }
        }
    }
    pts.advance(a);
    grads.advance(a);
    cov.advance(b);
    fp.n_u = a;
    fp.n_c = b;
    let Footprint { s_u, s_c, .. } = fp;
    pts.pad(far);
    grads.pad_with([0.0; 4]);
    cov.pad(far, fr.range2);
    s_u.resize(pts.len(), 0.0);
    s_c.resize(cov.len(), 0.0);
}

/// What one row of a slab shares: voxel `i` lies `x_min + (i + ½)h − px`
/// from the apex along x (in that order of operations), the row's offsets `dy, dz`
/// from the apex, the target, and the row's first voxel index, subdomain
/// (less `x[i]`) and position in the `h'` source.
struct RowConsts {
    x_min: f64,
    px: f64,
    h: f64,
    i0: u32,
    dy: f64,
    dz: f64,
    target: f64,
    base: u32,
    sub_row: u32,
    from: u32,
}

/// Lay out the voxels of one row as candidate points: offsets from the
/// apex and raw weights (`pts`), index, subdomain and, with `SRC`, `h'`
/// source position (`ids`; without, the third slice is not touched: the
/// source is the index itself). A function of its own so that the compiler
/// knows the slices apart (and vectorizes).
#[inline(always)]
fn fill_row<const SRC: bool>(
    pts: [&mut [f64]; 4],
    ids: [&mut [u32]; 3],
    qrow: &[f32],
    xsub: &[u32],
    c: RowConsts,
) {
    let [ux, uy, uz, uw] = pts;
    let [iu, su, sr] = ids;
    let m = qrow.len();
    let (ux, uy, uz, uw) = (&mut ux[..m], &mut uy[..m], &mut uz[..m], &mut uw[..m]);
    let (iu, su, xsub) = (&mut iu[..m], &mut su[..m], &xsub[..m]);
    let sr = if SRC { &mut sr[..m] } else { sr };
    for t in 0..m {
        ux[t] = c.x_min + ((c.i0 + t as u32) as f64 + 0.5) * c.h - c.px;
        uy[t] = c.dy;
        uz[t] = c.dz;
        uw[t] = c.target - qrow[t] as f64;
        iu[t] = c.base + t as u32;
        su[t] = c.sub_row + xsub[t];
        if SRC {
            sr[t] = c.from + t as u32;
        }
    }
}

/// `∇h'` by central differences (`model::quadrature::central_gradient`, the
/// same operations) at the points whose `h'` sits at `src[t]` in `v`, read
/// through `hp` (the field's `h'`, or the identity on [`HpLines`]), with its
/// neighbours at `src[t] ± strides[a]` along axis `a`.
///
/// # Safety
/// Every `src[t] ± strides[2]` (the largest stride) is an index of `v`.
#[inline(always)]
unsafe fn grads_at<T: Copy>(
    v: &[T],
    src: &[u32],
    strides: [usize; 3],
    inv: f64,
    hp: impl Fn(T) -> f64,
    g: [&mut [f64]; 3],
) {
    let [gx, gy, gz] = g;
    let n = src.len();
    let (gx, gy, gz) = (&mut gx[..n], &mut gy[..n], &mut gz[..n]);
    let [sx, sy, sz] = strides;
    // SAFETY: the caller's promise.
    let at = |c: usize| hp(unsafe { *v.get_unchecked(c) });
    for t in 0..n {
        let c = src[t] as usize;
        gx[t] = (at(c + sx) - at(c - sx)) * inv;
        gy[t] = (at(c + sy) - at(c - sy)) * inv;
        gz[t] = (at(c + sz) - at(c - sz)) * inv;
    }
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
            let (Some(sb), Some(sc)) = (
                grid.span(b, s.p[b] - s.range, s.p[b] + s.range),
                grid.span(c, s.p[c] - s.range, s.p[c] + s.range),
            ) else {
                continue;
            };
            // Only the face voxels of this slab's k (in the same order).
            let in_slab = |axis: usize, (lo, hi): (usize, usize)| {
                if axis == 2 {
                    (lo.max(ks.0), hi.min(ks.1.saturating_sub(1)))
                } else {
                    (lo, hi)
                }
            };
            let ((b0, b1), (c0, c1)) = (in_slab(b, sb), in_slab(c, sc));
            if ks.0 >= ks.1 || (a == 2 && !(ks.0..ks.1).contains(&inner_a)) {
                continue;
            }
            for ic in c0..=c1 {
                for ib in b0..=b1 {
                    let mut v = [0usize; 3];
                    v[a] = inner_a;
                    v[b] = ib;
                    v[c] = ic;
                    debug_assert!(ks.0 <= v[2] && v[2] < ks.1);
                    // h' first: a covered face voxel (the common case once
                    // covered) skips the sensing function's acos.
                    let inner = grid.centre(v[0], v[1], v[2]);
                    let idx = grid.index(v[0], v[1], v[2]);
                    let hpv = hp_at(q, target, &view.balls, idx, inner);
                    if hpv == 0.0 {
                        continue;
                    }
                    let mut x = inner;
                    x[a] = xa;
                    let sv = sensing_in(fr, x);
                    if sv <= 0.0 {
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
