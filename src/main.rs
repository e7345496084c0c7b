//! The `covsim` command line: `run`, `check`, and the tools around a run.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use clap::{Parser, Subcommand, ValueEnum};

use covsim::field::Grid;
use covsim::model::sensing::footprint_integral;
use covsim::scene::Scene;
use covsim::sim::run::{run, RunOptions};
use covsim::Error;

/// Energy-aware 3-D dynamic coverage by power-constrained UAV teams
/// (Bentz & Panagou, ICUAS 2017), on the CPU or any GPU.
#[derive(Parser)]
#[command(name = "covsim", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Which field backend to run on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum BackendArg {
    /// The CPU reference backend (rayon).
    Cpu,
    /// A wgpu adapter (hardware or software), chosen by WGPU_BACKEND / WGPU_ADAPTER_NAME.
    Gpu,
    /// A hardware GPU if there is one, else the CPU.
    Auto,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scene and write summary.json, metrics.csv, trajectory.csv, field.npy.
    Run {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Field backend.
        #[arg(long, value_enum, default_value = "auto")]
        backend: BackendArg,
        /// Output directory (default: runs/<scene name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override the scene's time.t_max, s.
        #[arg(long)]
        t_max: Option<f64>,
        /// Record interval in simulated seconds.
        #[arg(long, default_value_t = 1.0)]
        record_every: f64,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Validate a scene and print what it implies.
    Check {
        /// Scene file (TOML).
        scene: PathBuf,
    },
}

fn positive_arg(name: &str, v: Option<f64>) -> Result<(), Error> {
    match v {
        Some(x) if !(x.is_finite() && x > 0.0) => Err(Error::Argument {
            arg: name.into(),
            msg: format!("must be a positive number, got {x}"),
        }),
        _ => Ok(()),
    }
}

fn open_field(
    scene: &Scene,
    backend: BackendArg,
) -> Result<Box<dyn covsim::field::CoverageField>, Error> {
    let initial = scene.load_initial()?;
    let grid = scene.domain.grid();
    let side = scene.subdomain_side();
    covsim::field::open_backend(backend_kind(backend), grid, scene.target, side, initial)
}

fn backend_kind(b: BackendArg) -> covsim::field::BackendKind {
    match b {
        BackendArg::Cpu => covsim::field::BackendKind::Cpu,
        BackendArg::Gpu => covsim::field::BackendKind::Gpu,
        BackendArg::Auto => covsim::field::BackendKind::Auto,
    }
}

fn cmd_run(
    scene: PathBuf,
    backend: BackendArg,
    out: Option<PathBuf>,
    t_max: Option<f64>,
    record_every: f64,
    quiet: bool,
) -> Result<ExitCode, Error> {
    positive_arg("--t-max", t_max)?;
    positive_arg("--record-every", Some(record_every))?;
    let sc = Scene::load(&scene)?;
    let out =
        out.unwrap_or_else(|| PathBuf::from("runs").join(scene.file_stem().unwrap_or_default()));
    let mut field = open_field(&sc, backend)?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| Error::Other(e.to_string()))?;
    }
    let opts = RunOptions {
        out_dir: out.clone(),
        t_max,
        record_every,
        quiet,
    };
    let res = run(&sc, field.as_mut(), &opts, &stop)?;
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
            "warning: {} collision(s); first {:?}",
            s.collisions, s.first_collision
        );
    }
    if s.stop_reason == "interrupted" {
        eprintln!(
            "interrupted at t = {:.1} s; outputs written to {}",
            s.sim_time,
            out.display()
        );
        return Ok(ExitCode::from(130));
    }
    Ok(ExitCode::SUCCESS)
}

fn cmd_check(scene: PathBuf) -> Result<ExitCode, Error> {
    let sc = Scene::load(&scene)?;
    sc.load_initial()?;
    let g: Grid = sc.domain.grid();
    let subs = covsim::field::Subdomains::new(&g, sc.subdomain_side());
    println!("{}: valid", scene.display());
    println!(
        "  domain   {:?} – {:?} m, voxel {} m → {} × {} × {} = {} voxels, field {:.1} MiB (f32)",
        sc.domain.min,
        sc.domain.max,
        g.h,
        g.n[0],
        g.n[1],
        g.n[2],
        g.len(),
        g.len() as f64 * 4.0 / (1 << 20) as f64
    );
    println!(
        "  planner  {} subdomains of {} m ({} × {} × {}), orientation grid {} × {}",
        subs.len(),
        sc.planner.subdomain,
        subs.m[0],
        subs.m[1],
        subs.m[2],
        sc.planner.orientation_grid[0],
        sc.planner.orientation_grid[1]
    );
    println!(
        "  time     dt {} s, t_max {} s ({} steps), stop at E/E0 ≤ {:e}",
        sc.time.dt,
        sc.time.t_max,
        (sc.time.t_max / sc.time.dt).ceil(),
        sc.time.stop_error
    );
    let mut rate = 0.0;
    for (i, a) in sc.agents.iter().enumerate() {
        let fi = footprint_integral(a.range, a.half_angle, g.h);
        rate += fi;
        println!(
            "  agent {}  at {:?} m, R {} m, r {} m, α {}°, ∫S dV = {:.0}",
            i + 1,
            a.position,
            a.range,
            a.body_radius,
            a.half_angle.to_degrees(),
            fi
        );
    }
    let initial = if sc.initial.is_some() {
        " (ignoring the initial field)"
    } else {
        ""
    };
    println!(
        "  bound    t_90 ≥ 0.9 V_D C* / Σ∫S dV = {:.0} s{initial}",
        0.9 * g.volume() * sc.target / rate
    );
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let res = match cli.command {
        Command::Run {
            scene,
            backend,
            out,
            t_max,
            record_every,
            quiet,
        } => cmd_run(scene, backend, out, t_max, record_every, quiet),
        Command::Check { scene } => cmd_check(scene),
    };
    match res {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            if e.is_input() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}
