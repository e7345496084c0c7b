//! `covsim bench`'s choice between the scene matrix ([`super::run_bench`]),
//! the GPU batch rows ([`super::batch`]) and the sweep rows
//! ([`super::members`]), checked and run from plain options; the binary's
//! `src/cli/bench.rs` parses the command line into a [`BenchMode`].

use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::scene::Scene;

use super::BenchOptions;

/// What `covsim bench` measures.
#[derive(Clone, Debug)]
pub enum BenchMode {
    /// The sweep rows (`--members`): quick × 64 and paper-control × 16 members.
    Members {
        /// Folder of the scenes.
        scenes_dir: PathBuf,
        /// Steps per member (`None`: the default, 50).
        steps: Option<usize>,
        /// Whether to measure the GPU too.
        gpu: bool,
    },
    /// The scene matrix on each backend and quadrature.
    Matrix(BenchOptions),
    /// `--batch`: B members on one GPU context against the CPU backend.
    Batch(BatchBenchOptions),
}

/// Options of the `--batch` rows.
#[derive(Clone, Debug)]
pub struct BatchBenchOptions {
    /// Folder of the scenes.
    pub scenes_dir: PathBuf,
    /// The scene's name (`.toml` optional; `None`: paper-control).
    pub scene: Option<String>,
    /// The batch sizes to measure.
    pub sizes: Vec<usize>,
    /// Steps each member makes.
    pub steps: usize,
    /// Cohort counts to split each batch into.
    pub cohorts: Vec<usize>,
}

/// What one `covsim bench` measured: its markdown table and its rows.
#[derive(Clone, Debug)]
pub struct BenchReport {
    /// The table `covsim bench` prints.
    pub markdown: String,
    /// The rows as `--json` writes them (pretty JSON).
    pub json: String,
}

impl BenchReport {
    fn of<T: serde::Serialize>(markdown: String, rows: &[T]) -> Result<BenchReport, Error> {
        let json = super::json_text(rows)?;
        Ok(BenchReport { markdown, json })
    }

    /// Write the rows as JSON (`--json PATH`).
    pub fn write_json(&self, path: &Path) -> Result<(), Error> {
        crate::atomic::write_atomic(path, |w| std::io::Write::write_all(w, self.json.as_bytes()))
    }
}

/// Run `covsim bench` as `mode` says.
pub fn bench(mode: BenchMode) -> Result<BenchReport, Error> {
    match mode {
        BenchMode::Members {
            scenes_dir,
            steps,
            gpu,
        } => {
            let (rows, rt) = super::members::run_members_bench(&scenes_dir, steps, gpu)?;
            BenchReport::of(super::members::markdown(&rows, &rt), &rows)
        }
        BenchMode::Matrix(o) => {
            let rows = matrix(o)?;
            BenchReport::of(super::markdown(&rows), &rows)
        }
        BenchMode::Batch(o) => {
            let rows = batch(o)?;
            BenchReport::of(super::batch::markdown(&rows), &rows)
        }
    }
}

/// `--seconds` must be a positive number.
pub fn check_seconds(seconds: f64) -> Result<(), Error> {
    if seconds.is_finite() && seconds > 0.0 {
        Ok(())
    } else {
        Err(Error::Argument {
            arg: "--seconds".into(),
            msg: format!("must be a positive number, got {seconds}"),
        })
    }
}

/// The scene matrix on each backend and quadrature.
fn matrix(mut o: BenchOptions) -> Result<Vec<super::BenchRow>, Error> {
    check_seconds(o.seconds)?;
    // `paper-control` names `paper-control.toml`.
    o.only = o
        .only
        .into_iter()
        .map(|s| {
            if s.ends_with(".toml") {
                s
            } else {
                format!("{s}.toml")
            }
        })
        .collect();
    for s in &o.only {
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
    super::run_bench(&o)
}

/// `--batch`: B members on one GPU context against the CPU backend.
fn batch(o: BatchBenchOptions) -> Result<Vec<super::batch::BatchRow>, Error> {
    if o.sizes.contains(&0) || o.steps == 0 {
        return Err(Error::Argument {
            arg: "--batch".into(),
            msg: "give positive member counts and --batch-steps".into(),
        });
    }
    if o.cohorts.is_empty() || o.cohorts.contains(&0) {
        return Err(Error::Argument {
            arg: "--cohorts".into(),
            msg: "give positive cohort counts".into(),
        });
    }
    let name = o
        .scene
        .as_deref()
        .map(|s| s.trim_end_matches(".toml").to_string())
        .unwrap_or_else(|| "paper-control".into());
    let scene = Scene::load(&o.scenes_dir.join(format!("{name}.toml")))?;
    super::batch::run_batch_bench(
        &format!("{name}.toml"),
        &scene,
        &o.sizes,
        &o.cohorts,
        o.steps,
    )
}
