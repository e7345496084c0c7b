//! The tornado figures of `docs/calibration.md`: per factor, how far each
//! level moves a time from the base configuration's mean, factors ranked by
//! the span of their levels (largest on top).

use std::path::Path;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use crate::error::Error;
use crate::viz::draw::{draw_err, font, text};
use crate::viz::plots::{render_png, titled};

/// One bar: a factor and its levels' changes, % of the base mean
/// (`None`: not reached by any member).
#[derive(Clone, Debug, PartialEq)]
pub struct Bar {
    /// The factor.
    pub name: String,
    /// `(label, change %)` of each level that is not the base.
    pub levels: Vec<(String, Option<f64>)>,
}

impl Bar {
    /// The span of its levels' changes, 0 included (a level not reached
    /// counts as the largest span).
    pub fn span(&self) -> f64 {
        if self.levels.iter().any(|l| l.1.is_none()) {
            return f64::INFINITY;
        }
        let v = self.levels.iter().filter_map(|l| l.1);
        let (lo, hi) = v.fold((0.0f64, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
        hi - lo
    }
}

/// `bars` ranked, largest span first (ties by name).
pub fn ranked(mut bars: Vec<Bar>) -> Vec<Bar> {
    bars.sort_by(|a, b| b.span().total_cmp(&a.span()).then(a.name.cmp(&b.name)));
    bars
}

/// Draw the tornado of `bars` (ranked first) to `path`.
pub fn tornado(bars: &[Bar], title: &str, subtitle: &str, path: &Path) -> Result<(), Error> {
    let bars = ranked(bars.to_vec());
    let n = bars.len().max(1);
    let h = 140 + 46 * n as u32;
    let vals: Vec<f64> = bars
        .iter()
        .flat_map(|b| b.levels.iter().filter_map(|l| l.1))
        .collect();
    let lo = vals.iter().copied().fold(0.0f64, f64::min);
    let hi = vals.iter().copied().fold(0.0f64, f64::max);
    let pad = 0.12 * (hi - lo).max(10.0);
    let (x0, x1) = (lo - pad, hi + pad);
    render_png(path, 1200, h, |root| {
        let area = titled(root, title, Some(subtitle))?;
        let mut chart = ChartBuilder::on(&area)
            .margin(20)
            .margin_right(40)
            .x_label_area_size(45)
            .y_label_area_size(300)
            .build_cartesian_2d(x0..x1, 0.0..n as f64)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .disable_y_mesh()
            .disable_y_axis()
            .x_desc("change of the mean from the base configuration, %")
            .label_style(font(15.0, &BLACK))
            .axis_desc_style(font(16.0, &BLACK))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(draw_err)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(0.0, 0.0), (0.0, n as f64)],
                BLACK.stroke_width(2),
            )))
            .map_err(draw_err)?;
        let plot = chart.plotting_area().clone();
        for (k, b) in bars.iter().enumerate() {
            let y = n as f64 - k as f64 - 0.5;
            let reached: Vec<f64> = b.levels.iter().filter_map(|l| l.1).collect();
            let a = reached.iter().copied().fold(0.0f64, f64::min);
            let z = reached.iter().copied().fold(0.0f64, f64::max);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(a, y - 0.3), (z, y + 0.3)],
                    RGBColor(158, 202, 225).filled(),
                )))
                .map_err(draw_err)?;
            for (j, (label, v)) in b.levels.iter().enumerate() {
                let (x, shown) = match v {
                    Some(v) => (*v, format!("{label}: {v:+.0} %")),
                    None => (x1 - 0.02 * (x1 - x0), format!("{label}: not reached")),
                };
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (x, y),
                        5,
                        RGBColor(8, 81, 156).filled(),
                    )))
                    .map_err(draw_err)?;
                let (px, py) = plot.map_coordinate(&(x, y));
                // Levels alternate above and below the bar, so that close
                // ones do not overprint.
                let top = if j % 2 == 0 { py - 24 } else { py + 9 };
                let (px, anchor) = if x >= 0.0 {
                    (px + 4, HPos::Left)
                } else {
                    (px - 4, HPos::Right)
                };
                // The plotting area's pixels are relative to the root.
                text(
                    root,
                    &shown,
                    (px, top),
                    13.0,
                    &RGBColor(40, 40, 40),
                    anchor,
                    VPos::Top,
                    false,
                )?;
            }
            let (_, py) = plot.map_coordinate(&(x0, y));
            let (lx, _) = plot.map_coordinate(&(x0, y));
            text(
                root,
                &b.name,
                (lx - 10, py),
                15.0,
                &BLACK,
                HPos::Right,
                VPos::Center,
                false,
            )?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn factors_rank_by_the_span_of_their_levels() {
        let bar = |n: &str, l: &[Option<f64>]| Bar {
            name: n.into(),
            levels: l.iter().map(|v| ("x".to_string(), *v)).collect(),
        };
        let bars = vec![
            bar("small", &[Some(-2.0), Some(3.0)]),
            bar("one-sided", &[Some(10.0), Some(20.0)]),
            bar("two-sided", &[Some(-12.0), Some(12.0)]),
            bar("never", &[Some(1.0), None]),
        ];
        assert_eq!(bars[1].span(), 20.0, "0 is inside the span");
        assert_eq!(bars[2].span(), 24.0);
        let r: Vec<String> = ranked(bars).into_iter().map(|b| b.name).collect();
        assert_eq!(r, ["never", "two-sided", "one-sided", "small"]);
    }
}
