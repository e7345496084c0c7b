//! Progress bars of runs and sweeps: indicatif's on a terminal with the
//! `progress` feature; without it (or off a terminal) every bar is hidden,
//! and sweeps print their per-member lines plainly.

#[cfg(feature = "progress")]
use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar over `len` units, drawn to stderr on a terminal.
pub struct Bar {
    #[cfg(feature = "progress")]
    bar: ProgressBar,
}

impl Bar {
    /// A bar of `len` units drawn with the indicatif `template`.
    #[cfg_attr(not(feature = "progress"), allow(unused_variables))]
    pub fn new(len: u64, template: &str) -> Bar {
        #[cfg(feature = "progress")]
        {
            let bar = ProgressBar::new(len);
            bar.set_style(
                ProgressStyle::with_template(template)
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            Bar { bar }
        }
        #[cfg(not(feature = "progress"))]
        Bar::hidden()
    }

    /// A bar that draws nothing.
    pub fn hidden() -> Bar {
        Bar {
            #[cfg(feature = "progress")]
            bar: ProgressBar::hidden(),
        }
    }

    /// Whether it draws nothing (hidden, or stderr is no terminal).
    pub fn is_hidden(&self) -> bool {
        #[cfg(feature = "progress")]
        return self.bar.is_hidden();
        #[cfg(not(feature = "progress"))]
        true
    }

    /// Print `line` above the bar (only when it is drawn).
    #[cfg_attr(not(feature = "progress"), allow(unused_variables))]
    pub fn println(&self, line: impl AsRef<str>) {
        #[cfg(feature = "progress")]
        self.bar.println(line);
    }

    /// Move it to `pos`.
    #[cfg_attr(not(feature = "progress"), allow(unused_variables))]
    pub fn set_position(&self, pos: u64) {
        #[cfg(feature = "progress")]
        self.bar.set_position(pos);
    }

    /// Its message.
    #[cfg_attr(not(feature = "progress"), allow(unused_variables))]
    pub fn set_message(&self, msg: String) {
        #[cfg(feature = "progress")]
        self.bar.set_message(msg);
    }

    /// Remove it from the terminal.
    pub fn finish_and_clear(&self) {
        #[cfg(feature = "progress")]
        self.bar.finish_and_clear();
    }
}
