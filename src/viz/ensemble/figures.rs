//! The figures of a sweep directory (`covsim plot DIR`), into `DIR/plots/`:
//! - `times.png`: box-and-strip plots of `t_90` (left) and `t_999` (right)
//!   per configuration: the box spans the quartiles with the median across
//!   it, whiskers reach the furthest member within 1.5 × IQR, every member
//!   is a dot (replicate 0, the unperturbed start, a black triangle) and
//!   members that never reached the level are counted under the box;
//! - `effort.png`: each agent's effort per configuration, the same way,
//!   agents side by side in their colours;
//! - `error.png`: `E/E0` against time, the median of each configuration's
//!   members with their 10–90 % band ([`super::quantile_band`]).
//!
//! [`times_figure`] takes optional reference values per configuration (the
//! paper's, in `covsim report --sweep`), drawn as red bars.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::{quantile_band, time_grid, EnsembleData, ErrorRecord};
use crate::error::Error;
use crate::sweep::collect::MemberRow;
use crate::sweep::stats::quantile_sorted;
use crate::viz::draw::{
    color, draw_err, fmt_num, font, legend_entry, line_mark, series_legend, text, time_chart,
    time_mesh,
};
use crate::viz::plots::{pow10_label, render_png, titled, HEIGHT, WIDTH};

/// The figures [`plot_sweep`] writes, in order.
pub const SWEEP_FIGURES: [&str; 3] = ["times", "effort", "error"];

/// Points of the time grid of `error.png`.
const GRID_POINTS: usize = 1500;

/// A reference value drawn beside a configuration's box (the paper's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    /// `t_90`, s.
    pub t_90: Option<f64>,
    /// `t_999`, s.
    pub t_999: Option<f64>,
}

/// Write the figures of `data` into `out`; returns the files.
pub fn plot_sweep(
    data: &EnsembleData,
    out: &Path,
    refs: &[Option<Reference>],
    ref_label: &str,
) -> Result<Vec<PathBuf>, Error> {
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let mut files = Vec::new();
    for name in SWEEP_FIGURES {
        let path = out.join(format!("{name}.png"));
        match name {
            "times" => times_figure(data, &path, refs, ref_label)?,
            "effort" => effort_figure(data, &path)?,
            _ => error_band_figure(data, &path)?,
        }
        files.push(path);
    }
    Ok(files)
}

/// The label of configuration `c` under its box: its name, or its values.
pub fn config_label(data: &EnsembleData, c: usize) -> String {
    let plan = data.plan();
    if let Some(n) = plan.names.get(c) {
        return n.clone();
    }
    let v = plan
        .configs
        .get(c)
        .map(|v| v.join(", "))
        .unwrap_or_default();
    if v.is_empty() || v.chars().count() > 22 {
        format!("config {c}")
    } else {
        v
    }
}

/// Quartiles and Tukey whiskers of sorted values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxStats {
    /// Lower whisker: the smallest value ≥ Q1 − 1.5 IQR.
    pub lo: f64,
    /// First quartile.
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// Third quartile.
    pub q3: f64,
    /// Upper whisker: the largest value ≤ Q3 + 1.5 IQR.
    pub hi: f64,
}

/// [`BoxStats`] of `values` (any order); `None` for none.
pub fn box_stats(values: &[f64]) -> Option<BoxStats> {
    let mut s = values.to_vec();
    s.sort_by(f64::total_cmp);
    let q1 = quantile_sorted(&s, 0.25)?;
    let q3 = quantile_sorted(&s, 0.75)?;
    let iqr = q3 - q1;
    let lo = s.iter().copied().find(|&v| v >= q1 - 1.5 * iqr)?;
    let hi = s.iter().rev().copied().find(|&v| v <= q3 + 1.5 * iqr)?;
    Some(BoxStats {
        lo,
        q1,
        median: quantile_sorted(&s, 0.5)?,
        q3,
        hi,
    })
}

/// A member's offset within its strip, in [−0.5, 0.5): the fractional part
/// of `replicate · φ` (the golden ratio), so dots spread evenly and the
/// figure is the same every time.
pub fn jitter(replicate: usize) -> f64 {
    const PHI: f64 = 0.618_033_988_749_894_9;
    (replicate as f64 * PHI).fract() - 0.5
}

type Chart<'a> = ChartContext<
    'a,
    BitMapBackend<'a>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A chart with categories `0..n` on x (labels drawn by [`category_labels`]).
fn category_chart<'a>(
    area: &DrawingArea<BitMapBackend<'a>, Shift>,
    n: usize,
    y: std::ops::Range<f64>,
    caption: &str,
    y_desc: &str,
) -> Result<Chart<'a>, Error> {
    let mut chart = ChartBuilder::on(area)
        .margin(20)
        .margin_bottom(10)
        .x_label_area_size(70)
        .y_label_area_size(85)
        .caption(caption, font(20.0, &BLACK))
        .build_cartesian_2d(-0.5..n as f64 - 0.5, y)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .label_style(font(16.0, &BLACK))
        .axis_desc_style(font(18.0, &BLACK))
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(240, 240, 240))
        .y_desc(y_desc)
        .y_label_formatter(&|v| fmt_num(*v))
        .draw()
        .map_err(draw_err)?;
    Ok(chart)
}

/// Each category's label (and a note line under it) below the x axis.
fn category_labels(
    root: &DrawingArea<BitMapBackend<'_>, Shift>,
    chart: &Chart<'_>,
    y_lo: f64,
    labels: &[(String, String)],
) -> Result<(), Error> {
    for (c, (label, note)) in labels.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(c as f64, y_lo));
        text(
            root,
            label,
            (px, py + 10),
            17.0,
            &BLACK,
            HPos::Center,
            VPos::Top,
            false,
        )?;
        text(
            root,
            note,
            (px, py + 32),
            14.0,
            &RGBColor(90, 90, 90),
            HPos::Center,
            VPos::Top,
            false,
        )?;
    }
    Ok(())
}

/// A box, whiskers, median and dots of `values` at `x` (half-width `w`).
fn draw_box(
    chart: &mut Chart<'_>,
    x: f64,
    w: f64,
    values: &[(usize, f64)],
    c: RGBColor,
) -> Result<(), Error> {
    let v: Vec<f64> = values.iter().map(|p| p.1).collect();
    let Some(b) = box_stats(&v) else {
        return Ok(());
    };
    let edge = c.stroke_width(2);
    chart
        .draw_series([
            Rectangle::new([(x - w, b.q1), (x + w, b.q3)], c.mix(0.18).filled()),
            Rectangle::new([(x - w, b.q1), (x + w, b.q3)], edge),
        ])
        .map_err(draw_err)?;
    chart
        .draw_series([
            PathElement::new(
                vec![(x - w, b.median), (x + w, b.median)],
                c.stroke_width(4),
            ),
            PathElement::new(vec![(x, b.q3), (x, b.hi)], edge),
            PathElement::new(vec![(x, b.q1), (x, b.lo)], edge),
            PathElement::new(vec![(x - w / 2.0, b.hi), (x + w / 2.0, b.hi)], edge),
            PathElement::new(vec![(x - w / 2.0, b.lo), (x + w / 2.0, b.lo)], edge),
        ])
        .map_err(draw_err)?;
    let dots = values
        .iter()
        .filter(|(r, _)| *r != 0)
        .map(|&(r, y)| Circle::new((x + 1.3 * w * jitter(r), y), 4, c.mix(0.75).filled()));
    chart.draw_series(dots).map_err(draw_err)?;
    let first = values
        .iter()
        .filter(|(r, _)| *r == 0)
        .map(|&(_, y)| TriangleMarker::new((x, y), 8, BLACK.filled()));
    chart.draw_series(first).map_err(draw_err)?;
    Ok(())
}

/// The y range of `values`, padded by 8 % (and never empty).
fn padded(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
        (l.min(v), h.max(v))
    });
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = ((hi - lo) * 0.08).max(hi.abs() * 0.01).max(1e-9);
    (lo - pad)..(hi + pad)
}

fn missing_note(n: usize, missing: usize) -> String {
    if missing == 0 {
        format!("n = {n}")
    } else {
        format!("n = {n} · {missing} not reached")
    }
}

/// `times.png`.
pub fn times_figure(
    data: &EnsembleData,
    path: &Path,
    refs: &[Option<Reference>],
    ref_label: &str,
) -> Result<(), Error> {
    let n = data.configs();
    let plan = data.plan();
    let sub = format!(
        "{} · {} configurations × {} replicates · each dot a member, ▲ replicate 0 (start as written){}",
        crate::viz::plots::run_name(&data.dir),
        n,
        plan.replicates,
        if refs.iter().any(Option::is_some) {
            format!(", red bar: {ref_label}")
        } else {
            String::new()
        }
    );
    type Get = fn(&MemberRow) -> Option<f64>;
    type Pick = fn(&Reference) -> Option<f64>;
    let panels: [(&str, Get, Pick); 2] = [
        ("t₉₀: 90 % error reduction", |r| r.summary.t_90, |p| p.t_90),
        (
            "t₉₉.₉: 99.9 % error reduction",
            |r| r.summary.t_999,
            |p| p.t_999,
        ),
    ];
    render_png(path, WIDTH + 200, HEIGHT, |root| {
        let area = titled(root, "Coverage times per configuration", Some(&sub))?;
        let halves = area.split_evenly((1, 2));
        for ((caption, get, pick), half) in panels.iter().zip(&halves) {
            let per: Vec<(Vec<(usize, f64)>, usize)> =
                (0..n).map(|c| data.values(c, get)).collect();
            let refs_here: Vec<Option<f64>> = (0..n)
                .map(|c| refs.get(c).copied().flatten().and_then(|r| pick(&r)))
                .collect();
            let y = padded(
                per.iter()
                    .flat_map(|(v, _)| v.iter().map(|p| p.1))
                    .chain(refs_here.iter().flatten().copied()),
            );
            let y_lo = y.start;
            let mut chart = category_chart(half, n, y, caption, "time (s)")?;
            for (c, (vals, _)) in per.iter().enumerate() {
                draw_box(&mut chart, c as f64, 0.28, vals, color(c))?;
                if let Some(r) = refs_here[c] {
                    chart
                        .draw_series([PathElement::new(
                            vec![(c as f64 - 0.42, r), (c as f64 + 0.42, r)],
                            RED.stroke_width(3),
                        )])
                        .map_err(draw_err)?;
                }
            }
            let labels: Vec<(String, String)> = per
                .iter()
                .enumerate()
                .map(|(c, (v, m))| (config_label(data, c), missing_note(v.len(), *m)))
                .collect();
            category_labels(root, &chart, y_lo, &labels)?;
        }
        Ok(())
    })
}

/// `effort.png`.
pub fn effort_figure(data: &EnsembleData, path: &Path) -> Result<(), Error> {
    let n = data.configs();
    let agents = data.plan().agents.max(1);
    let per: Vec<Vec<Vec<(usize, f64)>>> = (0..n)
        .map(|c| {
            (0..agents)
                .map(|i| {
                    data.values(c, |r| r.summary.agents.get(i).map(|a| a.effort))
                        .0
                })
                .collect()
        })
        .collect();
    let y = padded(per.iter().flatten().flatten().map(|p| p.1));
    let y_lo = y.start;
    let sub = format!(
        "{} · effort ∫(|u|+|v|+|w|+|r|+|s|) dt of each agent, per configuration; each dot a member, ▲ replicate 0",
        crate::viz::plots::run_name(&data.dir)
    );
    render_png(path, WIDTH, HEIGHT, |root| {
        let area = titled(
            root,
            "Actuation effort per agent and configuration",
            Some(&sub),
        )?;
        let mut chart = category_chart(&area, n, y, "", "effort")?;
        let slot = 0.84 / agents as f64;
        for (c, aa) in per.iter().enumerate() {
            for (i, vals) in aa.iter().enumerate() {
                let x = c as f64 - 0.42 + slot * (i as f64 + 0.5);
                draw_box(&mut chart, x, slot * 0.36, vals, color(i))?;
            }
        }
        for i in 0..agents.min(10) {
            let c = color(i);
            legend_entry(&mut chart, format!("agent {}", i + 1), move |(x, y)| {
                Rectangle::new([(x, y - 6), (x + 24, y + 6)], c.mix(0.6).filled())
            })?;
        }
        series_legend(&mut chart, SeriesLabelPosition::UpperRight, 16.0, Some(12))?;
        let labels: Vec<(String, String)> = (0..n)
            .map(|c| {
                let members = data.members_of(c).count();
                (config_label(data, c), format!("n = {members}"))
            })
            .collect();
        category_labels(root, &chart, y_lo, &labels)
    })
}

/// `error.png`.
pub fn error_band_figure(data: &EnsembleData, path: &Path) -> Result<(), Error> {
    let n = data.configs();
    let t_end = data.t_end();
    let grid = time_grid(t_end, GRID_POINTS);
    let bands: Vec<Vec<Vec<f64>>> = (0..n)
        .map(|c| {
            let recs: Vec<&ErrorRecord> = data.members_of(c).map(|(_, e)| e).collect();
            quantile_band(&recs, &grid, &[0.1, 0.5, 0.9])
        })
        .collect();
    let floor = bands
        .iter()
        .flatten()
        .map(|q| q[0])
        .filter(|v| *v > 0.0)
        .fold(1e-3_f64, f64::min)
        / 3.0;
    let y_lo = floor.max(1e-12);
    let sub = format!(
        "{} · median of the members (line) and 10–90 % of them (band); a member that stopped keeps its final E/E₀",
        crate::viz::plots::run_name(&data.dir)
    );
    render_png(path, WIDTH, HEIGHT, |root| {
        let area = titled(
            root,
            "Normalized coverage error E(t)/E(0) per configuration",
            Some(&sub),
        )?;
        let mut chart = time_chart(&area, t_end, (y_lo..1.6).log_scale(), Some(40), None)?;
        time_mesh(&mut chart, 20.0)
            .y_desc("E / E₀ (log scale)")
            .y_label_formatter(&|v| pow10_label(*v))
            .draw()
            .map_err(draw_err)?;
        for level in [0.1, 0.01, 0.001] {
            if level < y_lo {
                continue;
            }
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(0.0, level), (t_end, level)],
                    6,
                    6,
                    RGBColor(120, 120, 120).stroke_width(1),
                ))
                .map_err(draw_err)?;
        }
        for (c, band) in bands.iter().enumerate() {
            let col = color(c);
            let clamp = |v: f64| v.max(y_lo);
            let mut poly: Vec<(f64, f64)> = grid
                .iter()
                .zip(band)
                .map(|(t, q)| (*t, clamp(q[2])))
                .collect();
            poly.extend(grid.iter().zip(band).rev().map(|(t, q)| (*t, clamp(q[0]))));
            chart
                .draw_series(std::iter::once(Polygon::new(poly, col.mix(0.3).filled())))
                .map_err(draw_err)?;
            let members = data.members_of(c).count();
            chart
                .draw_series(LineSeries::new(
                    grid.iter().zip(band).map(|(t, q)| (*t, clamp(q[1]))),
                    col.stroke_width(2),
                ))
                .map_err(draw_err)?
                .label(format!("{} (n = {members})", config_label(data, c)))
                .legend(line_mark(24, col.stroke_width(3)));
        }
        series_legend(&mut chart, SeriesLabelPosition::UpperRight, 17.0, Some(12))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_stats_follow_tukey() {
        // 1..=9 and an outlier at 100: Q1 = 3.25, Q3 = 7.75 (type 7),
        // IQR 4.5, so the upper whisker stops at 9, the outlier stays a dot.
        let mut v: Vec<f64> = (1..=9).map(f64::from).collect();
        v.push(100.0);
        let b = box_stats(&v).unwrap();
        assert_eq!((b.q1, b.median, b.q3), (3.25, 5.5, 7.75));
        assert_eq!((b.lo, b.hi), (1.0, 9.0));
        assert_eq!(box_stats(&[]), None);
        let one = box_stats(&[4.0]).unwrap();
        assert_eq!(
            (one.lo, one.q1, one.median, one.q3, one.hi),
            (4.0, 4.0, 4.0, 4.0, 4.0)
        );
    }

    #[test]
    fn jitter_spreads_replicates_within_the_strip() {
        let j: Vec<f64> = (1..33).map(jitter).collect();
        assert!(j.iter().all(|x| (-0.5..0.5).contains(x)));
        // No two of 32 closer than 1/100 of the strip; same every time.
        let mut s = j.clone();
        s.sort_by(f64::total_cmp);
        assert!(s.windows(2).all(|w| w[1] - w[0] > 0.01), "{s:?}");
        assert_eq!(jitter(7), jitter(7));
    }
}
