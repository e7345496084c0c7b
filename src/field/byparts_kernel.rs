//! The CPU hot loop of the by-parts quadrature (`model::quadrature`): `S` at
//! each footprint voxel, fused with the sums `Σ S∇h'`, `Σ S ω_Θ·(r⃗ × ∇h')`,
//! `Σ S ẑ·(r⃗ × ∇h')` (eq. 15–21 by parts) and the midpoint sums
//! `Σ h''(w)S²`, `Σ h'(w)S` (eq. 12, 21). Same layout and rules as
//! `batch_kernel`: eight lanes, branch-free, partial sums added in a fixed
//! order, so AVX-512, AVX2 and plain builds give the same bits.

use super::batch_kernel::{
    accumulate, acos_poly, apex_value, lanes_sum, Columns, Isa, Points, BLOCK, LANES,
};
use crate::field::isa::isa_dispatch;
use crate::model::coverage::LocalIntegrals;
use crate::model::sensing::{SensorFrame, D_MIN};

/// `∇h'` at each point of a [`Points`] set, by central differences: columns
/// `gx, gy, gz` and one unused (push `[gx, gy, gz, 0]`; pad with zeros).
pub type Grads = Columns<f64>;

/// `S` (eq. 3–5) alone, in `f64`, at the offset `(x, y, z)` from the apex:
/// zero outside the sector, the on-axis limit `apex_s` at the apex.
#[inline(always)]
fn sense(f: &SensorFrame, apex_s: f64, x: f64, y: f64, z: f64) -> f64 {
    let [a0, a1, a2] = f.axis;
    let d2 = x * x + y * y + z * z;
    let apex = d2 < D_MIN * D_MIN;
    let inv_d = 1.0 / (if apex { 1.0 } else { d2 }).sqrt();
    let mu = ((x * a0 + y * a1 + z * a2) * inv_d).clamp(-1.0, 1.0);
    let phi = acos_poly(mu);
    let c1 = f.range2 - d2;
    let c2 = f.alpha - phi;
    let c3 = f.alpha + phi;
    let inside = c1 > 0.0 && !apex && mu > f.cos_alpha && c2 > 0.0;
    let (c1s, c2, c3) = if inside {
        (c1, c2, c3)
    } else {
        (1.0, 1.0, 1.0)
    };
    let p = c2 * c3;
    let s = c1s * p / (p + c1s * (c2 + c3));
    if inside {
        s
    } else if apex && c1 > 0.0 {
        apex_s
    } else {
        0.0
    }
}

#[inline(always)]
fn terms_impl(f: &SensorFrame, pts: &Points, grads: &Grads, s_out: &mut [f32]) -> LocalIntegrals {
    let n = pts.len();
    assert!(n.is_multiple_of(LANES) && s_out.len() == n && grads.len() == n);
    let apex_s = apex_value(f);
    let [w0, w1, w2] = f.pitch;
    let mut acc = [[0.0f64; LANES]; 7];
    let mut prod = [[0.0f64; BLOCK]; 7];
    let mut start = 0;
    while start < n {
        let m = BLOCK.min(n - start);
        let r = start..start + m;
        let (xs, ys, zs, ws) = (
            &pts.col(0)[r.clone()],
            &pts.col(1)[r.clone()],
            &pts.col(2)[r.clone()],
            &pts.col(3)[r.clone()],
        );
        let (gxs, gys, gzs) = (
            &grads.col(0)[r.clone()],
            &grads.col(1)[r.clone()],
            &grads.col(2)[r.clone()],
        );
        let so = &mut s_out[r];
        let [p0, p1, p2, p3, p4, p5, p6] = &mut prod;
        let (p0, p1, p2, p3) = (&mut p0[..m], &mut p1[..m], &mut p2[..m], &mut p3[..m]);
        let (p4, p5, p6) = (&mut p4[..m], &mut p5[..m], &mut p6[..m]);
        for i in 0..m {
            let (x, y, z) = (xs[i], ys[i], zs[i]);
            let s = sense(f, apex_s, x, y, z);
            let w = ws[i];
            let pos = w > 0.0;
            let h1 = if pos { 3.0 * w * w } else { 0.0 }; // h'(w)
            let h2 = if pos { 6.0 * w } else { 0.0 }; // h''(w)
            let (gx, gy, gz) = (gxs[i], gys[i], gzs[i]);
            // r⃗ × ∇h' (model::quadrature::by_parts_terms)
            let cx = y * gz - z * gy;
            let cy = z * gx - x * gz;
            let cz = x * gy - y * gx;
            p0[i] = s * gx;
            p1[i] = s * gy;
            p2[i] = s * gz;
            p3[i] = s * (w0 * cx + w1 * cy + w2 * cz);
            p4[i] = s * cz;
            p5[i] = h2 * s * s;
            p6[i] = h1 * s;
            so[i] = s as f32;
        }
        for (a, p) in acc.iter_mut().zip(&prod) {
            accumulate(a, &p[..m]);
        }
        start += m;
    }
    LocalIntegrals::from_array(std::array::from_fn(|k| lanes_sum(&acc[k])))
}

/// The by-parts sums over `pts` with their gradients `grads` (not yet times
/// `h³`), `S` at each point written to `s_out`; every length a multiple of
/// [`LANES`] (see [`Points::pad`], [`Grads::pad`]).
pub fn footprint_terms_by_parts(
    isa: Isa,
    f: &SensorFrame,
    pts: &Points,
    grads: &Grads,
    s_out: &mut [f32],
) -> LocalIntegrals {
    isa_dispatch!(isa, fn(f: &SensorFrame, pts: &Points, grads: &Grads, s_out: &mut [f32]) -> LocalIntegrals => terms_impl)
}
