//! `covsim bench --members`: the sweep rows of issue 12 — `quick` × 64 and
//! `paper-control` × 16 members, each member a fixed number of steps from
//! its start, on each backend, as member-steps per second and as the ratio to
//! running the same members one after another; and the GPU adapter's round
//! trip (an empty submission with a 4-byte read-back, median of 100).
//!
//! - `cpu`, sequential: one thread, the members one after another;
//!   parallel: the members spread over every core, one thread each at a time.
//! - `gpu`, sequential: each member alone on the context, one after another
//!   (one submission per member-step); batched: all members at once through
//!   `field::gpu::batch` (one submission per round).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use serde::Serialize;

use super::median;
use crate::error::Error;
use crate::field::gpu::batch::{drive_collect, driver_threads, serve};
use crate::field::gpu::{AdapterSelector, GpuContext, GpuField, GpuOptions};
use crate::field::{open_backend, BackendKind, CoverageField};
use crate::scene::Scene;
use crate::sim::simulation::Simulation;

/// The rows: scene file, members, steps per member.
pub const ROWS: [(&str, usize, usize); 2] =
    [("quick.toml", 64, 50), ("paper-control.toml", 16, 50)];

/// One scene, backend and way of running its members.
#[derive(Clone, Debug, Serialize)]
pub struct MemberRow {
    /// Scene file name.
    pub scene: String,
    /// `cpu` or `gpu`.
    pub backend: String,
    /// `sequential`, `parallel` (CPU threads) or `batched` (GPU).
    pub mode: String,
    /// Members.
    pub members: usize,
    /// Steps per member.
    pub steps: usize,
    /// Wall seconds for all members.
    pub seconds: f64,
    /// Member-steps per wall second.
    pub member_steps_per_second: f64,
    /// Against the same members run one after another on this backend.
    pub vs_sequential: f64,
}

/// `steps` steps of a simulation of `scene` on `field`.
fn steps_on(scene: &Scene, field: &mut dyn CoverageField, steps: usize) -> Result<(), Error> {
    let mut sim = Simulation::with_field(scene.clone(), field)?;
    for _ in 0..steps {
        if sim.step()?.is_some() {
            break;
        }
    }
    Ok(())
}

/// A CPU field for `scene`, zero at the start.
pub(super) fn cpu_field(scene: &Scene) -> Result<Box<dyn CoverageField>, Error> {
    open_backend(
        BackendKind::Cpu,
        scene.domain.grid(),
        scene.target,
        scene.subdomain_side(),
        None,
    )
}

fn gpu_field(ctx: &std::sync::Arc<GpuContext>, scene: &Scene) -> Result<GpuField, Error> {
    GpuField::on(
        ctx.clone(),
        scene.domain.grid(),
        scene.target,
        scene.subdomain_side(),
        None,
        &GpuOptions::default(),
    )
}

/// Seconds for `members` members on one thread, one after another.
fn cpu_sequential(scene: &Scene, members: usize, steps: usize) -> Result<f64, Error> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let t0 = Instant::now();
    pool.install(|| -> Result<(), Error> {
        for _ in 0..members {
            steps_on(scene, cpu_field(scene)?.as_mut(), steps)?;
        }
        Ok(())
    })?;
    Ok(t0.elapsed().as_secs_f64())
}

/// Seconds for `members` members on every core, one thread each at a time.
fn cpu_parallel(scene: &Scene, members: usize, steps: usize) -> Result<f64, Error> {
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let next = AtomicUsize::new(0);
    let t0 = Instant::now();
    std::thread::scope(|s| -> Result<(), Error> {
        let workers: Vec<_> = (0..jobs)
            .map(|_| {
                let next = &next;
                s.spawn(move || -> Result<(), Error> {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
                    pool.install(|| {
                        while next.fetch_add(1, Ordering::Relaxed) < members {
                            steps_on(scene, cpu_field(scene)?.as_mut(), steps)?;
                        }
                        Ok(())
                    })
                })
            })
            .collect();
        for w in workers {
            w.join()
                .map_err(|_| Error::Other("a bench thread panicked".into()))??;
        }
        Ok(())
    })?;
    Ok(t0.elapsed().as_secs_f64())
}

fn gpu_sequential(
    ctx: &std::sync::Arc<GpuContext>,
    scene: &Scene,
    members: usize,
    steps: usize,
) -> Result<f64, Error> {
    let t0 = Instant::now();
    for _ in 0..members {
        steps_on(scene, &mut gpu_field(ctx, scene)?, steps)?;
    }
    Ok(t0.elapsed().as_secs_f64())
}

fn gpu_batched(
    ctx: &std::sync::Arc<GpuContext>,
    scene: &Scene,
    members: usize,
    steps: usize,
) -> Result<f64, Error> {
    let fields = (0..members)
        .map(|_| gpu_field(ctx, scene))
        .collect::<Result<Vec<_>, Error>>()?;
    let t0 = Instant::now();
    let (proxies, server) = serve(ctx.clone(), fields)?;
    let threads = driver_threads(members);
    drive_collect(proxies, vec![(); members], threads, |_, f| {
        steps_on(scene, f, steps)
    })?
    .into_iter()
    .collect::<Result<(), Error>>()?;
    server.join()?;
    Ok(t0.elapsed().as_secs_f64())
}

fn row(
    scene: &str,
    backend: &str,
    mode: &str,
    m: usize,
    steps: usize,
    secs: f64,
    seq: f64,
) -> MemberRow {
    MemberRow {
        scene: scene.into(),
        backend: backend.into(),
        mode: mode.into(),
        members: m,
        steps,
        seconds: secs,
        member_steps_per_second: (m * steps) as f64 / secs,
        vs_sequential: seq / secs,
    }
}

/// The adapter measured and its round trip in ms, when there is one.
pub type RoundTrip = Option<(String, f64)>;

/// The rows of [`ROWS`] (each member making `steps` steps when given) on
/// the CPU and, with `gpu` and when wgpu sees an adapter, the GPU, and that
/// adapter's round trip in ms (median of 100).
pub fn run_members_bench(
    scenes_dir: &std::path::Path,
    steps: Option<usize>,
    gpu: bool,
) -> Result<(Vec<MemberRow>, RoundTrip), Error> {
    let ctx = if gpu {
        match GpuContext::new(&AdapterSelector::any()) {
            Ok(c) => Some(c),
            Err(e) => {
                eprintln!("bench --members: no GPU rows: {e}");
                None
            }
        }
    } else {
        None
    };
    let mut rows = Vec::new();
    for (name, m, default_steps) in ROWS {
        let steps = steps.unwrap_or(default_steps).max(1);
        let scene = Scene::load(&scenes_dir.join(name))?;
        eprintln!("bench --members: {name} × {m}, {steps} steps each …");
        let seq = cpu_sequential(&scene, m, steps)?;
        rows.push(row(name, "cpu", "sequential", m, steps, seq, seq));
        let par = cpu_parallel(&scene, m, steps)?;
        rows.push(row(name, "cpu", "parallel", m, steps, par, seq));
        if let Some(ctx) = &ctx {
            let seq = gpu_sequential(ctx, &scene, m, steps)?;
            rows.push(row(name, "gpu", "sequential", m, steps, seq, seq));
            let bat = gpu_batched(ctx, &scene, m, steps)?;
            rows.push(row(name, "gpu", "batched", m, steps, bat, seq));
        }
    }
    let rt = match &ctx {
        Some(c) => Some((c.adapter().label(), median(c.round_trips(100)?) * 1e3)),
        None => None,
    };
    Ok((rows, rt))
}

/// The markdown table of `rows` and the round trip.
pub fn markdown(rows: &[MemberRow], rt: &RoundTrip) -> String {
    let mut s = String::from(
        "| scene | members × steps | backend | mode | member-steps/s | vs sequential |\n|---|---|---|---|---|---|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {} × {} | {} | {} | {:.0} | {:.2}× |\n",
            r.scene,
            r.members,
            r.steps,
            r.backend,
            r.mode,
            r.member_steps_per_second,
            r.vs_sequential
        ));
    }
    if let Some((a, ms)) = rt {
        s.push_str(&format!(
            "\nGPU round trip (empty submission, 4-byte read-back, median of 100): {ms:.3} ms on {a}\n"
        ));
    }
    s
}
