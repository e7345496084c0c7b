//! `covsim bench --batch B1,B2,…`: member-steps per second of `B` copies of
//! a scene stepped together on one GPU context (`field::gpu::batch`: one
//! submission per round for all members), against one member on one CPU
//! thread, measured in the same run.

use std::sync::{Arc, Barrier};
use std::time::Instant;

use serde::Serialize;

use crate::error::Error;
use crate::field::gpu::batch::serve;
use crate::field::gpu::{AdapterSelector, GpuContext, GpuField, GpuOptions};
use crate::field::{open_backend, BackendKind};
use crate::scene::Scene;
use crate::sim::simulation::Simulation;

/// One batch size on one backend.
#[derive(Clone, Debug, Serialize)]
pub struct BatchRow {
    /// Scene file name.
    pub scene: String,
    /// `gpu` (batched) or `cpu` (one member, one thread).
    pub backend: String,
    /// Adapter or CPU name.
    pub adapter: String,
    /// Members stepped together.
    pub members: usize,
    /// Steps each member made in the timed window.
    pub steps: usize,
    /// Wall seconds of the timed window.
    pub seconds: f64,
    /// Member-steps per wall second.
    pub member_steps_per_second: f64,
    /// GPU submissions per member-step (1/B when every round is full).
    pub submissions_per_member_step: f64,
    /// Host time of the batch server per member-step, µs (warm-up steps
    /// included), [`BatchStats::host_nanos`](crate::field::gpu::batch::BatchStats):
    /// the server's rate is at most 10⁶ / this member-steps/s on any GPU.
    pub server_host_us_per_member_step: f64,
}

/// Warm-up steps before the timed window (pipelines, caches, first rounds).
const WARMUP: usize = 3;

fn cpu_row(name: &str, scene: &Scene, steps: usize) -> Result<BatchRow, Error> {
    let field = open_backend(
        BackendKind::Cpu,
        scene.domain.grid(),
        scene.target,
        scene.subdomain_side(),
        None,
    )?;
    let adapter = field.info().adapter;
    let mut sim = Simulation::new(scene.clone(), field)?;
    for _ in 0..WARMUP {
        sim.step()?;
    }
    let t0 = Instant::now();
    for _ in 0..steps {
        sim.step()?;
    }
    let secs = t0.elapsed().as_secs_f64();
    Ok(BatchRow {
        scene: name.into(),
        backend: "cpu".into(),
        adapter,
        members: 1,
        steps,
        seconds: secs,
        member_steps_per_second: steps as f64 / secs,
        submissions_per_member_step: 0.0,
        server_host_us_per_member_step: 0.0,
    })
}

fn gpu_row(
    name: &str,
    scene: &Scene,
    ctx: &Arc<GpuContext>,
    members: usize,
    steps: usize,
) -> Result<BatchRow, Error> {
    let fields = (0..members)
        .map(|_| {
            GpuField::on(
                ctx.clone(),
                scene.domain.grid(),
                scene.target,
                scene.subdomain_side(),
                None,
                &GpuOptions::default(),
            )
        })
        .collect::<Result<Vec<_>, Error>>()?;
    let (proxies, server) = serve(ctx.clone(), fields)?;
    let start = Barrier::new(members + 1);
    let done = Barrier::new(members + 1);
    let secs = std::thread::scope(|s| -> Result<f64, Error> {
        let handles: Vec<_> = proxies
            .into_iter()
            .map(|p| {
                let (start, done) = (&start, &done);
                s.spawn(move || -> Result<(), Error> {
                    let mut sim = Simulation::new(scene.clone(), Box::new(p));
                    let mut run = || -> Result<(), Error> {
                        let sim = sim.as_mut().map_err(|e| Error::Other(e.to_string()))?;
                        for _ in 0..WARMUP {
                            sim.step()?;
                        }
                        Ok(())
                    };
                    let warm = run();
                    start.wait();
                    let timed = warm.and_then(|_| {
                        let sim = sim.as_mut().map_err(|e| Error::Other(e.to_string()))?;
                        for _ in 0..steps {
                            sim.step()?;
                        }
                        Ok(())
                    });
                    // Leave the batch before waiting, so that a member that
                    // failed does not hold up the others' rounds.
                    drop(sim);
                    done.wait();
                    timed
                })
            })
            .collect();
        start.wait();
        let t0 = Instant::now();
        done.wait();
        let secs = t0.elapsed().as_secs_f64();
        for h in handles {
            h.join()
                .map_err(|_| Error::Other("a batch member panicked".into()))??;
        }
        Ok(secs)
    })?;
    let stats = server.join()?;
    let warm_rounds = WARMUP as f64 + 1.0;
    let timed_rounds = (stats.rounds as f64 - warm_rounds).max(1.0);
    Ok(BatchRow {
        scene: name.into(),
        backend: "gpu".into(),
        adapter: ctx.adapter().label(),
        members,
        steps,
        seconds: secs,
        member_steps_per_second: (members * steps) as f64 / secs,
        submissions_per_member_step: timed_rounds / (members * steps) as f64,
        server_host_us_per_member_step: stats.host_nanos as f64
            / 1e3
            / (members * (steps + WARMUP)) as f64,
    })
}

/// Time `scene` (file `name`) batched `sizes` members at a time on the GPU,
/// each member making `steps` local-mode steps from the start pose, and one
/// member on the CPU.
pub fn run_batch_bench(
    name: &str,
    scene: &Scene,
    sizes: &[usize],
    steps: usize,
) -> Result<Vec<BatchRow>, Error> {
    let mut rows = vec![cpu_row(name, scene, steps)?];
    let ctx = match GpuContext::new(&AdapterSelector::any()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("bench --batch: no GPU rows: {e}");
            return Ok(rows);
        }
    };
    for &b in sizes {
        eprintln!("bench --batch: {name}, {b} members on {} …", ctx.adapter());
        rows.push(gpu_row(name, scene, &ctx, b, steps)?);
    }
    Ok(rows)
}

/// The markdown table of `rows`, with each row's rate against the CPU row.
pub fn markdown(rows: &[BatchRow]) -> String {
    let cpu = rows
        .iter()
        .find(|r| r.backend == "cpu")
        .map(|r| r.member_steps_per_second);
    let mut s = String::from(
        "| scene | backend | members | member-steps/s | vs one CPU thread | submissions per member-step | server host µs per member-step |\n|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let vs = cpu.map_or("—".into(), |c| {
            format!("{:.2}×", r.member_steps_per_second / c)
        });
        let host = if r.backend == "gpu" {
            format!("{:.1}", r.server_host_us_per_member_step)
        } else {
            "—".into()
        };
        s.push_str(&format!(
            "| {} | {} | {} | {:.0} | {} | {:.3} | {host} |\n",
            r.scene,
            r.backend,
            r.members,
            r.member_steps_per_second,
            vs,
            r.submissions_per_member_step
        ));
    }
    let mut adapters: Vec<String> = rows
        .iter()
        .map(|r| format!("{}: {}", r.backend, r.adapter))
        .collect();
    adapters.sort();
    adapters.dedup();
    for a in adapters {
        s.push_str(&format!("\n- {a}"));
    }
    s.push('\n');
    s
}
