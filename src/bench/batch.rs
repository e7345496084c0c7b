//! `covsim bench --batch B1,B2,…`: member-steps per second of `B` copies of
//! a scene stepped together on one GPU context (`field::gpu::batch`: one
//! submission per round for all members), against one member on the CPU
//! backend (with its threads) and against the CPU backend on every core (one member per core,
//! one thread each, stepped at once), measured in the same run.

use std::sync::{Arc, Barrier};
use std::time::Instant;

use serde::Serialize;

use super::members::cpu_field;
use crate::error::Error;
use crate::field::gpu::batch::{serve, thread_cpu_ns};
use crate::field::gpu::{AdapterSelector, GpuContext, GpuField, GpuOptions};
use crate::field::{AgentView, BackendInfo, Ball, CoverageField, StepTerms, SubdomainSum};
use crate::model::grid::Grid;
use crate::model::quadrature::Quadrature;
use crate::model::sensing::Sensor;
use crate::scene::Scene;
use crate::sim::simulation::Simulation;

/// One batch size on one backend.
#[derive(Clone, Debug, Serialize)]
pub struct BatchRow {
    /// Scene file name.
    pub scene: String,
    /// `gpu` (batched), `cpu` (one member, with the CPU backend's threads) or `cpu-cores`
    /// (one member per core, one thread each, at once).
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
    /// the server's rate is at most 10⁶ / this member-steps/s on any GPU
    /// (less, counting [`BatchRow::server_submit_us_per_member_step`]).
    pub server_host_us_per_member_step: f64,
    /// The server's CPU time in the submissions per member-step, µs
    /// ([`BatchStats::submit_nanos`](crate::field::gpu::batch::BatchStats)):
    /// the same thread, so the server's cap is 10⁶ / (this + the above) on
    /// a GPU whose driver does the same work per submission.
    pub server_submit_us_per_member_step: f64,
    /// CPU time of the members' own threads per member-step in the timed
    /// window, µs: the automaton, guards, laws and waypoints, encoding the
    /// member's own queries and reading their answers back (for the `cpu` row: the whole step, field
    /// included). Members run in parallel, so on `C` cores they cap a batch
    /// at `C · 10⁶ /` this member-steps/s whatever the GPU.
    pub member_host_us_per_member_step: f64,
    /// `cpu` row only: the part of [`BatchRow::member_host_us_per_member_step`]
    /// spent outside the field's calls, µs: the simulation itself (automaton,
    /// guards, laws, waypoints, collision avoidance), which no field backend
    /// can take away. 0 on `gpu` rows.
    pub outside_field_us_per_step: f64,
}

/// A [`CoverageField`] that adds up the thread CPU time spent in its
/// field's calls (the queries the simulation makes per step).
struct Timed {
    field: Box<dyn CoverageField>,
    nanos: std::rc::Rc<std::cell::Cell<u64>>,
}

impl Timed {
    fn time<T>(&mut self, f: impl FnOnce(&mut dyn CoverageField) -> T) -> T {
        let c0 = thread_cpu_ns();
        let out = f(&mut *self.field);
        self.nanos
            .set(self.nanos.get() + thread_cpu_ns().saturating_sub(c0));
        out
    }
}

impl CoverageField for Timed {
    fn info(&self) -> BackendInfo {
        self.field.info()
    }
    fn grid(&self) -> &Grid {
        self.field.grid()
    }
    fn quadrature(&self) -> Quadrature {
        self.field.quadrature()
    }
    fn set_quadrature(&mut self, q: Quadrature) {
        self.field.set_quadrature(q)
    }
    fn local_terms(&mut self, views: &[AgentView]) -> Result<StepTerms, Error> {
        self.time(|f| f.local_terms(views))
    }
    fn local_terms_where(
        &mut self,
        views: &[AgentView],
        need: &[bool],
    ) -> Result<StepTerms, Error> {
        self.time(|f| f.local_terms_where(views, need))
    }
    fn deposit(&mut self, sensors: &[Sensor], dt: f64) -> Result<(), Error> {
        self.time(|f| f.deposit(sensors, dt))
    }
    fn recompute_error(&mut self) -> Result<f64, Error> {
        self.time(|f| f.recompute_error())
    }
    fn subdomain_sums(&mut self, balls: &[Ball]) -> Result<Vec<SubdomainSum>, Error> {
        self.time(|f| f.subdomain_sums(balls))
    }
    fn orientation_scores(
        &mut self,
        sensor: &Sensor,
        balls: &[Ball],
        candidates: &[(f64, f64)],
    ) -> Result<Vec<f64>, Error> {
        self.time(|f| f.orientation_scores(sensor, balls, candidates))
    }
    fn read_field(&mut self) -> Result<Vec<f32>, Error> {
        self.time(|f| f.read_field())
    }
    fn sample(&mut self, idx: &[usize]) -> Result<Vec<f32>, Error> {
        self.time(|f| f.sample(idx))
    }
}

/// Warm-up steps before the timed window (pipelines, caches, first rounds).
const WARMUP: usize = 3;

fn cpu_row(name: &str, scene: &Scene, steps: usize) -> Result<BatchRow, Error> {
    let field = cpu_field(scene)?;
    let adapter = field.info().adapter;
    let nanos = std::rc::Rc::new(std::cell::Cell::new(0));
    let timed = Timed {
        field,
        nanos: nanos.clone(),
    };
    let mut sim = Simulation::new(scene.clone(), Box::new(timed))?;
    for _ in 0..WARMUP {
        sim.step()?;
    }
    let f0 = nanos.get();
    let (t0, c0) = (Instant::now(), thread_cpu_ns());
    for _ in 0..steps {
        sim.step()?;
    }
    let secs = t0.elapsed().as_secs_f64();
    let cpu_ns = thread_cpu_ns().saturating_sub(c0);
    let field_ns = nanos.get().saturating_sub(f0);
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
        server_submit_us_per_member_step: 0.0,
        member_host_us_per_member_step: cpu_ns as f64 / 1e3 / steps as f64,
        outside_field_us_per_step: cpu_ns.saturating_sub(field_ns) as f64 / 1e3 / steps as f64,
    })
}

/// Run `each` on every item, each on a thread of its own, and time the
/// window between the two barriers it is handed (every thread meets both,
/// whatever fails): the window's wall seconds and the sum of what the
/// threads return (their CPU time in it, ns).
fn window<I: Send>(
    items: Vec<I>,
    each: impl Fn(I, &Barrier, &Barrier) -> Result<u64, Error> + Sync,
) -> Result<(f64, u64), Error> {
    let start = Barrier::new(items.len() + 1);
    let done = Barrier::new(items.len() + 1);
    std::thread::scope(|s| -> Result<(f64, u64), Error> {
        let handles: Vec<_> = items
            .into_iter()
            .map(|item| {
                let (each, start, done) = (&each, &start, &done);
                s.spawn(move || each(item, start, done))
            })
            .collect();
        start.wait();
        let t0 = Instant::now();
        done.wait();
        let secs = t0.elapsed().as_secs_f64();
        let mut ns = 0u64;
        for h in handles {
            ns += h
                .join()
                .map_err(|_| Error::Other("a bench thread panicked".into()))??;
        }
        Ok((secs, ns))
    })
}

/// Make a simulation and its warm-up steps, wait at `start`, make `steps`
/// timed steps, drop the simulation (a batch member leaves the batch, so
/// that one that failed does not hold up the others' rounds) and wait at
/// `done`: the thread's CPU time in the timed steps, ns.
fn warm_then_time<'a>(
    make: impl FnOnce() -> Result<Simulation<'a>, Error>,
    steps: usize,
    start: &Barrier,
    done: &Barrier,
) -> Result<u64, Error> {
    let warm = make().and_then(|mut sim| {
        for _ in 0..WARMUP {
            sim.step()?;
        }
        Ok(sim)
    });
    start.wait();
    let timed = warm.and_then(|mut sim| {
        let c0 = thread_cpu_ns();
        for _ in 0..steps {
            sim.step()?;
        }
        Ok(thread_cpu_ns().saturating_sub(c0))
    });
    done.wait();
    timed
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
    let (secs, member_ns) = window(proxies, |p, start, done| {
        warm_then_time(
            || Simulation::new(scene.clone(), Box::new(p)),
            steps,
            start,
            done,
        )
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
        server_submit_us_per_member_step: stats.submit_nanos as f64
            / 1e3
            / (members * (steps + WARMUP)) as f64,
        member_host_us_per_member_step: member_ns as f64 / 1e3 / (members * steps) as f64,
        outside_field_us_per_step: 0.0,
    })
}

/// One member per core on the CPU backend, one thread each, all stepped at
/// once: what the CPU backend does with every core (the timed window is
/// the steps after the warm-up, as for the GPU rows).
fn cpu_cores_row(name: &str, scene: &Scene, steps: usize) -> Result<BatchRow, Error> {
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let adapter = std::sync::Mutex::new(String::new());
    let (secs, member_ns) = window((0..jobs).collect(), |_, start, done| {
        let make = || {
            let field = cpu_field(scene)?;
            if let Ok(mut a) = adapter.lock() {
                *a = field.info().adapter;
            }
            Simulation::new(scene.clone(), field)
        };
        // One thread per member: the steps run in a one-thread pool.
        match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
            Ok(pool) => pool.install(|| warm_then_time(make, steps, start, done)),
            Err(e) => warm_then_time(|| Err(Error::Other(e.to_string())), steps, start, done),
        }
    })?;
    let adapter = adapter.into_inner().unwrap_or_default();
    Ok(BatchRow {
        scene: name.into(),
        backend: "cpu-cores".into(),
        adapter: format!("{adapter}, {jobs} members at once"),
        members: jobs,
        steps,
        seconds: secs,
        member_steps_per_second: (jobs * steps) as f64 / secs,
        submissions_per_member_step: 0.0,
        server_host_us_per_member_step: 0.0,
        server_submit_us_per_member_step: 0.0,
        member_host_us_per_member_step: member_ns as f64 / 1e3 / (jobs * steps) as f64,
        outside_field_us_per_step: 0.0,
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
    let mut rows = vec![
        cpu_row(name, scene, steps)?,
        cpu_cores_row(name, scene, steps)?,
    ];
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

/// What the host alone allows a batch, whatever the GPU: the simulation
/// outside the field caps any backend at (CPU µs per step) / (µs outside the
/// field) times the CPU backend on the same cores; the members'
/// threads cap a batch at (CPU µs per step) / (member host µs per member-step)
/// times the CPU backend on the same cores, and the one server thread at
/// 10⁶ / (server host µs per member-step) member-steps/s (less, counting
/// the submissions' host work, which depends on the driver).
fn ceilings(rows: &[BatchRow]) -> String {
    let Some(cpu) = rows.iter().find(|r| r.backend == "cpu") else {
        return String::new();
    };
    let mut s = String::new();
    if cpu.outside_field_us_per_step > 0.0 {
        s.push_str(&format!(
            "\n- cpu: {:.1} of the {:.1} µs of a step are spent outside the field (the \
             simulation itself): no field backend can run members faster than {:.1}× the CPU \
             backend on the same cores",
            cpu.outside_field_us_per_step,
            cpu.member_host_us_per_member_step,
            cpu.member_host_us_per_member_step / cpu.outside_field_us_per_step
        ));
    }
    let cores = rows.iter().find(|r| r.backend == "cpu-cores");
    for r in rows.iter().filter(|r| r.backend == "gpu") {
        if let Some(c) = cores {
            s.push_str(&format!(
                "\n- {} members on the GPU: {:.2}× the CPU backend on all {} cores ({:.0} against \
                 {:.0} member-steps/s)",
                r.members,
                r.member_steps_per_second / c.member_steps_per_second,
                c.members,
                r.member_steps_per_second,
                c.member_steps_per_second
            ));
        }
        if r.member_host_us_per_member_step <= 0.0 || r.server_host_us_per_member_step <= 0.0 {
            continue;
        }
        s.push_str(&format!(
            "\n- {} members: the host alone caps the batch at {:.1}× the CPU backend on the \
             same cores (members' threads) and at {:.0} member-steps/s (the server thread; \
             {:.0} counting its submissions)",
            r.members,
            cpu.member_host_us_per_member_step / r.member_host_us_per_member_step,
            1e6 / r.server_host_us_per_member_step,
            1e6 / (r.server_host_us_per_member_step + r.server_submit_us_per_member_step)
        ));
    }
    s
}

/// The markdown table of `rows`, with each row's rate against the CPU row.
pub fn markdown(rows: &[BatchRow]) -> String {
    let cpu = rows
        .iter()
        .find(|r| r.backend == "cpu")
        .map(|r| r.member_steps_per_second);
    let mut s = String::from(
        "| scene | backend | members | member-steps/s | vs one CPU member | submissions per member-step | server host µs per member-step | server µs in submissions | member host µs per member-step |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let vs = cpu.map_or("—".into(), |c| {
            format!("{:.2}×", r.member_steps_per_second / c)
        });
        let (host, submit) = if r.backend == "gpu" {
            (
                format!("{:.1}", r.server_host_us_per_member_step),
                format!("{:.1}", r.server_submit_us_per_member_step),
            )
        } else {
            ("—".into(), "—".into())
        };
        s.push_str(&format!(
            "| {} | {} | {} | {:.0} | {} | {:.3} | {host} | {submit} | {:.1} |\n",
            r.scene,
            r.backend,
            r.members,
            r.member_steps_per_second,
            vs,
            r.submissions_per_member_step,
            r.member_host_us_per_member_step
        ));
    }
    s.push_str(&ceilings(rows));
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
