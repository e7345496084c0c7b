//! `trajectories.png`: the flight paths in a top view (x–y) and two side
//! views (x–z, y–z) at equal scale inside the domain box, with start and end
//! markers (Fig. 7).

use super::{render_png, segments, RunData, HEIGHT, WIDTH};
use crate::error::Error;
use crate::output::reader::GridSummary;
use crate::viz::draw::{color, draw_err, fmt_num, fmt_seconds, font, text};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use std::path::Path;

/// World ranges `(u, v)` around the box `[u0,u1]×[v0,v1]` (padded 4 %) that
/// fill a `pw × ph` pixel plot at equal metres per pixel.
pub fn equal_aspect(u: (f64, f64), v: (f64, f64), pw: f64, ph: f64) -> ((f64, f64), (f64, f64)) {
    let pad = 0.04 * (u.1 - u.0).max(v.1 - v.0);
    let (u0, u1) = (u.0 - pad, u.1 + pad);
    let (v0, v1) = (v.0 - pad, v.1 + pad);
    let scale = (pw / (u1 - u0)).min(ph / (v1 - v0));
    let du = pw / scale;
    let dv = ph / scale;
    let cu = 0.5 * (u0 + u1);
    let cv = 0.5 * (v0 + v1);
    (
        (cu - du / 2.0, cu + du / 2.0),
        (cv - dv / 2.0, cv + dv / 2.0),
    )
}

/// One projection of the flight paths onto world axes `(ua, va)`, with the
/// domain box and start/end markers, at equal scale, captioned.
fn projection_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    run: &RunData,
    grid: &GridSummary,
    (ua, va): (usize, usize),
    caption: &str,
) -> Result<(), Error> {
    const NAMES: [&str; 3] = ["x", "y", "z"];
    let (w, h) = area.dim_in_pixel();
    let (margin, xl, yl, cap) = (12u32, 50u32, 70u32, 34u32);
    let pw = w.saturating_sub(2 * margin + yl) as f64;
    let ph = h.saturating_sub(2 * margin + xl + cap) as f64;
    let lo = grid.min;
    let hi = grid.max();
    let (ur, vr) = equal_aspect((lo[ua], hi[ua]), (lo[va], hi[va]), pw, ph);
    text(
        area,
        caption,
        ((w / 2) as i32, 8),
        20.0,
        &BLACK,
        HPos::Center,
        VPos::Top,
        false,
    )?;
    let inner = area.margin(cap, 0, 0, 0);
    let mut chart = ChartBuilder::on(&inner)
        .margin(margin)
        .x_label_area_size(xl)
        .y_label_area_size(yl)
        .build_cartesian_2d(ur.0..ur.1, vr.0..vr.1)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .label_style(font(15.0, &BLACK))
        .axis_desc_style(font(18.0, &BLACK))
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(RGBColor(245, 245, 245))
        .x_desc(format!("{} (m)", NAMES[ua]))
        .y_desc(format!("{} (m)", NAMES[va]))
        .x_label_formatter(&|v| fmt_num(*v))
        .y_label_formatter(&|v| fmt_num(*v))
        .draw()
        .map_err(draw_err)?;
    let boxc = RGBColor(60, 60, 60);
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![
                (lo[ua], lo[va]),
                (hi[ua], lo[va]),
                (hi[ua], hi[va]),
                (lo[ua], hi[va]),
                (lo[ua], lo[va]),
            ],
            boxc.stroke_width(2),
        )))
        .map_err(draw_err)?;
    for (i, tr) in run.trajectory.tracks.iter().enumerate() {
        let c = color(i);
        chart
            .draw_series(segments(
                tr.pos.iter().map(|p| (p[ua], p[va])),
                c.stroke_width(if tr.pos.len() > 5000 { 1 } else { 2 }),
            ))
            .map_err(draw_err)?;
        if let (Some(a), Some(b)) = (tr.pos.first(), tr.pos.last()) {
            chart
                .draw_series([
                    Circle::new((a[ua], a[va]), 8, WHITE.filled()),
                    Circle::new((a[ua], a[va]), 8, c.stroke_width(3)),
                ])
                .map_err(draw_err)?;
            chart
                .draw_series([
                    TriangleMarker::new((b[ua], b[va]), 12, BLACK.filled()),
                    TriangleMarker::new((b[ua], b[va]), 8, c.filled()),
                ])
                .map_err(draw_err)?;
        }
    }
    Ok(())
}

/// One entry of a horizontal legend row.
enum LegendMark {
    Line(RGBColor),
    Start,
    End,
    Box,
}

/// Draw a centred horizontal legend row at height `y` of `area`.
fn legend_row(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    y: i32,
    items: &[(String, LegendMark)],
) -> Result<(), Error> {
    let style = font(17.0, &BLACK);
    let (w, _) = area.dim_in_pixel();
    let mark_w = 34;
    let gap = 26;
    let widths: Vec<i32> = items
        .iter()
        .map(|(t, _)| {
            area.estimate_text_size(t, &style)
                .map(|(w, _)| w as i32)
                .unwrap_or(8 * t.len() as i32)
        })
        .collect();
    let total: i32 = widths.iter().map(|w| w + mark_w + gap).sum::<i32>() - gap;
    let mut x = (w as i32 - total) / 2;
    let g = RGBColor(60, 60, 60);
    for ((label, mark), tw) in items.iter().zip(&widths) {
        match mark {
            LegendMark::Line(c) => area
                .draw(&PathElement::new(
                    vec![(x, y), (x + 26, y)],
                    c.stroke_width(4),
                ))
                .map_err(draw_err)?,
            LegendMark::Start => area
                .draw(&Circle::new((x + 13, y), 7, g.stroke_width(3)))
                .map_err(draw_err)?,
            LegendMark::End => area
                .draw(&TriangleMarker::new((x + 13, y), 9, g.filled()))
                .map_err(draw_err)?,
            LegendMark::Box => area
                .draw(&Rectangle::new(
                    [(x, y - 8), (x + 26, y + 8)],
                    g.stroke_width(2),
                ))
                .map_err(draw_err)?,
        }
        text(
            area,
            label,
            (x + mark_w, y),
            17.0,
            &BLACK,
            HPos::Left,
            VPos::Center,
            false,
        )?;
        x += tw + mark_w + gap;
    }
    Ok(())
}

/// `trajectories.png`: top view (x–y) on the left, side views (x–z, y–z) on
/// the right, all at equal scale within each panel.
pub fn trajectories_figure(run: &RunData, grid: &GridSummary, path: &Path) -> Result<(), Error> {
    let t_end = run.t_end();
    render_png(path, WIDTH, HEIGHT, |root| {
        let w = root.dim_in_pixel().0 as i32;
        let title = format!(
            "Flight paths: {}, {} agents, {}",
            run.name,
            run.trajectory.tracks.len(),
            fmt_seconds(t_end)
        );
        text(
            root,
            &title,
            (w / 2, 12),
            26.0,
            &BLACK,
            HPos::Center,
            VPos::Top,
            false,
        )?;
        let mut items: Vec<(String, LegendMark)> = vec![("domain D".into(), LegendMark::Box)];
        for i in 0..run.trajectory.tracks.len() {
            items.push((format!("agent {}", i + 1), LegendMark::Line(color(i))));
        }
        items.push(("start".into(), LegendMark::Start));
        items.push(("end".into(), LegendMark::End));
        legend_row(root, 60, &items)?;
        let area = root.margin(78, 0, 0, 0);
        let (aw, ah) = area.dim_in_pixel();
        let ext = grid.max();
        let (dx, dy) = (ext[0] - grid.min[0], ext[1] - grid.min[1]);
        // Left panel width from the top view's aspect, within [45 %, 62 %].
        let left_w = ((ah as f64 - 130.0) * dx / dy + 130.0)
            .clamp(0.45 * aw as f64, 0.62 * aw as f64) as u32;
        let (left, right) = area.split_horizontally(left_w);
        let (rt, rb) = right.split_vertically(ah / 2);
        projection_panel(&left, run, grid, (0, 1), "top view (x–y)")?;
        projection_panel(&rt, run, grid, (0, 2), "side view (x–z)")?;
        projection_panel(&rb, run, grid, (1, 2), "side view (y–z)")?;
        Ok(())
    })
}
