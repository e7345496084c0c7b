//! The one-pass footprint rows of `cpu/direct512.rs` on AVX2, which has no
//! compress store: four voxels at a time, the kept and the covered lanes of
//! each block are packed to the front of a register by a permutation from
//! a table (the usual left-pack) and stored whole, so a store may write up
//! to three slots past the last point it keeps (the columns carry
//! [`PACK_SLACK`] spare slots). The same operations on each voxel as
//! `rows_direct`, in the same order, so the same bits.

#![cfg(target_arch = "x86_64")]

use std::arch::x86_64::*;

use super::direct512::{enter_row, Columns, Frame};
use super::split::PACK_SLACK;
use super::SubLookup;
use crate::field::footprint::Row;
use crate::field::Grid;

/// Voxels per block (four `f64` lanes).
const B: usize = 4;

/// For each 4-bit mask, the 32-bit lane indices that move the marked
/// `f64` lanes (two 32-bit halves each) to the front, in order.
const PERM64: [[i32; 8]; 16] = {
    let mut t = [[0i32; 8]; 16];
    let mut m = 0;
    while m < 16 {
        let (mut j, mut l) = (0usize, 0i32);
        while l < 4 {
            if m >> l & 1 == 1 {
                t[m][2 * j] = 2 * l;
                t[m][2 * j + 1] = 2 * l + 1;
                j += 1;
            }
            l += 1;
        }
        m += 1;
    }
    t
};

/// For each 4-bit mask, the 32-bit lane indices that move the marked lanes
/// to the front, in order.
const PERM32: [[i32; 4]; 16] = {
    let mut t = [[0i32; 4]; 16];
    let mut m = 0;
    while m < 16 {
        let (mut j, mut l) = (0usize, 0i32);
        while l < 4 {
            if m >> l & 1 == 1 {
                t[m][j] = l;
                j += 1;
            }
            l += 1;
        }
        m += 1;
    }
    t
};

/// The marked lanes of `bits` as an all-ones 32-bit lane mask.
#[inline]
#[target_feature(enable = "avx2")]
fn mask32(bits: u8) -> __m128i {
    let b = _mm_setr_epi32(1, 2, 4, 8);
    _mm_cmpeq_epi32(_mm_and_si128(_mm_set1_epi32(bits as i32), b), b)
}

/// Store the `f64` lanes of `v` marked in `m` at `p`, packed (four slots written).
///
/// # Safety
/// AVX2; `p` valid for four writes.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn pack_pd(p: *mut f64, m: u8, v: __m256d) {
    let perm = _mm256_loadu_si256(PERM64[m as usize].as_ptr() as *const __m256i);
    let packed = _mm256_permutevar8x32_ps(_mm256_castpd_ps(v), perm);
    _mm256_storeu_pd(p, _mm256_castps_pd(packed));
}

/// Store the 32-bit lanes of `v` marked in `m` at `p`, packed (four slots written).
///
/// # Safety
/// AVX2; `p` valid for four writes.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn pack_32(p: *mut i32, m: u8, v: __m128i) {
    let perm = _mm_loadu_si128(PERM32[m as usize].as_ptr() as *const __m128i);
    let packed = _mm_permutevar_ps(_mm_castsi128_ps(v), perm);
    _mm_storeu_si128(p as *mut __m128i, _mm_castps_si128(packed));
}

/// `rows_direct::<GRADS>` on AVX2: lay out, differentiate (with `GRADS`)
/// and split the `rows` of one slab (voxels of the grid, none of whose
/// neighbours lies in a ball) into `out`; returns how many points were kept
/// and how many covered.
///
/// # Safety
/// The CPU has AVX2.
///
/// # Panics
/// When a row is not one of the grid's, the grid is `2³¹` voxels or more
/// along x, or a column is shorter than the slab and [`PACK_SLACK`].
#[target_feature(enable = "avx2")]
pub(super) unsafe fn rows_direct_avx2<const GRADS: bool>(
    grid: &Grid,
    q: &[f32],
    lookup: &SubLookup,
    rows: &[Row],
    fr: Frame,
    out: Columns,
) -> (usize, usize) {
    let Columns { u, g, ids, c, ic } = out;
    let [ux, uy, uz, uw] = u;
    let [gx, gy, gz] = g;
    let [iu, su] = ids;
    let [cx, cy, cz, cc] = c;
    let n: usize = rows.iter().map(|r| r.i1 + 1 - r.i0).sum::<usize>() + PACK_SLACK;
    let g_len = if GRADS {
        [gx.len(), gy.len(), gz.len()]
    } else {
        [n; 3]
    };
    let lens = [ux.len(), uy.len(), uz.len(), uw.len(), iu.len(), su.len()];
    let c_lens = [cx.len(), cy.len(), cz.len(), cc.len(), ic.len()];
    assert!(
        (lens.iter().chain(&g_len).chain(&c_lens)).all(|&l| l >= n),
        "columns shorter than the slab"
    );
    let [nx, ny, _] = grid.n;
    assert!(
        nx <= i32::MAX as usize,
        "the i32 lane conversion of x indices"
    );
    let plane = nx * ny;
    let h = grid.h;
    let zero = _mm256_setzero_pd();
    let target = _mm256_set1_pd(fr.target);
    let r2 = _mm256_set1_pd(fr.range2);
    let three = _mm256_set1_pd(3.0);
    let inv = _mm256_set1_pd(0.5 / h); // central_gradient's factor
    let (x_min, px, hh, half) = (
        _mm256_set1_pd(grid.min[0]),
        _mm256_set1_pd(fr.p[0]),
        _mm256_set1_pd(h),
        _mm256_set1_pd(0.5),
    );
    let iota = _mm_setr_epi32(0, 1, 2, 3);
    let (mut a, mut b) = (0usize, 0usize);
    for (r, row) in rows.iter().enumerate() {
        let [ym, yp, zm, zp] = enter_row(grid, q, rows, r).map(|v| if v { 0xFu8 } else { 0 });
        let first = row.base + row.i0;
        let m = row.i1 + 1 - row.i0;
        let (dy, dz) = (
            _mm256_set1_pd(row.y - fr.p[1]),
            _mm256_set1_pd(row.z - fr.p[2]),
        );
        let sub_row = _mm_set1_epi32(lookup.row(row.j, row.k) as i32);
        let xsub = &lookup.x[row.i0..=row.i1];
        let mut t0 = 0;
        while t0 < m {
            let k = (m - t0).min(B);
            let lanes = ((1u8 << k) - 1) & 0xF;
            let at = first + t0;
            let i = row.i0 + t0;
            let xm = if i >= 1 { lanes } else { lanes & !1 };
            let xp = if i + k < nx {
                lanes
            } else {
                lanes & !(1 << (k - 1))
            };
            // SAFETY (loads): the lanes of a mask are voxels of D, so in q;
            // masked-off lanes are not read (the address, computed
            // wrapping, may lie outside q then).
            let ld = |o: usize, mask: u8| {
                let p = q.as_ptr().wrapping_add(o);
                _mm256_cvtps_pd(_mm_maskload_ps(p, mask32(mask)))
            };
            // h'(C* − Q) of finite values, zero outside D, as in rows_direct.
            let hp = |o: usize, mask: u8| {
                let mask = mask & lanes;
                let m = _mm256_max_pd(_mm256_sub_pd(target, ld(o, mask)), zero);
                let v = _mm256_mul_pd(_mm256_mul_pd(three, m), m);
                let keep = _mm256_castsi256_pd(_mm256_cvtepi32_epi64(mask32(mask)));
                _mm256_and_pd(v, keep)
            };
            let w = _mm256_sub_pd(target, ld(at, lanes));
            let (vx, vy, vz, kept) = if GRADS {
                let (back, up) = (at.wrapping_sub(1), at + 1);
                let vx = _mm256_mul_pd(_mm256_sub_pd(hp(up, xp), hp(back, xm)), inv);
                let (back, up) = (at.wrapping_sub(nx), at + nx);
                let vy = _mm256_mul_pd(_mm256_sub_pd(hp(up, yp), hp(back, ym)), inv);
                let (back, up) = (at.wrapping_sub(plane), at + plane);
                let vz = _mm256_mul_pd(_mm256_sub_pd(hp(up, zp), hp(back, zm)), inv);
                let any = _mm256_or_pd(
                    _mm256_or_pd(
                        _mm256_cmp_pd::<_CMP_GT_OQ>(w, zero),
                        _mm256_cmp_pd::<_CMP_NEQ_UQ>(vx, zero),
                    ),
                    _mm256_or_pd(
                        _mm256_cmp_pd::<_CMP_NEQ_UQ>(vy, zero),
                        _mm256_cmp_pd::<_CMP_NEQ_UQ>(vz, zero),
                    ),
                );
                (vx, vy, vz, _mm256_movemask_pd(any) as u8 & lanes)
            } else {
                // Covered is w ≤ 0; a NaN w is not covered.
                let kept = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_NLE_UQ>(w, zero)) as u8;
                (zero, zero, zero, kept & lanes)
            };
            let gone = !kept & lanes;
            // x = x_min + ((i0 + t) + ½) h − px, with i0 + t < 2³¹.
            let vi = _mm_add_epi32(_mm_set1_epi32((row.i0 + t0) as i32), iota);
            let fi = _mm256_cvtepi32_pd(vi);
            let x = _mm256_sub_pd(
                _mm256_add_pd(x_min, _mm256_mul_pd(_mm256_add_pd(fi, half), hh)),
                px,
            );
            let idx = _mm_add_epi32(_mm_set1_epi32(at as i32), iota);
            // SAFETY (stores): each writes four slots at a (or b), and
            // a + kept, b + gone stay ≤ the slab's count, so a + 4 and
            // b + 4 ≤ its count and PACK_SLACK.
            if kept != 0 {
                let xs = _mm_maskload_epi32(xsub.as_ptr().add(t0) as *const i32, mask32(lanes));
                let sub = _mm_add_epi32(sub_row, xs);
                for (col, v) in [(&mut *ux, x), (&mut *uy, dy), (&mut *uz, dz), (&mut *uw, w)] {
                    pack_pd(col.as_mut_ptr().add(a), kept, v);
                }
                if GRADS {
                    for (col, v) in [(&mut *gx, vx), (&mut *gy, vy), (&mut *gz, vz)] {
                        pack_pd(col.as_mut_ptr().add(a), kept, v);
                    }
                }
                for (col, v) in [(&mut *iu, idx), (&mut *su, sub)] {
                    pack_32(col.as_mut_ptr().add(a) as *mut i32, kept, v);
                }
            }
            if gone != 0 {
                // C1 = R² − (x² + (dy² + dz²)), as in split.
                let yz2 = _mm256_add_pd(_mm256_mul_pd(dy, dy), _mm256_mul_pd(dz, dz));
                let c1 = _mm256_sub_pd(r2, _mm256_add_pd(_mm256_mul_pd(x, x), yz2));
                for (col, v) in [
                    (&mut *cx, x),
                    (&mut *cy, dy),
                    (&mut *cz, dz),
                    (&mut *cc, c1),
                ] {
                    let f = _mm_castps_si128(_mm256_cvtpd_ps(v));
                    pack_32(col.as_mut_ptr().add(b) as *mut i32, gone, f);
                }
                pack_32(ic.as_mut_ptr().add(b) as *mut i32, gone, idx);
            }
            a += kept.count_ones() as usize;
            b += gone.count_ones() as usize;
            t0 += k;
        }
    }
    (a, b)
}
