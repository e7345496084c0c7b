//! Comparing several runs (`covsim compare RUN_DIR...`): the paper's
//! three-trial comparison.
//!
//! [`compare_figure`] overlays the runs' `E/E0` curves (left, log scale) and
//! their agents' cumulative efforts (right; colour = run, line style = agent)
//! in one picture; [`markdown_table`] lists `t_90`, `t_99`, `t_999`, `t_full`,
//! each agent's effort as a percentage of that run's largest, and the wall time.

use crate::error::Error;
use crate::viz::draw::{
    color, draw_err, fmt_num, fmt_seconds, legend_entry, line_mark, series_legend, time_chart,
    time_mesh,
};
use crate::viz::plots::{log_floor, pow10_label, render_png, segments, titled, RunData};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Width of the comparison figure, px.
pub const WIDTH: u32 = 1600;
/// Height of the comparison figure, px.
pub const HEIGHT: u32 = 800;

/// Load several run directories, giving each a distinct display name.
pub fn load_runs(dirs: &[PathBuf]) -> Result<Vec<RunData>, Error> {
    if dirs.is_empty() {
        return Err(Error::Argument {
            arg: "RUN_DIR".into(),
            msg: "give at least one run directory".into(),
        });
    }
    let mut runs = dirs
        .iter()
        .map(|d| RunData::load(d))
        .collect::<Result<Vec<_>, _>>()?;
    let names: Vec<String> = runs.iter().map(|r| r.name.clone()).collect();
    for (i, r) in runs.iter_mut().enumerate() {
        if names.iter().filter(|n| **n == names[i]).count() > 1 {
            r.name = r.dir.display().to_string();
        }
    }
    Ok(runs)
}

/// `—` for a missing time, else the seconds grouped by thousands.
pub fn fmt_opt_seconds(t: Option<f64>) -> String {
    match t {
        Some(t) => fmt_seconds(t).trim_end_matches(" s").to_string(),
        None => "—".into(),
    }
}

/// Each agent's effort as a whole percentage of the run's largest, `a / b / c`.
pub fn effort_percentages(run: &RunData) -> String {
    run.summary
        .effort_fractions()
        .iter()
        .map(|f| format!("{:.0}", 100.0 * f))
        .collect::<Vec<_>>()
        .join(" / ")
}

/// Wall seconds: two decimals below 10 s, else whole seconds.
pub fn fmt_wall(s: f64) -> String {
    if s < 10.0 {
        format!("{s:.2}")
    } else {
        format!("{s:.0}")
    }
}

/// The markdown comparison table.
pub fn markdown_table(runs: &[RunData]) -> String {
    let mut s = String::new();
    s.push_str("| run | t_90 (s) | t_99 (s) | t_999 (s) | t_full (s) | effort per agent (% of peak) | wall (s) |\n");
    s.push_str("|---|---:|---:|---:|---:|---|---:|\n");
    for r in runs {
        let m = r.summary.milestones();
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} |\n",
            r.name,
            fmt_opt_seconds(m[0]),
            fmt_opt_seconds(m[1]),
            fmt_opt_seconds(m[2]),
            fmt_opt_seconds(m[3]),
            effort_percentages(r),
            fmt_wall(r.summary.wall_seconds)
        ));
    }
    s
}

/// Read `dirs`, write the overlay figure to `out`, return the markdown table.
pub fn compare_runs(dirs: &[PathBuf], out: &Path) -> Result<String, Error> {
    let runs = load_runs(dirs)?;
    compare_figure(&runs, out)?;
    Ok(markdown_table(&runs))
}

fn agent_style_legend(k: usize) -> &'static str {
    ["solid", "dashed", "dotted", "thin"][k % 4]
}

/// Draw one effort curve in the line style of agent `k`.
fn effort_series<'a>(
    chart: &mut ChartContext<
        'a,
        BitMapBackend<'a>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    pts: Vec<(f64, f64)>,
    c: RGBColor,
    k: usize,
) -> Result<(), Error> {
    match k % 4 {
        0 => chart
            .draw_series(segments(pts, c.stroke_width(3)))
            .map(|_| ()),
        1 => chart
            .draw_series(DashedLineSeries::new(pts, 12, 6, c.stroke_width(3)))
            .map(|_| ()),
        2 => chart
            .draw_series(DashedLineSeries::new(pts, 3, 5, c.stroke_width(3)))
            .map(|_| ()),
        _ => chart
            .draw_series(LineSeries::new(pts, c.stroke_width(1)))
            .map(|_| ()),
    }
    .map_err(draw_err)
}

/// Pixel segments `(from, to)` along a 30 px legend line for agent `k`'s
/// style, and the stroke width.
fn legend_segments(k: usize) -> ([(i32, i32); 4], u32) {
    match k % 4 {
        0 => ([(0, 8), (8, 16), (16, 24), (24, 30)], 3),
        1 => ([(0, 12), (18, 30), (18, 30), (18, 30)], 3),
        2 => ([(0, 3), (9, 12), (18, 21), (27, 30)], 3),
        _ => ([(0, 8), (8, 16), (16, 24), (24, 30)], 1),
    }
}

/// The overlay figure of several runs.
pub fn compare_figure(runs: &[RunData], path: &Path) -> Result<(), Error> {
    let t_end = runs.iter().map(|r| r.t_end()).fold(1.0_f64, f64::max);
    let y_lo = log_floor(
        runs.iter()
            .flat_map(|r| r.metrics.error_norm.iter().cloned()),
    );
    let e_max = runs
        .iter()
        .flat_map(|r| r.metrics.effort.iter().filter_map(|e| e.last().copied()))
        .fold(0.0_f64, f64::max)
        .max(1e-9)
        * 1.08;
    let n_agents = runs.iter().map(|r| r.metrics.n_agents()).max().unwrap_or(0);
    let names: Vec<String> = runs.iter().map(|r| r.name.clone()).collect();
    let sub = format!("{} runs: {}", runs.len(), names.join(", "));
    render_png(path, WIDTH, HEIGHT, |root| {
        let area = titled(
            root,
            "Comparison of runs: coverage error and actuation effort",
            Some(&sub),
        )?;
        let (l, r) = area.split_horizontally(WIDTH / 2);
        // Left: error curves.
        let mut chart = time_chart(&l, t_end, (y_lo..1.6).log_scale(), None, Some("E(t)/E(0)"))?;
        time_mesh(&mut chart, 19.0)
            .y_desc("E / E₀ (log scale)")
            .y_label_formatter(&|v| pow10_label(*v))
            .draw()
            .map_err(draw_err)?;
        for level in crate::sim::state::MILESTONE_LEVELS[..3].iter().copied() {
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(0.0, level), (t_end, level)],
                    6,
                    6,
                    RGBColor(130, 130, 130).stroke_width(1),
                ))
                .map_err(draw_err)?;
        }
        for (i, run) in runs.iter().enumerate() {
            let c = color(i);
            let m = &run.metrics;
            let t90 = run
                .summary
                .t_90
                .map(fmt_seconds)
                .unwrap_or_else(|| "—".into());
            chart
                .draw_series(segments(
                    m.t.iter()
                        .zip(&m.error_norm)
                        .map(|(t, e)| (*t, e.max(y_lo))),
                    c.stroke_width(3),
                ))
                .map_err(draw_err)?
                .label(format!("{} (t₉₀ = {t90})", run.name))
                .legend(line_mark(30, c.stroke_width(3)));
        }
        series_legend(&mut chart, SeriesLabelPosition::UpperRight, 16.0, None)?;

        // Right: effort curves.
        let mut chart = time_chart(
            &r,
            t_end,
            0.0..e_max,
            None,
            Some("cumulative effort ∫(|u|+|v|+|w|+|r|+|s|) dt"),
        )?;
        time_mesh(&mut chart, 19.0)
            .y_desc("effort (m + rad)")
            .y_label_formatter(&|v| fmt_num(*v))
            .draw()
            .map_err(draw_err)?;
        for (i, run) in runs.iter().enumerate() {
            let c = color(i);
            let m = &run.metrics;
            for (k, e) in m.effort.iter().enumerate() {
                let pts: Vec<(f64, f64)> = m.t.iter().zip(e).map(|(t, v)| (*t, *v)).collect();
                effort_series(&mut chart, pts, c, k)?;
            }
            legend_entry(
                &mut chart,
                format!("{} ({} % of peak)", run.name, effort_percentages(run)),
                line_mark(30, c.stroke_width(3)),
            )?;
        }
        for k in 0..n_agents.min(4) {
            let g = RGBColor(40, 40, 40);
            let label = if n_agents > 4 && k == 3 {
                format!("agents 4+ ({})", agent_style_legend(k))
            } else {
                format!("agent {} ({})", k + 1, agent_style_legend(k))
            };
            legend_entry(&mut chart, label, move |(x, y)| {
                let (seg, w) = legend_segments(k);
                let st = g.stroke_width(w);
                let line = |i: usize| PathElement::new(vec![(seg[i].0, 0), (seg[i].1, 0)], st);
                EmptyElement::at((x, y)) + line(0) + line(1) + line(2) + line(3)
            })?;
        }
        series_legend(&mut chart, SeriesLabelPosition::UpperLeft, 16.0, None)
    })
}
