//! Where the parts of a slice picture go ([`layout`], [`SliceLayout`]):
//! the plot at equal metres per pixel, the colour bar beside it, the mapping
//! between pixels and plane points, and the pixels of a footprint's outline.

use super::{Slice, SliceAgent};
use crate::model::sensing::sensing;

/// Where things are in a rendered picture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SliceLayout {
    /// Plot rectangle: left, top, width, height, px.
    pub plot: [u32; 4],
    /// World range shown horizontally `(u_lo, u_hi)`, m.
    pub u_range: (f64, f64),
    /// World range shown vertically `(v_lo, v_hi)`, m (v grows upwards).
    pub v_range: (f64, f64),
    /// Colour bar rectangle: left, top, width, height, px.
    pub colorbar: [u32; 4],
}

impl SliceLayout {
    fn su(&self) -> f64 {
        (self.u_range.1 - self.u_range.0) / self.plot[2] as f64
    }
    fn sv(&self) -> f64 {
        (self.v_range.1 - self.v_range.0) / self.plot[3] as f64
    }

    /// Metres per pixel (equal on both axes up to rounding).
    pub fn metres_per_pixel(&self) -> f64 {
        self.su()
    }

    /// The world point `(u, v)` at the centre of pixel `(px, py)`.
    pub fn world_of(&self, px: u32, py: u32) -> (f64, f64) {
        let u = self.u_range.0 + (px as f64 - self.plot[0] as f64 + 0.5) * self.su();
        let v = self.v_range.1 - (py as f64 - self.plot[1] as f64 + 0.5) * self.sv();
        (u, v)
    }

    /// The pixel whose area contains the world point `(u, v)`, if in the plot.
    pub fn pixel_of(&self, u: f64, v: f64) -> Option<(u32, u32)> {
        let fx = (u - self.u_range.0) / self.su();
        let fy = (self.v_range.1 - v) / self.sv();
        if fx < 0.0 || fy < 0.0 || fx >= self.plot[2] as f64 || fy >= self.plot[3] as f64 {
            return None;
        }
        Some((self.plot[0] + fx as u32, self.plot[1] + fy as u32))
    }

    /// Fractional pixel coordinates of a world point (for markers).
    pub(super) fn px_of(&self, u: f64, v: f64) -> (i32, i32) {
        (
            (self.plot[0] as f64 + (u - self.u_range.0) / self.su()).round() as i32,
            (self.plot[1] as f64 + (self.v_range.1 - v) / self.sv()).round() as i32,
        )
    }
}

const LEFT: u32 = 95;
const TOP: u32 = 100;
const BOTTOM: u32 = 75;
const BAR_GAP: u32 = 30;
const BAR_W: u32 = 28;
const BAR_RIGHT: u32 = 130;

/// The voxel `(iu, iv)` of `slice` shown at plot pixel `(px, py)` of `lay`:
/// the one under the pixel's centre. The column index depends on `px` only,
/// the row index on `py` only (the GPU slice uploads them as two tables).
pub fn voxel_of_pixel(slice: &Slice, lay: &SliceLayout, px: u32, py: u32) -> (usize, usize) {
    let (u, v) = lay.world_of(px, py);
    let iu = (((u - slice.min_uv[0]) / slice.h).floor().max(0.0) as usize).min(slice.nu - 1);
    let iv = (((v - slice.min_uv[1]) / slice.h).floor().max(0.0) as usize).min(slice.nv - 1);
    (iu, iv)
}

/// The layout for a slice of `(width_m, height_m)` in a picture of `w × h` px.
pub fn layout(slice: &Slice, w: u32, h: u32) -> SliceLayout {
    let [u0, v0] = slice.min_uv;
    let [u1, v1] = slice.max_uv();
    let avail_w = (w - LEFT - BAR_GAP - BAR_W - BAR_RIGHT) as f64;
    let avail_h = (h - TOP - BOTTOM) as f64;
    let scale = (avail_w / (u1 - u0)).min(avail_h / (v1 - v0));
    let pw = ((u1 - u0) * scale).floor().max(1.0) as u32;
    let ph = ((v1 - v0) * scale).floor().max(1.0) as u32;
    // Centre plot + bar horizontally in the room left of the labels.
    let used = pw + BAR_GAP + BAR_W + BAR_RIGHT;
    let x0 = LEFT + (w - LEFT - used) / 2;
    let y0 = TOP + (avail_h as u32 - ph) / 2;
    SliceLayout {
        plot: [x0, y0, pw, ph],
        u_range: (u0, u1),
        v_range: (v0, v1),
        colorbar: [x0 + pw + BAR_GAP, y0, BAR_W, ph],
    }
}

/// Pixels on the boundary of the set `{pixel : S(agent, plane point) > 0}`.
pub(super) fn footprint_boundary(
    slice: &Slice,
    lay: &SliceLayout,
    ag: &SliceAgent,
) -> Vec<(i64, i64)> {
    let a = slice.axis.index();
    let (ua, va) = slice.axis.plane_axes();
    let off = ag.p[a] - slice.coord;
    let rr = ag.range * ag.range - off * off;
    if rr <= 0.0 {
        return Vec::new();
    }
    let r = rr.sqrt();
    let [px0, py0, pw, ph] = lay.plot;
    let mpp = lay.metres_per_pixel();
    let (cx, cy) = lay.px_of(ag.p[ua], ag.p[va]);
    let rp = (r / mpp).ceil() as i64 + 2;
    let xlo = (cx as i64 - rp).max(px0 as i64);
    let xhi = (cx as i64 + rp).min((px0 + pw) as i64 - 1);
    let ylo = (cy as i64 - rp).max(py0 as i64);
    let yhi = (cy as i64 + rp).min((py0 + ph) as i64 - 1);
    if xlo > xhi || ylo > yhi {
        return Vec::new();
    }
    let bw = (xhi - xlo + 1) as usize;
    let bh = (yhi - ylo + 1) as usize;
    let sensor = ag.sensor();
    let mut mask = vec![false; bw * bh];
    for j in 0..bh {
        for i in 0..bw {
            let (u, v) = lay.world_of((xlo + i as i64) as u32, (ylo + j as i64) as u32);
            let mut x = [0.0; 3];
            x[a] = slice.coord;
            x[ua] = u;
            x[va] = v;
            mask[j * bw + i] = sensing(&sensor, x) > 0.0;
        }
    }
    let inside = |i: i64, j: i64| -> bool {
        i >= 0
            && j >= 0
            && (i as usize) < bw
            && (j as usize) < bh
            && mask[j as usize * bw + i as usize]
    };
    let mut out = Vec::new();
    for j in 0..bh as i64 {
        for i in 0..bw as i64 {
            if inside(i, j)
                && (!inside(i - 1, j)
                    || !inside(i + 1, j)
                    || !inside(i, j - 1)
                    || !inside(i, j + 1))
            {
                out.push((xlo + i, ylo + j));
            }
        }
    }
    out
}
