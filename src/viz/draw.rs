//! Small drawing helpers shared by the plots and the slice renders: palettes,
//! nice tick values, number formatting, text on a pixel buffer, PNG output,
//! and the house style of the time-series charts (layout, mesh, legend).

use crate::error::Error;
use crate::viz::font::FONT_FAMILY;
use plotters::chart::MeshStyle;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::IntoDynElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;

/// Qualitative colours for agents / runs on a white background (Tableau 10).
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Colours for agents drawn over the viridis field: none of them is close to
/// a viridis colour.
pub const OVERLAY_PALETTE: [RGBColor; 5] = [
    RGBColor(255, 48, 48),
    RGBColor(255, 150, 20),
    RGBColor(255, 130, 230),
    RGBColor(255, 255, 255),
    RGBColor(255, 200, 160),
];

/// The `i`-th (0-based) colour of [`PALETTE`], cycling.
pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Map a plotters error to the library's error type.
pub fn draw_err<E: std::fmt::Display>(e: E) -> Error {
    Error::Other(format!("drawing failed: {e}"))
}

/// About `max_count` "nice" tick values (1, 2, 5 × 10ᵏ steps) within `[lo, hi]`.
pub fn nice_ticks(lo: f64, hi: f64, max_count: usize) -> Vec<f64> {
    if !lo.is_finite() || !hi.is_finite() || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / max_count.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|k| k as f64 * step).collect()
}

/// A number for an axis label: no exponent for ordinary magnitudes, trailing
/// zeros dropped.
pub fn fmt_num(x: f64) -> String {
    if x == 0.0 {
        return "0".into();
    }
    let a = x.abs();
    if !(1e-3..1e6).contains(&a) {
        return format!("{x:.0e}");
    }
    let decimals = if a >= 100.0 {
        0
    } else if a >= 10.0 {
        1
    } else if a >= 1.0 {
        2
    } else {
        (-(a.log10().floor()) as usize) + 2
    };
    let s = format!("{x:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Seconds as a short label: `1,402 s`-style grouping, one decimal below 100 s.
pub fn fmt_seconds(t: f64) -> String {
    if t.abs() < 100.0 {
        return format!("{t:.1} s");
    }
    let n = t.round() as i64;
    let digits = n.abs().to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    format!("{}{} s", if n < 0 { "-" } else { "" }, out)
}

/// A text style in the embedded font.
pub fn font(size: f64, color: &RGBColor) -> TextStyle<'static> {
    let c = *color;
    TextStyle {
        font: (FONT_FAMILY, size).into_font(),
        color: c.to_backend_color(),
        pos: Pos::new(HPos::Left, VPos::Top),
    }
}

/// Draw `text` at pixel `(x, y)` anchored by `(h, v)`; `rotate` turns it
/// 90° counter-clockwise (a y-axis label).
#[allow(clippy::too_many_arguments)]
pub fn text<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    s: &str,
    (x, y): (i32, i32),
    size: f64,
    color: &RGBColor,
    h: HPos,
    v: VPos,
    rotate: bool,
) -> Result<(), Error> {
    let mut style = font(size, color).pos(Pos::new(h, v));
    if rotate {
        style = style.transform(FontTransform::Rotate270);
    }
    area.draw(&Text::new(s.to_string(), (x, y), style))
        .map_err(draw_err)
}

/// A chart on a bitmap with time (`f64`, s) on the x axis.
pub type TimeChart<'a, Y> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<RangedCoordf64, Y>>;

/// A chart over `0..t_end` × `y` on `area` in the house layout: 20 px margins
/// (`margin_right` on the right when given), a 55 px x-label area, an 85 px
/// y-label area, and `caption` (20 px) above it when given.
pub fn time_chart<'a, Y: AsRangedCoord>(
    area: &DrawingArea<BitMapBackend<'a>, Shift>,
    t_end: f64,
    y: Y,
    margin_right: Option<u32>,
    caption: Option<&str>,
) -> Result<TimeChart<'a, Y::CoordDescType>, Error> {
    let mut builder = ChartBuilder::on(area);
    builder.margin(20);
    if let Some(r) = margin_right {
        builder.margin_right(r);
    }
    builder.x_label_area_size(55).y_label_area_size(85);
    if let Some(c) = caption {
        builder.caption(c, font(20.0, &BLACK));
    }
    builder.build_cartesian_2d(0.0..t_end, y).map_err(draw_err)
}

fn fmt_num_label(v: &f64) -> String {
    fmt_num(*v)
}

/// `chart.configure_mesh()` with the house style (16 px labels, `desc_size`
/// px axis descriptions, light grey grid) and the time axis described and
/// labelled; the caller adds the y axis and draws.
pub fn time_mesh<'a, 'b, Y>(
    chart: &'b mut TimeChart<'a, Y>,
    desc_size: f64,
) -> MeshStyle<'a, 'b, RangedCoordf64, Y, BitMapBackend<'a>>
where
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let mut mesh = chart.configure_mesh();
    mesh.label_style(font(16.0, &BLACK))
        .axis_desc_style(font(desc_size, &BLACK))
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(240, 240, 240))
        .x_desc("time t (s)")
        .x_label_formatter(&fmt_num_label);
    mesh
}

/// Draw the series legend of `chart` at `pos` in the house style: a boxed,
/// slightly see-through panel with `label_size` px labels and a 42 px mark
/// area (`margin` px from the plot edge when given, plotters' default else).
pub fn series_legend<'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    pos: SeriesLabelPosition,
    label_size: f64,
    margin: Option<u32>,
) -> Result<(), Error> {
    let mut labels = chart.configure_series_labels();
    labels
        .legend_area_size(42)
        .position(pos)
        .label_font(font(label_size, &BLACK))
        .background_style(WHITE.mix(0.9))
        .border_style(RGBColor(150, 150, 150));
    if let Some(m) = margin {
        labels.margin(m);
    }
    labels.draw().map_err(draw_err)
}

/// A legend mark: a `len` px horizontal line in `style`.
pub fn line_mark(len: i32, style: ShapeStyle) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new(vec![(x, y), (x + len, y)], style)
}

/// A legend entry `label` with the mark `mark` that belongs to no drawn series.
pub fn legend_entry<'a, X, Y, E, F>(
    chart: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    label: impl Into<String>,
    mark: F,
) -> Result<(), Error>
where
    X: Ranged<ValueType = f64>,
    Y: Ranged<ValueType = f64>,
    E: IntoDynElement<'a, BitMapBackend<'a>, (i32, i32)>,
    F: Fn((i32, i32)) -> E + 'a,
{
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(draw_err)?
        .label(label)
        .legend(mark);
    Ok(())
}

/// Save an RGB buffer as PNG.
pub fn save_rgb(path: &Path, buf: &[u8], w: u32, h: u32) -> Result<(), Error> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    image::save_buffer_with_format(
        path,
        buf,
        w,
        h,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .map_err(|e| match e {
        image::ImageError::IoError(io) => Error::io(path, io),
        other => Error::Other(format!("{}: {other}", path.display())),
    })
}

/// Save an RGBA image as PNG.
pub fn save_rgba(path: &Path, img: &image::RgbaImage) -> Result<(), Error> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    img.save_with_format(path, image::ImageFormat::Png)
        .map_err(|e| match e {
            image::ImageError::IoError(io) => Error::io(path, io),
            other => Error::Other(format!("{}: {other}", path.display())),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_nice() {
        assert_eq!(
            nice_ticks(0.0, 200.0, 5),
            vec![0.0, 50.0, 100.0, 150.0, 200.0]
        );
        assert_eq!(
            nice_ticks(0.0, 1.0, 5),
            vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]
        );
        assert_eq!(fmt_num(0.25), "0.25");
        assert_eq!(fmt_num(150.0), "150");
        assert_eq!(fmt_num(0.6000000000000001), "0.6");
        assert_eq!(fmt_seconds(19292.0), "19,292 s");
        assert_eq!(fmt_seconds(12.34), "12.3 s");
    }
}
