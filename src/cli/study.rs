//! `covsim study`: the grid-convergence study's arguments.

use std::path::PathBuf;
use std::process::ExitCode;

use covsim::Error;

use super::positive_arg;

/// The arguments of `covsim study`.
#[derive(clap::Args)]
pub struct StudyArgs {
    /// Scene file (TOML).
    #[arg(default_value = "scenes/paper-control.toml")]
    pub scene: PathBuf,
    /// Voxel edges, m, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,0.5,0.25")]
    pub voxels: Vec<f64>,
    /// Time steps, s, comma-separated; the first runs at every voxel size.
    #[arg(long, value_delimiter = ',', default_value = "0.1,0.05")]
    pub dts: Vec<f64>,
    /// The extra time steps run only at voxels of at least this edge, m.
    #[arg(long, default_value_t = 0.5)]
    pub dt_voxel_min: f64,
    /// Quadratures, comma-separated (byparts, midpoint).
    #[arg(long, value_delimiter = ',', default_value = "byparts,midpoint")]
    pub quadratures: Vec<String>,
    /// Window of the chatter count, s.
    #[arg(long, default_value_t = 300.0)]
    pub window: f64,
    /// Wall seconds of `covsim bench` per quadrature for the cost table (0: none).
    #[arg(long, default_value_t = 10.0)]
    pub bench_seconds: f64,
    /// Folder for the member runs.
    #[arg(long, default_value = "runs/convergence")]
    pub runs: PathBuf,
    /// The report to write (figures go to its folder's img/).
    #[arg(long, default_value = "docs/convergence.md")]
    pub out: PathBuf,
}

/// Run `covsim study`.
pub fn study(a: StudyArgs) -> Result<ExitCode, Error> {
    let StudyArgs {
        scene,
        voxels,
        dts,
        dt_voxel_min,
        quadratures,
        window,
        bench_seconds,
        runs,
        out,
    } = a;
    let quadratures = super::bench::parse_quadratures(&quadratures)?;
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
    let cost_table = if bench_seconds > 0.0 && covsim::bench::MATRIX.contains(&name.as_str()) {
        let rows = covsim::bench::run_bench(&covsim::bench::BenchOptions {
            backends: vec![covsim::field::Backend::Cpu],
            quadratures: quadratures.clone(),
            scenes_dir: scene
                .parent()
                .unwrap_or_else(|| std::path::Path::new("."))
                .to_path_buf(),
            only: vec![name],
            seconds: bench_seconds,
            controllers: Vec::new(),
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
}
