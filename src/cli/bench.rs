//! `covsim bench`: its arguments, turned into a [`covsim::bench::BenchMode`]
//! (the names of backends and quadratures parsed here), and what it prints.

use std::path::PathBuf;

use covsim::bench::{BatchBenchOptions, BenchMode, BenchOptions};
use covsim::field::Backend;
use covsim::model::quadrature::Quadrature;
use covsim::scene::ControllerKind;
use covsim::Error;

/// The arguments of `covsim bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Backends to compare, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "cpu,gpu")]
    pub backends: Vec<String>,
    /// Gradient quadratures to time, comma-separated (byparts, midpoint).
    #[arg(long, value_delimiter = ',', default_value = "byparts,midpoint")]
    pub quadratures: Vec<String>,
    /// Also write the results as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Only these scenes of the matrix or of the obstacle scenes (file names, `.toml` optional), comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub scenes: Vec<String>,
    /// Folder holding the matrix's scenes.
    #[arg(long, default_value = "scenes")]
    pub scenes_dir: PathBuf,
    /// Wall seconds of stepping per scene and backend.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Also time these controller kinds on paper-control, after its paper
    /// row in the same run (comma-separated; `all`: every baseline), with
    /// each one's time per step against paper's.
    #[arg(long, value_delimiter = ',')]
    pub controllers: Vec<String>,
    /// Instead of the matrix: step this many copies of the (first) scene
    /// together on one GPU context, one submission per round, for each
    /// size given (comma-separated), against one member on the CPU backend and one member per core at once.
    #[arg(long, value_delimiter = ',')]
    pub batch: Vec<usize>,
    /// Steps each member makes in a `--batch` measurement.
    #[arg(long, default_value_t = 200)]
    pub batch_steps: usize,
    /// `--batch` only: split each batch into this many cohorts, each
    /// with a server thread and rounds of its own, for each count given
    /// (comma-separated): while one cohort's round is on the GPU, the
    /// others compute.
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub cohorts: Vec<usize>,
    /// Instead of the matrix: the sweep rows (quick × 64, paper-control ×
    /// 16 members) on each backend, sequential against parallel (CPU) or
    /// batched (GPU), and the GPU adapter's round trip.
    #[arg(long)]
    pub members: bool,
    /// Steps each member makes in a `--members` measurement (default:
    /// 50). Few steps weigh each member's setup (field allocation, E0) in;
    /// a sweep member makes tens of thousands.
    #[arg(long)]
    pub member_steps: Option<usize>,
}

/// `--quadratures byparts,midpoint`.
pub fn parse_quadratures(names: &[String]) -> Result<Vec<Quadrature>, Error> {
    names
        .iter()
        .map(|q| {
            Quadrature::parse(q).ok_or_else(|| Error::Argument {
                arg: "--quadratures".into(),
                msg: format!("unknown quadrature `{q}` (byparts, midpoint)"),
            })
        })
        .collect()
}

/// `--controllers lawnmower,lloyd` or `all`.
fn parse_controllers(names: &[String]) -> Result<Vec<ControllerKind>, Error> {
    let mut out = Vec::new();
    for n in names {
        if n == "all" {
            out.extend(ControllerKind::ALL);
            continue;
        }
        out.push(ControllerKind::parse(n).ok_or_else(|| Error::Argument {
            arg: "--controllers".into(),
            msg: format!(
                "unknown controller kind `{n}` ({}, all)",
                ControllerKind::ALL.map(|k| k.name()).join(", ")
            ),
        })?);
    }
    Ok(out)
}

/// `--backends cpu,gpu`.
fn parse_backends(names: &[String]) -> Result<Vec<Backend>, Error> {
    names
        .iter()
        .map(|b| {
            Backend::parse(b).ok_or_else(|| Error::Argument {
                arg: "--backends".into(),
                msg: format!("unknown backend `{b}` (cpu, gpu)"),
            })
        })
        .collect()
}

/// What `a` asks to measure.
fn mode(a: BenchArgs) -> Result<BenchMode, Error> {
    Ok(if a.members {
        BenchMode::Members {
            scenes_dir: a.scenes_dir,
            steps: a.member_steps,
            gpu: a.backends.iter().any(|b| b != "cpu"),
        }
    } else if a.batch.is_empty() {
        // `--seconds` is refused before the names, as it always was.
        covsim::bench::command::check_seconds(a.seconds)?;
        BenchMode::Matrix(BenchOptions {
            backends: parse_backends(&a.backends)?,
            quadratures: parse_quadratures(&a.quadratures)?,
            scenes_dir: a.scenes_dir,
            only: a.scenes,
            seconds: a.seconds,
            controllers: parse_controllers(&a.controllers)?,
        })
    } else {
        BenchMode::Batch(BatchBenchOptions {
            scenes_dir: a.scenes_dir,
            scene: a.scenes.into_iter().next(),
            sizes: a.batch,
            steps: a.batch_steps,
            cohorts: a.cohorts,
        })
    })
}

/// Run `covsim bench`: print its table, and write its JSON where `--json` asks.
pub fn bench(a: BenchArgs) -> Result<(), Error> {
    let json = a.json.clone();
    let report = covsim::bench::bench(mode(a)?)?;
    print!("{}", report.markdown);
    json.as_deref().map_or(Ok(()), |p| report.write_json(p))
}
