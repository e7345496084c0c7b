//! The by-parts quadrature (`model::quadrature`) on the CPU: the footprint
//! gather that computes `∇h'` at every footprint voxel by central
//! differences of the zero-extended `h'(C* − Q́_i)`, and the ghost-layer
//! terms at the faces of `D`. Same footprint, split and deposit lists as the
//! midpoint gather (`local_terms_one`); the twin of
//! `field::reference::local_terms_reference` with `Quadrature::ByParts`.

use super::{Footprint, Scratch, SubLookup};
use crate::field::batch_kernel::Isa;
use crate::field::byparts_kernel::footprint_terms_by_parts;
use crate::field::footprint::{for_each_ball_row, front_of};
use crate::field::{AgentView, Ball, Grid};
use crate::model::coverage::{h_prime, LocalIntegrals};
use crate::model::quadrature::{by_parts_terms, central_gradient};
use crate::model::sensing::{sensing_in, SensorFrame};

/// `h'(C* − Q)` of voxel `idx` at centre `x`, zero inside any of `balls`.
#[inline]
fn hp_at(q: &[f32], target: f64, balls: &[Ball], idx: usize, x: [f64; 3]) -> f64 {
    if !balls.is_empty() && balls.iter().any(|b| b.contains(x)) {
        0.0
    } else {
        h_prime(target - q[idx] as f64)
    }
}

/// Writes `h'` of the voxels `i0 − pad ..= i1 + pad` of row `(j, k)` into
/// `out` (zero for voxels outside the grid); `j`, `k` may lie outside it.
#[allow(clippy::too_many_arguments)]
fn hp_row(
    grid: &Grid,
    q: &[f32],
    target: f64,
    balls: &[Ball],
    (j, k): (i64, i64),
    (i0, i1): (usize, usize),
    pad: usize,
    out: &mut Vec<f64>,
) {
    out.clear();
    let len = i1 - i0 + 1 + 2 * pad;
    let (nx, ny, nz) = (grid.n[0] as i64, grid.n[1] as i64, grid.n[2] as i64);
    if j < 0 || j >= ny || k < 0 || k >= nz {
        out.resize(len, 0.0);
        return;
    }
    let (j, k) = (j as usize, k as usize);
    let h = grid.h;
    let (y, z) = (
        grid.min[1] + (j as f64 + 0.5) * h,
        grid.min[2] + (k as f64 + 0.5) * h,
    );
    let base = grid.index(0, j, k);
    for t in 0..len {
        let i = i0 as i64 + t as i64 - pad as i64;
        if i < 0 || i >= nx {
            out.push(0.0);
        } else {
            let x = grid.min[0] + (i as f64 + 0.5) * h;
            out.push(hp_at(q, target, balls, base + i as usize, [x, y, z]));
        }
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
    let s = &view.sensor;
    let fr = SensorFrame::new(s);
    fp.sensor = Some(*s);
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
    idx_u.clear();
    sub_u.clear();
    idx_c.clear();
    pts.clear();
    grads.clear();
    cov.clear();
    let [hc, hym, hyp, hzm, hzp] = hp;
    for row in rows.iter() {
        // Balls that can hold a voxel of this row or of its four neighbour rows.
        near.clear();
        near.extend(view.balls.iter().filter(|b| {
            let (by, bz) = (row.y - b.centre[1], row.z - b.centre[2]);
            let r = b.radius + 1.5 * h;
            by * by + bz * bz <= r * r
        }));
        let (j, k) = (row.j as i64, row.k as i64);
        let span = (row.i0, row.i1);
        hp_row(grid, q, target, near, (j, k), span, 1, hc);
        hp_row(grid, q, target, near, (j - 1, k), span, 0, hym);
        hp_row(grid, q, target, near, (j + 1, k), span, 0, hyp);
        hp_row(grid, q, target, near, (j, k - 1), span, 0, hzm);
        hp_row(grid, q, target, near, (j, k + 1), span, 0, hzp);
        let (dy, dz) = (row.y - s.p[1], row.z - s.p[2]);
        let sub_row = lookup.row(row.j, row.k);
        for (t, i) in (row.i0..=row.i1).enumerate() {
            let idx = row.base + i;
            let xc = grid.min[0] + (i as f64 + 0.5) * h;
            let x = xc - s.p[0];
            let inball = !near.is_empty() && near.iter().any(|b| b.contains([xc, row.y, row.z]));
            let w = if inball {
                -1.0
            } else {
                target - q[idx] as f64
            };
            let g = central_gradient(
                [hc[t], hym[t], hzm[t]],
                [hc[t + 2], hyp[t], hzp[t]],
                h,
            );
            if w > 0.0 || g != [0.0; 3] {
                pts.push(x, dy, dz, w);
                grads.push_point([g[0], g[1], g[2], 0.0]);
                idx_u.push(idx as u32);
                sub_u.push(sub_row + lookup.x[i]);
            } else {
                cov.push([x, dy, dz], fr.range2);
                idx_c.push(idx as u32);
            }
        }
    }
    fp.n_u = idx_u.len();
    fp.n_c = idx_c.len();
    let Footprint { s_u, s_c, .. } = fp;
    pts.pad(far);
    grads.pad_with([0.0; 4]);
    cov.pad(far, fr.range2);
    s_u.resize(pts.len(), 0.0);
    s_c.resize(cov.len(), 0.0);
    let mut terms = footprint_terms_by_parts(isa, &fr, pts, grads, s_u);
    crate::field::batch_kernel::footprint_s(isa, &fr, cov, s_c);
    terms.add(&face_terms(grid, q, target, view, &fr, ks));
    terms.scaled(grid.cell_volume())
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
                    let (gp, th, ps) = by_parts_terms(sv, g, r, fr.pitch);
                    for k in 0..3 {
                        li.grad_p[k] += gp[k];
                    }
                    li.d_theta += th;
                    li.d_psi += ps;
                }
            }
        }
    }
    li
}
