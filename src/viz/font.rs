//! The embedded font: DejaVu Sans (`assets/DejaVuSans.ttf`, licence in
//! `assets/DejaVuSans-LICENSE.txt`), so that no system font is needed.
//!
//! plotters is built with its `ab_glyph` feature, which loads no system
//! fonts: every family used must be registered first. [`ensure_font`]
//! registers the embedded face once per process, under [`FONT_FAMILY`] and
//! under `sans-serif` (the family plotters' chart defaults ask for).

use crate::error::Error;
use plotters::style::FontStyle;
use std::sync::OnceLock;

/// The family name the viz module draws all text with.
pub const FONT_FAMILY: &str = "sans-serif";

/// The raw TrueType file.
pub static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

static REGISTERED: OnceLock<bool> = OnceLock::new();

/// Register the embedded font with plotters (idempotent, thread-safe).
pub fn ensure_font() -> Result<(), Error> {
    let ok = *REGISTERED.get_or_init(|| {
        let mut ok = true;
        for family in [FONT_FAMILY, "serif", "monospace", "covsim"] {
            for style in [
                FontStyle::Normal,
                FontStyle::Bold,
                FontStyle::Italic,
                FontStyle::Oblique,
            ] {
                ok &= plotters::style::register_font(family, style, FONT_BYTES).is_ok();
            }
        }
        ok
    });
    if ok {
        Ok(())
    } else {
        Err(Error::Other(
            "the embedded font assets/DejaVuSans.ttf could not be loaded".into(),
        ))
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn registers() {
        super::ensure_font().unwrap();
        super::ensure_font().unwrap();
    }
}
