//! `covsim sweep` and `covsim collect` as library calls: [`SweepOptions`]
//! (plain options; the binary's `src/cli/sweep.rs` turns its arguments into
//! them, Python's `run_sweep` builds them too) and [`sweep`], which runs
//! the members and collects.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use super::collect::{collect as collect_dir, table};
use super::{
    run_sweep, GpuBatchExecutor, MemberRunOptions, PlanOptions, PoolExecutor, Shard, Sweep,
    SweepExecutor,
};
use crate::error::Error;
use crate::field::gpu::AdapterSelector;
use crate::field::BackendKind;

/// The options of `covsim sweep SWEEP.toml` (everything but the sweep
/// file); [`SweepOptions::default`] has every default of the command line.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepOptions {
    /// Sweep directory (default: runs/<sweep file name>).
    pub out: Option<PathBuf>,
    /// Field backend of every member (`auto` is decided once for the sweep).
    pub backend: BackendKind,
    /// Members run at once on the CPU, one thread each (default: the number of cores).
    pub jobs: Option<usize>,
    /// On the GPU: members stepped together on one device.
    pub gpu_batch: usize,
    /// On the GPU: cohorts per batch, each with a server thread and rounds of its own.
    pub gpu_cohorts: usize,
    /// This process's part of the members.
    pub shard: Shard,
    /// The members' run options that shape their outputs (in `plan.json`):
    /// record and checkpoint intervals, simulated seconds.
    pub run: PlanOptions,
    /// Collect at the end (`members.csv`, `sweep.json`, the table).
    pub collect: bool,
    /// No progress bar and no line per member.
    pub quiet: bool,
    /// Go on when the filesystem lacks the space the plan estimates.
    pub ignore_disk: bool,
    /// Run even when the members running at once may need more memory than
    /// this machine has available.
    pub ignore_memory: bool,
}

impl Default for SweepOptions {
    fn default() -> Self {
        SweepOptions {
            out: None,
            backend: BackendKind::Cpu,
            jobs: None,
            gpu_batch: 32,
            gpu_cohorts: 1,
            shard: Shard { index: 0, count: 1 },
            run: PlanOptions {
                record_every: 1.0,
                checkpoint_every: crate::output::run::DEFAULT_CHECKPOINT_EVERY,
            },
            collect: true,
            quiet: false,
            ignore_disk: false,
            ignore_memory: false,
        }
    }
}

impl SweepOptions {
    /// Refuse intervals that are not positive and zero counts (the command
    /// line checks these before it reads `--shard`).
    pub fn check(&self) -> Result<(), Error> {
        positive("--record-every", self.run.record_every)?;
        positive("--checkpoint-every", self.run.checkpoint_every)?;
        if self.gpu_batch == 0 {
            return Err(Error::Argument {
                arg: "--gpu-batch".into(),
                msg: "must be at least 1".into(),
            });
        }
        if self.gpu_cohorts == 0 {
            return Err(Error::Argument {
                arg: "--gpu-cohorts".into(),
                msg: "must be at least 1".into(),
            });
        }
        if self.jobs == Some(0) {
            return Err(Error::Argument {
                arg: "--jobs".into(),
                msg: "must be at least 1".into(),
            });
        }
        Ok(())
    }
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
fn resolve_backend(b: BackendKind) -> BackendKind {
    match b {
        BackendKind::Cpu => BackendKind::Cpu,
        BackendKind::Gpu => BackendKind::Gpu,
        BackendKind::Auto => {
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

/// Run `covsim sweep` of the sweep file `file`; `stop` is the signal flag.
/// The exit status: 0 done, 2 a bad input or members refused for their
/// input (a locked directory), 1 members failed otherwise, 130 interrupted
/// (members checkpointed).
pub fn sweep(file: &Path, a: &SweepOptions, stop: &AtomicBool) -> Result<u8, Error> {
    a.check()?;
    let shard = a.shard;
    let sw = Sweep::load(file)?;
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let member = MemberRunOptions {
        backend: resolve_backend(a.backend),
        record_every: a.run.record_every,
        checkpoint_every: a.run.checkpoint_every,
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
        .unwrap_or_else(|| PathBuf::from("runs").join(file.file_stem().unwrap_or_default()));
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
    let started = std::time::Instant::now();
    if sw.fit.is_some() {
        return super::fit::run_fit_cli(&sw, &out, a, exec.as_ref(), stop, started);
    }
    let res = run_sweep(&sw, &out, a, exec.as_ref(), stop)?;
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
    if a.collect {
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
