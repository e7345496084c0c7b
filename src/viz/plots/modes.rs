//! `modes.png`: each agent's automaton mode over time as a raster, with the
//! share of time in each mode (Fig. 6).

use super::{render_png, titled, RunData, HEIGHT, WIDTH};
use crate::error::Error;
use crate::output::reader::Mode;
use crate::viz::draw::{draw_err, text, time_mesh};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use std::path::Path;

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
    let names: Vec<String> = Mode::ALL
        .iter()
        .map(|m| format!("{m} ζ{}", m.index()))
        .collect();
    let sub = format!(
        "{} · mode of each agent over time ({})",
        run.name,
        names.join(", ")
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
            let root_y = py;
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
            let share = |m: Mode| format!("{m} {:.0} %", 100.0 * s[m.index()]);
            let [local, global, scan, hold] = Mode::ALL.map(share);
            let lines = [format!("{local}  {global}"), format!("{scan}  {hold}")];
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
