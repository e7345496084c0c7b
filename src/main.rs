//! The `covsim` command line: `run`, `check`, and the tools around a run.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use clap::{Parser, Subcommand, ValueEnum};

use covsim::field::Grid;
use covsim::model::sensing::footprint_integral;
use covsim::output::run::{run, RunOptions};
use covsim::scene::Scene;
use covsim::Error;

/// Energy-aware 3-D dynamic coverage by power-constrained UAV teams
/// (Bentz & Panagou, ICUAS 2017), on the CPU or any GPU.
#[derive(Parser)]
#[command(name = "covsim", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Extra export formats of the final field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum ExportArg {
    /// VTK ImageData (`field.vti`, cell data `coverage`).
    Vti,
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
    /// Simulate a scene and write summary.json, metrics.csv, trajectory.csv, field.npy
    /// (and a checkpoint); or continue a run with --resume.
    Run(RunArgs),
    /// Validate a scene and print what it implies.
    Check {
        /// Scene file (TOML).
        scene: PathBuf,
    },
    /// List the GPU adapters wgpu sees (honouring WGPU_BACKEND) and which one each backend choice takes.
    Adapters,
    /// Benchmark the scene matrix on every available backend.
    Bench(covsim::bench::cli::BenchArgs),
    /// Grid-convergence study of a scene: runs it at several voxel sizes, time
    /// steps and quadratures and writes a report with t_90, t_99, chatter and
    /// first-step bias (docs/convergence.md).
    Study {
        /// Scene file (TOML).
        #[arg(default_value = "scenes/paper-control.toml")]
        scene: PathBuf,
        /// Voxel edges, m, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "1,0.5,0.25")]
        voxels: Vec<f64>,
        /// Time steps, s, comma-separated; the first runs at every voxel size.
        #[arg(long, value_delimiter = ',', default_value = "0.1,0.05")]
        dts: Vec<f64>,
        /// The extra time steps run only at voxels of at least this edge, m.
        #[arg(long, default_value_t = 0.5)]
        dt_voxel_min: f64,
        /// Quadratures, comma-separated (byparts, midpoint).
        #[arg(long, value_delimiter = ',', default_value = "byparts,midpoint")]
        quadratures: Vec<String>,
        /// Window of the chatter count, s.
        #[arg(long, default_value_t = 300.0)]
        window: f64,
        /// Wall seconds of `covsim bench` per quadrature for the cost table (0: none).
        #[arg(long, default_value_t = 10.0)]
        bench_seconds: f64,
        /// Folder for the member runs.
        #[arg(long, default_value = "runs/convergence")]
        runs: PathBuf,
        /// The report to write (figures go to its folder's img/).
        #[arg(long, default_value = "docs/convergence.md")]
        out: PathBuf,
    },
    /// Animate a run's snapshots (a slice, or --view 3d) into a GIF, or an MP4 through ffmpeg.
    Animate(covsim::viz::cli_render::AnimateArgs),
    /// Plot a run: RUN_DIR/plots/{error,effort,separation,modes,trajectories}.png;
    /// or a sweep directory: DIR/plots/{times,effort,error}.png.
    Plot(covsim::viz::cli::PlotArgs),
    /// Overlay the error and effort curves of several runs; print a table.
    Compare(covsim::viz::cli::CompareArgs),
    /// Render a slice of the coverage field Q (or every snapshot with --frames).
    Render(covsim::viz::cli::RenderArgs),
    /// Regenerate docs/reproduction.md from the paper trials' run directories, or
    /// docs/ensembles.md from a sweep of them (--sweep).
    Report(covsim::viz::cli::ReportArgs),
    /// Run a sweep file: replicates with perturbed starts and varied scene keys,
    /// members in parallel (one thread each), each in OUT/runs/<config>-<replicate>/;
    /// then collect. A rerun skips finished members and resumes interrupted ones.
    Sweep(covsim::sweep::cli::SweepArgs),
    /// Collect a sweep directory: DIR/members.csv, DIR/sweep.json and a table of
    /// per-configuration statistics.
    Collect {
        /// The sweep directory (`covsim sweep --out`).
        dir: PathBuf,
    },
}

/// Arguments of `covsim run`.
#[derive(clap::Args)]
struct RunArgs {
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

fn positive_arg(name: &str, v: Option<f64>) -> Result<(), Error> {
    match v {
        Some(x) if !(x.is_finite() && x > 0.0) => Err(Error::Argument {
            arg: name.into(),
            msg: format!("must be a positive number, got {x}"),
        }),
        _ => Ok(()),
    }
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
    covsim::field::open_backend_with(
        backend_kind(backend),
        grid,
        scene.target,
        side,
        initial,
        clutter,
    )
}

fn backend_kind(b: BackendArg) -> covsim::field::BackendKind {
    match b {
        BackendArg::Cpu => covsim::field::BackendKind::Cpu,
        BackendArg::Gpu => covsim::field::BackendKind::Gpu,
        BackendArg::Auto => covsim::field::BackendKind::Auto,
    }
}

/// A flag raised by SIGINT, SIGTERM or SIGHUP, however many arrive: the run
/// (or every running sweep member) finishes its step, writes every output
/// and a checkpoint, and exits 130. A second signal changes nothing, since
/// GNU `timeout`, Slurm and CI runners signal the process and then its
/// group, so the second one is routine, not a user in a hurry (issue 32).
/// Only SIGKILL (or SIGQUIT, `Ctrl-\`) ends a run without its outputs; it
/// resumes from its last periodic checkpoint.
fn stop_flag() -> Result<Arc<AtomicBool>, Error> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .map_err(|e| Error::Other(e.to_string()))?;
    }
    Ok(stop)
}

fn cmd_run(a: RunArgs) -> Result<ExitCode, Error> {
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
            backend_kind(a.backend),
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
    println!(
        "  coverage C* {}, gradient quadrature {}",
        sc.target, sc.quadrature
    );
    let need = covsim::output::run::memory_need(&sc);
    let avail = covsim::output::run::available_memory();
    println!(
        "  memory   about {:.2} GiB for a run{}",
        need as f64 / (1u64 << 30) as f64,
        match avail {
            Some(a) if need > a => format!(
                ", more than the {:.2} GiB available: `covsim run` refuses it (--ignore-memory)",
                a as f64 / (1u64 << 30) as f64
            ),
            Some(a) => format!(" ({:.2} GiB available)", a as f64 / (1u64 << 30) as f64),
            None => String::new(),
        }
    );
    let mut rate = 0.0;
    // Agents mostly share their sensor: one integral per (R, α).
    let mut integrals = std::collections::HashMap::new();
    for (i, a) in sc.agents.iter().enumerate() {
        let fi = *integrals
            .entry((a.range.to_bits(), a.half_angle.to_bits()))
            .or_insert_with(|| footprint_integral(a.range, a.half_angle));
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
    let volume = match sc.world()? {
        Some(w) => {
            print_world(&sc, &w);
            w.counts().coverable as f64 * g.cell_volume()
        }
        None => g.volume(),
    };
    println!(
        "  bound    t_90 ≥ 0.9 V C* / Σ∫S dV = {:.0} s{initial}{}",
        0.9 * volume * sc.target / rate,
        if sc.has_clutter() {
            " (V: the coverable voxels)"
        } else {
            ""
        }
    );
    Ok(ExitCode::SUCCESS)
}

/// `covsim check`'s lines on obstacles, the region and what can be covered.
fn print_world(sc: &Scene, w: &covsim::scene::World) {
    let c = w.counts();
    let g = w.grid();
    for (i, o) in w.obstacles().iter().enumerate() {
        println!(
            "  obstacle {}  {} → {} voxels{}{}",
            i + 1,
            o.key,
            o.voxels,
            if o.clipped {
                ", partly outside the domain: clipped to it"
            } else {
                ""
            },
            if o.note.is_empty() {
                String::new()
            } else {
                format!(" ({})", o.note)
            }
        );
    }
    let pct = |n: usize| 100.0 * n as f64 / g.len() as f64;
    println!(
        "  voxels   solid {} ({:.1} %), free {}, outside the region {}, coverable {} ({:.1} %), uncoverable {}",
        c.solid,
        pct(c.solid),
        c.free,
        c.outside_region,
        c.coverable,
        pct(c.coverable),
        c.uncoverable
    );
    // Masks (solid, active, roadmap nodes) a bit each, the distance
    // transform and the roadmap's components 4 bytes each.
    let bits = 3.0 * g.len() as f64 / 8.0;
    let words = if w.clearance().is_some() {
        8.0 * g.len() as f64
    } else {
        0.0
    };
    println!(
        "  world    {:.1} MiB (masks, distance transform, roadmap), built in {:.2} s",
        (bits + words) / (1 << 20) as f64,
        w.build_seconds
    );
    for i in 0..sc.agents.len() {
        if !w.agent_on_roadmap(i) {
            println!(
                "  note     agent {} starts where the roadmap (free space inflated by r + {} m + h√3/2) does not reach: it takes no waypoints",
                i + 1,
                covsim::model::navigation::CONTACT_CLEARANCE
            );
        }
    }
}

fn cmd_adapters() -> Result<ExitCode, Error> {
    use covsim::field::gpu::{list_adapters, probe, AdapterSelector};
    let all = list_adapters();
    if all.is_empty() {
        println!("no adapters: wgpu sees no GPU and no software rasterizer (install mesa-vulkan-drivers for lavapipe)");
    }
    for a in &all {
        println!("{}", a.label());
    }
    let pick = |sel: &AdapterSelector| {
        probe(sel).map_or_else(
            |e| format!("none ({})", e.to_string().lines().next().unwrap_or("")),
            |a| a.label(),
        )
    };
    println!("--backend gpu  → {}", pick(&AdapterSelector::any()));
    println!(
        "--backend auto → {}",
        match probe(&AdapterSelector::hardware_only()) {
            Ok(a) => a.label(),
            Err(_) => "the CPU backend (no hardware GPU)".into(),
        }
    );
    Ok(ExitCode::SUCCESS)
}

/// Without `XDG_RUNTIME_DIR`, probing adapters makes the Vulkan/EGL loaders
/// print `error: XDG_RUNTIME_DIR is invalid or not set in the environment.`
/// (twice), which reads as a failure of covsim: give the process a private
/// one (mode 0700 under the temp folder) before any thread starts.
#[cfg(unix)]
fn ensure_runtime_dir() {
    use std::os::unix::fs::PermissionsExt;
    let valid =
        std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| std::path::Path::new(&d).is_dir());
    if valid {
        return;
    }
    // SAFETY: getuid has no preconditions.
    let uid = unsafe { libc::getuid() };
    let dir = std::env::temp_dir().join(format!("covsim-runtime-{uid}"));
    if std::fs::create_dir_all(&dir).is_ok()
        && std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).is_ok()
    {
        // Single-threaded here: nothing reads the environment concurrently.
        std::env::set_var("XDG_RUNTIME_DIR", &dir);
    }
}

fn main() -> ExitCode {
    // Die quietly on a closed pipe (`covsim check … | head`) instead of panicking.
    #[cfg(unix)]
    // SAFETY: setting a signal disposition to its default before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    #[cfg(unix)]
    ensure_runtime_dir();
    // The main thread joins rayon's pool, so the per-step parallel loops run
    // here and on the other workers without a hand-off to the pool each step.
    let _ = rayon::ThreadPoolBuilder::new()
        .use_current_thread()
        .build_global();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if !e.use_stderr() => e.exit(), // --help, --version
        Err(e) => {
            // One line, like every other error (exit 2: bad command line).
            let text = e.render().to_string();
            let para: Vec<&str> = text
                .lines()
                .map(str::trim)
                .take_while(|l| !l.is_empty())
                .collect();
            eprintln!("{} (see --help)", para.join(" "));
            return ExitCode::from(2);
        }
    };
    // A bad COVSIM_ISA is refused before any command starts (the CPU
    // backend reads it when it opens; a sweep would otherwise fail member
    // by member).
    if let Err(e) = covsim::field::batch_kernel::Isa::from_env() {
        eprintln!("error: {e}");
        return ExitCode::from(2);
    }
    let res = match cli.command {
        Command::Run(a) => cmd_run(a),
        Command::Check { scene } => cmd_check(scene),
        Command::Adapters => cmd_adapters(),
        Command::Bench(a) => covsim::bench::cli::bench(a).map(|()| ExitCode::SUCCESS),
        Command::Study {
            scene,
            voxels,
            dts,
            dt_voxel_min,
            quadratures,
            window,
            bench_seconds,
            runs,
            out,
        } => (|| {
            let quadratures = covsim::bench::cli::parse_quadratures(&quadratures)?;
            for (name, v) in [("--voxels", &voxels), ("--dts", &dts)] {
                if v.is_empty() || v.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
                    return Err(Error::Argument {
                        arg: name.into(),
                        msg: "give positive numbers".into(),
                    });
                }
            }
            positive_arg("--window", Some(window))?;
            // The cost per step of each quadrature, measured in one run.
            let name = scene
                .file_name()
                .and_then(|n| n.to_str())
                .unwrap_or("")
                .to_string();
            let cost_table =
                if bench_seconds > 0.0 && covsim::bench::MATRIX.contains(&name.as_str()) {
                    let rows = covsim::bench::run_bench(&covsim::bench::BenchOptions {
                        backends: vec![covsim::field::BackendKind::Cpu],
                        quadratures: quadratures.clone(),
                        scenes_dir: scene
                            .parent()
                            .unwrap_or_else(|| std::path::Path::new("."))
                            .to_path_buf(),
                        only: vec![name],
                        seconds: bench_seconds,
                    })?;
                    Some(covsim::bench::markdown(&rows))
                } else {
                    None
                };
            let o = covsim::viz::study::StudyOptions {
                scene,
                runs_dir: runs,
                out,
                voxels,
                dts,
                dt_voxel_min,
                quadratures,
                window,
                cost_table,
            };
            let rows = covsim::viz::study::write_study(&o)?;
            eprintln!(
                "study: {} configurations, report {}",
                rows.len(),
                o.out.display()
            );
            Ok(ExitCode::SUCCESS)
        })(),
        Command::Plot(a) => covsim::viz::cli::plot(&a).map(|_| ExitCode::SUCCESS),
        Command::Compare(a) => covsim::viz::cli::compare(&a).map(|_| ExitCode::SUCCESS),
        Command::Render(a) => covsim::viz::cli::render(&a).map(|_| ExitCode::SUCCESS),
        Command::Animate(a) => covsim::viz::cli_render::animate(&a).map(|_| ExitCode::SUCCESS),
        Command::Report(a) => covsim::viz::cli::report(&a).map(|_| ExitCode::SUCCESS),
        Command::Sweep(a) => stop_flag()
            .and_then(|stop| covsim::sweep::cli::sweep(&a, &stop))
            .map(ExitCode::from),
        Command::Collect { dir } => covsim::sweep::cli::collect(&dir).map(|_| ExitCode::SUCCESS),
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
