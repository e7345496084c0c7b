//! The `covsim` command line: `run`, `check`, and the tools around a run.

mod cli;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Energy-aware 3-D dynamic coverage by power-constrained UAV teams
/// (Bentz & Panagou, ICUAS 2017), on the CPU or any GPU.
#[derive(Parser)]
#[command(name = "covsim", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scene and write summary.json, metrics.csv, trajectory.csv, field.npy
    /// (and a checkpoint); or continue a run with --resume.
    Run(cli::run::RunArgs),
    /// Validate a scene and print what it implies.
    Check {
        /// Scene file (TOML).
        scene: PathBuf,
    },
    /// List the GPU adapters wgpu sees (honouring WGPU_BACKEND) and which one each backend choice takes.
    Adapters,
    /// Benchmark the scene matrix on every available backend.
    Bench(cli::bench::BenchArgs),
    /// Grid-convergence study of a scene: runs it at several voxel sizes, time
    /// steps and quadratures and writes a report with t_90, t_99, chatter and
    /// first-step bias (docs/convergence.md).
    Study(cli::study::StudyArgs),
    /// Animate a run's snapshots (a slice, or --view 3d) into a GIF, or an MP4 through ffmpeg.
    Animate(cli::viz::AnimateArgs),
    /// Plot a run: RUN_DIR/plots/{error,effort,separation,modes,trajectories}.png;
    /// or a sweep directory: DIR/plots/{times,effort,error}.png.
    Plot(cli::viz::PlotArgs),
    /// Overlay the error and effort curves of several runs; print a table.
    Compare(cli::viz::CompareArgs),
    /// Render a slice of the coverage field Q (or every snapshot with --frames).
    Render(cli::viz::RenderArgs),
    /// Regenerate docs/reproduction.md from the paper trials' run directories, or
    /// docs/ensembles.md from a sweep of them (--sweep).
    Report(cli::viz::ReportArgs),
    /// Run a sweep file: replicates with perturbed starts and varied scene keys,
    /// members in parallel (one thread each), each in OUT/runs/<config>-<replicate>/;
    /// then collect. A rerun skips finished members and resumes interrupted ones.
    Sweep(cli::sweep::SweepArgs),
    /// Collect a sweep directory: DIR/members.csv, DIR/sweep.json and a table of
    /// per-configuration statistics.
    Collect {
        /// The sweep directory (`covsim sweep --out`).
        dir: PathBuf,
    },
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
        Command::Run(a) => cli::run::run_command(a),
        Command::Check { scene } => cli::check::cmd_check(scene),
        Command::Adapters => cli::check::cmd_adapters(),
        Command::Bench(a) => cli::bench::bench(a).map(|()| ExitCode::SUCCESS),
        Command::Study(a) => cli::study::study(a),
        Command::Plot(a) => cli::viz::plot(a).map(|()| ExitCode::SUCCESS),
        Command::Compare(a) => cli::viz::compare(a).map(|()| ExitCode::SUCCESS),
        Command::Render(a) => cli::viz::render(a).map(|()| ExitCode::SUCCESS),
        Command::Animate(a) => cli::viz::animate(a).map(|()| ExitCode::SUCCESS),
        Command::Report(a) => cli::viz::report(a).map(|()| ExitCode::SUCCESS),
        Command::Sweep(a) => cli::stop_flag()
            .and_then(|stop| cli::sweep::sweep(a, &stop))
            .map(ExitCode::from),
        Command::Collect { dir } => cli::sweep::collect(&dir).map(|()| ExitCode::SUCCESS),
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
