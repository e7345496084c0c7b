//! The CPU's hot loops, over points given as a structure of arrays, eight at
//! a time and branch-free so that the compiler vectorizes them (AVX-512 or
//! AVX2 chosen at run time, plain SSE2 otherwise). Every lane runs the same
//! IEEE operations and the eight partial sums are added in a fixed order, so
//! all three builds give the same bits.
//!
//! - [`footprint_terms`]: `S` and its derivatives at each footprint voxel,
//!   fused with the weighted sums of eq. 12, 15–21 (`h'(w)∇S`, `h''(w)S²`,
//!   `h'(w)S`), and `S` kept for the deposit.
//! - [`footprint_s`]: `S` alone, in `f32`, at the footprint voxels already
//!   covered, where nothing but the deposit needs it.
//! - [`direction_scores`]: eq. 32's objective `Σ h'(w) S` for one candidate
//!   attitude over precomputed unit directions (`S` in `f32`: eq. 32 only
//!   ranks candidates; the sums stay `f64`).
//!
//! Both evaluate the formulas of `model::sensing` (eq. 3–5 and the
//! derivatives of docs/model.md §2), rearranged to need few divisions: with
//! `P = C2·C3` and `D = P + C1(C2 + C3)`,
//!
//! ```text
//! S = C1·P/D,   S²/C1² = (P/D)²,   S²(1/C3² − 1/C2²) = (C1/D)² (C2 − C3)(C2 + C3),
//! ```
//!
//! and one reciprocal `1/(D sin φ)` gives both `1/D` and `1/sin φ`. `acos` is
//! a polynomial accurate to 5e-16 rad, since libm's cannot be vectorized.

use crate::model::coverage::LocalIntegrals;
use crate::model::sensing::{SensorFrame, D_MIN, PHI_SMALL};

/// Points per chunk (and partial sums per reduction).
pub const LANES: usize = 8;

use super::isa::isa_dispatch;
pub use super::isa::{Isa, ISA_ENV};

/// Four columns of points, a structure of arrays whose storage is kept
/// between uses (`clear` only resets the count).
#[derive(Clone, Debug, Default)]
pub struct Columns<T> {
    cols: [Vec<T>; 4],
    n: usize,
}

impl<T: Copy + Default> Columns<T> {
    /// Forget every point (keeping the storage).
    pub fn clear(&mut self) {
        self.n = 0;
    }

    #[inline]
    fn reserve(&mut self, m: usize) {
        let need = self.n + m;
        if self.cols[0].len() < need {
            for v in &mut self.cols {
                v.resize(need, T::default());
            }
        }
    }

    /// Append one point, a value per column.
    #[inline]
    pub fn push_point(&mut self, p: [T; 4]) {
        self.reserve(1);
        let n = self.n;
        for (c, v) in self.cols.iter_mut().zip(p) {
            c[n] = v;
        }
        self.n += 1;
    }

    /// The next `m` slots of each column, to fill in place; then [`advance`](Self::advance).
    #[inline]
    pub fn slots(&mut self, m: usize) -> [&mut [T]; 4] {
        self.reserve(m);
        let r = self.n..self.n + m;
        self.cols.each_mut().map(|c| &mut c[r.clone()])
    }

    /// Keep the first `k` slots last handed out by [`slots`](Self::slots).
    pub fn advance(&mut self, k: usize) {
        assert!(self.n + k <= self.cols[0].len(), "advance past the slots");
        self.n += k;
    }

    /// Points held (padding included).
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there is no point.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Column `c` of the points held.
    #[inline]
    pub(crate) fn col(&self, c: usize) -> &[T] {
        &self.cols[c][..self.n]
    }

    /// Pad to a whole number of chunks with copies of `p`.
    pub(crate) fn pad_with(&mut self, p: [T; 4]) {
        while !self.n.is_multiple_of(LANES) {
            self.push_point(p);
        }
    }
}

/// Footprint voxels as offsets from the apex, with their weights: columns
/// `x, y, z` (m) and `w = C* − Q́` (zero or negative where the voxel must
/// not weigh).
pub type Points = Columns<f64>;

impl Points {
    /// Append one point: offset `(x, y, z)` (m), weight `w`.
    #[inline]
    pub fn push(&mut self, x: f64, y: f64, z: f64, w: f64) {
        self.push_point([x, y, z, w]);
    }

    /// Pad to a whole number of chunks with points at distance `far` from the
    /// apex (beyond the range, so `S = 0` there) and no weight.
    pub fn pad(&mut self, far: f64) {
        self.pad_with([far, 0.0, 0.0, -1.0]);
    }
}

/// `asin(s)` for `|s| ≤ 0.5` with `z = s²` (odd minimax polynomial).
#[inline(always)]
#[allow(clippy::excessive_precision)] // the coefficients as published
fn asin_kernel(s: f64, z: f64) -> f64 {
    let mut u = 0.316_158_765_065_393_462_8e-1;
    u = u * z - 0.158_191_824_332_999_664_3e-1;
    u = u * z + 0.192_904_547_726_791_067_4e-1;
    u = u * z + 0.660_607_747_627_717_061_0e-2;
    u = u * z + 0.121_536_052_557_737_733_1e-1;
    u = u * z + 0.138_871_518_450_160_921_8e-1;
    u = u * z + 0.173_595_699_122_361_460_4e-1;
    u = u * z + 0.223_717_618_193_204_834_1e-1;
    u = u * z + 0.303_819_592_803_813_223_7e-1;
    u = u * z + 0.446_428_568_137_710_243_8e-1;
    u = u * z + 0.750_000_000_037_858_161_1e-1;
    u = u * z + 0.166_666_666_666_649_754_3;
    s + s * z * u
}

/// `acos(x)` for `x ∈ [−1, 1]`, branch-free, within 5e-16 rad of libm.
#[inline(always)]
pub fn acos_poly(x: f64) -> f64 {
    let t = x.abs();
    let big = t > 0.5;
    let z = if big { (1.0 - t) * 0.5 } else { t * t };
    let s = if big { z.sqrt() } else { t };
    let a = asin_kernel(s, z);
    let pi = std::f64::consts::PI;
    let big_val = if x > 0.0 { 2.0 * a } else { pi - 2.0 * a };
    let small_val = std::f64::consts::FRAC_PI_2 - if x >= 0.0 { a } else { -a };
    if big {
        big_val
    } else {
        small_val
    }
}

/// `S` and its five derivatives at one point.
#[derive(Clone, Copy)]
struct Lane {
    s: f64,
    gx: f64,
    gy: f64,
    gz: f64,
    gth: f64,
    gps: f64,
}

/// `S` (eq. 3–5) and `∂S/∂p`, `∂S/∂Θ`, `∂S/∂Ψ` (docs/model.md §2) at the offset
/// `(x, y, z)` from the apex; zeros outside the sector, the on-axis limit
/// `apex_s` at the apex.
#[inline(always)]
fn sense_grad(f: &SensorFrame, apex_s: f64, k0: f64, x: f64, y: f64, z: f64) -> Lane {
    let [a0, a1, a2] = f.axis;
    let d2 = x * x + y * y + z * z;
    let dot = x * a0 + y * a1 + z * a2;
    let apex = d2 < D_MIN * D_MIN;
    let inv_d = 1.0 / (if apex { 1.0 } else { d2 }).sqrt();
    let mu = (dot * inv_d).clamp(-1.0, 1.0);
    let phi = acos_poly(mu);
    let c1 = f.range2 - d2;
    let c2 = f.alpha - phi;
    let c3 = f.alpha + phi;
    // Reject by the dot product: φ < α ⇔ μ > cos α.
    let inside = c1 > 0.0 && !apex && mu > f.cos_alpha && c2 > 0.0;
    let (c1, c2, c3) = if inside {
        (c1, c2, c3)
    } else {
        (1.0, 1.0, 1.0)
    };
    let p = c2 * c3;
    let sum23 = c2 + c3;
    let dd = p + c1 * sum23;
    let sin_phi = (1.0 - mu * mu).max(1e-300).sqrt();
    let q = 1.0 / (dd * sin_phi);
    let inv_dd = q * sin_phi;
    let inv_sin = q * dd;
    let s = c1 * p * inv_dd;
    let t1 = p * inv_dd; // S/C1
    let ds_dc1 = t1 * t1;
    let u = c1 * inv_dd; // S/P
                         // S²k with k = (1/C3² − 1/C2²)/sin φ, and its limit S²(−4/α³) as φ → 0.
    let sk = if phi < PHI_SMALL {
        s * s * k0
    } else {
        u * u * (c2 - c3) * sum23 * inv_sin
    };
    let (rhx, rhy, rhz) = (x * inv_d, y * inv_d, z * inv_d);
    let gx = ds_dc1 * 2.0 * x + sk * (a0 - mu * rhx) * inv_d;
    let gy = ds_dc1 * 2.0 * y + sk * (a1 - mu * rhy) * inv_d;
    let gz = ds_dc1 * 2.0 * z + sk * (a2 - mu * rhz) * inv_d;
    let gth = -sk * (rhx * f.axis_dtheta[0] + rhy * f.axis_dtheta[1] + rhz * f.axis_dtheta[2]);
    let gps = -sk * (rhx * f.axis_dpsi[0] + rhy * f.axis_dpsi[1] + rhz * f.axis_dpsi[2]);
    let at_apex = apex && f.range2 - d2 > 0.0;
    let keep = |v: f64| if inside { v } else { 0.0 };
    Lane {
        s: if inside {
            s
        } else if at_apex {
            apex_s
        } else {
            0.0
        },
        gx: keep(gx),
        gy: keep(gy),
        gz: keep(gz),
        gth: keep(gth),
        gps: keep(gps),
    }
}

/// `S` on the camera axis at the apex, `1/(1/R² + 2/α)`.
#[inline(always)]
pub(crate) fn apex_value(f: &SensorFrame) -> f64 {
    1.0 / (1.0 / f.range2 + 2.0 / f.alpha)
}

/// A chunk as an array, so that the lane loops need no bounds checks.
#[inline(always)]
pub(crate) fn lanes(c: &[f64]) -> &[f64; LANES] {
    c.try_into().expect("a whole chunk")
}

/// Adds the eight partial sums of `acc` in a fixed order.
#[inline(always)]
pub(crate) fn lanes_sum(acc: &[f64; LANES]) -> f64 {
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
}

/// Points per block: the per-point products of a block stay in L1.
pub(crate) const BLOCK: usize = 64;

/// Adds `v` (a whole number of chunks) into the partial sums `acc`, lane by lane.
#[inline(always)]
pub(crate) fn accumulate(acc: &mut [f64; LANES], v: &[f64]) {
    for c in v.chunks_exact(LANES) {
        let c = lanes(c);
        for l in 0..LANES {
            acc[l] += c[l];
        }
    }
}

// Each block runs in two passes: an element-wise pass over its points,
// which the compiler vectorizes (no reduction, so any vector width gives
// the same bits), then lane-wise sums in a fixed order.
#[inline(always)]
fn terms_impl(f: &SensorFrame, pts: &Points, s_out: &mut [f32]) -> LocalIntegrals {
    let n = pts.len();
    assert!(n.is_multiple_of(LANES) && s_out.len() == n);
    let apex_s = apex_value(f);
    let k0 = -4.0 / (f.alpha * f.alpha * f.alpha);
    let mut acc = [[0.0f64; LANES]; 7];
    let mut prod = [[0.0f64; BLOCK]; 7];
    let mut start = 0;
    while start < n {
        let m = BLOCK.min(n - start);
        let (xs, ys, zs, ws) = (
            &pts.col(0)[start..start + m],
            &pts.col(1)[start..start + m],
            &pts.col(2)[start..start + m],
            &pts.col(3)[start..start + m],
        );
        let so = &mut s_out[start..start + m];
        let [p0, p1, p2, p3, p4, p5, p6] = &mut prod;
        let (p0, p1, p2, p3) = (&mut p0[..m], &mut p1[..m], &mut p2[..m], &mut p3[..m]);
        let (p4, p5, p6) = (&mut p4[..m], &mut p5[..m], &mut p6[..m]);
        for i in 0..m {
            let v = sense_grad(f, apex_s, k0, xs[i], ys[i], zs[i]);
            let w = ws[i];
            let pos = w > 0.0;
            let h1 = if pos { 3.0 * w * w } else { 0.0 }; // h'(w)
            let h2 = if pos { 6.0 * w } else { 0.0 }; // h''(w)
            p0[i] = h1 * v.gx;
            p1[i] = h1 * v.gy;
            p2[i] = h1 * v.gz;
            p3[i] = h1 * v.gth;
            p4[i] = h1 * v.gps;
            p5[i] = h2 * v.s * v.s;
            p6[i] = h1 * v.s;
            so[i] = v.s as f32;
        }
        for (a, p) in acc.iter_mut().zip(&prod) {
            accumulate(a, &p[..m]);
        }
        start += m;
    }
    LocalIntegrals::from_array(std::array::from_fn(|k| lanes_sum(&acc[k])))
}

/// The footprint's sums `Σ h'(w)∇_p S`, `Σ h'(w)∂S/∂Θ`, `Σ h'(w)∂S/∂Ψ`,
/// `Σ h''(w)S²`, `Σ h'(w)S` over `pts` (not yet times `h³`), with `S` at each
/// point written to `s_out` (`pts.len()` long; the point count must be a
/// multiple of [`LANES`], see [`Points::pad`]).
pub fn footprint_terms(
    isa: Isa,
    f: &SensorFrame,
    pts: &Points,
    s_out: &mut [f32],
) -> LocalIntegrals {
    isa_dispatch!(isa, fn(f: &SensorFrame, pts: &Points, s_out: &mut [f32]) -> LocalIntegrals => terms_impl)
}

/// Footprint voxels already covered (`Q ≥ C*`): columns `x, y, z` (m, as
/// `f32` offsets from the apex) and `C1 = R² − d²` (computed in `f64`; in
/// `f32` it would cancel). Only `S` is needed there, for the deposit: such a
/// voxel weighs nothing in eq. 12–21 (`h' = h'' = 0`), in `E` or in eq.
/// 31–32, so its `S` only moves `Q` above `C*`, and `f32` (the field's own
/// precision) is enough.
pub type CoveredPoints = Columns<f32>;

impl CoveredPoints {
    /// Append the point at offset `r` (m) from an apex of range² `range2`.
    #[inline]
    pub fn push(&mut self, r: [f64; 3], range2: f64) {
        let c1 = range2 - (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
        self.push_point([r[0] as f32, r[1] as f32, r[2] as f32, c1 as f32]);
    }

    /// Pad to a whole number of chunks with points at distance `far`
    /// (beyond the range `R`, `range2 = R²`).
    pub fn pad(&mut self, far: f64, range2: f64) {
        self.pad_with([far as f32, 0.0, 0.0, (range2 - far * far) as f32]);
    }
}

#[inline(always)]
fn s_impl(f: &SensorFrame, pts: &CoveredPoints, s_out: &mut [f32]) {
    let n = pts.len();
    assert!(n.is_multiple_of(LANES) && s_out.len() == n);
    let [a0, a1, a2] = f.axis.map(|a| a as f32);
    let (alpha, cos_alpha) = (f.alpha as f32, f.cos_alpha as f32);
    let apex_s = apex_value(f) as f32;
    let d_min2 = (D_MIN * D_MIN) as f32;
    let (xs, ys, zs, c1s) = (pts.col(0), pts.col(1), pts.col(2), pts.col(3));
    let s_out = &mut s_out[..n];
    for i in 0..n {
        let (x, y, z, c1) = (xs[i], ys[i], zs[i], c1s[i]);
        let d2 = x * x + y * y + z * z;
        let apex = d2 < d_min2;
        let inv_d = 1.0 / (if apex { 1.0 } else { d2 }).sqrt();
        let mu = ((x * a0 + y * a1 + z * a2) * inv_d).clamp(-1.0, 1.0);
        let phi = acos_poly_f32(mu);
        let c2 = alpha - phi;
        let c3 = alpha + phi;
        let inside = c1 > 0.0 && !apex && mu > cos_alpha && c2 > 0.0;
        let (c1s, c2, c3) = if inside {
            (c1, c2, c3)
        } else {
            (1.0, 1.0, 1.0)
        };
        let p = c2 * c3;
        let s = c1s * p / (p + c1s * (c2 + c3));
        s_out[i] = if inside {
            s
        } else if apex && c1 > 0.0 {
            apex_s
        } else {
            0.0
        };
    }
}

/// `S` (eq. 3–5) in `f32` at each covered point, written to `s_out`
/// (`pts.len()` long, a multiple of [`LANES`]).
pub fn footprint_s(isa: Isa, f: &SensorFrame, pts: &CoveredPoints, s_out: &mut [f32]) {
    isa_dispatch!(isa, fn(f: &SensorFrame, pts: &CoveredPoints, s_out: &mut [f32]) => s_impl)
}

/// `asin(s)` for `|s| ≤ 0.5` with `z = s²`, in `f32` (Cephes' `asinf`).
#[inline(always)]
#[allow(clippy::excessive_precision)] // the coefficients as published
fn asin_kernel_f32(s: f32, z: f32) -> f32 {
    let mut u = 4.216_319_904_8e-2_f32;
    u = u * z + 2.418_131_104_9e-2;
    u = u * z + 4.547_002_599_8e-2;
    u = u * z + 7.495_300_268_6e-2;
    u = u * z + 1.666_675_242_2e-1;
    s + s * z * u
}

/// `acos(x)` for `x ∈ [−1, 1]` in `f32`, branch-free, within 2e-7 rad of libm.
#[inline(always)]
pub fn acos_poly_f32(x: f32) -> f32 {
    let t = x.abs();
    let big = t > 0.5;
    let z = if big { (1.0 - t) * 0.5 } else { t * t };
    let s = if big { z.sqrt() } else { t };
    let a = asin_kernel_f32(s, z);
    let pi = std::f32::consts::PI;
    let big_val = if x > 0.0 { 2.0 * a } else { pi - 2.0 * a };
    let small_val = std::f32::consts::FRAC_PI_2 - if x >= 0.0 { a } else { -a };
    if big {
        big_val
    } else {
        small_val
    }
}

/// The voxels an orientation search weighs, seen from its apex: unit
/// directions and `C1 = R² − d²` in `f32`, the weight `h'(w)` in `f64`,
/// padded to whole chunks with weightless points. A voxel at the apex scores
/// the same for every candidate and is kept apart in `apex_weight`.
///
/// Eq. 32 only ranks candidates, so `S` is evaluated in `f32` here (as on
/// the GPU), twice as many lanes per instruction; the weighted sums stay `f64`.
#[derive(Clone, Debug, Default)]
pub struct Directions {
    /// Unit direction, x.
    pub ux: Vec<f32>,
    /// Unit direction, y.
    pub uy: Vec<f32>,
    /// Unit direction, z.
    pub uz: Vec<f32>,
    /// `C1 = R² − d² > 0`, m².
    pub c1: Vec<f32>,
    /// `h'(C* − Q́)`.
    pub weight: Vec<f64>,
    /// `Σ h'(w)` over voxels at the apex (`d < D_MIN`).
    pub apex_weight: f64,
}

impl Directions {
    /// Add the voxel at offset `r` from the apex with weight `weight`, if it
    /// lies strictly inside the range `R` (`range2 = R²`).
    #[inline]
    pub fn push(&mut self, r: [f64; 3], range2: f64, weight: f64) {
        let d2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
        let c1 = range2 - d2;
        if c1 <= 0.0 {
            return;
        }
        if d2 < D_MIN * D_MIN {
            self.apex_weight += weight;
            return;
        }
        let inv_d = 1.0 / d2.sqrt();
        self.ux.push((r[0] * inv_d) as f32);
        self.uy.push((r[1] * inv_d) as f32);
        self.uz.push((r[2] * inv_d) as f32);
        self.c1.push(c1 as f32);
        self.weight.push(weight);
    }

    /// Pad to a whole number of chunks with weightless points.
    pub fn pad(&mut self) {
        while !self.ux.len().is_multiple_of(LANES) {
            self.ux.push(0.0);
            self.uy.push(0.0);
            self.uz.push(0.0);
            self.c1.push(1.0);
            self.weight.push(0.0);
        }
    }
}

#[inline(always)]
fn scores_impl(f: &SensorFrame, d: &Directions) -> f64 {
    let n = d.ux.len();
    assert!(n.is_multiple_of(LANES));
    let [a0, a1, a2] = f.axis.map(|a| a as f32);
    let (alpha, cos_alpha) = (f.alpha as f32, f.cos_alpha as f32);
    let mut acc = [0.0f64; LANES];
    let mut sv = [0.0f32; BLOCK];
    let mut prod = [0.0f64; BLOCK];
    let mut start = 0;
    while start < n {
        let m = BLOCK.min(n - start);
        let r = start..start + m;
        let (ux, uy, uz) = (&d.ux[r.clone()], &d.uy[r.clone()], &d.uz[r.clone()]);
        let (c1, wt) = (&d.c1[r.clone()], &d.weight[r]);
        let sv = &mut sv[..m];
        for i in 0..m {
            let mu = (ux[i] * a0 + uy[i] * a1 + uz[i] * a2).clamp(-1.0, 1.0);
            let phi = acos_poly_f32(mu);
            let c2 = alpha - phi;
            let c3 = alpha + phi;
            let inside = mu > cos_alpha && c2 > 0.0;
            let (c2, c3) = if inside { (c2, c3) } else { (1.0, 1.0) };
            let pp = c2 * c3;
            let s = c1[i] * pp / (pp + c1[i] * (c2 + c3));
            sv[i] = if inside { s } else { 0.0 };
        }
        let p = &mut prod[..m];
        for i in 0..m {
            p[i] = wt[i] * sv[i] as f64;
        }
        accumulate(&mut acc, p);
        start += m;
    }
    lanes_sum(&acc) + d.apex_weight * apex_value(f)
}

/// `Σ h'(w) S` over `d` for the sensor frame `f` (eq. 32's objective, not
/// yet times `h³`), with `S` in `f32`.
pub fn direction_scores(isa: Isa, f: &SensorFrame, d: &Directions) -> f64 {
    isa_dispatch!(isa, fn(f: &SensorFrame, d: &Directions) -> f64 => scores_impl)
}

#[cfg(test)]
mod tests;
