//! The 3-D pictures of the baselines report ([`super::baselines`]): one
//! per configuration of a sweep, all at the same simulated time. Sweep
//! members keep no snapshots, so replicate 0 of each configuration (its
//! `scene.toml`) is run again on the CPU to that time, into
//! `DIR/pictures/<kind>/`, and drawn by the 3-D view of `covsim render
//! --view 3d` (a wgpu adapter; lavapipe will do).

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use super::EnsembleData;
use crate::error::Error;
use crate::field::{open_backend_with, BackendKind};
use crate::output::run::{run, RunOptions};
use crate::scene::Scene;
use crate::viz::render::{render_files, RenderOptions, View};

/// Run replicate 0 of every configuration to `at` s and draw its field;
/// `kinds[c]` names configuration `c`'s picture `view_<kind>.png` in `img_dir`.
pub fn draw(
    data: &EnsembleData,
    kinds: &[String],
    img_dir: &Path,
    at: f64,
) -> Result<Vec<PathBuf>, Error> {
    let plan = data.plan();
    let mut out = Vec::new();
    for (c, kind) in kinds.iter().enumerate() {
        let name = &plan.members[c * plan.replicates];
        let scene_path = data.dir.join("runs").join(name).join("scene.toml");
        let scene = Scene::load(&scene_path)?;
        let run_dir = data.dir.join("pictures").join(kind);
        let mut opts = RunOptions::new(&run_dir);
        opts.t_max = Some(at);
        opts.quiet = true;
        opts.overwrite = true;
        let mut field = open_backend_with(
            BackendKind::Cpu,
            scene.domain.grid(),
            scene.target,
            scene.subdomain_side(),
            None,
            scene.clutter()?,
        )?;
        run(&scene, field.as_mut(), &opts, &AtomicBool::new(false))?;
        let png = img_dir.join(format!("view_{kind}.png"));
        let args = RenderOptions {
            view: View::ThreeD,
            out: Some(png.clone()),
            size: "900x600".into(),
            ..RenderOptions::new(&run_dir)
        };
        render_files(&args)?;
        out.push(png);
    }
    Ok(out)
}
