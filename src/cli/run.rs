//! `covsim run`: its arguments, the field it opens and the lines it prints.

use std::path::PathBuf;
use std::process::ExitCode;

use covsim::output::run::{run, RunOptions};
use covsim::scene::Scene;
use covsim::Error;

use super::{positive_arg, stop_flag, BackendArg};

/// Extra export formats of the final field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportArg {
    /// VTK ImageData (`field.vti`, cell data `coverage`).
    Vti,
}

/// Arguments of `covsim run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// Scene file (TOML); with --resume, default RUN_DIR/scene.toml.
    #[arg(required_unless_present = "resume")]
    scene: Option<PathBuf>,
    /// Field backend.
    #[arg(long, value_enum, default_value = "auto")]
    backend: BackendArg,
    /// Output directory (default: runs/<scene name>).
    #[arg(long, conflicts_with = "resume")]
    out: Option<PathBuf>,
    /// Override the scene's time.t_max, s (with --resume: default the run's horizon).
    #[arg(long, allow_hyphen_values = true)]
    t_max: Option<f64>,
    /// Record interval in simulated seconds [default: 1; with --resume, the run's].
    #[arg(long, allow_hyphen_values = true)]
    record_every: Option<f64>,
    /// Checkpoint interval in simulated seconds (a checkpoint is also written at the end).
    #[arg(long, allow_hyphen_values = true, default_value_t = covsim::output::run::DEFAULT_CHECKPOINT_EVERY)]
    checkpoint_every: f64,
    /// Continue the run in RUN_DIR from RUN_DIR/checkpoint, appending to its outputs.
    #[arg(long, value_name = "RUN_DIR")]
    resume: Option<PathBuf>,
    /// Keep a field snapshot every S simulated seconds in OUT/snapshots/ (for `render --frames`).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    snapshot_every: Option<f64>,
    /// Also export the final field: `vti` writes OUT/field.vti (VTK ImageData, for ParaView).
    #[arg(long, value_enum)]
    export: Option<ExportArg>,
    /// Replace a run already in the --out directory (finished or not); without
    /// it such a directory is refused (`--resume DIR` continues the run there).
    #[arg(long, conflicts_with = "resume")]
    overwrite: bool,
    /// Run even when the memory estimate exceeds what this machine has available.
    #[arg(long)]
    ignore_memory: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

/// `--t-max` must allow a step and stay within the step cap
/// ([`covsim::scene::MAX_STEPS`]).
fn check_t_max(scene: &Scene, t_max: Option<f64>) -> Result<(), Error> {
    let Some(t) = t_max else { return Ok(()) };
    let dt = scene.time.dt;
    let bad = |msg: String| {
        Err(Error::Argument {
            arg: "--t-max".into(),
            msg,
        })
    };
    if t < dt {
        return bad(format!(
            "{t} s is less than one step (time.dt = {dt} s of {}): the run would still take a whole step",
            scene.source.display()
        ));
    }
    let steps = (t / dt).ceil();
    if steps > covsim::scene::MAX_STEPS as f64 {
        return bad(format!(
            "{t} s is {steps:.3e} steps of {dt} s, more than {:.0e}",
            covsim::scene::MAX_STEPS as f64
        ));
    }
    Ok(())
}

fn open_field(
    scene: &Scene,
    backend: BackendArg,
) -> Result<Box<dyn covsim::field::CoverageField>, Error> {
    let initial = scene.load_initial()?;
    let clutter = scene.clutter()?;
    let grid = scene.domain.grid();
    let side = scene.subdomain_side();
    covsim::field::open_backend_with(backend.into(), grid, scene.target, side, initial, clutter)
}

/// Run `covsim run`.
pub fn run_command(a: RunArgs) -> Result<ExitCode, Error> {
    positive_arg("--t-max", a.t_max)?;
    positive_arg("--record-every", a.record_every)?;
    positive_arg("--checkpoint-every", Some(a.checkpoint_every))?;
    positive_arg("--snapshot-every", a.snapshot_every)?;
    let stop = stop_flag()?;
    let (out, res) = if let Some(dir) = a.resume {
        let mut r = covsim::output::run::load_resumable(&dir, a.scene.as_deref())?;
        covsim::output::run::check_memory(&r.scene, 1, a.ignore_memory)?;
        check_t_max(&r.scene, a.t_max)?;
        let initial = Some(std::mem::take(&mut r.checkpoint.field));
        let sc = &r.scene;
        let mut field = covsim::field::open_backend_with(
            a.backend.into(),
            sc.domain.grid(),
            sc.target,
            sc.subdomain_side(),
            initial,
            sc.clutter()?,
        )?;
        let opts = RunOptions {
            out_dir: dir.clone(),
            t_max: a.t_max,
            record_every: a.record_every.unwrap_or(r.checkpoint.record_every),
            quiet: a.quiet,
            checkpoint_every: a.checkpoint_every,
            snapshot_every: a.snapshot_every,
            export_vti: a.export == Some(ExportArg::Vti),
            overwrite: false,
        };
        let res = covsim::output::run::resume(r, field.as_mut(), &opts, &stop)?;
        (dir, res)
    } else {
        let scene = a.scene.unwrap_or_default();
        let sc = Scene::load(&scene)?;
        covsim::output::run::check_memory(&sc, 1, a.ignore_memory)?;
        check_t_max(&sc, a.t_max)?;
        let out = a
            .out
            .unwrap_or_else(|| PathBuf::from("runs").join(scene.file_stem().unwrap_or_default()));
        covsim::output::run::claim_out(&out, a.overwrite)?;
        let mut field = open_field(&sc, a.backend)?;
        let opts = RunOptions {
            out_dir: out.clone(),
            t_max: a.t_max,
            record_every: a.record_every.unwrap_or(1.0),
            quiet: a.quiet,
            checkpoint_every: a.checkpoint_every,
            snapshot_every: a.snapshot_every,
            export_vti: a.export == Some(ExportArg::Vti),
            overwrite: a.overwrite,
        };
        (out, run(&sc, field.as_mut(), &opts, &stop)?)
    };
    let s = &res.summary;
    let fmt = |t: Option<f64>| t.map_or("—".to_string(), |v| format!("{v:.1} s"));
    println!(
        "{}: {} steps, t = {:.1} s, E/E0 = {:.3e}, t_90 {}, t_99 {}, t_999 {}, t_full {}, wall {:.1} s on {} ({})",
        out.display(),
        s.steps,
        s.sim_time,
        s.error_norm_final,
        fmt(s.t_90),
        fmt(s.t_99),
        fmt(s.t_999),
        fmt(s.t_full),
        s.wall_seconds,
        s.backend,
        s.adapter
    );
    if s.collisions > 0 {
        eprintln!(
            "warning: {} collision(s); first {}",
            s.collisions,
            s.first_collision
                .as_ref()
                .map_or("?".into(), |v| v.to_string())
        );
    }
    if s.error_rises > 0 {
        eprintln!(
            "warning: E rose {} time(s) beyond float tolerance; first {}",
            s.error_rises,
            s.first_error_rise
                .as_ref()
                .map_or("?".into(), |v| v.to_string())
        );
    }
    if s.stop_reason == covsim::output::summary::StopStatus::Interrupted {
        eprintln!(
            "interrupted at t = {:.1} s; outputs and checkpoint written to {} (continue with --resume {})",
            s.sim_time,
            out.display(),
            out.display()
        );
        return Ok(ExitCode::from(130));
    }
    Ok(ExitCode::SUCCESS)
}
