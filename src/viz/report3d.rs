//! The 3-D views of the reproduction report (`covsim report`): the control
//! trial at 1,000 s and 5,000 s, rendered from the snapshots nearest those
//! times (the run is made with `--snapshot-every 125`, so both are
//! snapshots) by the same path as `covsim render --view 3d --at-time T`.
//! Without snapshots or without a GPU adapter the report says why instead.

use std::fmt::Write as _;
use std::path::Path;

use crate::error::Error;
use crate::viz::draw::{fmt_seconds, save_rgba};
use crate::viz::frames::{nearest_field, open_gpu, Picture, RunView, MAX_RENDER_VOXELS};
use crate::viz::render3d::gpu::{Rays, Renderer3d};
use crate::viz::render3d::CameraSpec;

/// The times shown, s.
pub const TIMES: [f64; 2] = [1000.0, 5000.0];
/// The snapshot interval the report's command for the control trial asks for, s.
pub const SNAPSHOT_EVERY: f64 = 125.0;

/// What [`write_views`] did.
#[derive(Clone, Debug, PartialEq)]
pub enum Views3d {
    /// Pictures written: (time asked, time shown, file name in `img/`).
    Drawn(Vec<(f64, f64, String)>),
    /// Why there are none.
    Skipped(String),
}

/// The file name of the 3-D view of `key` at `t`.
pub fn file_name(key: &str, t: f64) -> String {
    format!("{key}-3d-{}.png", t.round() as i64)
}

/// Render the views of the run `dir` (named `key`) into `img_dir`.
pub fn write_views(dir: &Path, key: &str, img_dir: &Path) -> Result<Views3d, Error> {
    let skip = |e: Error| -> Result<Views3d, Error> {
        match e {
            e @ (Error::Gpu(_) | Error::GpuApi { .. }) => Ok(Views3d::Skipped(format!(
                "no 3-D views: {}",
                e.gpu_message()
            ))),
            e if e.is_input() => Ok(Views3d::Skipped(format!("no 3-D views: {e}"))),
            e => Err(e),
        }
    };
    let run = match RunView::load(dir) {
        Ok(r) => r,
        Err(e) => return skip(e),
    };
    if crate::output::reader::list_snapshots(dir)?.is_empty() {
        return Ok(Views3d::Skipped(format!(
            "no 3-D views: {} has no snapshots (make it with --snapshot-every {SNAPSHOT_EVERY})",
            dir.display()
        )));
    }
    let renderer = match open_gpu().and_then(Renderer3d::new) {
        Ok(r) => r,
        Err(e) => return skip(e),
    };
    let mut pic = Picture::View3d {
        renderer: Box::new(renderer),
        camera: CameraSpec::default(),
        size: (1200, 800),
        trail: 300.0,
        vmax_frac: 0.5,
        max_voxels: MAX_RENDER_VOXELS,
        rays: Rays::Full,
    };
    let mut out = Vec::new();
    for t in TIMES {
        let at = nearest_field(&run, t)?;
        let img = pic.draw(&run, &at)?;
        let name = file_name(key, t);
        save_rgba(&img_dir.join(&name), &img)?;
        out.push((t, at.t, name));
    }
    Ok(Views3d::Drawn(out))
}

/// The report's section on the views.
pub fn markdown(views: &Views3d, label: &str) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "## The {label} trial in 3-D\n");
    match views {
        Views3d::Skipped(why) => {
            let _ = writeln!(s, "*{why}.*\n");
        }
        Views3d::Drawn(v) => {
            let _ = writeln!(
                s,
                "The uncovered region (Q < C*) as a translucent volume, shaded where it \
                 meets Q = C*, coloured by Q on the slices' scale; spheres are the agents \
                 (colour = mode), with their sensing sectors and the last 300 s of their \
                 tracks (`covsim render DIR --view 3d --at-time T`).\n"
            );
            for (asked, shown, name) in v {
                let note = if (asked - shown).abs() > 1e-6 {
                    format!(" (nearest snapshot: {})", fmt_seconds(*shown))
                } else {
                    String::new()
                };
                let _ = writeln!(s, "t = {}{note}:\n", fmt_seconds(*asked));
                let _ = writeln!(s, "![{label} at {}](img/{name})\n", fmt_seconds(*asked));
            }
        }
    }
    s
}
