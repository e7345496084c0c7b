//! The `sweep` and `collect` subcommands: their clap arguments and entry
//! points (`main` embeds [`SweepArgs`] and calls [`sweep`] or [`collect`]).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use super::collect::{collect as collect_dir, table};
use super::{
    run_sweep, GpuBatchExecutor, MemberRunOptions, PlanOptions, PoolExecutor, Shard, Sweep,
    SweepExecutor, SweepOptions,
};
use crate::error::Error;
use crate::field::gpu::AdapterSelector;
use crate::field::BackendKind;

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
    #[arg(long, allow_hyphen_values = true, default_value_t = crate::output::run::DEFAULT_CHECKPOINT_EVERY)]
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

fn positive(arg: &str, v: f64) -> Result<(), Error> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::Argument {
            arg: arg.into(),
            msg: format!("must be a positive number, got {v}"),
        })
    }
}

/// `auto` decided once for the whole sweep, not once per member.
fn resolve_backend(b: BackendArg) -> BackendKind {
    match b {
        BackendArg::Cpu => BackendKind::Cpu,
        BackendArg::Gpu => BackendKind::Gpu,
        BackendArg::Auto => {
            use crate::field::gpu::{probe, AdapterSelector};
            match probe(&AdapterSelector::hardware_only()) {
                Ok(_) => BackendKind::Auto,
                Err(e) => {
                    let why = e.to_string();
                    eprintln!(
                        "note: --backend auto: using the CPU backend ({})",
                        why.lines().next().unwrap_or("no hardware GPU")
                    );
                    BackendKind::Cpu
                }
            }
        }
    }
}

/// Run `covsim sweep`; `stop` is the signal flag. The exit status: 0 done,
/// 2 a bad input or members refused for their input (a locked directory),
/// 1 members failed otherwise, 130 interrupted (members checkpointed).
pub fn sweep(a: &SweepArgs, stop: &AtomicBool) -> Result<u8, Error> {
    positive("--record-every", a.record_every)?;
    positive("--checkpoint-every", a.checkpoint_every)?;
    if a.gpu_batch == 0 {
        return Err(Error::Argument {
            arg: "--gpu-batch".into(),
            msg: "must be at least 1".into(),
        });
    }
    if a.gpu_cohorts == 0 {
        return Err(Error::Argument {
            arg: "--gpu-cohorts".into(),
            msg: "must be at least 1".into(),
        });
    }
    if a.jobs == Some(0) {
        return Err(Error::Argument {
            arg: "--jobs".into(),
            msg: "must be at least 1".into(),
        });
    }
    let shard = match &a.shard {
        Some(s) => Shard::parse(s)?,
        None => Shard { index: 0, count: 1 },
    };
    let sw = Sweep::load(&a.sweep)?;
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let member = MemberRunOptions {
        backend: resolve_backend(a.backend),
        record_every: a.record_every,
        checkpoint_every: a.checkpoint_every,
    };
    // Members held in memory at once: --jobs on the CPU, a batch on the GPU.
    let at_once = if member.backend == BackendKind::Cpu {
        jobs.min(sw.len())
    } else {
        a.gpu_batch.min(sw.len())
    };
    for c in &sw.configs {
        crate::output::run::check_memory(&c.scene, at_once, a.ignore_memory)?;
    }
    // The CPU backend's instruction set (COVSIM_ISA), before any member
    // starts rather than in each.
    crate::field::batch_kernel::Isa::from_env()?;
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(a.sweep.file_stem().unwrap_or_default()));
    let pool = PoolExecutor { jobs, member };
    let batched = |selector| GpuBatchExecutor {
        batch: a.gpu_batch,
        cohorts: a.gpu_cohorts,
        selector,
        member,
        quiet: a.quiet,
    };
    let how = match member.backend {
        BackendKind::Cpu => format!("{jobs} job(s)"),
        _ => format!("GPU batches of up to {}", a.gpu_batch),
    };
    let exec: Box<dyn SweepExecutor> = match member.backend {
        BackendKind::Cpu => Box::new(pool),
        BackendKind::Gpu => Box::new(batched(AdapterSelector::any())),
        BackendKind::Auto => Box::new(batched(AdapterSelector::hardware_only())),
    };
    let opts = SweepOptions {
        out: out.clone(),
        shard,
        quiet: a.quiet,
        run: PlanOptions {
            record_every: a.record_every,
            checkpoint_every: a.checkpoint_every,
        },
        ignore_disk: a.ignore_disk,
    };
    let started = std::time::Instant::now();
    if sw.fit.is_some() {
        return super::fit::run_fit_cli(&sw, &opts, exec.as_ref(), stop, started);
    }
    let res = run_sweep(&sw, &opts, exec.as_ref(), stop)?;
    let of = if shard.count > 1 {
        format!(" (shard {}/{})", shard.index, shard.count)
    } else {
        String::new()
    };
    let redone = if res.redone > 0 {
        format!(
            " ({} of them run again: an output was missing or corrupt)",
            res.redone
        )
    } else {
        String::new()
    };
    eprintln!(
        "{}: {} members{of}: {} ran{redone}, {} resumed, {} already done, {} interrupted, {} failed; {:.1} s with {how}",
        out.display(),
        res.members,
        res.ran,
        res.resumed,
        res.skipped,
        res.interrupted,
        res.failed.len(),
        started.elapsed().as_secs_f64()
    );
    // Every member's error, before anything else can fail (a collect).
    if a.quiet {
        for (name, e) in &res.failed {
            eprintln!("{name}: error: {e}");
        }
    }
    if res.interrupted > 0 && stop.load(Ordering::Relaxed) {
        eprintln!(
            "interrupted: running members were checkpointed; the same command continues them"
        );
        return Ok(130);
    }
    if !a.no_collect {
        match collect_dir(&out) {
            Ok(c) => print!("{}", table(&c.report)),
            Err(e) if res.failed.is_empty() => return Err(e),
            Err(e) => eprintln!("error: collect: {e}"),
        }
    }
    if let Some((name, e)) = res.failed.first() {
        eprintln!("error: member {name}: {e}");
        if res.failed.len() > 1 {
            eprintln!("({} more members failed; see above)", res.failed.len() - 1);
        }
        return Ok(if res.failed.iter().all(|(_, e)| e.is_input()) {
            2
        } else {
            1
        });
    }
    Ok(0)
}

/// Run `covsim collect DIR`: write and print the statistics.
pub fn collect(dir: &Path) -> Result<(), Error> {
    let c = collect_dir(dir)?;
    print!("{}", table(&c.report));
    eprintln!(
        "wrote {} and {}",
        dir.join("members.csv").display(),
        dir.join("sweep.json").display()
    );
    Ok(())
}
