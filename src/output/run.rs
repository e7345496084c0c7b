//! The run loop: steps a scene on a field backend until full coverage or the
//! horizon, records the outputs of docs/model.md §10, writes checkpoints, and shows
//! progress.
//!
//! Checkpoints ([`crate::sim::checkpoint`]) are written every
//! `checkpoint_every` simulated seconds and at the end, each holding the state
//! before a step's decision phase. A run stopped by the `stop` flag (SIGINT, SIGHUP,
//! SIGTERM) finishes its step, decides and records the next instant, writes a
//! checkpoint and every output, and reports `stop_reason = "interrupted"`.
//! [`resume`] continues from a checkpoint; on the CPU backend the outputs are
//! then byte for byte those of the run done in one go (but `wall_seconds`).
//! A run holds its directory's lock ([`super::lock`]) from start to end.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::ckwriter::CheckpointWriter;
use super::lock::RunLock;
use super::npy::write_f32;
use super::records::Records;
use super::summary::{StopStatus, Summary};
use crate::error::Error;
use crate::field::CoverageField;
use crate::model::automaton::Mode;
use crate::scene::Scene;
use crate::sim::checkpoint::{self, Checkpoint};
use crate::sim::simulation::{steps_for, Simulation, StopReason};
use crate::sim::state::SimState;

/// Default checkpoint interval, s of simulated time.
pub const DEFAULT_CHECKPOINT_EVERY: f64 = 600.0;

/// Options of `covsim run`.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory (created).
    pub out_dir: PathBuf,
    /// Horizon override, s (on resume: default the checkpoint's horizon).
    pub t_max: Option<f64>,
    /// Record interval, s of simulated time.
    pub record_every: f64,
    /// No progress bar.
    pub quiet: bool,
    /// Checkpoint interval, s of simulated time.
    pub checkpoint_every: f64,
    /// Keep a copy of the field every this many simulated seconds in
    /// `OUT/snapshots/` (for `covsim render --frames`).
    pub snapshot_every: Option<f64>,
    /// Also write `field.vti` (VTK ImageData) next to `field.npy`.
    pub export_vti: bool,
    /// Replace a run already in `out_dir` (`--overwrite`); without it a new
    /// run there is refused ([`super::rundir::claim_for_run`]).
    pub overwrite: bool,
}

impl RunOptions {
    /// The defaults of `covsim run` (record every 1 s, checkpoint every 600 s,
    /// the scene's horizon, a progress bar) writing into `out_dir`.
    pub fn new(out_dir: impl Into<PathBuf>) -> RunOptions {
        RunOptions {
            out_dir: out_dir.into(),
            t_max: None,
            record_every: 1.0,
            quiet: false,
            checkpoint_every: DEFAULT_CHECKPOINT_EVERY,
            snapshot_every: None,
            export_vti: false,
            overwrite: false,
        }
    }
}

/// What a finished run leaves.
pub struct RunOutcome {
    /// The summary written to `summary.json`.
    pub summary: Summary,
    /// The final state.
    pub state: SimState,
}

fn mode_counts(st: &SimState) -> String {
    let mut c = [0usize; 4];
    for a in &st.agents {
        c[a.mode.index()] += 1;
    }
    Mode::ALL
        .iter()
        .map(|m| format!("{}:{}", &m.name()[..1].to_uppercase(), c[m.index()]))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The memory one run of `scene` needs at most, bytes: the field `Q` and,
/// for its outputs and checkpoints, one copy (4 bytes a voxel each), the
/// per-agent state and records (~4 KiB an agent), and each worker thread's
/// footprint buffers (~48 bytes a voxel of the largest sensing ball, or of
/// the domain when that is smaller; the CPU backend gathers one agent's
/// footprint at a time per thread).
pub fn memory_need(scene: &Scene) -> u64 {
    let voxels = scene.domain.grid().len() as u64;
    let h3 = scene.domain.voxel.powi(3);
    let ball = scene
        .agents
        .iter()
        .map(|a| 4.19 * a.range.powi(3) / h3)
        .fold(0.0, f64::max)
        .min(voxels as f64) as u64;
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
    8 * voxels + 4096 * scene.agents.len() as u64 + threads * 48 * ball + (16 << 20)
}

/// Refuse a scene whose run (`runs` of them at once: a sweep's `--jobs`)
/// this machine cannot hold, before anything is allocated
/// ([`memory_need`] against `MemAvailable`), unless `ignore`
/// (`--ignore-memory`).
pub fn check_memory(scene: &Scene, runs: usize, ignore: bool) -> Result<(), Error> {
    let need = memory_need(scene).saturating_mul(runs.max(1) as u64);
    let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
    if let Some(avail) = available_memory() {
        if need > avail && !ignore {
            let each = if runs > 1 {
                format!(" ({runs} runs at once)")
            } else {
                String::new()
            };
            return Err(Error::input(
                &scene.source,
                "domain.voxel",
                format!(
                    "the run needs about {need} bytes ({:.2} GiB: the field and its output copy, agents, footprint buffers){each}; this machine has {avail} bytes ({:.2} GiB) available; use larger voxels or fewer agents, or --ignore-memory to try anyway",
                    gib(need),
                    gib(avail)
                ),
            ));
        }
    }
    Ok(())
}

/// `MemAvailable` of `/proc/meminfo`, bytes, where there is one.
pub fn available_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb.saturating_mul(1024))
}

/// Run `scene` on `field`, writing into `opts.out_dir`, which this process
/// locks for the run ([`RunLock`]; a directory another live run holds is
/// refused with [`Error::Locked`]). A directory that holds a run or a sweep
/// is refused unless `opts.overwrite` (runs only; [`super::rundir`]).
/// `stop` ends the run early (after the current step, with a checkpoint and
/// every output written).
pub fn run(
    scene: &Scene,
    field: &mut dyn CoverageField,
    opts: &RunOptions,
    stop: &AtomicBool,
) -> Result<RunOutcome, Error> {
    let out = &opts.out_dir;
    super::rundir::open_out(out)?;
    let lock = RunLock::acquire(out)?;
    super::rundir::claim_for_run(out, opts.overwrite)?;
    run_locked(scene, field, opts, stop, &lock)
}

/// What [`run`] checks of `out` before it writes: usable, not locked by
/// another run, holding no run (unless `overwrite`, which removes it) and no
/// sweep. The CLI calls it before it opens a field, so that a refusal comes
/// first.
pub fn claim_out(out: &Path, overwrite: bool) -> Result<(), Error> {
    if !out.exists() {
        // Nothing there to refuse; [`run`] creates it once the field opens,
        // so a scene refused before then leaves no directory behind.
        return Ok(());
    }
    super::rundir::open_out(out)?;
    let _lock = RunLock::acquire(out)?;
    super::rundir::claim_for_run(out, overwrite)
}

/// [`run`] into a directory whose lock the caller holds (`lock` is that of
/// `opts.out_dir`): a sweep locks a member before it decides how to run it.
pub fn run_locked(
    scene: &Scene,
    field: &mut dyn CoverageField,
    opts: &RunOptions,
    stop: &AtomicBool,
    lock: &RunLock,
) -> Result<RunOutcome, Error> {
    let out = &opts.out_dir;
    debug_assert_eq!(lock.dir(), out.as_path());
    // A checkpoint of an earlier run here would not match the new outputs.
    let stale = out.join(checkpoint::FILE_NAME);
    match std::fs::remove_file(&stale) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(Error::io(&stale, e)),
        _ => {}
    }
    copy_scene(scene, out)?;
    write_voxels(scene, out)?;
    let mut sim = Simulation::with_field(scene.clone(), field)?;
    sim.set_t_max(opts.t_max.unwrap_or(scene.time.t_max));
    let rec = Records::create(out, scene.agents.len(), false)?;
    let files = RunFiles::new(&sim, opts, rec, 0.0, scene.source.display().to_string());
    drive(sim, opts, stop, files)
}

/// A run directory ready to resume: the scene and its checkpoint, checked
/// against each other, and the directory's lock, held until the resumed run
/// ends.
pub struct Resumable {
    /// The scene (the directory's `scene.toml` or the one given).
    pub scene: Scene,
    /// The checkpoint.
    pub checkpoint: Checkpoint,
    /// Where the checkpoint was read.
    pub path: PathBuf,
    /// The run directory's lock.
    pub lock: RunLock,
}

/// Lock `dir`, read `dir/checkpoint` and the scene (`scene`, else
/// `dir/scene.toml`), and check that they belong together. A directory
/// another live run holds is [`Error::Locked`]; every other problem is an
/// [`Error::Input`].
pub fn load_resumable(dir: &Path, scene: Option<&Path>) -> Result<Resumable, Error> {
    let path = dir.join(checkpoint::FILE_NAME);
    if !path.exists() {
        return Err(Error::input(
            &path,
            "-",
            if dir.is_dir() {
                "no checkpoint in this run directory (is it a covsim run directory?)"
            } else {
                "no such run directory"
            },
        ));
    }
    load_resumable_locked(RunLock::acquire(dir)?, scene)
}

/// [`load_resumable`] of the directory `lock` holds.
pub fn load_resumable_locked(lock: RunLock, scene: Option<&Path>) -> Result<Resumable, Error> {
    let dir = lock.dir();
    let path = dir.join(checkpoint::FILE_NAME);
    let scene_path = scene
        .map(Path::to_path_buf)
        .unwrap_or_else(|| dir.join("scene.toml"));
    let sc = Scene::load(&scene_path)?;
    let ck = Checkpoint::read(&path)?;
    ck.check_scene(&path, &sc)?;
    Ok(Resumable {
        scene: sc,
        checkpoint: ck,
        path,
        lock,
    })
}

/// Continue the run of `r` in `opts.out_dir` (its directory) on `field`,
/// which the caller created from the checkpoint's field (moved out of
/// `r.checkpoint.field`). Cuts `metrics.csv` and `trajectory.csv` back to
/// the checkpoint's lengths, appends to them, and rewrites `summary.json`,
/// `field.npy` and the checkpoint. `opts.t_max` defaults to the
/// checkpoint's. The directory stays locked until the run ends.
pub fn resume(
    r: Resumable,
    field: &mut dyn CoverageField,
    opts: &RunOptions,
    stop: &AtomicBool,
) -> Result<RunOutcome, Error> {
    let Resumable {
        scene,
        checkpoint: ck,
        path: ck_path,
        lock,
    } = r;
    debug_assert_eq!(lock.dir(), opts.out_dir.as_path());
    let info = field.info();
    if info.backend != ck.backend {
        eprintln!(
            "note: the checkpoint was written on the {} backend, resuming on {}: the result is not bit for bit the run done in one go",
            ck.backend, info.backend
        );
    }
    let t_max = opts.t_max.unwrap_or(ck.t_max);
    if t_max < ck.state.t {
        return Err(Error::Argument {
            arg: "--t-max".into(),
            msg: format!("{t_max} s is before the checkpoint's time {} s", ck.state.t),
        });
    }
    let mut sim = Simulation::resume(scene.clone(), field, &ck, &ck_path)?;
    sim.set_t_max(t_max);
    write_voxels(&scene, &opts.out_dir)?;
    let rec = Records::resume(&opts.out_dir, ck.csv_bytes, &ck_path)?;
    let files = RunFiles::new(&sim, opts, rec, ck.wall_seconds, ck.scene_source);
    let out = drive(sim, opts, stop, files);
    drop(lock);
    out
}

/// Every recorded number must be finite: a non-finite one stops the run
/// before it is written, naming the agent and the quantity.
fn check_recordable(st: &SimState, margin: f64) -> Result<(), Error> {
    let nf = |quantity: &str, agent: usize| Error::NonFinite {
        quantity: quantity.into(),
        agent,
        time: st.t,
    };
    if !st.t.is_finite() {
        return Err(nf("time", 0));
    }
    if !st.error_norm().is_finite() {
        return Err(nf("error E/E0", 0));
    }
    if margin.is_nan() || (margin.is_infinite() && st.agents.len() > 1) {
        return Err(nf("separation margin", 0));
    }
    for (i, a) in st.agents.iter().enumerate() {
        let checks: [(&str, &[f64]); 6] = [
            ("position", &a.p),
            ("attitude", &a.att),
            ("linear command", &a.cmd.lin),
            ("rate command", &a.cmd.rates),
            ("effort", &[a.effort, a.gamma_acc]),
            ("e_hat", &[a.e_hat]),
        ];
        for (q, v) in checks {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(nf(q, i + 1));
            }
        }
    }
    Ok(())
}

/// Hooks a run loop calls around a [`Simulation`]'s two phases (rapier's
/// `EventHandler` is the model): the CLI's records, checkpoints, snapshots,
/// progress bar and signals are observers; the simulation knows none of them.
pub trait RunObserver {
    /// After each decision phase; `reason` ends the run at this instant.
    fn decided(&mut self, sim: &mut Simulation, reason: Option<StopReason>) -> Result<(), Error> {
        let _ = (sim, reason);
        Ok(())
    }

    /// After each integration phase.
    fn advanced(&mut self, sim: &mut Simulation) -> Result<(), Error> {
        let _ = sim;
        Ok(())
    }

    /// Once at the end, whatever happened (`result` is the loop's).
    fn finished(
        &mut self,
        sim: &mut Simulation,
        result: &Result<StopReason, Error>,
    ) -> Result<(), Error> {
        let _ = (sim, result);
        Ok(())
    }
}

/// Step `sim` to its end, calling `observers` in order around each phase.
/// Every observer's `finished` runs whatever happened; the loop's error, else
/// the first observer's, is returned.
pub fn run_observed(
    sim: &mut Simulation,
    observers: &mut [&mut dyn RunObserver],
) -> Result<StopReason, Error> {
    let result = (|| loop {
        let reason = sim.decide()?;
        for o in observers.iter_mut() {
            o.decided(sim, reason)?;
        }
        if let Some(r) = reason {
            return Ok(r);
        }
        sim.advance()?;
        for o in observers.iter_mut() {
            o.advanced(sim)?;
        }
    })();
    let mut first_err = None;
    for o in observers.iter_mut() {
        if let Err(e) = o.finished(sim, &result) {
            first_err.get_or_insert(e);
        }
    }
    let r = result?;
    match first_err {
        Some(e) => Err(e),
        None => Ok(r),
    }
}

/// SIGINT/SIGTERM/SIGHUP: a raised flag interrupts the run after the step.
struct Interrupt<'a>(&'a AtomicBool);

impl RunObserver for Interrupt<'_> {
    fn advanced(&mut self, sim: &mut Simulation) -> Result<(), Error> {
        if self.0.load(Ordering::Relaxed) {
            sim.interrupt();
        }
        Ok(())
    }
}

/// The progress bar.
struct Progress(super::progress::Bar);

impl RunObserver for Progress {
    fn advanced(&mut self, sim: &mut Simulation) -> Result<(), Error> {
        let st = sim.state();
        if st.steps.is_multiple_of(256) {
            self.0.set_position(st.steps);
            self.0.set_message(format!(
                "t={:.0}s E/E0={:.3e} {}",
                st.t,
                st.error_norm(),
                mode_counts(st)
            ));
        }
        Ok(())
    }

    fn finished(&mut self, _: &mut Simulation, _: &Result<StopReason, Error>) -> Result<(), Error> {
        self.0.finish_and_clear();
        Ok(())
    }
}

/// The run directory's files: records every `record_every`, snapshots,
/// checkpoints every `checkpoint_every` and at the end, `field.npy` (and
/// `field.vti`) and `summary.json`.
struct RunFiles {
    out: PathBuf,
    rec: Records,
    stride: u64,
    ck_stride: u64,
    snap_stride: Option<u64>,
    record_every: f64,
    export_vti: bool,
    shape: [usize; 3],
    wall: Instant,
    wall_prior: f64,
    scene_source: String,
    last_ck: Option<u64>,
    /// The state before the last decision and the CSV lengths then: the end checkpoint.
    end: Option<(SimState, [u64; 2])>,
    summary: Option<Summary>,
    /// The periodic checkpoints' writer.
    writer: CheckpointWriter,
}

impl RunFiles {
    fn new(
        sim: &Simulation,
        opts: &RunOptions,
        rec: Records,
        wall_prior: f64,
        scene_source: String,
    ) -> RunFiles {
        let dt = sim.scene().time.dt;
        let g = sim.scene().domain.grid();
        RunFiles {
            out: opts.out_dir.clone(),
            rec,
            stride: ((opts.record_every / dt).round() as u64).max(1),
            ck_stride: ((opts.checkpoint_every / dt).round() as u64).max(1),
            snap_stride: opts
                .snapshot_every
                .map(|s| ((s / dt).round() as u64).max(1)),
            record_every: opts.record_every,
            export_vti: opts.export_vti,
            shape: [g.n[2], g.n[1], g.n[0]],
            wall: Instant::now(),
            wall_prior,
            scene_source,
            last_ck: None,
            end: None,
            summary: None,
            writer: CheckpointWriter::default(),
        }
    }

    fn wall_seconds(&self) -> f64 {
        self.wall_prior + self.wall.elapsed().as_secs_f64()
    }

    /// The checkpoint of state `st` (the field as it is now) with the CSV
    /// files at `bytes`.
    fn checkpoint_of(
        &self,
        sim: &mut Simulation,
        st: &SimState,
        bytes: [u64; 2],
    ) -> Result<Checkpoint, Error> {
        Checkpoint::of(
            sim,
            st,
            self.scene_source.clone(),
            self.record_every,
            self.wall_seconds(),
            bytes,
        )
    }
}

impl RunObserver for RunFiles {
    fn decided(&mut self, sim: &mut Simulation, reason: Option<StopReason>) -> Result<(), Error> {
        let pre_bytes = self.rec.bytes();
        let steps = sim.steps();
        if steps.is_multiple_of(self.stride) || reason.is_some() {
            check_recordable(sim.state(), sim.separation_margin())?;
            self.rec.record(sim.state(), sim.separation_margin())?;
        }
        if let Some(k) = self.snap_stride {
            if steps.is_multiple_of(k) || reason.is_some() {
                let q = sim.read_field()?;
                super::snapshots::write_snapshot(&self.out, sim.time(), &q, self.shape)?;
            }
        }
        if reason.is_some() {
            let pre = sim.state_before_decision().cloned();
            self.end = pre.map(|p| (p, pre_bytes));
        }
        Ok(())
    }

    fn advanced(&mut self, sim: &mut Simulation) -> Result<(), Error> {
        // An interrupted run decides and records this instant, then stops.
        if !sim.interrupt_requested() && sim.steps().is_multiple_of(self.ck_stride) {
            // Written on a thread of its own (output::ckwriter); the one
            // before must be done first, so that one copy of the field is
            // held at a time (check_memory).
            self.writer.wait()?;
            let files = self.rec.flush_for_sync()?;
            let st = sim.state().clone();
            let ck = self.checkpoint_of(sim, &st, self.rec.bytes())?;
            self.writer
                .submit(ck, self.out.join(checkpoint::FILE_NAME), files)?;
            self.last_ck = Some(sim.steps());
        }
        Ok(())
    }

    fn finished(
        &mut self,
        sim: &mut Simulation,
        result: &Result<StopReason, Error>,
    ) -> Result<(), Error> {
        // Whatever happened, write what was simulated; the first error wins.
        let mut first_err: Option<Error> = None;
        let mut keep = |r: Result<(), Error>| {
            if let Err(e) = r {
                first_err.get_or_insert(e);
            }
        };
        keep(self.writer.wait());
        keep(self.rec.sync());
        let reason = match result {
            Ok(r) => StopStatus::from(*r),
            Err(_) => StopStatus::Error,
        };
        // The end checkpoint (unless the last periodic one is it) and
        // field.npy hold the same field: one copy, written by two threads.
        let end_ck = match (result, &self.end) {
            (Ok(_), Some((pre, bytes))) if self.last_ck != Some(pre.steps) => {
                Some(self.checkpoint_of(sim, pre, *bytes))
            }
            _ => None,
        };
        let (ck, q) = match end_ck {
            Some(Ok(ck)) => (Some(ck), None),
            Some(Err(e)) => {
                keep(Err(e));
                (None, None)
            }
            None => match sim.read_field() {
                Ok(q) => (None, Some(q)),
                Err(e) => {
                    keep(Err(e));
                    (None, None)
                }
            },
        };
        let field = ck.as_ref().map(|c| &c.field[..]).or(q.as_deref());
        let ck_path = self.out.join(checkpoint::FILE_NAME);
        let grid = sim.scene().domain.grid();
        let (out, shape, vti) = (&self.out, &self.shape, self.export_vti);
        // The files written, whose checksums summary.json records.
        let mut written = vec!["metrics.csv", "trajectory.csv"];
        if sim.scene().has_clutter() {
            written.push(super::voxels::FILE);
        }
        let (ck_res, field_res) = std::thread::scope(|scope| {
            let ck_job = ck.as_ref().map(|c| scope.spawn(|| c.write(&ck_path)));
            let mut field_res = Vec::new();
            // The field only if finite: nothing non-finite is written as data.
            if let Some(q) = field.filter(|q| q.iter().all(|v| v.is_finite())) {
                written.push("field.npy");
                field_res.push(write_f32(&out.join("field.npy"), shape, q));
                if vti {
                    written.push("field.vti");
                    let (min, h) = (grid.min, grid.h);
                    let p = out.join("field.vti");
                    // Among obstacles: the `solid` and `region` cell arrays too.
                    let masks = match sim.scene().world() {
                        Ok(Some(w)) => super::voxels::VoxelClasses::of_world(&w)
                            .vti_masks()
                            .to_vec(),
                        _ => Vec::new(),
                    };
                    let masks: Vec<_> = masks.iter().map(|(n, m)| (*n, &m[..])).collect();
                    field_res.push(super::vti::write_vti_with(&p, q, min, h, *shape, &masks));
                }
            }
            let ck_res = ck_job.map(|j| {
                j.join()
                    .unwrap_or_else(|_| Err(Error::Other("the checkpoint writer panicked".into())))
            });
            (ck_res, field_res)
        });
        // In the order of the one-thread writes: the checkpoint's error first.
        ck_res.into_iter().chain(field_res).for_each(&mut keep);
        let mut summary = Summary::of(sim, self.wall_seconds(), reason);
        summary.scene = self.scene_source.clone();
        match super::verify::checksums(&self.out) {
            Ok(mut files) => {
                files.retain(|name, _| written.contains(&name.as_str()));
                summary.files = files;
            }
            Err(e) => keep(Err(e)),
        }
        keep(summary.write(&self.out.join("summary.json")));
        self.summary = Some(summary);
        match first_err {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// The run loop shared by [`run`] and [`resume`]: the simulation with the
/// signal flag, the progress bar and the run directory's files as observers.
fn drive(
    mut sim: Simulation,
    opts: &RunOptions,
    stop: &AtomicBool,
    mut files: RunFiles,
) -> Result<RunOutcome, Error> {
    let bar = if opts.quiet {
        super::progress::Bar::hidden()
    } else {
        let b = super::progress::Bar::new(
            steps_for(sim.t_max(), sim.scene().time.dt),
            "{elapsed_precise} [{bar:30}] {percent:>3}% {msg}",
        );
        b.set_position(sim.steps());
        b
    };
    let mut interrupt = Interrupt(stop);
    let mut progress = Progress(bar);
    run_observed(&mut sim, &mut [&mut interrupt, &mut files, &mut progress])?;
    let summary = files
        .summary
        .take()
        .ok_or_else(|| Error::Other("the run wrote no summary".into()))?;
    Ok(RunOutcome {
        summary,
        state: sim.state().clone(),
    })
}

/// `out/voxels.npy` (`output::voxels`) when the scene has obstacles or a
/// region: what the readers of the run need to know of its world.
fn write_voxels(scene: &Scene, out: &Path) -> Result<(), Error> {
    match scene.world()? {
        Some(w) => super::voxels::VoxelClasses::of_world(&w).write(out),
        None => Ok(()),
    }
}

fn copy_scene(scene: &Scene, out: &Path) -> Result<(), Error> {
    let dst = out.join("scene.toml");
    let text = if scene.obstacle_files().is_empty() {
        std::fs::read(&scene.source).map_err(|e| Error::io(&scene.source, e))?
    } else {
        // Obstacle and region files by their absolute paths, so that a
        // resume from this directory's scene.toml finds them.
        let abs = scene.with_overrides(&scene.absolute_file_overrides()?)?;
        format!(
            "# {}, with its files named by their absolute paths\n{}",
            scene.source.display(),
            abs.to_toml()
        )
        .into_bytes()
    };
    crate::atomic::write_atomic(&dst, |w| std::io::Write::write_all(w, &text))
}
