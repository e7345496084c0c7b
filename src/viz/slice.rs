//! Slice renders of the coverage field `Q` (`covsim render`).
//!
//! [`extract_slice`] cuts the voxel layer nearest a coordinate out of the
//! `(nz, ny, nx)` field; [`render_slice`] turns that slice and the agents'
//! poses into an RGBA picture. The latter is a pure function of plain inputs
//! (values, geometry, poses, options → pixels), so that a GPU twin can be
//! compared with it pixel for pixel:
//!
//! - every plot pixel shows the voxel under the pixel's centre, coloured
//!   `viridis(Q / vmax)` (clamped), with equal metres per pixel on both axes;
//! - a colour bar from 0 to `vmax` with the `C*` level marked;
//! - each agent within `R` of the plane: a marker at its projected position
//!   (radius = body radius, at least 6 px), its camera axis projected, its
//!   number; and the outline of its footprint where the plane cuts it: the
//!   boundary of the set of pixels whose plane point has `S > 0`
//!   ([`crate::model::sensing::sensing`]).
//!
//! Text is drawn with the embedded font ([`crate::viz::font`]).

use crate::error::Error;
use crate::model::sensing::{sensing, Sensor};
use crate::viz::colormap::scaled;
use crate::viz::draw::{draw_err, fmt_num, fmt_seconds, nice_ticks, text, OVERLAY_PALETTE};
use crate::viz::font::ensure_font;
use crate::viz::rundir::{GridSummary, Mode};
use image::RgbaImage;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

/// The axis normal to the slice plane.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// Plane `x = const` (shows y–z).
    X,
    /// Plane `y = const` (shows x–z).
    Y,
    /// Plane `z = const` (shows x–y).
    Z,
}

impl Axis {
    /// World axis index (0 = x, 1 = y, 2 = z).
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// `x`, `y` or `z`.
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self.index()]
    }

    /// The world axes shown horizontally and vertically.
    pub fn plane_axes(self) -> (usize, usize) {
        match self {
            Axis::X => (1, 2),
            Axis::Y => (0, 2),
            Axis::Z => (0, 1),
        }
    }

    /// Parse `x`, `y` or `z`.
    pub fn parse(s: &str) -> Option<Axis> {
        match s.trim().to_ascii_lowercase().as_str() {
            "x" => Some(Axis::X),
            "y" => Some(Axis::Y),
            "z" => Some(Axis::Z),
            _ => None,
        }
    }
}

/// One voxel layer of the field.
#[derive(Clone, Debug, PartialEq)]
pub struct Slice {
    /// The plane's normal.
    pub axis: Axis,
    /// Voxel index of the layer along `axis`.
    pub index: usize,
    /// Number of voxel layers along `axis`.
    pub layers: usize,
    /// The plane's coordinate along `axis` (the layer's voxel centres), m.
    pub coord: f64,
    /// Voxels along the horizontal (u) and vertical (v) axes.
    pub nu: usize,
    /// See `nu`.
    pub nv: usize,
    /// Lower corner of the slice in (u, v), m.
    pub min_uv: [f64; 2],
    /// Voxel edge, m.
    pub h: f64,
    /// Values, u fastest, rows from low v to high v.
    pub values: Vec<f32>,
}

impl Slice {
    /// Value of voxel `(iu, iv)`.
    #[inline]
    pub fn at(&self, iu: usize, iv: usize) -> f32 {
        self.values[iv * self.nu + iu]
    }

    /// Upper corner in (u, v), m.
    pub fn max_uv(&self) -> [f64; 2] {
        [
            self.min_uv[0] + self.nu as f64 * self.h,
            self.min_uv[1] + self.nv as f64 * self.h,
        ]
    }

    /// Largest value.
    pub fn max(&self) -> f32 {
        self.values.iter().cloned().fold(0.0, f32::max)
    }
}

/// Cut the voxel layer whose centres are nearest `at` (m) along `axis` out of
/// `field` (`grid.shape = (nz, ny, nx)`, C order). `at` must lie within the
/// domain (else an [`Error::Argument`] for `--at`).
pub fn extract_slice(
    field: &[f32],
    grid: &GridSummary,
    axis: Axis,
    at: f64,
) -> Result<Slice, Error> {
    let [nz, ny, nx] = grid.shape;
    if field.len() != nx * ny * nz {
        return Err(Error::Other(format!(
            "field has {} values but the grid {:?} needs {}",
            field.len(),
            grid.shape,
            nx * ny * nz
        )));
    }
    let a = axis.index();
    let lo = grid.min[a];
    let hi = grid.max()[a];
    if !(at >= lo && at <= hi) {
        return Err(Error::Argument {
            arg: "--at".into(),
            msg: format!(
                "{at} m is outside the domain along {} ([{lo}, {hi}] m)",
                axis.name()
            ),
        });
    }
    let n = grid.n(a);
    let index = (((at - lo) / grid.voxel).floor().max(0.0) as usize).min(n - 1);
    let coord = lo + (index as f64 + 0.5) * grid.voxel;
    let (ua, va) = axis.plane_axes();
    let (nu, nv) = (grid.n(ua), grid.n(va));
    let mut values = Vec::with_capacity(nu * nv);
    let idx = |i: usize, j: usize, k: usize| (k * ny + j) * nx + i;
    for iv in 0..nv {
        for iu in 0..nu {
            let mut ijk = [0usize; 3];
            ijk[a] = index;
            ijk[ua] = iu;
            ijk[va] = iv;
            values.push(field[idx(ijk[0], ijk[1], ijk[2])]);
        }
    }
    Ok(Slice {
        axis,
        index,
        layers: n,
        coord,
        nu,
        nv,
        min_uv: [grid.min[ua], grid.min[va]],
        h: grid.voxel,
        values,
    })
}

/// An agent's pose and sensor, for drawing over a slice.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceAgent {
    /// Agent number (from 1).
    pub number: usize,
    /// Position, m.
    pub p: [f64; 3],
    /// Pitch Θ, rad.
    pub theta: f64,
    /// Yaw Ψ, rad.
    pub psi: f64,
    /// Sensing range `R`, m.
    pub range: f64,
    /// Half-angle `α`, rad.
    pub half_angle: f64,
    /// Body radius `r`, m.
    pub body_radius: f64,
    /// Mode at that time, if known.
    pub mode: Option<Mode>,
}

impl SliceAgent {
    fn sensor(&self) -> Sensor {
        Sensor {
            p: self.p,
            theta: self.theta,
            psi: self.psi,
            range: self.range,
            half_angle: self.half_angle,
        }
    }
}

/// Picture options.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderOptions {
    /// Image width, px (at least 400).
    pub width: u32,
    /// Image height, px (at least 300).
    pub height: u32,
    /// Value at the top of the colour scale (> 0); larger values saturate.
    pub vmax: f64,
    /// `C*`, marked on the colour bar.
    pub target: f64,
    /// Simulated time shown in the title, s.
    pub time: Option<f64>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 1200,
            height: 800,
            vmax: 1.0,
            target: 0.5,
            time: None,
        }
    }
}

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
    fn px_of(&self, u: f64, v: f64) -> (i32, i32) {
        (
            (self.plot[0] as f64 + (u - self.u_range.0) / self.su()).round() as i32,
            (self.plot[1] as f64 + (self.v_range.1 - v) / self.sv()).round() as i32,
        )
    }
}

/// A rendered slice: the picture and where its parts are.
#[derive(Clone, Debug)]
pub struct SliceImage {
    /// The picture.
    pub image: RgbaImage,
    /// Its layout.
    pub layout: SliceLayout,
    /// The agents that were drawn (within `R` of the plane), by number.
    pub drawn_agents: Vec<usize>,
}

const LEFT: u32 = 95;
const TOP: u32 = 100;
const BOTTOM: u32 = 75;
const BAR_GAP: u32 = 30;
const BAR_W: u32 = 28;
const BAR_RIGHT: u32 = 130;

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

fn put(buf: &mut [u8], w: u32, h: u32, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
        let i = 3 * (y as usize * w as usize + x as usize);
        buf[i..i + 3].copy_from_slice(&c);
    }
}

/// Render `slice` with the `agents` near it into an RGBA picture.
pub fn render_slice(
    slice: &Slice,
    agents: &[SliceAgent],
    opts: &RenderOptions,
) -> Result<SliceImage, Error> {
    let (w, h) = (opts.width, opts.height);
    if w < 400 || h < 300 {
        return Err(Error::Argument {
            arg: "--size".into(),
            msg: format!("{w}x{h} is too small (at least 400x300)"),
        });
    }
    if !(opts.vmax > 0.0 && opts.vmax.is_finite()) {
        return Err(Error::Argument {
            arg: "--vmax".into(),
            msg: format!("must be a positive number, got {}", opts.vmax),
        });
    }
    ensure_font()?;
    let lay = layout(slice, w, h);
    let [px0, py0, pw, ph] = lay.plot;
    let mut buf = vec![255u8; (w * h * 3) as usize];

    // 1. The field, one voxel lookup per pixel centre.
    for py in py0..py0 + ph {
        for px in px0..px0 + pw {
            let (u, v) = lay.world_of(px, py);
            let iu =
                (((u - slice.min_uv[0]) / slice.h).floor().max(0.0) as usize).min(slice.nu - 1);
            let iv =
                (((v - slice.min_uv[1]) / slice.h).floor().max(0.0) as usize).min(slice.nv - 1);
            put(
                &mut buf,
                w,
                h,
                px as i64,
                py as i64,
                scaled(slice.at(iu, iv) as f64, opts.vmax),
            );
        }
    }

    // 2. The colour bar, top = vmax.
    let [bx, by, bw, bh] = lay.colorbar;
    for row in 0..bh {
        let q = opts.vmax * (1.0 - (row as f64 + 0.5) / bh as f64);
        let c = scaled(q, opts.vmax);
        for col in 0..bw {
            put(&mut buf, w, h, (bx + col) as i64, (by + row) as i64, c);
        }
    }

    // 3. Footprint outlines of the agents within R of the plane.
    let a = slice.axis.index();
    let (ua, va) = slice.axis.plane_axes();
    let near: Vec<(usize, &SliceAgent)> = agents
        .iter()
        .enumerate()
        .filter(|(_, ag)| (ag.p[a] - slice.coord).abs() <= ag.range)
        .collect();
    for &(k, ag) in &near {
        let col = OVERLAY_PALETTE[k % OVERLAY_PALETTE.len()];
        let boundary = footprint_boundary(slice, &lay, ag);
        for &(x, y) in &boundary {
            for dy in -2..=2i64 {
                for dx in -2..=2i64 {
                    if dx * dx + dy * dy <= 5 {
                        put(&mut buf, w, h, x + dx, y + dy, [0, 0, 0]);
                    }
                }
            }
        }
        for &(x, y) in &boundary {
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    if dx * dx + dy * dy <= 1 {
                        put(&mut buf, w, h, x + dx, y + dy, [col.0, col.1, col.2]);
                    }
                }
            }
        }
    }

    // 4. Frames, ticks, text, markers (plotters on the same buffer).
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let frame = |x0: u32, y0: u32, fw: u32, fh: u32| {
            Rectangle::new(
                [
                    (x0 as i32 - 1, y0 as i32 - 1),
                    ((x0 + fw) as i32, (y0 + fh) as i32),
                ],
                BLACK.stroke_width(1),
            )
        };
        root.draw(&frame(px0, py0, pw, ph)).map_err(draw_err)?;
        root.draw(&frame(bx, by, bw, bh)).map_err(draw_err)?;

        let tick_font = 17.0;
        let names = ["x", "y", "z"];
        // Horizontal axis.
        let (u0, u1) = lay.u_range;
        for t in nice_ticks(u0, u1, ((pw / 90).max(2)) as usize) {
            let (x, _) = lay.px_of(t, lay.v_range.0);
            let yb = (py0 + ph) as i32;
            root.draw(&PathElement::new(vec![(x, yb), (x, yb + 6)], BLACK))
                .map_err(draw_err)?;
            text(
                &root,
                &fmt_num(t),
                (x, yb + 9),
                tick_font,
                &BLACK,
                HPos::Center,
                VPos::Top,
                false,
            )?;
        }
        text(
            &root,
            &format!("{} (m)", names[ua]),
            ((px0 + pw / 2) as i32, (py0 + ph) as i32 + 36),
            20.0,
            &BLACK,
            HPos::Center,
            VPos::Top,
            false,
        )?;
        // Vertical axis.
        let (v0, v1) = lay.v_range;
        for t in nice_ticks(v0, v1, ((ph / 70).max(2)) as usize) {
            let (_, y) = lay.px_of(lay.u_range.0, t);
            let xl = px0 as i32 - 1;
            root.draw(&PathElement::new(vec![(xl - 6, y), (xl, y)], BLACK))
                .map_err(draw_err)?;
            text(
                &root,
                &fmt_num(t),
                (xl - 9, y),
                tick_font,
                &BLACK,
                HPos::Right,
                VPos::Center,
                false,
            )?;
        }
        text(
            &root,
            &format!("{} (m)", names[va]),
            (px0 as i32 - 70, (py0 + ph / 2) as i32),
            20.0,
            &BLACK,
            HPos::Center,
            VPos::Center,
            true,
        )?;

        // Colour bar ticks, C* mark, label.
        let bar_y =
            |q: f64| -> i32 { (by as f64 + (1.0 - q / opts.vmax) * bh as f64).round() as i32 };
        let target_y = bar_y(opts.target);
        let bar_right = (bx + bw) as i32;
        for t in nice_ticks(0.0, opts.vmax, 5) {
            let y = bar_y(t);
            root.draw(&PathElement::new(
                vec![(bar_right, y), (bar_right + 5, y)],
                BLACK,
            ))
            .map_err(draw_err)?;
            if opts.target > 0.0 && opts.target <= opts.vmax && (y - target_y).abs() < 20 {
                continue;
            }
            text(
                &root,
                &fmt_num(t),
                (bar_right + 8, y),
                tick_font,
                &BLACK,
                HPos::Left,
                VPos::Center,
                false,
            )?;
        }
        if opts.target > 0.0 && opts.target <= opts.vmax {
            let y = target_y;
            root.draw(&PathElement::new(
                vec![(bx as i32 - 6, y), (bar_right + 6, y)],
                BLACK.stroke_width(3),
            ))
            .map_err(draw_err)?;
            root.draw(&PathElement::new(
                vec![(bx as i32 - 4, y), (bar_right + 4, y)],
                WHITE.stroke_width(1),
            ))
            .map_err(draw_err)?;
            text(
                &root,
                &format!("C* = {}", fmt_num(opts.target)),
                (bar_right + 9, y),
                17.0,
                &BLACK,
                HPos::Left,
                VPos::Center,
                false,
            )?;
        }
        text(
            &root,
            "coverage Q",
            ((bx + bw / 2) as i32, by as i32 - 10),
            18.0,
            &BLACK,
            HPos::Center,
            VPos::Bottom,
            false,
        )?;
        if slice.max() as f64 > opts.vmax {
            text(
                &root,
                &format!("values ≥ {} saturate", fmt_num(opts.vmax)),
                (bx as i32, (by + bh) as i32 + 10),
                15.0,
                &RGBColor(80, 80, 80),
                HPos::Left,
                VPos::Top,
                false,
            )?;
        }

        // Title and subtitle.
        let mut title = format!(
            "Coverage Q on the plane {} = {} m",
            slice.axis.name(),
            fmt_num(slice.coord)
        );
        if let Some(t) = opts.time {
            title.push_str(&format!(",  t = {}", fmt_seconds(t)));
        }
        text(
            &root,
            &title,
            ((w / 2) as i32, 14),
            26.0,
            &BLACK,
            HPos::Center,
            VPos::Top,
            false,
        )?;
        let sub = if near.is_empty() {
            format!(
                "voxel layer {} of {} (h = {} m); no agent within R of the plane",
                slice.index + 1,
                slice.layers,
                fmt_num(slice.h)
            )
        } else {
            let list: Vec<String> = near
                .iter()
                .map(|(_, ag)| {
                    let off = ag.p[a] - slice.coord;
                    match ag.mode {
                        Some(m) => format!("{} ({m}, {:+.1} m)", ag.number, off),
                        None => format!("{} ({:+.1} m)", ag.number, off),
                    }
                })
                .collect();
            format!(
                "voxel layer {} of {} (h = {} m); agents within R, offset along {}: {}",
                slice.index + 1,
                slice.layers,
                fmt_num(slice.h),
                slice.axis.name(),
                list.join(", ")
            )
        };
        text(
            &root,
            &sub,
            ((w / 2) as i32, 50),
            17.0,
            &RGBColor(60, 60, 60),
            HPos::Center,
            VPos::Top,
            false,
        )?;

        // Markers, heading, number.
        let mpp = lay.metres_per_pixel();
        for &(k, ag) in &near {
            let col = OVERLAY_PALETTE[k % OVERLAY_PALETTE.len()];
            let (x, y) = lay.px_of(ag.p[ua], ag.p[va]);
            let axis3 = crate::model::sensing::camera_axis(ag.theta, ag.psi);
            let (du, dv) = (axis3[ua], axis3[va]);
            let len = 0.6 * ag.range / mpp;
            let tip = (x + (du * len).round() as i32, y - (dv * len).round() as i32);
            root.draw(&PathElement::new(vec![(x, y), tip], BLACK.stroke_width(4)))
                .map_err(draw_err)?;
            root.draw(&PathElement::new(vec![(x, y), tip], col.stroke_width(2)))
                .map_err(draw_err)?;
            let rad = ((ag.body_radius / mpp).round() as i32).max(6);
            root.draw(&Circle::new((x, y), rad, col.filled()))
                .map_err(draw_err)?;
            root.draw(&Circle::new((x, y), rad, BLACK.stroke_width(2)))
                .map_err(draw_err)?;
            let label = ag.number.to_string();
            let lx = x + rad + 4;
            let ly = y - rad - 4;
            for (ox, oy) in [(-1, -1), (1, -1), (-1, 1), (1, 1), (0, 2), (2, 0)] {
                text(
                    &root,
                    &label,
                    (lx + ox, ly + oy),
                    22.0,
                    &BLACK,
                    HPos::Left,
                    VPos::Bottom,
                    false,
                )?;
            }
            text(
                &root,
                &label,
                (lx, ly),
                22.0,
                &col,
                HPos::Left,
                VPos::Bottom,
                false,
            )?;
        }
        root.present().map_err(draw_err)?;
    }

    let mut rgba = RgbaImage::new(w, h);
    for (i, p) in rgba.pixels_mut().enumerate() {
        p.0 = [buf[3 * i], buf[3 * i + 1], buf[3 * i + 2], 255];
    }
    Ok(SliceImage {
        image: rgba,
        layout: lay,
        drawn_agents: near.iter().map(|(_, ag)| ag.number).collect(),
    })
}

/// Pixels on the boundary of the set `{pixel : S(agent, plane point) > 0}`.
fn footprint_boundary(slice: &Slice, lay: &SliceLayout, ag: &SliceAgent) -> Vec<(i64, i64)> {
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
