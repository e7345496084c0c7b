//! Seeing the coverage (issue 4): the paper's figures as plots, slice
//! renders, ParaView export and the reproduction report.
//!
//! - The run directory is read by [`crate::output::reader`] (beside its
//!   writers), with input errors that name the file and key.
//! - [`plots`]: `covsim plot RUN_DIR` → `RUN_DIR/plots/{error,effort,separation,modes,trajectories}.png`.
//! - [`ensemble`]: `covsim plot SWEEP_DIR` → box-and-strip times, effort and
//!   the E/E0 band per configuration; `covsim report --sweep` → docs/ensembles.md.
//! - [`compare`]: `covsim compare RUN_DIR...` → one overlay figure and a markdown table.
//! - [`slice`](mod@slice) + [`colormap`]: `covsim render` → a slice of `Q` (a pure
//!   function of plain inputs, so a GPU twin can be compared with it).
//! - [`vti`]: VTK ImageData export (`covsim run --export vti`).
//! - [`report`]: `covsim report` → `docs/reproduction.md` next to the paper's table.
//! - [`render`]: `covsim render` and `covsim animate` as library calls,
//!   with their plain options ([`RenderOptions`], [`AnimateOptions`]); the
//!   binary's `src/cli/` holds the command line's arguments.
//! - [`font`]: the embedded DejaVu Sans; [`draw`]: shared drawing helpers.
//! - [`render3d`]: the 3-D view, ray-marched on the GPU (`render --view 3d`);
//!   [`gpu_slice`]: slices with the field area drawn on the GPU (`--gpu`);
//!   [`gpu`]: the wgpu plumbing both share; [`frames`]: which field a picture
//!   shows and how it is drawn; [`animate`]: GIF/MP4 (`covsim animate`);
//!   [`report3d`]: the report's 3-D views of the control trial.
//!
//! Called by the simulation: [`write_snapshot`] (`--snapshot-every`) and
//! [`write_vti`] (`--export vti`).

pub mod animate;
pub mod calibration;
pub mod calibration_fig;
pub mod colormap;
pub mod compare;
pub mod draw;
pub mod ensemble;
pub mod font;
pub mod frames;
pub mod gpu;
pub mod gpu_slice;
pub mod paper;
pub mod plots;
pub mod render;
pub mod render3d;
pub mod report;
pub mod report3d;
pub mod slice;
pub mod study;
pub use crate::output::vti;

pub use crate::output::snapshots::{snapshot_path, write_snapshot};
pub use vti::write_vti;

pub use crate::output::npy::write_npy;
pub use render::{animate, render_files, AnimateOptions, RenderOptions, View};

/// `covsim plot DIR`: the figures of `dir` into `out`, a sweep directory's
/// (one with `plan.json`) or a run directory's; returns the files written.
pub fn plot_dir(
    dir: &std::path::Path,
    out: &std::path::Path,
) -> Result<Vec<std::path::PathBuf>, crate::Error> {
    if dir.join(crate::sweep::Plan::FILE_NAME).is_file() {
        let data = ensemble::EnsembleData::load(dir)?;
        ensemble::plot_sweep(&data, out, &[], "")
    } else {
        plots::plot_run_to(dir, out)
    }
}
