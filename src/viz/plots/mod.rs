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
//!
//! This file holds the run data, the entry points and the helpers the
//! figures share (canvas, title, labels, segments); each figure family has
//! its own file: `error.rs`, `effort.rs`, `separation.rs`, `modes.rs`,
//! `trajectories.rs`.

use crate::error::Error;
use crate::output::reader::{
    read_metrics, read_summary, read_trajectory, Metrics, Summary, Trajectory,
};
use crate::viz::draw::{draw_err, fmt_num, save_rgb, series_legend, text};
use crate::viz::font::ensure_font;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use std::path::{Path, PathBuf};

mod effort;
mod error;
mod modes;
mod separation;
mod trajectories;

pub use effort::effort_figure;
pub use error::{error_figure, fmt_error, log_floor};
pub use modes::{mode_color, mode_shares, modes_figure};
pub use separation::{separation_figure, MAX_LABELLED_PAIRS};
pub use trajectories::{equal_aspect, trajectories_figure};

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

/// The series legend of a single-run figure at `pos`.
pub(super) fn legend<'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    pos: SeriesLabelPosition,
) -> Result<(), Error> {
    series_legend(chart, pos, 17.0, Some(12))
}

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
