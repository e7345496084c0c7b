//! Ensembles and parameter sweeps: many runs of one scene, with perturbed
//! starts and varied keys, on all cores or a cluster, and their statistics.
//!
//! - [`file`]: the sweep file and its validation ([`Sweep`], its
//!   configurations and their scenes, through [`crate::scene::overrides`]).
//! - [`perturb`]: the seeded perturbation of replicates' starts.
//! - [`exec`]: how members run: [`exec::SweepExecutor`] (today a pool of
//!   threads, one member each, on any backend), and the member runner that
//!   locks, skips, resumes or starts a member's run directory.
//! - [`design`]: the one-at-a-time and Latin-hypercube designs
//!   (`combine = "oat"`, `"lhs"`); [`fit`]: `[fit]`, a hypercube fitted to
//!   target numbers and refined around its best settings.
//! - [`collect`]: `members.csv`, `sweep.json` and the printed table, from
//!   the run directories; [`stats`] holds the statistics as pure functions.
//!
//! A sweep directory `DIR` holds `plan.json` (what the sweep is: keys,
//! configurations, replicates; every shard checks it), `runs/<c>-<r>/`
//! (one ordinary run directory per member, with its resolved `scene.toml`,
//! which `covsim run` reproduces bit for bit on the CPU), and after a collect
//! `members.csv` and `sweep.json`. Members are numbered configuration-major
//! (`k = c · replicates + r`); shard `I/N` takes the members with
//! `k mod N = I`.
//!
//! Layer: above `output` (members are `output::run` runs), below `viz`.

pub mod batch;
mod build;
pub mod collect;
pub mod command;
pub mod design;
pub mod estimate;
pub mod exec;
pub mod file;
pub mod fit;
pub mod perturb;
pub mod plan;
pub mod stats;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::error::Error;
use crate::output::progress::Bar;
use crate::output::summary::StopStatus;
use crate::scene::Scene;
pub use batch::GpuBatchExecutor;
pub use build::{Combine, MAX_MEMBERS};
pub use command::{sweep, SweepOptions};
pub use exec::{MemberOutcome, MemberRunOptions, MemberStatus, PoolExecutor, SweepExecutor};
pub use file::{Config, Perturb, Sweep};
pub use plan::{Plan, PlanOptions};

/// One member: a configuration and a replicate.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Member {
    /// Configuration number, from 0.
    pub config: usize,
    /// Replicate number, from 0 (0: unperturbed).
    pub replicate: usize,
    /// Position in the sweep, `config · replicates + replicate`.
    pub index: usize,
    /// Its run directory's name under `DIR/runs/`: `<config>-<replicate>`,
    /// zero-padded so that names sort in order.
    pub name: String,
}

/// A member ready to run: its directory and resolved scene.
#[derive(Clone, Debug)]
pub struct MemberTask {
    /// Which member.
    pub member: Member,
    /// `DIR/runs/<name>`.
    pub dir: PathBuf,
    /// The text of its `scene.toml`.
    pub text: String,
    /// That text parsed (its source is `dir/scene.toml`).
    pub scene: Scene,
}

/// Shard `index` of `count` (`--shard I/N`, `0 ≤ I < N`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// `I`.
    pub index: usize,
    /// `N`.
    pub count: usize,
}

impl Shard {
    /// Parse `I/N`.
    pub fn parse(s: &str) -> Result<Shard, Error> {
        let bad = |m: &str| Error::Argument {
            arg: "--shard".into(),
            msg: format!("{m}, got {s:?}"),
        };
        let (i, n) = s.split_once('/').ok_or_else(|| bad("expected I/N"))?;
        let index: usize = i
            .trim()
            .parse()
            .map_err(|_| bad("I is not a whole number"))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| bad("N is not a whole number"))?;
        if count == 0 || index >= count {
            return Err(bad("need 0 ≤ I < N"));
        }
        Ok(Shard { index, count })
    }

    /// Whether member number `k` belongs to this shard.
    pub fn holds(&self, k: usize) -> bool {
        k % self.count == self.index
    }
}

fn width(n: usize) -> usize {
    n.saturating_sub(1).to_string().len()
}

impl Sweep {
    /// Every member, in order.
    pub fn members(&self) -> Vec<Member> {
        let (wc, wr) = (width(self.configs.len()), width(self.replicates));
        let mut out = Vec::with_capacity(self.len());
        for c in 0..self.configs.len() {
            for r in 0..self.replicates {
                out.push(Member {
                    config: c,
                    replicate: r,
                    index: c * self.replicates + r,
                    name: format!("{c:0wc$}-{r:0wr$}"),
                });
            }
        }
        out
    }

    /// Member `m`'s scene in `out/runs/<name>/`: its configuration with the
    /// perturbed start of its replicate, as text and parsed. The files it
    /// reads (an initial field, obstacle and region files) are named by
    /// their absolute paths, so that the text can live in the member's folder.
    pub fn task(&self, m: &Member, out: &Path) -> Result<MemberTask, Error> {
        let cfg = &self.configs[m.config];
        let mut ov = perturb::overrides(&cfg.scene, &self.perturb, m.config, m.replicate)
            .map_err(|e| {
                Error::input(
                    &self.file,
                    "perturb.position_sigma",
                    format!(
                        "member {} (configuration {}, replicate {}): agent {} found no start inside the domain and out of collision in {} draws",
                        m.name, m.config, m.replicate, e.agent, perturb::MAX_TRIES
                    ),
                )
            })?;
        // Files (initial field, obstacles, region) by their absolute paths.
        ov.extend(cfg.scene.absolute_file_overrides()?);
        let scene = cfg
            .scene
            .with_overrides(&ov)
            .map_err(|e| Error::input(&self.file, "perturb", format!("member {}: {e}", m.name)))?;
        let mut text = format!(
            "# covsim sweep member {}: configuration {}, replicate {} ({}).\n",
            m.name,
            m.config,
            m.replicate,
            if ov.iter().any(|(k, _)| k.starts_with("agents.")) {
                format!(
                    "start perturbed, seed {}{}",
                    self.perturb.seed,
                    if self.perturb.common {
                        ", common random numbers"
                    } else {
                        ""
                    }
                )
            } else {
                "start as written".into()
            }
        );
        for (k, v) in self.keys.iter().zip(cfg.labels()) {
            text.push_str(&format!("# {k} = {v}\n"));
        }
        text.push_str(&scene.to_toml());
        let dir = out.join("runs").join(&m.name);
        let scene = Scene::parse(&text, &dir.join("scene.toml"))?;
        Ok(MemberTask {
            member: m.clone(),
            dir,
            text,
            scene,
        })
    }
}

/// What a sweep (or one shard) did.
#[derive(Debug, Default)]
pub struct SweepOutcome {
    /// Members of this shard.
    pub members: usize,
    /// Run from the start.
    pub ran: usize,
    /// Continued from a checkpoint.
    pub resumed: usize,
    /// Already finished.
    pub skipped: usize,
    /// Of those run, how many had finished before but had a missing or
    /// corrupt output (run again from the start).
    pub redone: usize,
    /// Stopped by a signal (checkpointed) or never started because of it.
    pub interrupted: usize,
    /// Members that failed, with why.
    pub failed: Vec<(String, Error)>,
}

/// Run this shard (`o.shard`) of `sweep` into the sweep directory `out`
/// with `exec`; `stop` (SIGINT, SIGTERM) checkpoints the running members
/// and starts no more. Every member's scene is built (and validated)
/// before any runs.
pub fn run_sweep(
    sweep: &Sweep,
    out: &Path,
    o: &SweepOptions,
    exec: &dyn SweepExecutor,
    stop: &AtomicBool,
) -> Result<SweepOutcome, Error> {
    // Every member's scene, for the plan's hashes; this shard runs its own.
    let all = sweep
        .members()
        .iter()
        .map(|m| sweep.task(m, out))
        .collect::<Result<Vec<_>, _>>()?;
    let plan = sweep.full_plan(&all, o.run)?;
    let tasks: Vec<MemberTask> = all
        .into_iter()
        .filter(|t| o.shard.holds(t.member.index))
        .collect();
    crate::output::rundir::open_out(out)?;
    crate::output::rundir::check_sweep_out(out)?;
    if out.join(Plan::FILE_NAME).exists() {
        // Compare before anything is written.
        plan.write_or_check(out, sweep)?;
    }
    estimate::check_disk(sweep, &tasks, out, o)?;
    // The plan first: a runs/ with members then always has one.
    plan.write_or_check(out, sweep)?;
    let runs = out.join("runs");
    std::fs::create_dir_all(&runs).map_err(|e| Error::io(&runs, e))?;
    let bar = if o.quiet {
        Bar::hidden()
    } else {
        Bar::new(
            tasks.len() as u64,
            "{elapsed_precise} [{bar:30}] {pos}/{len} members {msg}",
        )
    };
    // A line per member: above the bar on a terminal, plain lines in a log.
    let say = |line: String| match (o.quiet, bar.is_hidden()) {
        (true, _) => {}
        (false, true) => eprintln!("{line}"),
        (false, false) => bar.println(line),
    };
    let outcome = Mutex::new(SweepOutcome {
        members: tasks.len(),
        ..Default::default()
    });
    let seen = AtomicUsize::new(0);
    let done = |t: &MemberTask, r: Result<MemberOutcome, Error>| {
        let mut out = outcome.lock().unwrap_or_else(|e| e.into_inner());
        match r {
            Ok(m) => {
                let s = &m.summary;
                let interrupted = s.stop_reason == StopStatus::Interrupted;
                match (&m.status, interrupted) {
                    (_, true) => out.interrupted += 1,
                    (MemberStatus::Skipped, _) => out.skipped += 1,
                    (MemberStatus::Ran, _) => out.ran += 1,
                    (MemberStatus::Redone(_), _) => {
                        out.ran += 1;
                        out.redone += 1;
                    }
                    (MemberStatus::Resumed, _) => out.resumed += 1,
                }
                if let MemberStatus::Redone(why) = &m.status {
                    // Said even with --quiet: a finished member was thrown away.
                    let line = format!("{}: run again: {why}", t.member.name);
                    if bar.is_hidden() {
                        eprintln!("{line}");
                    } else {
                        bar.println(line);
                    }
                }
                if m.status != MemberStatus::Skipped {
                    let t90 = s.t_90.map_or("—".into(), |v| format!("{v:.1} s"));
                    say(format!(
                        "{}: {} at t = {:.1} s, t_90 {t90}, wall {:.1} s{}",
                        t.member.name,
                        s.stop_reason.as_str(),
                        s.sim_time,
                        s.wall_seconds,
                        if m.status == MemberStatus::Resumed {
                            " (resumed)"
                        } else {
                            ""
                        }
                    ));
                }
            }
            Err(e) => {
                say(format!("{}: error: {e}", t.member.name));
                out.failed.push((t.member.name.clone(), e));
            }
        }
        let k = seen.fetch_add(1, Ordering::Relaxed) + 1;
        bar.set_position(k as u64);
        bar.set_message(format!(
            "ran {} resumed {} skipped {} failed {}",
            out.ran,
            out.resumed,
            out.skipped,
            out.failed.len()
        ));
    };
    exec.execute(&tasks, stop, &done)?;
    bar.finish_and_clear();
    let mut out = outcome.into_inner().unwrap_or_else(|e| e.into_inner());
    // Members never started because of a signal.
    let accounted = out.ran + out.resumed + out.skipped + out.interrupted + out.failed.len();
    out.interrupted += out.members - accounted;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_split_members_round_robin() {
        let s = Shard::parse("1/3").unwrap();
        let mine: Vec<usize> = (0..10).filter(|&k| s.holds(k)).collect();
        assert_eq!(mine, vec![1, 4, 7]);
        // Every member in exactly one shard.
        for k in 0..50 {
            assert_eq!(
                (0..3)
                    .filter(|&i| Shard { index: i, count: 3 }.holds(k))
                    .count(),
                1
            );
        }
        for bad in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(width(1), 1);
        assert_eq!(width(10), 1);
        assert_eq!(width(11), 2);
        assert_eq!(width(32), 2);
    }
}
