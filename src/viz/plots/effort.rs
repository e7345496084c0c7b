//! `effort.png`: each agent's cumulative effort over time as a percentage of
//! the largest final effort (Fig. 4–5).

use super::{legend, render_png, segments, titled, RunData, HEIGHT, WIDTH};
use crate::error::Error;
use crate::viz::draw::{color, draw_err, fmt_num, line_mark, time_chart, time_mesh};
use plotters::prelude::*;
use std::path::Path;

/// `effort.png`.
pub fn effort_figure(run: &RunData, path: &Path) -> Result<(), Error> {
    let m = &run.metrics;
    let finals: Vec<f64> = run.summary.agents.iter().map(|a| a.effort).collect();
    let from_metrics = m.effort.iter().map(|e| e.last().copied().unwrap_or(0.0));
    let peak = finals
        .iter()
        .cloned()
        .chain(from_metrics)
        .fold(0.0_f64, f64::max);
    let fr = run.summary.effort_fractions();
    let t_end = run.t_end();
    let sub = format!(
        "{} · effort ∫(|u|+|v|+|w|+|r|+|s|) dt of each agent, as % of the largest final effort ({})",
        run.name,
        fmt_num(peak)
    );
    render_png(path, WIDTH, HEIGHT, |root| {
        let area = titled(
            root,
            "Actuation effort per agent, normalized to the peak",
            Some(&sub),
        )?;
        let mut chart = time_chart(&area, t_end, 0.0..105.0, Some(40), None)?;
        time_mesh(&mut chart, 20.0)
            .y_desc("cumulative effort (% of peak)")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .draw()
            .map_err(draw_err)?;
        for (i, e) in m.effort.iter().enumerate() {
            let c = color(i);
            let scale = if peak > 0.0 { 100.0 / peak } else { 0.0 };
            chart
                .draw_series(segments(
                    m.t.iter().zip(e).map(|(t, v)| (*t, v * scale)),
                    c.stroke_width(3),
                ))
                .map_err(draw_err)?
                .label(format!(
                    "agent {}: {:.0} % (effort {})",
                    i + 1,
                    100.0 * fr.get(i).copied().unwrap_or(0.0),
                    fmt_num(finals.get(i).copied().unwrap_or(0.0))
                ))
                .legend(line_mark(24, c.stroke_width(3)));
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)
    })
}
