//! The run loop: steps a scene on a field backend until full coverage or the
//! horizon, records the outputs of docs/model.md §10, writes checkpoints, and shows
//! progress.
//!
//! Checkpoints ([`super::checkpoint`]) are written every
//! `checkpoint_every` simulated seconds and at the end, each holding the state
//! before a step's decision phase. A run stopped by the `stop` flag (SIGINT, SIGHUP,
//! SIGTERM) finishes its step, decides and records the next instant, writes a
//! checkpoint and every output, and reports `stop_reason = "interrupted"`.
//! [`resume`] continues from a checkpoint; on the CPU backend the outputs are
//! then byte for byte those of the run done in one go (but `wall_seconds`).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

use super::checkpoint::{self, Checkpoint};
use super::state::SimState;
use super::step::{advance, augmentation_balls, decide, monitor_separation, StepContext};
use crate::error::Error;
use crate::field::{AgentView, CoverageField};
use crate::model::automaton::Mode;
use crate::output::npy::write_f32;
use crate::output::records::Records;
use crate::output::summary::Summary;
use crate::scene::Scene;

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

/// Steps to reach `t_max` with step `dt`.
fn steps_for(t_max: f64, dt: f64) -> u64 {
    (t_max / dt - 1e-9).ceil().max(0.0) as u64
}

/// Refuse a scene whose field this machine cannot hold, before anything is
/// allocated: the run keeps `Q` and, for its outputs and checkpoints, one copy.
pub fn check_memory(scene: &Scene) -> Result<(), Error> {
    let need = scene.domain.grid().len() as u64 * 4 * 2;
    if let Some(avail) = available_memory() {
        if need > avail {
            return Err(Error::input(
                &scene.source,
                "domain.voxel",
                format!(
                    "the field and its output copy need {need} bytes ({:.2} GiB); this machine has {avail} bytes ({:.2} GiB) available",
                    need as f64 / (1u64 << 30) as f64,
                    avail as f64 / (1u64 << 30) as f64
                ),
            ));
        }
    }
    Ok(())
}

/// `MemAvailable` of `/proc/meminfo`, bytes, where there is one.
fn available_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb.saturating_mul(1024))
}

/// `E(0)` as the backend reports it for the start state: the same sum as
/// every later `E(t)`, so that `E/E0` is exactly 1 at `t = 0` and the
/// reduction order is fixed.
fn initial_error(
    scene: &Scene,
    st: &SimState,
    field: &mut dyn CoverageField,
) -> Result<f64, Error> {
    let views: Vec<AgentView> = (0..st.agents.len())
        .map(|i| AgentView {
            sensor: st.agents[i].sensor(&scene.agents[i]),
            balls: augmentation_balls(scene, &st.agents, i),
        })
        .collect();
    let e = field.local_terms(&views)?.error;
    if e.is_finite() {
        Ok(e)
    } else {
        Err(Error::NonFinite {
            quantity: "initial field error E(0)".into(),
            agent: 0,
            time: 0.0,
        })
    }
}

/// Run `scene` on `field`, writing into `opts.out_dir`. `stop` ends the run
/// early (after the current step, with a checkpoint and every output written).
pub fn run(
    scene: &Scene,
    field: &mut dyn CoverageField,
    opts: &RunOptions,
    stop: &AtomicBool,
) -> Result<RunOutcome, Error> {
    let out = &opts.out_dir;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    // A checkpoint of an earlier run here would not match the new outputs.
    let stale = out.join(checkpoint::FILE_NAME);
    match std::fs::remove_file(&stale) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(Error::io(&stale, e)),
        _ => {}
    }
    copy_scene(scene, out)?;
    field.set_quadrature(scene.quadrature);
    let mut st = SimState::new(scene, 0.0);
    let e0 = initial_error(scene, &st, field)?;
    st.e0 = e0;
    st.error = e0;
    let rec = Records::create(out, scene.agents.len(), false)?;
    drive(
        scene,
        field,
        opts,
        stop,
        Start {
            st,
            rec,
            wall_prior: 0.0,
            scene_source: scene.source.display().to_string(),
            t_max: opts.t_max.unwrap_or(scene.time.t_max),
        },
    )
}

/// A run directory ready to resume: the scene and its checkpoint, checked
/// against each other.
pub struct Resumable {
    /// The scene (the directory's `scene.toml` or the one given).
    pub scene: Scene,
    /// The checkpoint.
    pub checkpoint: Checkpoint,
    /// Where the checkpoint was read.
    pub path: PathBuf,
}

/// Read `dir/checkpoint` and the scene (`scene`, else `dir/scene.toml`), and
/// check that they belong together. Every problem is an [`Error::Input`].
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
    let scene_path = scene
        .map(Path::to_path_buf)
        .unwrap_or_else(|| dir.join("scene.toml"));
    let sc = Scene::load(&scene_path)?;
    check_memory(&sc)?;
    let ck = Checkpoint::read(&path)?;
    ck.check_scene(&path, &sc)?;
    Ok(Resumable {
        scene: sc,
        checkpoint: ck,
        path,
    })
}

/// Continue the run of `ck` (read from `ck_path` in `opts.out_dir`) on
/// `field`, which the caller created from the checkpoint's field (moved out
/// of `ck.field`). Cuts `metrics.csv` and `trajectory.csv` back to the
/// checkpoint's lengths, appends to them, and rewrites `summary.json`,
/// `field.npy` and the checkpoint. `opts.t_max` defaults to the checkpoint's.
pub fn resume(
    scene: &Scene,
    field: &mut dyn CoverageField,
    opts: &RunOptions,
    stop: &AtomicBool,
    ck: Checkpoint,
    ck_path: &Path,
) -> Result<RunOutcome, Error> {
    field.set_quadrature(scene.quadrature);
    if let Some(s) = &ck.sums {
        field
            .import_sums(s)
            .map_err(|e| Error::input(ck_path, "sums", e.to_string()))?;
    }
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
    let rec = Records::resume(&opts.out_dir, ck.csv_bytes, ck_path)?;
    drive(
        scene,
        field,
        opts,
        stop,
        Start {
            st: ck.state,
            rec,
            wall_prior: ck.wall_seconds,
            scene_source: ck.scene_source,
            t_max,
        },
    )
}

/// Where [`drive`] starts.
struct Start {
    st: SimState,
    rec: Records,
    wall_prior: f64,
    scene_source: String,
    t_max: f64,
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

/// The run loop shared by [`run`] and [`resume`].
fn drive(
    scene: &Scene,
    field: &mut dyn CoverageField,
    opts: &RunOptions,
    stop: &AtomicBool,
    start: Start,
) -> Result<RunOutcome, Error> {
    let wall = Instant::now();
    let out = &opts.out_dir;
    let Start {
        mut st,
        mut rec,
        wall_prior,
        scene_source,
        t_max,
    } = start;
    let ctx = StepContext::new(scene);
    let dt = scene.time.dt;
    let max_steps = steps_for(t_max, dt);
    let stride = ((opts.record_every / dt).round() as u64).max(1);
    let ck_stride = ((opts.checkpoint_every / dt).round() as u64).max(1);
    let snap_stride = opts
        .snapshot_every
        .map(|s| ((s / dt).round() as u64).max(1));
    let ck_path = out.join(checkpoint::FILE_NAME);
    let info = field.info();
    let g = ctx.grid.clone();
    let shape = [g.n[2], g.n[1], g.n[0]];
    let make_ck = |st: &SimState, bytes: [u64; 2], field: &mut dyn CoverageField| {
        Ok::<_, Error>(Checkpoint {
            version: checkpoint::covsim_version().into(),
            fingerprint: checkpoint::scene_fingerprint(scene),
            quadrature: scene.quadrature,
            scene_source: scene_source.clone(),
            backend: info.backend.clone(),
            t_max,
            record_every: opts.record_every,
            wall_seconds: wall_prior + wall.elapsed().as_secs_f64(),
            csv_bytes: bytes,
            state: st.clone(),
            shape,
            field: field.read_field()?,
            sums: field.export_sums(),
        })
    };

    let bar = if opts.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(max_steps);
        b.set_style(
            ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {percent:>3}% {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b.set_position(st.steps);
        b
    };

    let mut interrupted = false;
    let mut last_ck: Option<u64> = None;
    // The state before the last decision phase and the CSV lengths then: the
    // end checkpoint.
    let mut end: Option<(SimState, [u64; 2])> = None;
    let result: Result<&str, Error> = (|| loop {
        let pre = st.clone();
        let pre_bytes = rec.bytes();
        let prev_error = st.error;
        decide(&ctx, &mut st, field)?;
        let en = st.error_norm();
        st.milestones.observe(st.t, en);
        if st.error > prev_error + 1e-12 * st.e0.max(1e-30) {
            st.monitors.error_rises += 1;
            if st.monitors.first_error_rise.is_none() {
                st.monitors.first_error_rise = Some((st.t, st.error - prev_error));
            }
        }
        let margin = monitor_separation(scene, &mut st);
        let reason = if en <= scene.time.stop_error {
            Some("full_coverage")
        } else if st.steps >= max_steps {
            Some("t_max")
        } else if interrupted {
            Some("interrupted")
        } else {
            None
        };
        if st.steps % stride == 0 || reason.is_some() {
            check_recordable(&st, margin)?;
            rec.record(&st, margin)?;
        }
        if let Some(k) = snap_stride {
            if st.steps % k == 0 || reason.is_some() {
                crate::viz::write_snapshot(out, st.t, &field.read_field()?, shape)?;
            }
        }
        if let Some(r) = reason {
            end = Some((pre, pre_bytes));
            return Ok(r);
        }
        advance(&ctx, &mut st, field)?;
        if stop.load(Ordering::Relaxed) {
            // Finish: decide and record this instant, then stop.
            interrupted = true;
        } else if st.steps % ck_stride == 0 {
            rec.sync()?;
            make_ck(&st, rec.bytes(), field)?.write(&ck_path)?;
            last_ck = Some(st.steps);
        }
        if st.steps % 256 == 0 {
            bar.set_position(st.steps);
            bar.set_message(format!(
                "t={:.0}s E/E0={:.3e} {}",
                st.t,
                st.error_norm(),
                mode_counts(&st)
            ));
        }
    })();
    bar.finish_and_clear();

    // Whatever happened, write what was simulated; the first error wins.
    let mut first_err: Option<Error> = None;
    let mut keep = |r: Result<(), Error>| {
        if let Err(e) = r {
            first_err.get_or_insert(e);
        }
    };
    keep(rec.sync());
    let reason = match &result {
        Ok(r) => *r,
        Err(_) => "error",
    };
    if let (Ok(_), Some((pre, bytes))) = (&result, &end) {
        if last_ck != Some(pre.steps) {
            keep(make_ck(pre, *bytes, field).and_then(|c| c.write(&ck_path)));
        }
    }
    match field.read_field() {
        // The field only if finite: nothing non-finite is written as data.
        Ok(q) if q.iter().all(|v| v.is_finite()) => {
            keep(write_f32(&out.join("field.npy"), &shape, &q));
            if opts.export_vti {
                keep(crate::viz::write_vti(
                    &out.join("field.vti"),
                    &q,
                    g.min,
                    g.h,
                    shape,
                ));
            }
        }
        Ok(_) => {}
        Err(e) => keep(Err(e)),
    }
    let mut summary = Summary::new(
        scene,
        &st,
        &info.backend,
        &info.adapter,
        wall_prior + wall.elapsed().as_secs_f64(),
        reason,
    );
    summary.scene = scene_source;
    keep(summary.write(&out.join("summary.json")));
    result?;
    if let Some(e) = first_err {
        return Err(e);
    }
    Ok(RunOutcome { summary, state: st })
}

fn copy_scene(scene: &Scene, out: &Path) -> Result<(), Error> {
    let dst = out.join("scene.toml");
    let text = std::fs::read(&scene.source).map_err(|e| Error::io(&scene.source, e))?;
    crate::output::atomic::write_atomic(&dst, |w| std::io::Write::write_all(w, &text))
}
