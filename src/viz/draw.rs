//! Small drawing helpers shared by the plots and the slice renders: palettes,
//! nice tick values, number formatting, text on a pixel buffer, PNG output.

use crate::error::Error;
use crate::viz::font::FONT_FAMILY;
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
        if i > 0 && (digits.len() - i) % 3 == 0 {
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
