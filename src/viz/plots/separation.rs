//! `separation.png`: the pairwise distances `d_ij(t)` from `trajectory.csv`
//! with the collision distance `r_i + r_j` of each pair and the closest
//! approach marked.

use super::{legend, pair_sub, render_png, segments, subscript, titled, RunData, HEIGHT, WIDTH};
use crate::error::Error;
use crate::output::reader::AgentParamsSummary;
use crate::viz::draw::{color, draw_err, fmt_num, fmt_seconds, line_mark, time_chart, time_mesh};
use plotters::prelude::*;
use std::path::Path;

/// `separation.png`.
pub fn separation_figure(
    run: &RunData,
    params: &[AgentParamsSummary],
    path: &Path,
) -> Result<(), Error> {
    let (times, pairs, d) = run.trajectory.pairwise_distances();
    let t_end = run.t_end();
    // Closest approach relative to the collision distance.
    let mut worst: Option<(f64, f64, usize)> = None; // (margin, t, pair)
    for (p, &(i, j)) in pairs.iter().enumerate() {
        let lim = params[i].body_radius + params[j].body_radius;
        for (k, dist) in d[p].iter().enumerate() {
            let mg = dist - lim;
            if worst.is_none_or(|w| mg < w.0) {
                worst = Some((mg, times[k], p));
            }
        }
    }
    let sub = match worst {
        Some((mg, t, p)) => format!(
            "{} · closest approach: d{} − (r{} + r{}) = {} m at t = {}",
            run.name,
            pair_sub(pairs[p].0, pairs[p].1),
            subscript(pairs[p].0 + 1),
            subscript(pairs[p].1 + 1),
            fmt_num(mg),
            fmt_seconds(t)
        ),
        None => format!("{} · fewer than two agents: no pairs", run.name),
    };
    let d_max = d
        .iter()
        .flat_map(|v| v.iter().cloned())
        .fold(0.0_f64, f64::max);
    let lim_max = pairs
        .iter()
        .map(|&(i, j)| params[i].body_radius + params[j].body_radius)
        .fold(0.0_f64, f64::max);
    let y_hi = (d_max.max(lim_max) * 1.08).max(1.0);
    render_png(path, WIDTH, HEIGHT, |root| {
        let area = titled(root, "Pairwise distances between agents", Some(&sub))?;
        let mut chart = time_chart(&area, t_end, 0.0..y_hi, Some(40), None)?;
        time_mesh(&mut chart, 20.0)
            .y_desc("distance d_ij (m)")
            .y_label_formatter(&|v| fmt_num(*v))
            .draw()
            .map_err(draw_err)?;
        if pairs.len() <= MAX_LABELLED_PAIRS {
            for (p, &(i, j)) in pairs.iter().enumerate() {
                let c = color(p);
                chart
                    .draw_series(segments(
                        times.iter().zip(&d[p]).map(|(t, v)| (*t, *v)),
                        c.stroke_width(2),
                    ))
                    .map_err(draw_err)?
                    .label(format!(
                        "d{} (agents {} and {})",
                        pair_sub(i, j),
                        i + 1,
                        j + 1
                    ))
                    .legend(line_mark(24, c.stroke_width(3)));
            }
        } else {
            // Many pairs: all of them faint, the closest pair at each time bold.
            for (p, dp) in d.iter().enumerate() {
                let c = color(p).mix(0.35);
                let s = chart
                    .draw_series(LineSeries::new(
                        times.iter().zip(dp).map(|(t, v)| (*t, *v)),
                        c.stroke_width(1),
                    ))
                    .map_err(draw_err)?;
                if p == 0 {
                    s.label(format!("d_ij, all {} pairs", pairs.len()))
                        .legend(line_mark(24, c.stroke_width(2)));
                }
            }
            let closest = RGBColor(20, 20, 120);
            chart
                .draw_series(segments(
                    times
                        .iter()
                        .enumerate()
                        .map(|(k, t)| (*t, d.iter().map(|dp| dp[k]).fold(f64::INFINITY, f64::min))),
                    closest.stroke_width(3),
                ))
                .map_err(draw_err)?
                .label("min over pairs of d_ij")
                .legend(line_mark(24, closest.stroke_width(3)));
        }
        // One dashed line per distinct r_i + r_j.
        let mut limits: Vec<(f64, Vec<(usize, usize)>)> = Vec::new();
        for &(i, j) in &pairs {
            let lim = params[i].body_radius + params[j].body_radius;
            match limits.iter_mut().find(|(l, _)| (l - lim).abs() < 1e-9) {
                Some((_, v)) => v.push((i, j)),
                None => limits.push((lim, vec![(i, j)])),
            }
        }
        let single = limits.len() == 1;
        for (lim, who) in &limits {
            let label = if single {
                format!("r_i + r_j = {} m (collision)", fmt_num(*lim))
            } else {
                let names: Vec<String> = who
                    .iter()
                    .map(|(i, j)| format!("{}{}", i + 1, j + 1))
                    .collect();
                format!(
                    "r_i + r_j = {} m (pairs {})",
                    fmt_num(*lim),
                    names.join(", ")
                )
            };
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(0.0, *lim), (t_end, *lim)],
                    10,
                    6,
                    BLACK.stroke_width(2),
                ))
                .map_err(draw_err)?
                .label(label)
                .legend(line_mark(24, BLACK.stroke_width(2)));
        }
        if let Some((mg, t, p)) = worst {
            let (i, j) = pairs[p];
            let y = mg + params[i].body_radius + params[j].body_radius;
            chart
                .draw_series(std::iter::once(Circle::new((t, y), 6, RED.stroke_width(2))))
                .map_err(draw_err)?
                .label("closest approach")
                .legend(|(x, y)| Circle::new((x + 12, y), 6, RED.stroke_width(2)));
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)
    })
}

/// Above this many pairs `separation.png` draws them faint, unlabelled, with
/// the per-time minimum in bold.
pub const MAX_LABELLED_PAIRS: usize = 6;
