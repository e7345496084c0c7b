//! Drawing a slice ([`render_slice`]): the field raster, the solid voxels in
//! grey, the colour bar and the footprint outlines are written straight into the pixel buffer; the
//! frames, ticks, labels, titles and agent markers are drawn over it with
//! plotters, in that order.

use super::layout::{footprint_boundary, layout, voxel_of_pixel, SliceLayout};
use super::{Slice, SliceAgent, SliceStyle, SOLID_GREY};
use crate::error::Error;
use crate::viz::colormap::scaled;
use crate::viz::draw::{draw_err, fmt_num, fmt_seconds, nice_ticks, text, OVERLAY_PALETTE};
use crate::viz::font::ensure_font;
use image::RgbaImage;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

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

/// The plotters drawing area over the picture's pixel buffer.
type Root<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Size of the tick labels, px.
const TICK_FONT: f64 = 17.0;

/// An RGB pixel buffer of `w × h`, row after row.
struct Canvas {
    buf: Vec<u8>,
    w: u32,
    h: u32,
}

impl Canvas {
    /// Set pixel `(x, y)` to `c` (nothing outside the picture).
    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.w && (y as u32) < self.h {
            let i = 3 * (y as usize * self.w as usize + x as usize);
            self.buf[i..i + 3].copy_from_slice(&c);
        }
    }
}

/// Render `slice` with the `agents` near it into an RGBA picture.
pub fn render_slice(
    slice: &Slice,
    agents: &[SliceAgent],
    opts: &SliceStyle,
) -> Result<SliceImage, Error> {
    render_slice_with(slice, agents, opts, None)
}

/// [`render_slice`] with the plot area's pixels given (`field`: RGB, row by
/// row, `plot[2] × plot[3]` of [`layout`]), as the GPU slice
/// (`viz::gpu_slice`) draws them; `None` paints them here. Everything else
/// is drawn over them here.
pub fn render_slice_with(
    slice: &Slice,
    agents: &[SliceAgent],
    opts: &SliceStyle,
    field: Option<&[u8]>,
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
    let a = slice.axis.index();
    // The agents within R of the plane, with their index (for the colour).
    let near: Vec<(usize, &SliceAgent)> = agents
        .iter()
        .enumerate()
        .filter(|(_, ag)| (ag.p[a] - slice.coord).abs() <= ag.range)
        .collect();
    let mut canvas = Canvas {
        buf: vec![255u8; (w * h * 3) as usize],
        w,
        h,
    };
    match field {
        Some(rgb) => copy_field(&mut canvas, &lay, rgb)?,
        None => paint_field(&mut canvas, slice, &lay, opts.vmax),
    }
    paint_solids(&mut canvas, slice, &lay);
    paint_colorbar(&mut canvas, &lay, opts.vmax);
    paint_outlines(&mut canvas, slice, &lay, &near);
    {
        let root = BitMapBackend::with_buffer(&mut canvas.buf, (w, h)).into_drawing_area();
        draw_frames(&root, &lay)?;
        draw_axes(&root, slice, &lay)?;
        draw_colorbar_labels(&root, slice, &lay, opts)?;
        draw_titles(&root, slice, &near, opts)?;
        draw_agents(&root, slice, &lay, &near)?;
        root.present().map_err(draw_err)?;
    }
    let buf = &canvas.buf;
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

/// The field, one voxel lookup per pixel centre.
fn paint_field(canvas: &mut Canvas, slice: &Slice, lay: &SliceLayout, vmax: f64) {
    let [px0, py0, pw, ph] = lay.plot;
    for py in py0..py0 + ph {
        for px in px0..px0 + pw {
            let (iu, iv) = voxel_of_pixel(slice, lay, px, py);
            canvas.put(px as i64, py as i64, scaled(slice.at(iu, iv) as f64, vmax));
        }
    }
}

/// The plot area drawn elsewhere (RGB, row by row).
fn copy_field(canvas: &mut Canvas, lay: &SliceLayout, rgb: &[u8]) -> Result<(), Error> {
    let [px0, py0, pw, ph] = lay.plot;
    if rgb.len() != 3 * (pw * ph) as usize {
        return Err(Error::Other(format!(
            "the field area has {} bytes, the plot {pw}x{ph} needs {}",
            rgb.len(),
            3 * pw * ph
        )));
    }
    for (row, line) in rgb.chunks(3 * pw as usize).enumerate() {
        let i = 3 * ((py0 as usize + row) * canvas.w as usize + px0 as usize);
        canvas.buf[i..i + line.len()].copy_from_slice(line);
    }
    Ok(())
}

/// Where the legend's "solid" swatch goes: below the colour bar and its
/// saturation note, `[x, y, w, h]` px.
fn solid_swatch(lay: &SliceLayout) -> [u32; 4] {
    let [bx, by, bw, bh] = lay.colorbar;
    [bx, by + bh + 34, bw, 18]
}

/// The solid voxels in grey over the field (the same pixel-to-voxel map as
/// the field, on either path), and the legend's swatch.
fn paint_solids(canvas: &mut Canvas, slice: &Slice, lay: &SliceLayout) {
    if slice.solid.is_none() {
        return;
    }
    let [px0, py0, pw, ph] = lay.plot;
    for py in py0..py0 + ph {
        for px in px0..px0 + pw {
            let (iu, iv) = voxel_of_pixel(slice, lay, px, py);
            if slice.is_solid(iu, iv) {
                canvas.put(px as i64, py as i64, SOLID_GREY);
            }
        }
    }
    let [x, y, w, h] = solid_swatch(lay);
    for row in 0..h {
        for col in 0..w {
            let edge = row == 0 || col == 0 || row + 1 == h || col + 1 == w;
            let c = if edge { [0, 0, 0] } else { SOLID_GREY };
            canvas.put((x + col) as i64, (y + row) as i64, c);
        }
    }
}

/// The colour bar, top = `vmax`.
fn paint_colorbar(canvas: &mut Canvas, lay: &SliceLayout, vmax: f64) {
    let [bx, by, bw, bh] = lay.colorbar;
    for row in 0..bh {
        let q = vmax * (1.0 - (row as f64 + 0.5) / bh as f64);
        let c = scaled(q, vmax);
        for col in 0..bw {
            canvas.put((bx + col) as i64, (by + row) as i64, c);
        }
    }
}

/// The footprint outline of each agent in `near`: black, then its colour.
fn paint_outlines(
    canvas: &mut Canvas,
    slice: &Slice,
    lay: &SliceLayout,
    near: &[(usize, &SliceAgent)],
) {
    for &(k, ag) in near {
        let col = OVERLAY_PALETTE[k % OVERLAY_PALETTE.len()];
        let boundary = footprint_boundary(slice, lay, ag);
        for &(x, y) in &boundary {
            for dy in -2..=2i64 {
                for dx in -2..=2i64 {
                    if dx * dx + dy * dy <= 5 {
                        canvas.put(x + dx, y + dy, [0, 0, 0]);
                    }
                }
            }
        }
        for &(x, y) in &boundary {
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    if dx * dx + dy * dy <= 1 {
                        canvas.put(x + dx, y + dy, [col.0, col.1, col.2]);
                    }
                }
            }
        }
    }
}

/// The frames of the plot and of the colour bar.
fn draw_frames(root: &Root<'_>, lay: &SliceLayout) -> Result<(), Error> {
    let [px0, py0, pw, ph] = lay.plot;
    let [bx, by, bw, bh] = lay.colorbar;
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
    Ok(())
}

/// Ticks and labels of the horizontal and vertical axes.
fn draw_axes(root: &Root<'_>, slice: &Slice, lay: &SliceLayout) -> Result<(), Error> {
    let [px0, py0, pw, ph] = lay.plot;
    let (ua, va) = slice.axis.plane_axes();
    let names = ["x", "y", "z"];
    // Horizontal axis.
    let (u0, u1) = lay.u_range;
    for t in nice_ticks(u0, u1, ((pw / 90).max(2)) as usize) {
        let (x, _) = lay.px_of(t, lay.v_range.0);
        let yb = (py0 + ph) as i32;
        root.draw(&PathElement::new(vec![(x, yb), (x, yb + 6)], BLACK))
            .map_err(draw_err)?;
        text(
            root,
            &fmt_num(t),
            (x, yb + 9),
            TICK_FONT,
            &BLACK,
            HPos::Center,
            VPos::Top,
            false,
        )?;
    }
    text(
        root,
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
            root,
            &fmt_num(t),
            (xl - 9, y),
            TICK_FONT,
            &BLACK,
            HPos::Right,
            VPos::Center,
            false,
        )?;
    }
    text(
        root,
        &format!("{} (m)", names[va]),
        (px0 as i32 - 70, (py0 + ph / 2) as i32),
        20.0,
        &BLACK,
        HPos::Center,
        VPos::Center,
        true,
    )?;
    Ok(())
}

/// The colour bar's ticks, the `C*` mark, its label and the saturation note.
fn draw_colorbar_labels(
    root: &Root<'_>,
    slice: &Slice,
    lay: &SliceLayout,
    opts: &SliceStyle,
) -> Result<(), Error> {
    let [bx, by, bw, bh] = lay.colorbar;
    let bar_y = |q: f64| -> i32 { (by as f64 + (1.0 - q / opts.vmax) * bh as f64).round() as i32 };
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
            root,
            &fmt_num(t),
            (bar_right + 8, y),
            TICK_FONT,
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
            root,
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
        root,
        "coverage Q",
        ((bx + bw / 2) as i32, by as i32 - 10),
        18.0,
        &BLACK,
        HPos::Center,
        VPos::Bottom,
        false,
    )?;
    if slice.solid.is_some() {
        let [x, y, w, h] = solid_swatch(lay);
        text(
            root,
            "solid",
            ((x + w) as i32 + 8, (y + h / 2) as i32),
            17.0,
            &BLACK,
            HPos::Left,
            VPos::Center,
            false,
        )?;
    }
    if slice.max() as f64 > opts.vmax {
        text(
            root,
            &format!("values ≥ {} saturate", fmt_num(opts.vmax)),
            (bx as i32, (by + bh) as i32 + 10),
            15.0,
            &RGBColor(80, 80, 80),
            HPos::Left,
            VPos::Top,
            false,
        )?;
    }
    Ok(())
}

/// The title (plane, time) and the subtitle (layer, agents near the plane).
fn draw_titles(
    root: &Root<'_>,
    slice: &Slice,
    near: &[(usize, &SliceAgent)],
    opts: &SliceStyle,
) -> Result<(), Error> {
    let w = opts.width;
    let a = slice.axis.index();
    let mut title = format!(
        "Coverage Q on the plane {} = {} m",
        slice.axis.name(),
        fmt_num(slice.coord)
    );
    if let Some(t) = opts.time {
        title.push_str(&format!(",  t = {}", fmt_seconds(t)));
    }
    text(
        root,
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
        root,
        &sub,
        ((w / 2) as i32, 50),
        17.0,
        &RGBColor(60, 60, 60),
        HPos::Center,
        VPos::Top,
        false,
    )?;
    Ok(())
}

/// Each agent near the plane: its camera axis, body marker and number.
fn draw_agents(
    root: &Root<'_>,
    slice: &Slice,
    lay: &SliceLayout,
    near: &[(usize, &SliceAgent)],
) -> Result<(), Error> {
    let (ua, va) = slice.axis.plane_axes();
    let mpp = lay.metres_per_pixel();
    for &(k, ag) in near {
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
                root,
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
            root,
            &label,
            (lx, ly),
            22.0,
            &col,
            HPos::Left,
            VPos::Bottom,
            false,
        )?;
    }
    Ok(())
}
