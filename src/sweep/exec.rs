//! How a sweep's members run.
//!
//! [`SweepExecutor`] takes the whole list of members, so that an executor
//! may run them however it likes: [`PoolExecutor`] (today) runs them on a
//! pool of `jobs` threads, one member per thread at a time, each on its own
//! field of any backend; a batched GPU executor, stepping many members per
//! submission on one shared GPU context, can take its place without
//! changing the rest of the sweep.
//!
//! Every executor treats a member the same way: [`prepare`] locks its run
//! directory (`output::lock`; a member that another live process runs is an
//! error for this one), checks or writes its `scene.toml`, and says whether
//! to skip it (finished), resume it (a checkpoint) or start it;
//! [`Prepared::take_start_field`] gives the field to open the member's
//! backend with, and [`run_prepared`] runs it on that field. A member's
//! outputs are those of `covsim run` of its `scene.toml` with the same
//! `--record-every`, and do not depend on the executor or on `jobs`.
//!
//! The batched GPU executor (`super::batch`) takes members B at a time,
//! [`prepare`]s each, opens one `GpuField` per member on one shared
//! `GpuContext` from its start field, `serve`s them, and runs each member's
//! [`run_prepared`] against its batched field as a coroutine of a driver
//! thread (`field::gpu::batch::drive`).

use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use super::MemberTask;
use crate::error::Error;
use crate::field::{open_backend_with, BackendKind, CoverageField};
use crate::output::lock::RunLock;
use crate::output::run::{load_resumable_locked, resume, run_locked, Resumable, RunOptions};
use crate::output::summary::Summary;
use crate::output::verify::verify_all;
use crate::sim::checkpoint;

/// How each member runs.
#[derive(Clone, Copy, Debug)]
pub struct MemberRunOptions {
    /// Field backend of every member (`Auto` is resolved once, before).
    pub backend: BackendKind,
    /// Record interval, s of simulated time (as `covsim run --record-every`).
    pub record_every: f64,
    /// Checkpoint interval, s of simulated time.
    pub checkpoint_every: f64,
}

/// What became of a member.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MemberStatus {
    /// It had finished before: nothing ran.
    Skipped,
    /// Run from the start.
    Ran,
    /// Continued from its checkpoint.
    Resumed,
    /// Run again from the start: it had finished, but an output it
    /// recorded was missing or corrupt (why).
    Redone(String),
}

/// A member's status and `summary.json`.
#[derive(Clone, Debug)]
pub struct MemberOutcome {
    /// What happened.
    pub status: MemberStatus,
    /// Its summary (`stop_reason` says whether a signal stopped it).
    pub summary: Summary,
}

/// The callback an executor calls once per member as it ends, from any thread.
pub type Done<'a> = dyn Fn(&MemberTask, Result<MemberOutcome, Error>) + Sync + 'a;

/// Runs a list of members.
pub trait SweepExecutor: Sync {
    /// Run every member of `tasks`, calling `done` once for each as it ends
    /// (a member that fails is `Err`; the others go on). Once `stop` is
    /// raised, running members are interrupted (checkpoint, outputs,
    /// `stop_reason = "interrupted"`) and no more start. An `Err` return is
    /// for the executor itself failing (e.g. no threads).
    fn execute(&self, tasks: &[MemberTask], stop: &AtomicBool, done: &Done) -> Result<(), Error>;
}

/// A member's directory, locked, and what is to be done with it.
pub enum Prepared {
    /// It finished before; its summary (the lock is released).
    Finished(Box<Summary>),
    /// Start it.
    Fresh(RunLock),
    /// Continue it from its checkpoint.
    Resume(Box<Resumable>),
    /// Start it again: it had finished, but an output it recorded is
    /// missing or corrupt (why), and its outputs were removed.
    Redo(RunLock, String),
}

/// Lock `task`'s directory and decide: [`Prepared::Finished`] if its
/// `summary.json` says it ended by its own rules and every output it
/// recorded matches its checksum ([`crate::output::verify`]),
/// [`Prepared::Redo`] if one does not (or the summary does not read),
/// [`Prepared::Resume`] if it has a checkpoint, else [`Prepared::Fresh`]. A `scene.toml` already there
/// must be the task's (else the sweep changed under the directory: an
/// input error); a missing one is written.
pub fn prepare(task: &MemberTask) -> Result<Prepared, Error> {
    let dir = &task.dir;
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let lock = RunLock::acquire(dir)?;
    let scene_path = dir.join("scene.toml");
    match std::fs::read_to_string(&scene_path) {
        Ok(t) if t == task.text => {}
        Ok(_) => {
            return Err(Error::input(
                &scene_path,
                "-",
                "is not the scene the sweep gives this member (the sweep file or its base scene changed since); use another --out",
            ))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            crate::atomic::write_atomic(&scene_path, |w| {
                std::io::Write::write_all(w, task.text.as_bytes())
            })?;
        }
        Err(e) => return Err(Error::io(&scene_path, e)),
    }
    let summary = dir.join("summary.json");
    if summary.exists() {
        // A finished member is trusted only when every output it recorded
        // is there as it was written; else it is run again.
        let why = match Summary::read(&summary) {
            Ok(s) if s.finished() => match verify_all(dir, &s) {
                Ok(()) => return Ok(Prepared::Finished(Box::new(s))),
                Err(c) => Some(format!(
                    "{}: {}",
                    c.file.file_name().unwrap_or_default().to_string_lossy(),
                    c.what
                )),
            },
            Ok(_) => None,
            Err(e) => Some(format!("summary.json unreadable ({e})")),
        };
        if let Some(why) = why {
            crate::output::rundir::remove_run(dir)?;
            crate::atomic::write_atomic(&scene_path, |w| {
                std::io::Write::write_all(w, task.text.as_bytes())
            })?;
            return Ok(Prepared::Redo(lock, why));
        }
    }
    if dir.join(checkpoint::FILE_NAME).exists() {
        return Ok(Prepared::Resume(Box::new(load_resumable_locked(
            lock, None,
        )?)));
    }
    Ok(Prepared::Fresh(lock))
}

fn run_options(dir: &Path, record_every: f64, checkpoint_every: f64) -> RunOptions {
    let mut o = RunOptions::new(dir);
    o.record_every = record_every;
    o.checkpoint_every = checkpoint_every;
    o.quiet = true;
    o
}

impl Prepared {
    /// The field a member starts from (for a backend the executor opens):
    /// the scene's initial field when fresh, the checkpoint's when resuming
    /// (moved out of it); `None` when finished or the scene has none.
    pub fn take_start_field(&mut self, task: &MemberTask) -> Result<Option<Vec<f32>>, Error> {
        match self {
            Prepared::Finished(_) => Ok(None),
            Prepared::Fresh(_) | Prepared::Redo(..) => task.scene.load_initial(),
            Prepared::Resume(r) => Ok(Some(std::mem::take(&mut r.checkpoint.field))),
        }
    }
}

/// Run a prepared member on `field`, which holds its start field
/// ([`Prepared::take_start_field`]); any backend, e.g. a batched one.
pub fn run_prepared(
    task: &MemberTask,
    prepared: Prepared,
    field: &mut dyn CoverageField,
    o: &MemberRunOptions,
    stop: &AtomicBool,
) -> Result<MemberOutcome, Error> {
    match prepared {
        Prepared::Finished(summary) => Ok(MemberOutcome {
            status: MemberStatus::Skipped,
            summary: *summary,
        }),
        Prepared::Fresh(lock) => {
            let opts = run_options(&task.dir, o.record_every, o.checkpoint_every);
            let res = run_locked(&task.scene, field, &opts, stop, &lock)?;
            Ok(MemberOutcome {
                status: MemberStatus::Ran,
                summary: res.summary,
            })
        }
        Prepared::Redo(lock, why) => {
            let opts = run_options(&task.dir, o.record_every, o.checkpoint_every);
            let res = run_locked(&task.scene, field, &opts, stop, &lock)?;
            Ok(MemberOutcome {
                status: MemberStatus::Redone(why),
                summary: res.summary,
            })
        }
        Prepared::Resume(r) => {
            let opts = run_options(&task.dir, r.checkpoint.record_every, o.checkpoint_every);
            let res = resume(*r, field, &opts, stop)?;
            Ok(MemberOutcome {
                status: MemberStatus::Resumed,
                summary: res.summary,
            })
        }
    }
}

/// Run one member on its own field of `o.backend`: [`prepare`], then skip,
/// resume or start ([`run_prepared`]).
pub fn run_member(
    task: &MemberTask,
    o: &MemberRunOptions,
    stop: &AtomicBool,
) -> Result<MemberOutcome, Error> {
    let mut prepared = prepare(task)?;
    if let Prepared::Finished(summary) = prepared {
        return Ok(MemberOutcome {
            status: MemberStatus::Skipped,
            summary: *summary,
        });
    }
    let start = prepared.take_start_field(task)?;
    let sc = &task.scene;
    let mut field = open_backend_with(
        o.backend,
        sc.domain.grid(),
        sc.target,
        sc.subdomain_side(),
        start,
        sc.clutter()?,
    )?;
    run_prepared(task, prepared, field.as_mut(), o, stop)
}

/// Members on `jobs` threads, one member per thread at a time, taken in
/// the order of the list, each on its own field ([`run_member`]). Each
/// thread is a one-thread rayon pool of its own, so a member never spreads
/// over other threads and reports the same CPU adapter (`… (1 threads, avx512)`)
/// whatever `jobs` is. On the GPU backend each member opens its own device
/// ("solo").
#[derive(Clone, Copy, Debug)]
pub struct PoolExecutor {
    /// Threads (members at once).
    pub jobs: usize,
    /// How each member runs.
    pub member: MemberRunOptions,
}

impl SweepExecutor for PoolExecutor {
    fn execute(&self, tasks: &[MemberTask], stop: &AtomicBool, done: &Done) -> Result<(), Error> {
        let jobs = self.jobs.clamp(1, tasks.len().max(1));
        let next = AtomicUsize::new(0);
        std::thread::scope(|s| {
            let workers: Vec<_> = (0..jobs)
                .map(|i| {
                    let next = &next;
                    std::thread::Builder::new()
                        .name(format!("covsim-member-{i}"))
                        .spawn_scoped(s, move || -> Result<(), Error> {
                            let pool = rayon::ThreadPoolBuilder::new()
                                .num_threads(1)
                                .use_current_thread()
                                .build()
                                .map_err(|e| Error::thread("sweep thread", e))?;
                            pool.install(|| loop {
                                if stop.load(Ordering::Relaxed) {
                                    break;
                                }
                                let k = next.fetch_add(1, Ordering::Relaxed);
                                let Some(t) = tasks.get(k) else { break };
                                done(t, run_member(t, &self.member, stop));
                            });
                            Ok(())
                        })
                        .map_err(|e| Error::thread("sweep thread", e))
                })
                .collect();
            let mut first = Ok(());
            for w in workers {
                let r = w.and_then(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err(Error::Other("a sweep thread panicked".into())))
                });
                if let Err(e) = r {
                    first = first.and(Err(e));
                }
            }
            first
        })
    }
}
