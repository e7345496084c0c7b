//! `covsim bench`: its arguments and the choice between the scene matrix
//! ([`super::run_bench`]), the GPU batch rows (`--batch`,
//! [`super::batch`]) and the sweep rows (`--members`, [`super::members`]).
//! The binary only parses and hands over.

use std::path::PathBuf;

use crate::error::Error;
use crate::field::BackendKind;
use crate::model::quadrature::Quadrature;
use crate::scene::Scene;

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

/// Run `covsim bench` as `a` says: print its table, and write its JSON
/// where `--json` asks.
pub fn bench(a: BenchArgs) -> Result<(), Error> {
    if a.members {
        let gpu = a.backends.iter().any(|b| b != "cpu");
        let (rows, rt) = super::members::run_members_bench(&a.scenes_dir, a.member_steps, gpu)?;
        print!("{}", super::members::markdown(&rows, &rt));
        a.json
            .as_deref()
            .map_or(Ok(()), |p| super::write_json(p, &rows))
    } else if a.batch.is_empty() {
        matrix(a)
    } else {
        batch(a)
    }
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

/// The scene matrix on each backend and quadrature.
fn matrix(a: BenchArgs) -> Result<(), Error> {
    if !(a.seconds.is_finite() && a.seconds > 0.0) {
        return Err(Error::Argument {
            arg: "--seconds".into(),
            msg: format!("must be a positive number, got {}", a.seconds),
        });
    }
    let kinds = a
        .backends
        .iter()
        .map(|b| match b.as_str() {
            "cpu" => Ok(BackendKind::Cpu),
            "gpu" => Ok(BackendKind::Gpu),
            other => Err(Error::Argument {
                arg: "--backends".into(),
                msg: format!("unknown backend `{other}` (cpu, gpu)"),
            }),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let quadratures = parse_quadratures(&a.quadratures)?;
    // `paper-control` names `paper-control.toml`.
    let scenes: Vec<String> = a
        .scenes
        .into_iter()
        .map(|s| {
            if s.ends_with(".toml") {
                s
            } else {
                format!("{s}.toml")
            }
        })
        .collect();
    for s in &scenes {
        if !super::MATRIX.contains(&s.as_str()) && !super::OBSTACLE_SCENES.contains(&s.as_str()) {
            return Err(Error::Argument {
                arg: "--scenes".into(),
                msg: format!(
                    "`{s}` is not in the matrix {:?} or the obstacle scenes {:?}",
                    super::MATRIX,
                    super::OBSTACLE_SCENES
                ),
            });
        }
    }
    let rows = super::run_bench(&super::BenchOptions {
        backends: kinds,
        quadratures,
        scenes_dir: a.scenes_dir,
        only: scenes,
        seconds: a.seconds,
    })?;
    print!("{}", super::markdown(&rows));
    a.json
        .as_deref()
        .map_or(Ok(()), |p| super::write_json(p, &rows))
}

/// `--batch`: B members on one GPU context against the CPU backend.
fn batch(a: BenchArgs) -> Result<(), Error> {
    if a.batch.contains(&0) || a.batch_steps == 0 {
        return Err(Error::Argument {
            arg: "--batch".into(),
            msg: "give positive member counts and --batch-steps".into(),
        });
    }
    if a.cohorts.is_empty() || a.cohorts.contains(&0) {
        return Err(Error::Argument {
            arg: "--cohorts".into(),
            msg: "give positive cohort counts".into(),
        });
    }
    let name = a
        .scenes
        .first()
        .map(|s| s.trim_end_matches(".toml").to_string())
        .unwrap_or_else(|| "paper-control".into());
    let scene = Scene::load(&a.scenes_dir.join(format!("{name}.toml")))?;
    let rows = super::batch::run_batch_bench(
        &format!("{name}.toml"),
        &scene,
        &a.batch,
        &a.cohorts,
        a.batch_steps,
    )?;
    print!("{}", super::batch::markdown(&rows));
    a.json
        .as_deref()
        .map_or(Ok(()), |p| super::write_json(p, &rows))
}
