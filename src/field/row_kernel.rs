//! The CPU's hot loop: `S` and its derivatives for a whole row of voxels at
//! once, written branch-free so that the compiler vectorizes it (AVX2 where
//! the CPU has it, chosen at run time; plain SSE2 otherwise, bit-identical).
//!
//! It evaluates the same formulas as `model::sensing::sensing_grad_parts`
//! (eq. 3–5 and the derivatives of SPEC §1.4), with a polynomial `acos`
//! accurate to 5e-16 rad instead of libm's, which cannot be vectorized.

use crate::model::sensing::{SensorFrame, D_MIN, PHI_SMALL};

/// Per-voxel results of one row, as a structure of arrays.
#[derive(Clone, Debug, Default)]
pub struct RowScratch {
    /// `S`; 0 outside the sector.
    pub s: Vec<f64>,
    /// `∂S/∂p` (x, y, z).
    pub dp: [Vec<f64>; 3],
    /// `∂S/∂Θ`.
    pub dtheta: Vec<f64>,
    /// `∂S/∂Ψ`.
    pub dpsi: Vec<f64>,
}

impl RowScratch {
    fn resize(&mut self, n: usize) {
        for v in [&mut self.s, &mut self.dtheta, &mut self.dpsi] {
            v.resize(n, 0.0);
        }
        for v in &mut self.dp {
            v.resize(n, 0.0);
        }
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

/// The shared, branch-free core of eq. 3–5 at one point: from `d²` and
/// `r⃗·x̂_B`, the polar angle, the clipped terms and `S` (eq. 5), with safe
/// stand-ins (all `Ck = 1`) wherever the point lies outside the sector.
#[derive(Clone, Copy)]
struct Sector {
    inv_d: f64,
    mu: f64,
    phi: f64,
    c1: f64,
    inside: bool,
    apex: bool,
    i1: f64,
    i2: f64,
    i3: f64,
    s: f64,
}

#[inline(always)]
fn sector(f: &SensorFrame, d2: f64, dot: f64) -> Sector {
    let d = d2.sqrt();
    let apex = d2 < D_MIN * D_MIN;
    let inv_d = 1.0 / if apex { 1.0 } else { d };
    let mu = (dot * inv_d).clamp(-1.0, 1.0);
    let phi = acos_poly(mu);
    let c1 = f.range2 - d2;
    let c2 = f.alpha - phi;
    let c3 = f.alpha + phi;
    let inside = c1 > 0.0 && !apex && dot > f.cos_alpha * d && c2 > 0.0;
    let (c1s, c2s, c3s) = if inside {
        (c1, c2, c3)
    } else {
        (1.0, 1.0, 1.0)
    };
    let (i1, i2, i3) = (1.0 / c1s, 1.0 / c2s, 1.0 / c3s);
    let s = 1.0 / (i1 + i2 + i3);
    Sector {
        inv_d,
        mu,
        phi,
        c1,
        inside,
        apex,
        i1,
        i2,
        i3,
        s,
    }
}

/// The row `x_i = x_min + (i0 + i + ½) h`, `i < n`, at offsets `dy`, `dz` from the apex.
#[inline(always)]
fn row_impl(f: &SensorFrame, row: &RowSpec, out: &mut RowScratch) {
    let RowSpec {
        x_min,
        h,
        i0,
        n,
        dy,
        dz,
    } = *row;
    out.resize(n);
    let [a0, a1, a2] = f.axis;
    let (r2max, alpha) = (f.range2, f.alpha);
    let apex_s = 1.0 / (1.0 / r2max + 2.0 / alpha);
    let k0 = -4.0 / (alpha * alpha * alpha);
    let s_out = &mut out.s[..n];
    let [dpx, dpy, dpz] = &mut out.dp;
    let (dpx, dpy, dpz) = (&mut dpx[..n], &mut dpy[..n], &mut dpz[..n]);
    let dth = &mut out.dtheta[..n];
    let dps = &mut out.dpsi[..n];
    let yz2 = dy * dy + dz * dz;
    let dot_yz = dy * a1 + dz * a2;
    for i in 0..n {
        let rx = (x_min + ((i0 + i) as f64 + 0.5) * h) - f.p[0];
        let d2 = rx * rx + yz2;
        let dot = rx * a0 + dot_yz;
        let Sector {
            inv_d,
            mu,
            phi,
            c1,
            inside,
            apex,
            i1,
            i2,
            i3,
            s,
        } = sector(f, d2, dot);
        let s2 = s * s;
        let ds_dc1 = s2 * i1 * i1;
        let sin_phi = (1.0 - mu * mu).max(1e-300).sqrt();
        let k = if phi < PHI_SMALL {
            k0
        } else {
            (i3 * i3 - i2 * i2) / sin_phi
        };
        let sk = s2 * k;
        let (rhx, rhy, rhz) = (rx * inv_d, dy * inv_d, dz * inv_d);
        let gx = ds_dc1 * 2.0 * rx + sk * (a0 - mu * rhx) * inv_d;
        let gy = ds_dc1 * 2.0 * dy + sk * (a1 - mu * rhy) * inv_d;
        let gz = ds_dc1 * 2.0 * dz + sk * (a2 - mu * rhz) * inv_d;
        let gth = -sk * (rhx * f.axis_dtheta[0] + rhy * f.axis_dtheta[1] + rhz * f.axis_dtheta[2]);
        let gps = -sk * (rhx * f.axis_dpsi[0] + rhy * f.axis_dpsi[1] + rhz * f.axis_dpsi[2]);
        let at_apex = apex && c1 > 0.0;
        s_out[i] = if inside {
            s
        } else if at_apex {
            apex_s
        } else {
            0.0
        };
        dpx[i] = if inside { gx } else { 0.0 };
        dpy[i] = if inside { gy } else { 0.0 };
        dpz[i] = if inside { gz } else { 0.0 };
        dth[i] = if inside { gth } else { 0.0 };
        dps[i] = if inside { gps } else { 0.0 };
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn row_avx2(f: &SensorFrame, row: &RowSpec, out: &mut RowScratch) {
    row_impl(f, row, out)
}

fn row_plain(f: &SensorFrame, row: &RowSpec, out: &mut RowScratch) {
    row_impl(f, row, out)
}

/// One row of voxels for the row kernel: `x_i = x_min + (i0 + i + ½) h` for
/// `i < n`, at offsets `dy`, `dz` (m) from the apex.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowSpec {
    /// The grid's lower x, m.
    pub x_min: f64,
    /// Voxel edge, m.
    pub h: f64,
    /// First voxel index along x.
    pub i0: usize,
    /// Voxels in the row.
    pub n: usize,
    /// `y − p_y` of the row, m.
    pub dy: f64,
    /// `z − p_z` of the row, m.
    pub dz: f64,
}

/// A row kernel: `(frame, row, out)`.
pub type RowFn = fn(&SensorFrame, &RowSpec, &mut RowScratch);

#[cfg(target_arch = "x86_64")]
fn row_avx2_safe(f: &SensorFrame, row: &RowSpec, out: &mut RowScratch) {
    // SAFETY: only handed out by `best_row_kernel` after detecting AVX2.
    unsafe { row_avx2(f, row, out) }
}

/// The fastest row kernel this CPU runs (AVX2 if present), and its name.
pub fn best_row_kernel() -> (RowFn, &'static str) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            return (row_avx2_safe, "avx2");
        }
    }
    (row_plain, "scalar")
}

/// The portable row kernel (for tests comparing the two).
pub fn plain_row_kernel() -> RowFn {
    row_plain
}

/// `S` alone at points given as offsets from the apex (`rx, ry, rz`), for
/// the orientation search; branch-free like the row kernel.
#[inline(always)]
fn points_impl(f: &SensorFrame, rx: &[f64], ry: &[f64], rz: &[f64], out: &mut [f64]) {
    let n = out.len();
    let (rx, ry, rz) = (&rx[..n], &ry[..n], &rz[..n]);
    let [a0, a1, a2] = f.axis;
    let (r2max, alpha) = (f.range2, f.alpha);
    let apex_s = 1.0 / (1.0 / r2max + 2.0 / alpha);
    for i in 0..n {
        let (x, y, z) = (rx[i], ry[i], rz[i]);
        let d2 = x * x + y * y + z * z;
        let dot = x * a0 + y * a1 + z * a2;
        let Sector {
            c1,
            inside,
            apex,
            s,
            ..
        } = sector(f, d2, dot);
        out[i] = if inside {
            s
        } else if apex && c1 > 0.0 {
            apex_s
        } else {
            0.0
        };
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn points_avx2(f: &SensorFrame, rx: &[f64], ry: &[f64], rz: &[f64], out: &mut [f64]) {
    points_impl(f, rx, ry, rz, out)
}

fn points_plain(f: &SensorFrame, rx: &[f64], ry: &[f64], rz: &[f64], out: &mut [f64]) {
    points_impl(f, rx, ry, rz, out)
}

#[cfg(target_arch = "x86_64")]
fn points_avx2_safe(f: &SensorFrame, rx: &[f64], ry: &[f64], rz: &[f64], out: &mut [f64]) {
    // SAFETY: only handed out by `best_points_kernel` after detecting AVX2.
    unsafe { points_avx2(f, rx, ry, rz, out) }
}

/// A points kernel: `(frame, rx, ry, rz, out)`; `out.len()` points.
pub type PointsFn = fn(&SensorFrame, &[f64], &[f64], &[f64], &mut [f64]);

/// The fastest points kernel this CPU runs.
pub fn best_points_kernel() -> PointsFn {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            return points_avx2_safe;
        }
    }
    points_plain
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::sensing::{sensing_grad, Sensor};

    #[test]
    fn points_kernel_matches_the_reference_sensing() {
        use crate::model::sensing::sensing;
        let s = Sensor {
            p: [1.0, 2.0, 3.0],
            theta: -0.6,
            psi: 2.9,
            range: 9.0,
            half_angle: 1.57,
        };
        let fr = SensorFrame::new(&s);
        let pts: Vec<[f64; 3]> = (0..500)
            .map(|k| {
                let u = k as f64 * 0.37;
                [8.0 * u.sin(), 7.0 * (1.3 * u).cos(), 6.0 * (0.7 * u).sin()]
            })
            .chain(std::iter::once([0.0; 3]))
            .collect();
        let rx: Vec<f64> = pts.iter().map(|p| p[0]).collect();
        let ry: Vec<f64> = pts.iter().map(|p| p[1]).collect();
        let rz: Vec<f64> = pts.iter().map(|p| p[2]).collect();
        let mut out = vec![0.0; pts.len()];
        best_points_kernel()(&fr, &rx, &ry, &rz, &mut out);
        let mut nonzero = 0;
        for (k, p) in pts.iter().enumerate() {
            let want = sensing(&s, [s.p[0] + p[0], s.p[1] + p[1], s.p[2] + p[2]]);
            assert!(
                (out[k] - want).abs() <= 1e-12 * (1.0 + want),
                "point {k}: {} vs {want}",
                out[k]
            );
            nonzero += (want > 0.0) as usize;
        }
        assert!(nonzero > 100);
    }

    #[test]
    fn acos_poly_matches_libm() {
        let mut worst: f64 = 0.0;
        for k in 0..=200_000 {
            let x = -1.0 + 2.0 * k as f64 / 200_000.0;
            worst = worst.max((acos_poly(x) - x.acos()).abs());
        }
        assert!(worst < 1e-15, "acos_poly off by {worst:e}");
    }

    #[test]
    fn row_kernel_matches_the_reference_sensing() {
        let s = Sensor {
            p: [3.3, -1.2, 0.7],
            theta: 0.4,
            psi: -2.2,
            range: 7.0,
            half_angle: 1.3,
        };
        let fr = SensorFrame::new(&s);
        let (kern, _) = best_row_kernel();
        let mut out = RowScratch::default();
        let mut plain = RowScratch::default();
        let h = 0.5;
        let mut seen = 0;
        for (dy, dz) in [(0.25, -0.45), (-3.2, 1.1), (0.0, 0.0), (5.0, -4.0)] {
            let row = RowSpec {
                x_min: -10.0,
                h,
                i0: 0,
                n: 40,
                dy,
                dz,
            };
            kern(&fr, &row, &mut out);
            plain_row_kernel()(&fr, &row, &mut plain);
            for i in 0..40 {
                let x = [-10.0 + (i as f64 + 0.5) * h, s.p[1] + dy, s.p[2] + dz];
                let g = sensing_grad(&s, x);
                let tol = |a: f64| 1e-12 * (1.0 + a.abs());
                assert!(
                    (out.s[i] - g.s).abs() <= tol(g.s),
                    "S at {x:?}: {} vs {}",
                    out.s[i],
                    g.s
                );
                for a in 0..3 {
                    assert!((out.dp[a][i] - g.dp[a]).abs() <= 1e-10 * (1.0 + g.dp[a].abs()));
                }
                assert!((out.dtheta[i] - g.dtheta).abs() <= 1e-10 * (1.0 + g.dtheta.abs()));
                assert!((out.dpsi[i] - g.dpsi).abs() <= 1e-10 * (1.0 + g.dpsi.abs()));
                // Vectorized and portable builds agree to the bit.
                assert_eq!(out.s[i].to_bits(), plain.s[i].to_bits());
                assert_eq!(out.dp[0][i].to_bits(), plain.dp[0][i].to_bits());
                if g.s > 0.0 {
                    seen += 1;
                }
            }
        }
        assert!(seen > 40, "too few sensed voxels ({seen})");
    }
}
