//! What the CPU draws over the read-back 3-D image, with the same camera
//! math ([`Camera::project`]): the domain box (hidden edges dashed), three
//! axes with ticks in metres, each agent's trail (coloured by mode, fading
//! with age), its sensing sector as a wireframe and its number, the title
//! with the time, and the legend panel (modes, trail, sector, the fog's
//! colour scale, the uncovered share, the camera).

use glam::DVec3;
use image::RgbaImage;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::camera::Camera;
use super::{Agent3d, Frame3d, LEGEND_W};
use crate::error::Error;
use crate::model::automaton::Mode;
use crate::viz::colormap::viridis;
use crate::viz::draw::{draw_err, fmt_num, fmt_seconds, nice_ticks, text};
use crate::viz::font::ensure_font;
use crate::viz::plots::mode_color;

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

const EDGE: RGBColor = RGBColor(40, 40, 40);
const HIDDEN: RGBColor = RGBColor(150, 150, 150);
const GREY: RGBColor = RGBColor(70, 70, 70);

fn rgb(c: RGBColor) -> [u8; 3] {
    [c.0, c.1, c.2]
}

/// `a` blended towards `b` by `w` (0: `a`, 1: `b`).
fn mix(a: [u8; 3], b: [u8; 3], w: f64) -> RGBColor {
    let m = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * w).round() as u8;
    RGBColor(m(a[0], b[0]), m(a[1], b[1]), m(a[2], b[2]))
}

fn px(p: (f64, f64, f64)) -> (i32, i32) {
    (p.0.round() as i32, p.1.round() as i32)
}

/// A segment in world space, skipped where an end is behind the eye.
fn seg(
    area: &Area,
    cam: &Camera,
    a: [f64; 3],
    b: [f64; 3],
    style: ShapeStyle,
) -> Result<(), Error> {
    if let (Some(p), Some(q)) = (cam.project(a), cam.project(b)) {
        area.draw(&PathElement::new(vec![px(p), px(q)], style))
            .map_err(draw_err)?;
    }
    Ok(())
}

/// A dashed segment (dashes of about `dash` px).
fn dashed(
    area: &Area,
    cam: &Camera,
    a: [f64; 3],
    b: [f64; 3],
    dash: f64,
    style: ShapeStyle,
) -> Result<(), Error> {
    let (Some(p), Some(q)) = (cam.project(a), cam.project(b)) else {
        return Ok(());
    };
    let len = ((q.0 - p.0).powi(2) + (q.1 - p.1).powi(2)).sqrt();
    let n = ((len / dash).ceil() as usize).max(1);
    let (va, vb) = (DVec3::from_array(a), DVec3::from_array(b));
    for k in (0..n).step_by(2) {
        let s0 = va.lerp(vb, k as f64 / n as f64);
        let s1 = va.lerp(vb, ((k + 1) as f64 / n as f64).min(1.0));
        seg(area, cam, s0.to_array(), s1.to_array(), style)?;
    }
    Ok(())
}

/// An edge of the box: along `axis`, at the low or high end (`ends`) of the
/// other two axes in increasing order.
#[derive(Clone, Copy, Debug, PartialEq)]
struct BoxEdge {
    axis: usize,
    others: [usize; 2],
    ends: [bool; 2],
}

impl BoxEdge {
    fn all() -> Vec<BoxEdge> {
        let mut v = Vec::new();
        for axis in 0..3 {
            let others = [(axis + 1) % 3, (axis + 2) % 3];
            let others = [others[0].min(others[1]), others[0].max(others[1])];
            for k in 0..4 {
                v.push(BoxEdge {
                    axis,
                    others,
                    ends: [k & 1 == 1, k & 2 == 2],
                });
            }
        }
        v
    }

    fn points(&self, lo: [f64; 3], hi: [f64; 3]) -> ([f64; 3], [f64; 3]) {
        let mut a = lo;
        for (o, e) in self.others.iter().zip(self.ends) {
            a[*o] = if e { hi[*o] } else { lo[*o] };
        }
        let mut b = a;
        a[self.axis] = lo[self.axis];
        b[self.axis] = hi[self.axis];
        (a, b)
    }

    /// How many of its two faces look at the eye.
    fn front_faces(&self, cam: &Camera, lo: [f64; 3], hi: [f64; 3]) -> usize {
        let (a, _) = self.points(lo, hi);
        self.others
            .iter()
            .zip(self.ends)
            .filter(|(o, e)| {
                let mut n = [0.0; 3];
                n[**o] = if *e { 1.0 } else { -1.0 };
                cam.faces(a, n)
            })
            .count()
    }
}

/// Draw the box, its axes, the agents' overlays, the title and the legend on `img`.
pub fn draw_overlay(img: &mut RgbaImage, cam: &Camera, frame: &Frame3d) -> Result<(), Error> {
    ensure_font()?;
    let (w, h) = img.dimensions();
    let mut buf: Vec<u8> = img
        .pixels()
        .flat_map(|p| [p.0[0], p.0[1], p.0[2]])
        .collect();
    {
        let area = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let (lo, hi) = (frame.domain_min, frame.domain_max);
        let edges = BoxEdge::all();
        for e in &edges {
            let (a, b) = e.points(lo, hi);
            if e.front_faces(cam, lo, hi) == 0 {
                dashed(&area, cam, a, b, 7.0, HIDDEN.stroke_width(1))?;
            }
        }
        for ag in frame.agents {
            draw_trail(&area, cam, ag, frame)?;
        }
        for ag in frame.agents {
            draw_sector(&area, cam, ag)?;
        }
        for e in &edges {
            let (a, b) = e.points(lo, hi);
            if e.front_faces(cam, lo, hi) > 0 {
                seg(&area, cam, a, b, EDGE.stroke_width(2))?;
            }
        }
        draw_axes(&area, cam, lo, hi, &edges)?;
        for ag in frame.agents {
            draw_label(&area, cam, ag)?;
        }
        draw_title(&area, w, cam, frame)?;
        draw_legend(&area, w, h, frame)?;
        area.present().map_err(draw_err)?;
    }
    for (i, p) in img.pixels_mut().enumerate() {
        p.0 = [buf[3 * i], buf[3 * i + 1], buf[3 * i + 2], 255];
    }
    Ok(())
}

fn draw_trail(area: &Area, cam: &Camera, ag: &Agent3d, frame: &Frame3d) -> Result<(), Error> {
    let now = frame.time.unwrap_or(f64::INFINITY);
    let span = frame.trail_seconds.max(1e-9);
    let bg = super::gpu::BACKGROUND;
    for wnd in ag.trail.windows(2) {
        let (a, b) = (&wnd[0], &wnd[1]);
        let age = ((now - b.t) / span).clamp(0.0, 1.0);
        let col = mix(rgb(mode_color(a.mode)), bg, 0.75 * age);
        seg(area, cam, a.p, b.p, col.stroke_width(2))?;
    }
    Ok(())
}

/// The sector's wireframe: the rim circle, four generators from the apex to
/// the rim and four meridian arcs over the spherical cap, and the axis.
fn draw_sector(area: &Area, cam: &Camera, ag: &Agent3d) -> Result<(), Error> {
    let axis = DVec3::from_array(crate::model::sensing::camera_axis(ag.theta, ag.psi));
    let b = axis.any_orthonormal_vector();
    let c = axis.cross(b);
    let p = DVec3::from_array(ag.p);
    let (r, al) = (ag.range, ag.half_angle);
    let col = ag
        .mode
        .map_or(GREY, |m| mix(rgb(mode_color(m)), [0, 0, 0], 0.35));
    let style = col.stroke_width(1);
    let on = |th: f64, ph: f64| -> [f64; 3] {
        (p + r * (th.cos() * axis + th.sin() * (ph.cos() * b + ph.sin() * c))).to_array()
    };
    let n = 48;
    for k in 0..n {
        let (p0, p1) = (
            2.0 * std::f64::consts::PI * k as f64 / n as f64,
            2.0 * std::f64::consts::PI * (k + 1) as f64 / n as f64,
        );
        seg(area, cam, on(al, p0), on(al, p1), style)?;
    }
    for k in 0..4 {
        let ph = std::f64::consts::FRAC_PI_2 * k as f64 + std::f64::consts::FRAC_PI_4;
        // Generator from the body's surface to the rim.
        let dir = DVec3::from_array(on(al, ph)) - p;
        let start = p + dir * (ag.body_radius / r).min(1.0);
        seg(area, cam, start.to_array(), on(al, ph), style)?;
        let m = 12;
        for j in 0..m {
            let (t0, t1) = (al * j as f64 / m as f64, al * (j + 1) as f64 / m as f64);
            seg(area, cam, on(t0, ph), on(t1, ph), style)?;
        }
    }
    let tip = (p + r * axis).to_array();
    let start = (p + ag.body_radius * axis).to_array();
    seg(area, cam, start, tip, col.stroke_width(2))
}

fn draw_label(area: &Area, cam: &Camera, ag: &Agent3d) -> Result<(), Error> {
    let Some((x, y, z)) = cam.project(ag.p) else {
        return Ok(());
    };
    let rad = cam.f * ag.body_radius / z;
    let (lx, ly) = ((x + 0.75 * rad + 3.0) as i32, (y - 0.75 * rad - 3.0) as i32);
    let label = ag.number.to_string();
    for (ox, oy) in [(-1, -1), (1, -1), (-1, 1), (1, 1)] {
        text(
            area,
            &label,
            (lx + ox, ly + oy),
            20.0,
            &WHITE,
            HPos::Left,
            VPos::Bottom,
            false,
        )?;
    }
    text(
        area,
        &label,
        (lx, ly),
        20.0,
        &BLACK,
        HPos::Left,
        VPos::Bottom,
        false,
    )
}

/// Ticks in metres along one silhouette edge per axis: the lowest on screen
/// for x and y, the leftmost for z.
fn draw_axes(
    area: &Area,
    cam: &Camera,
    lo: [f64; 3],
    hi: [f64; 3],
    edges: &[BoxEdge],
) -> Result<(), Error> {
    let centre: [f64; 3] = std::array::from_fn(|a| 0.5 * (lo[a] + hi[a]));
    let Some(cc) = cam.project(centre) else {
        return Ok(());
    };
    let names = ["x", "y", "z"];
    for axis in 0..3 {
        let score = |e: &BoxEdge| -> Option<f64> {
            let (a, b) = e.points(lo, hi);
            let (pa, pb) = (cam.project(a)?, cam.project(b)?);
            Some(if axis == 2 {
                -(pa.0 + pb.0)
            } else {
                pa.1 + pb.1
            })
        };
        let cands: Vec<&BoxEdge> = edges
            .iter()
            .filter(|e| e.axis == axis && e.front_faces(cam, lo, hi) == 1)
            .collect();
        let pool: Vec<&BoxEdge> = if cands.is_empty() {
            edges.iter().filter(|e| e.axis == axis).collect()
        } else {
            cands
        };
        let Some(edge) = pool
            .into_iter()
            .filter_map(|e| score(e).map(|s| (s, e)))
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, e)| *e)
        else {
            continue;
        };
        let (a, b) = edge.points(lo, hi);
        let (Some(pa), Some(pb)) = (cam.project(a), cam.project(b)) else {
            continue;
        };
        // Outwards: from the box centre's image to the edge's midpoint.
        let mid = (0.5 * (pa.0 + pb.0), 0.5 * (pa.1 + pb.1));
        let (mut ox, mut oy) = (mid.0 - cc.0, mid.1 - cc.1);
        // Perpendicular to the edge on screen, on the outward side.
        let (ex, ey) = (pb.0 - pa.0, pb.1 - pa.1);
        let el = (ex * ex + ey * ey).sqrt().max(1e-9);
        let (nx, ny) = (-ey / el, ex / el);
        let s = if nx * ox + ny * oy >= 0.0 { 1.0 } else { -1.0 };
        (ox, oy) = (s * nx, s * ny);
        let anchor = |dx: f64, dy: f64| -> (HPos, VPos) {
            let hp = if dx > 0.35 {
                HPos::Left
            } else if dx < -0.35 {
                HPos::Right
            } else {
                HPos::Center
            };
            let vp = if dy > 0.35 {
                VPos::Top
            } else if dy < -0.35 {
                VPos::Bottom
            } else {
                VPos::Center
            };
            (hp, vp)
        };
        let (hp, vp) = anchor(ox, oy);
        let ticks = nice_ticks(lo[axis], hi[axis], 5);
        for t in &ticks {
            let mut q = a;
            q[axis] = *t;
            let Some(p) = cam.project(q) else { continue };
            let (x0, y0) = (p.0, p.1);
            area.draw(&PathElement::new(
                vec![px((x0, y0, 0.0)), px((x0 + 7.0 * ox, y0 + 7.0 * oy, 0.0))],
                EDGE.stroke_width(2),
            ))
            .map_err(draw_err)?;
            text(
                area,
                &fmt_num(*t),
                ((x0 + 11.0 * ox) as i32, (y0 + 11.0 * oy) as i32),
                15.0,
                &BLACK,
                hp,
                vp,
                false,
            )?;
        }
        text(
            area,
            &format!("{} (m)", names[axis]),
            ((mid.0 + 40.0 * ox) as i32, (mid.1 + 40.0 * oy) as i32),
            18.0,
            &BLACK,
            HPos::Center,
            VPos::Center,
            false,
        )?;
    }
    Ok(())
}

fn draw_title(area: &Area, w: u32, cam: &Camera, frame: &Frame3d) -> Result<(), Error> {
    let mut title = format!("Uncovered region Q < C* = {}", fmt_num(frame.target));
    if let Some(t) = frame.time {
        title.push_str(&format!(",  t = {}", fmt_seconds(t)));
    }
    let cx = ((w - LEGEND_W) / 2) as i32;
    text(
        area,
        &title,
        (cx, 12),
        26.0,
        &BLACK,
        HPos::Center,
        VPos::Top,
        false,
    )?;
    let ext: Vec<String> = (0..3)
        .map(|a| fmt_num(frame.domain_max[a] - frame.domain_min[a]))
        .collect();
    let sub = format!(
        "domain {} m, voxel {} m; camera az {}°, el {}°, {} m from the centre",
        ext.join(" × "),
        fmt_num(frame.field_voxel),
        fmt_num(cam.az_deg),
        fmt_num(cam.el_deg),
        fmt_num(cam.dist.round())
    );
    text(
        area,
        &sub,
        (cx, 46),
        16.0,
        &RGBColor(60, 60, 60),
        HPos::Center,
        VPos::Top,
        false,
    )
}

fn draw_legend(area: &Area, w: u32, h: u32, frame: &Frame3d) -> Result<(), Error> {
    let x0 = (w - LEGEND_W + 12) as i32;
    let mut y = 90;
    let dark = RGBColor(50, 50, 50);
    text(
        area,
        "agents (colour = mode)",
        (x0, y),
        17.0,
        &BLACK,
        HPos::Left,
        VPos::Top,
        false,
    )?;
    y += 28;
    for m in Mode::ALL {
        let c = mode_color(m);
        area.draw(&Circle::new((x0 + 10, y + 8), 8, c.filled()))
            .map_err(draw_err)?;
        area.draw(&Circle::new((x0 + 10, y + 8), 8, BLACK.stroke_width(1)))
            .map_err(draw_err)?;
        text(
            area,
            m.name(),
            (x0 + 28, y + 8),
            16.0,
            &dark,
            HPos::Left,
            VPos::Center,
            false,
        )?;
        y += 24;
    }
    y += 8;
    let c = rgb(mode_color(Mode::Local));
    for k in 0..6 {
        let col = mix(c, super::gpu::BACKGROUND, 0.75 * (1.0 - k as f64 / 5.0));
        area.draw(&PathElement::new(
            vec![(x0 + 4 * k, y + 8), (x0 + 4 * k + 4, y + 8)],
            col.stroke_width(2),
        ))
        .map_err(draw_err)?;
    }
    text(
        area,
        &format!("trail, last {}", fmt_seconds(frame.trail_seconds)),
        (x0 + 32, y + 8),
        16.0,
        &dark,
        HPos::Left,
        VPos::Center,
        false,
    )?;
    y += 26;
    area.draw(&PathElement::new(
        vec![(x0, y + 14), (x0 + 24, y + 14)],
        GREY.stroke_width(1),
    ))
    .map_err(draw_err)?;
    for k in 0..8 {
        let (a0, a1) = (
            std::f64::consts::PI * k as f64 / 8.0,
            std::f64::consts::PI * (k + 1) as f64 / 8.0,
        );
        let p = |a: f64| {
            (
                x0 + 12 + (12.0 * a.cos()) as i32,
                y + 14 - (12.0 * a.sin()) as i32,
            )
        };
        area.draw(&PathElement::new(vec![p(a0), p(a1)], GREY.stroke_width(1)))
            .map_err(draw_err)?;
    }
    let sector = match frame.agents.first() {
        Some(a) => format!(
            "sensing sector (R {} m, α {}°)",
            fmt_num(a.range),
            fmt_num(a.half_angle.to_degrees())
        ),
        None => "sensing sector".to_string(),
    };
    text(
        area,
        &sector,
        (x0 + 32, y + 8),
        16.0,
        &dark,
        HPos::Left,
        VPos::Center,
        false,
    )?;
    y += 44;

    // The fog's colours: Q from 0 to C* on the slices' scale.
    text(
        area,
        "uncovered, coverage Q",
        (x0, y),
        17.0,
        &BLACK,
        HPos::Left,
        VPos::Top,
        false,
    )?;
    y += 28;
    let (bw, bh) = (26, (h as i32 - y - 150).clamp(80, 260));
    for row in 0..bh {
        let q = frame.target * (1.0 - (row as f64 + 0.5) / bh as f64);
        let c = viridis(q / frame.target * frame.vmax_frac);
        area.draw(&PathElement::new(
            vec![(x0, y + row), (x0 + bw - 1, y + row)],
            RGBColor(c[0], c[1], c[2]).stroke_width(1),
        ))
        .map_err(draw_err)?;
    }
    area.draw(&Rectangle::new(
        [(x0 - 1, y - 1), (x0 + bw, y + bh)],
        BLACK.stroke_width(1),
    ))
    .map_err(draw_err)?;
    for (q, label) in [
        (frame.target, format!("C* = {}", fmt_num(frame.target))),
        (0.5 * frame.target, fmt_num(0.5 * frame.target)),
        (0.0, "0 (never seen)".to_string()),
    ] {
        let yy = y + ((1.0 - q / frame.target) * bh as f64).round() as i32;
        area.draw(&PathElement::new(
            vec![(x0 + bw, yy), (x0 + bw + 5, yy)],
            BLACK.stroke_width(1),
        ))
        .map_err(draw_err)?;
        text(
            area,
            &label,
            (x0 + bw + 8, yy),
            15.0,
            &dark,
            HPos::Left,
            VPos::Center,
            false,
        )?;
    }
    y += bh + 16;
    let lines = [
        format!(
            "{:.1} % of the voxels uncovered",
            100.0 * frame.volume.uncovered_fraction
        ),
        "surfaces: Q = C*; covered: clear".to_string(),
    ];
    for l in lines {
        text(area, &l, (x0, y), 15.0, &dark, HPos::Left, VPos::Top, false)?;
        y += 21;
    }
    if frame.volume.factor > 1 {
        let v = frame.volume.voxel;
        text(
            area,
            &format!(
                "drawn at {} × {} × {} m voxels",
                fmt_num(v[0]),
                fmt_num(v[1]),
                fmt_num(v[2])
            ),
            (x0, y),
            15.0,
            &dark,
            HPos::Left,
            VPos::Top,
            false,
        )?;
        y += 21;
        text(
            area,
            &format!("(÷{}, lowest Q of each block)", frame.volume.factor),
            (x0, y),
            15.0,
            &dark,
            HPos::Left,
            VPos::Top,
            false,
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn twelve_edges_with_the_right_faces() {
        let edges = BoxEdge::all();
        assert_eq!(edges.len(), 12);
        let (lo, hi) = ([0.0; 3], [2.0, 4.0, 6.0]);
        // From +x, +y, +z (az 45°, el 35°): the edge x = hi, y = hi along z
        // touches two front faces, x = lo, y = lo along z none.
        let cam = Camera::orbit(
            [1.0, 2.0, 3.0],
            45.0,
            35.0,
            50.0,
            30.0,
            [0.0, 0.0, 800.0, 600.0],
        )
        .unwrap();
        let find = |axis: usize, ends: [bool; 2]| {
            *edges
                .iter()
                .find(|e| e.axis == axis && e.ends == ends)
                .unwrap()
        };
        let e = find(2, [true, true]);
        assert_eq!(e.points(lo, hi), ([2.0, 4.0, 0.0], [2.0, 4.0, 6.0]));
        assert_eq!(e.front_faces(&cam, lo, hi), 2);
        assert_eq!(find(2, [false, false]).front_faces(&cam, lo, hi), 0);
        assert_eq!(find(2, [true, false]).front_faces(&cam, lo, hi), 1);
        // Every axis has four edges; 3 + 6 + 3 front faces in all (a convex
        // box seen from outside shows three faces, each with four edges).
        let total: usize = edges.iter().map(|e| e.front_faces(&cam, lo, hi)).sum();
        assert_eq!(total, 12);
    }
}
