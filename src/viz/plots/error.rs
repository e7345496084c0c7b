//! `error.png`: `E/E0` against time on a log scale, with the reduction levels
//! of [`MILESTONE_LEVELS`] and the times each was reached (Fig. 3).

use super::{legend, pow10_label, render_png, segments, titled, RunData, HEIGHT, WIDTH};
use crate::error::Error;
use crate::sim::state::MILESTONE_LEVELS;
use crate::viz::draw::{
    draw_err, fmt_seconds, legend_entry, line_mark, text, time_chart, time_mesh, PALETTE,
};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use std::path::Path;

/// The milestones' names in the legend, in the order of [`MILESTONE_LEVELS`].
const MILESTONE_NAMES: [&str; 4] = ["t₉₀", "t₉₉", "t₉₉.₉", "t_full"];
/// The colour of each milestone's mark.
const MILESTONE_COLORS: [RGBColor; 4] = [PALETTE[3], PALETTE[1], PALETTE[4], PALETTE[2]];

/// Lower end of a log axis of `E/E0` showing `values` (and the milestone
/// levels reached): a third of the smallest positive value or of 10⁻³,
/// whichever is lower, but not below 10⁻¹².
pub fn log_floor(values: impl Iterator<Item = f64>) -> f64 {
    let min_pos = values.filter(|v| *v > 0.0).fold(1.0_f64, f64::min);
    (min_pos.min(1e-3) / 3.0).max(1e-12)
}

/// `error.png`.
pub fn error_figure(run: &RunData, path: &Path) -> Result<(), Error> {
    let m = &run.metrics;
    let t_end = run.t_end();
    let mut y_lo = log_floor(m.error_norm.iter().cloned());
    if run.summary.t_full.is_some() {
        y_lo = y_lo.min(MILESTONE_LEVELS[3] / 3.0);
    }
    let y_hi = m.error_norm.iter().cloned().fold(1.0_f64, f64::max) * 1.6;
    let sub = format!(
        "{} · final E/E₀ = {}",
        run.name,
        fmt_error(Some(run.summary.error_norm_final))
    );
    render_png(path, WIDTH, HEIGHT, |root| {
        let area = titled(root, "Normalized coverage error E(t)/E(0)", Some(&sub))?;
        let mut chart = time_chart(&area, t_end, (y_lo..y_hi).log_scale(), Some(40), None)?;
        time_mesh(&mut chart, 20.0)
            .y_desc("E / E₀ (log scale)")
            .y_label_formatter(&|v| pow10_label(*v))
            .draw()
            .map_err(draw_err)?;
        // Reduction levels.
        for (k, level) in MILESTONE_LEVELS.iter().enumerate() {
            if *level < y_lo {
                continue;
            }
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(0.0, *level), (t_end, *level)],
                    6,
                    6,
                    RGBColor(120, 120, 120).stroke_width(1),
                ))
                .map_err(draw_err)?;
            let (px, py) = chart.backend_coord(&(0.0, *level));
            let label = ["90 %", "99 %", "99.9 %", "full (10⁻¹⁰)"][k];
            text(
                root,
                label,
                (px + 8, py - 3),
                15.0,
                &RGBColor(90, 90, 90),
                HPos::Left,
                VPos::Bottom,
                false,
            )?;
        }
        chart
            .draw_series(segments(
                m.t.iter()
                    .zip(&m.error_norm)
                    .map(|(t, e)| (*t, e.max(y_lo))),
                PALETTE_MAIN.stroke_width(3),
            ))
            .map_err(draw_err)?
            .label("E / E₀")
            .legend(line_mark(24, PALETTE_MAIN.stroke_width(3)));
        for (k, t) in run.summary.milestones().iter().enumerate() {
            let Some(t) = *t else { continue };
            let c = MILESTONE_COLORS[k];
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(t, y_lo), (t, y_hi)],
                    10,
                    5,
                    c.stroke_width(2),
                ))
                .map_err(draw_err)?
                .label(format!("{} = {}", MILESTONE_NAMES[k], fmt_seconds(t)))
                .legend(line_mark(24, c.stroke_width(2)));
            if MILESTONE_LEVELS[k] >= y_lo {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (t, MILESTONE_LEVELS[k]),
                        5,
                        c.filled(),
                    )))
                    .map_err(draw_err)?;
            }
        }
        let unreached: Vec<&str> = run
            .summary
            .milestones()
            .iter()
            .enumerate()
            .filter(|(_, t)| t.is_none())
            .map(|(k, _)| MILESTONE_NAMES[k])
            .collect();
        if !unreached.is_empty() {
            legend_entry(
                &mut chart,
                format!("not reached: {}", unreached.join(", ")),
                |(x, y)| Cross::new((x + 12, y), 5, RGBColor(150, 150, 150).stroke_width(2)),
            )?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    })
}

/// `E/E0` for a caption: `3.142e-4`, `0`, or `—`.
pub fn fmt_error(e: Option<f64>) -> String {
    match e {
        None => "—".into(),
        Some(x) if x != 0.0 => format!("{x:.3e}"),
        Some(_) => "0".into(),
    }
}

/// The colour of the `E/E0` curve: the first of the palette.
const PALETTE_MAIN: RGBColor = PALETTE[0];
