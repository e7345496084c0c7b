//! `covsim sweep` and `covsim collect`: their arguments, turned into
//! [`covsim::sweep::SweepOptions`], and what collect prints.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use covsim::field::BackendKind;
use covsim::sweep::{PlanOptions, Shard, SweepOptions};
use covsim::Error;

/// The field backend of every member.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendArg {
    /// The CPU reference backend, one thread per member.
    Cpu,
    /// A wgpu adapter; `--gpu-batch` members share it, one submission per round.
    Gpu,
    /// A hardware GPU if there is one, else the CPU (decided once).
    Auto,
}

/// `covsim sweep SWEEP.toml`.
#[derive(clap::Args, Clone, Debug)]
pub struct SweepArgs {
    /// Sweep file (TOML).
    pub sweep: PathBuf,
    /// Sweep directory (default: runs/<sweep file name>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Field backend of every member.
    #[arg(long, value_enum, default_value = "cpu")]
    pub backend: BackendArg,
    /// Members run at once on the CPU, one thread each [default: the number of cores].
    #[arg(long)]
    pub jobs: Option<usize>,
    /// On the GPU: members stepped together on one device, their queries of
    /// a round in one submission (each member still equals its solo GPU run).
    #[arg(long, default_value_t = 32)]
    pub gpu_batch: usize,
    /// On the GPU: split each batch into this many cohorts, each with a
    /// server thread and rounds of its own, so that while one cohort's
    /// round is on the GPU the others' members compute (results unchanged).
    #[arg(long, default_value_t = 1)]
    pub gpu_cohorts: usize,
    /// Run only shard I of N (0 ≤ I < N): the members k with k mod N = I.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Record interval of every member, simulated seconds.
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    pub record_every: f64,
    /// Checkpoint interval of every member, simulated seconds.
    #[arg(long, allow_hyphen_values = true, default_value_t = covsim::output::run::DEFAULT_CHECKPOINT_EVERY)]
    pub checkpoint_every: f64,
    /// Do not collect at the end (one shard of many: run `covsim collect` after).
    #[arg(long)]
    pub no_collect: bool,
    /// No progress bar and no line per member.
    #[arg(long)]
    pub quiet: bool,
    /// Go on when the filesystem lacks the space the plan's disk estimate says
    /// the members may take.
    #[arg(long)]
    pub ignore_disk: bool,
    /// Run even when the members running at once may need more memory than
    /// this machine has available.
    #[arg(long)]
    pub ignore_memory: bool,
}

impl From<BackendArg> for BackendKind {
    fn from(b: BackendArg) -> BackendKind {
        match b {
            BackendArg::Cpu => BackendKind::Cpu,
            BackendArg::Gpu => BackendKind::Gpu,
            BackendArg::Auto => BackendKind::Auto,
        }
    }
}

/// Run `covsim sweep`; returns its exit status (see [`covsim::sweep::sweep`]).
pub fn sweep(a: SweepArgs, stop: &AtomicBool) -> Result<u8, Error> {
    let mut o = SweepOptions {
        out: a.out,
        backend: a.backend.into(),
        jobs: a.jobs,
        gpu_batch: a.gpu_batch,
        gpu_cohorts: a.gpu_cohorts,
        shard: Shard { index: 0, count: 1 },
        run: PlanOptions {
            record_every: a.record_every,
            checkpoint_every: a.checkpoint_every,
        },
        collect: !a.no_collect,
        quiet: a.quiet,
        ignore_disk: a.ignore_disk,
        ignore_memory: a.ignore_memory,
    };
    // The options are checked before `--shard`, as they always were.
    o.check()?;
    if let Some(s) = &a.shard {
        o.shard = Shard::parse(s)?;
    }
    covsim::sweep::sweep(&a.sweep, &o, stop)
}

/// Run `covsim collect DIR`: write and print the statistics. A fit's top
/// folder (run by shards: each stops at a stage another shard has not
/// finished) collects each stage begun, and says how to go on.
pub fn collect(dir: &Path) -> Result<(), Error> {
    if covsim::sweep::fit::is_fit_dir(dir) {
        let stages = covsim::sweep::fit::collect_stages(dir)?;
        let mut done = true;
        for (name, c) in &stages {
            println!("## stage {name}\n");
            print!("{}", covsim::sweep::collect::table(&c.report));
            println!();
            done &= c.report.unfinished.is_empty();
            eprintln!(
                "wrote {}/{{members.csv,sweep.json}}",
                dir.join(name).display()
            );
        }
        if !(done && stages.len() == 3 && dir.join("fit.json").is_file()) {
            eprintln!(
                "a fit whose stages are not all done: run the same sweep again (every shard, or `covsim sweep FIT.toml --out {}`) to go on to the next stage and write fit.json",
                dir.display()
            );
        }
        return Ok(());
    }
    let c = covsim::sweep::collect::collect(dir)?;
    print!("{}", covsim::sweep::collect::table(&c.report));
    eprintln!(
        "wrote {} and {}",
        dir.join("members.csv").display(),
        dir.join("sweep.json").display()
    );
    Ok(())
}
