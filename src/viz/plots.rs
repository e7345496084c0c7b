//! The paper's figures for one run (`covsim plot RUN_DIR`).
//!
//! [`plot_run`] reads a run directory ([`RunData::load`]) and writes
//! `RUN_DIR/plots/`:
//! - `error.png`: `E/E0` against time, log scale, with the 0.1 / 0.01 / 0.001
//!   levels and the `t_90`, `t_99`, `t_999` (and `t_full`) marks (Fig. 3);
//! - `effort.png`: each agent's cumulative effort over time as a percentage of
//!   the largest final effort (Fig. 4–5);
//! - `separation.png`: the pairwise distances `d_ij(t)` from `trajectory.csv`
//!   with the `r_i + r_j` line of each pair;
//! - `modes.png`: each agent's mode over time as a raster (Fig. 6);
//! - `trajectories.png`: flight paths, top (x–y) and side (x–z, y–z)
//!   projections at equal scale inside the domain box, with start and end
//!   markers (Fig. 7).
//!
//! Every figure is [`WIDTH`] × [`HEIGHT`] px, white, with the embedded font.

use crate::error::Error;
use crate::viz::draw::{
    color, draw_err, fmt_num, fmt_seconds, font, legend_entry, line_mark, save_rgb, series_legend,
    text, time_chart, time_mesh,
};
use crate::viz::font::ensure_font;
use crate::viz::rundir::{
    read_metrics, read_summary, read_trajectory, AgentParamsSummary, GridSummary, Metrics, Mode,
    Summary, Trajectory,
};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use std::path::{Path, PathBuf};

/// Figure width, px.
pub const WIDTH: u32 = 1200;
/// Figure height, px.
pub const HEIGHT: u32 = 800;

/// The names of the figures [`plot_run`] writes, in order.
pub const FIGURES: [&str; 5] = ["error", "effort", "separation", "modes", "trajectories"];

/// Everything a run directory holds that the plots use.
#[derive(Clone, Debug)]
pub struct RunData {
    /// The run directory.
    pub dir: PathBuf,
    /// A short name (the directory's last component).
    pub name: String,
    /// `summary.json`.
    pub summary: Summary,
    /// `metrics.csv`.
    pub metrics: Metrics,
    /// `trajectory.csv`.
    pub trajectory: Trajectory,
}

impl RunData {
    /// Read and cross-check `summary.json`, `metrics.csv` and `trajectory.csv`.
    pub fn load(dir: &Path) -> Result<RunData, Error> {
        let summary = read_summary(dir)?;
        let metrics = read_metrics(dir)?;
        let trajectory = read_trajectory(dir)?;
        let n = summary.agents.len();
        if metrics.n_agents() != n {
            return Err(Error::input(
                dir.join("metrics.csv"),
                "mode_i",
                format!(
                    "has columns for {} agents, summary.json lists {n}",
                    metrics.n_agents()
                ),
            ));
        }
        if trajectory.tracks.len() != n {
            return Err(Error::input(
                dir.join("trajectory.csv"),
                "agent",
                format!(
                    "has {} agents, summary.json lists {n}",
                    trajectory.tracks.len()
                ),
            ));
        }
        Ok(RunData {
            dir: dir.to_path_buf(),
            name: run_name(dir),
            summary,
            metrics,
            trajectory,
        })
    }

    /// Time span of the records, s (at least 1 s, for an axis).
    pub fn t_end(&self) -> f64 {
        let t = self.metrics.t.last().copied().unwrap_or(0.0);
        let tt = self
            .trajectory
            .tracks
            .iter()
            .filter_map(|tr| tr.t.last())
            .cloned();
        tt.fold(t, f64::max).max(1.0)
    }
}

/// The last path component of `dir` (or the whole path).
pub fn run_name(dir: &Path) -> String {
    dir.file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| dir.display().to_string())
}

/// Read `run_dir` and write the five figures to `run_dir/plots/`; returns
/// the files written.
pub fn plot_run(run_dir: &Path) -> Result<Vec<PathBuf>, Error> {
    plot_run_to(run_dir, &run_dir.join("plots"))
}

/// Like [`plot_run`] but into `out_dir`.
pub fn plot_run_to(run_dir: &Path, out_dir: &Path) -> Result<Vec<PathBuf>, Error> {
    let run = RunData::load(run_dir)?;
    let params = &run.summary.agents_params;
    let grid = &run.summary.grid;
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let mut files = Vec::new();
    for name in FIGURES {
        let path = out_dir.join(format!("{name}.png"));
        match name {
            "error" => error_figure(&run, &path)?,
            "effort" => effort_figure(&run, &path)?,
            "separation" => separation_figure(&run, params, &path)?,
            "modes" => modes_figure(&run, &path)?,
            _ => trajectories_figure(&run, grid, &path)?,
        }
        files.push(path);
    }
    Ok(files)
}

/// Draw into a fresh white `w × h` canvas with `f`, then save it as PNG.
pub fn render_png(
    path: &Path,
    w: u32,
    h: u32,
    f: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), Error>,
) -> Result<(), Error> {
    ensure_font()?;
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        f(&root)?;
        root.present().map_err(draw_err)?;
    }
    save_rgb(path, &buf, w, h)
}

/// Title at the top of a figure; returns the area below it.
pub fn titled<'a>(
    root: &DrawingArea<BitMapBackend<'a>, Shift>,
    title: &str,
    subtitle: Option<&str>,
) -> Result<DrawingArea<BitMapBackend<'a>, Shift>, Error> {
    let w = root.dim_in_pixel().0 as i32;
    text(
        root,
        title,
        (w / 2, 12),
        26.0,
        &BLACK,
        HPos::Center,
        VPos::Top,
        false,
    )?;
    let mut top = 50;
    if let Some(s) = subtitle {
        text(
            root,
            s,
            (w / 2, 46),
            17.0,
            &RGBColor(70, 70, 70),
            HPos::Center,
            VPos::Top,
            false,
        )?;
        top = 74;
    }
    Ok(root.margin(top, 0, 0, 0))
}

/// `10⁻³`-style label for exact powers of ten, else a plain number.
pub fn pow10_label(v: f64) -> String {
    if v <= 0.0 {
        return fmt_num(v);
    }
    let k = v.log10().round();
    if (v.log10() - k).abs() > 1e-6 {
        return fmt_num(v);
    }
    let k = k as i32;
    if k == 0 {
        return "1".into();
    }
    const SUP: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::from("10");
    if k < 0 {
        s.push('⁻');
    }
    for c in k.unsigned_abs().to_string().chars() {
        s.push(SUP[c.to_digit(10).unwrap_or(0) as usize]);
    }
    s
}

/// `n` in subscript digits.
pub fn subscript(n: usize) -> String {
    const SUB: [char; 10] = ['₀', '₁', '₂', '₃', '₄', '₅', '₆', '₇', '₈', '₉'];
    n.to_string()
        .chars()
        .map(|c| SUB[c.to_digit(10).unwrap_or(0) as usize])
        .collect()
}

/// The subscript of pair `(i, j)` (0-based): `₁₂`, or `₁,₁₀` past 9 agents.
pub fn pair_sub(i: usize, j: usize) -> String {
    if j < 9 {
        format!("{}{}", subscript(i + 1), subscript(j + 1))
    } else {
        format!("{},{}", subscript(i + 1), subscript(j + 1))
    }
}

const MILESTONE_NAMES: [&str; 4] = ["t₉₀", "t₉₉", "t₉₉.₉", "t_full"];
use crate::sim::state::MILESTONE_LEVELS;
const MILESTONE_COLORS: [RGBColor; 4] = [
    RGBColor(214, 39, 40),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(44, 160, 44),
];

/// Lower end of a log axis showing `values` (and the milestone levels reached).
fn log_floor(values: impl Iterator<Item = f64>) -> f64 {
    let min_pos = values.filter(|v| *v > 0.0).fold(1.0_f64, f64::min);
    (min_pos.min(1e-3) / 3.0).max(1e-12)
}

/// The series legend of a single-run figure at `pos`.
fn legend<'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    pos: SeriesLabelPosition,
) -> Result<(), Error> {
    series_legend(chart, pos, 17.0, Some(12))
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

const PALETTE_MAIN: RGBColor = RGBColor(31, 119, 180);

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

/// A polyline as separate two-point segments: plotters' thick polylines
/// draw long miter spikes at sharp reversals, separate segments do not.
pub fn segments(
    points: impl IntoIterator<Item = (f64, f64)>,
    style: ShapeStyle,
) -> Vec<PathElement<(f64, f64)>> {
    let pts: Vec<(f64, f64)> = points.into_iter().collect();
    pts.windows(2)
        .filter(|w| w[0] != w[1])
        .map(|w| PathElement::new(vec![w[0], w[1]], style))
        .collect()
}

/// The colour of a mode in `modes.png`.
pub fn mode_color(m: Mode) -> RGBColor {
    match m {
        Mode::Local => RGBColor(55, 126, 184),
        Mode::Global => RGBColor(255, 127, 0),
        Mode::Scan => RGBColor(77, 175, 74),
        Mode::Hold => RGBColor(228, 26, 28),
    }
}

/// Fraction of the run's time each agent spent in each mode, in
/// [`Mode::ALL`] order (the summary's `time_in_mode`).
pub fn mode_shares(run: &RunData) -> Vec<[f64; 4]> {
    run.summary
        .agents
        .iter()
        .map(|a| {
            let mut s = a.time_in_mode.seconds();
            let total: f64 = s.iter().sum();
            if total > 0.0 {
                s.iter_mut().for_each(|x| *x /= total);
            }
            s
        })
        .collect()
}

/// `modes.png`.
pub fn modes_figure(run: &RunData, path: &Path) -> Result<(), Error> {
    let m = &run.metrics;
    let n = m.n_agents();
    let t_end = run.t_end();
    let shares = mode_shares(run);
    let sub = format!(
        "{} · mode of each agent over time (local ζ0, global ζ1, scan ζ2, hold ζ3)",
        run.name
    );
    render_png(path, WIDTH, HEIGHT, |root| {
        let area = titled(root, "Automaton mode of each agent", Some(&sub))?;
        let (aw, ah) = area.dim_in_pixel();
        // Legend strip at the bottom.
        let (plot_area, legend_area) = area.split_vertically(ah - 50);
        let mut chart = ChartBuilder::on(&plot_area)
            .margin(20)
            .margin_right(250)
            .x_label_area_size(55)
            .y_label_area_size(100)
            .build_cartesian_2d(0.0..t_end, 0.0..n as f64)
            .map_err(draw_err)?;
        time_mesh(&mut chart, 20.0)
            .light_line_style(TRANSPARENT)
            .disable_y_mesh()
            .y_labels(0)
            .y_label_formatter(&|_| String::new())
            .draw()
            .map_err(draw_err)?;
        for (i, s) in shares.iter().enumerate() {
            // Agent 1 on top.
            let row = (n - 1 - i) as f64;
            let (y0, y1) = (row + 0.12, row + 0.88);
            let mut rects = Vec::new();
            let mut k = 0;
            while k < m.t.len() {
                let mode = m.modes[i][k];
                let mut e = k + 1;
                while e < m.t.len() && m.modes[i][e] == mode {
                    e += 1;
                }
                let t0 = m.t[k];
                let t1 = if e < m.t.len() {
                    m.t[e]
                } else {
                    t_end.max(m.t[k])
                };
                rects.push(Rectangle::new(
                    [(t0, y0), (t1, y1)],
                    mode_color(mode).filled(),
                ));
                k = e;
            }
            chart.draw_series(rects).map_err(draw_err)?;
            let (_, py) = chart.backend_coord(&(0.0, row + 0.5));
            let (px_left, _) = chart.backend_coord(&(0.0, 0.0));
            let (px_right, _) = chart.backend_coord(&(t_end, 0.0));
            let offset = plot_area.get_base_pixel();
            let root_y = py;
            let _ = offset;
            text(
                root,
                &format!("agent {}", i + 1),
                (px_left - 12, root_y),
                20.0,
                &BLACK,
                HPos::Right,
                VPos::Center,
                false,
            )?;
            let lines = [
                format!("local {:.0} %  global {:.0} %", 100.0 * s[0], 100.0 * s[1]),
                format!("scan {:.0} %  hold {:.0} %", 100.0 * s[2], 100.0 * s[3]),
            ];
            text(
                root,
                &lines[0],
                (px_right + 14, root_y - 2),
                16.0,
                &BLACK,
                HPos::Left,
                VPos::Bottom,
                false,
            )?;
            text(
                root,
                &lines[1],
                (px_right + 14, root_y + 2),
                16.0,
                &BLACK,
                HPos::Left,
                VPos::Top,
                false,
            )?;
        }
        // Mode legend.
        let mut x = (aw / 2) as i32 - 260;
        let (lw, _) = legend_area.dim_in_pixel();
        let _ = lw;
        for mode in Mode::ALL {
            legend_area
                .draw(&Rectangle::new(
                    [(x, 12), (x + 28, 34)],
                    mode_color(mode).filled(),
                ))
                .map_err(draw_err)?;
            text(
                &legend_area,
                mode.as_str(),
                (x + 36, 23),
                19.0,
                &BLACK,
                HPos::Left,
                VPos::Center,
                false,
            )?;
            x += 130;
        }
        Ok(())
    })
}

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
