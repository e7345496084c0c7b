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
use crate::field::gpu::batch::{drive_collect, driver_threads, serve_cohorts, thread_cpu_ns};
use crate::field::gpu::{AdapterSelector, GpuContext, GpuField, GpuOptions};
use crate::field::{AgentView, BackendInfo, Ball, CoverageField, StepTerms, SubdomainSum};
use crate::model::grid::Grid;
use crate::model::quadrature::Quadrature;
use crate::model::sensing::Sensor;
use crate::scene::Scene;
use crate::sim::simulation::Simulation;

/// What ran a batch row's members (`bench.json`'s `backend`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BatchBackend {
    /// One member, with the CPU backend's threads (`cpu`).
    Cpu,
    /// One member per core on the CPU backend, one thread each (`cpu-cores`).
    CpuCores,
    /// The members batched on one GPU (`gpu`).
    Gpu,
}

impl std::fmt::Display for BatchBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            BatchBackend::Cpu => "cpu",
            BatchBackend::CpuCores => "cpu-cores",
            BatchBackend::Gpu => "gpu",
        })
    }
}

/// One batch size on one backend.
#[derive(Clone, Debug, Serialize)]
pub struct BatchRow {
    /// Scene file name.
    pub scene: String,
    /// What ran the members.
    pub backend: BatchBackend,
    /// Adapter or CPU name.
    pub adapter: String,
    /// Members stepped together.
    pub members: usize,
    /// `gpu` rows: the cohorts the members were split into, each with a
    /// server thread of its own and its own rounds in flight
    /// ([`serve_cohorts`]); 0 on CPU rows.
    pub cohorts: usize,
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
    /// CPU time of the threads that run the members per member-step in the
    /// timed window, µs (`gpu` rows: the driver threads, one per core, each
    /// running its members as coroutines): the automaton, guards, laws and
    /// waypoints, encoding the members' queries, handing them over and
    /// reading their answers back (for the `cpu` row: the whole step, field
    /// included). They run in parallel, so on `C` cores they cap a batch at
    /// `C · 10⁶ /` this member-steps/s whatever the GPU.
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
    nanos: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl Timed {
    fn time<T>(&mut self, f: impl FnOnce(&mut dyn CoverageField) -> T) -> T {
        let c0 = thread_cpu_ns();
        let out = f(&mut *self.field);
        self.nanos.fetch_add(
            thread_cpu_ns().saturating_sub(c0),
            std::sync::atomic::Ordering::Relaxed,
        );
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
    fn voronoi_moments(
        &mut self,
        sites: &[crate::model::lloyd::Site],
        whole: bool,
    ) -> Result<Vec<crate::model::lloyd::CellMoments>, Error> {
        self.time(|f| f.voronoi_moments(sites, whole))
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
    let nanos = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let timed = Timed {
        field,
        nanos: nanos.clone(),
    };
    let mut sim = Simulation::new(scene.clone(), Box::new(timed))?;
    for _ in 0..WARMUP {
        sim.step()?;
    }
    let f0 = nanos.load(std::sync::atomic::Ordering::Relaxed);
    let (t0, c0) = (Instant::now(), thread_cpu_ns());
    for _ in 0..steps {
        sim.step()?;
    }
    let secs = t0.elapsed().as_secs_f64();
    let cpu_ns = thread_cpu_ns().saturating_sub(c0);
    let field_ns = nanos
        .load(std::sync::atomic::Ordering::Relaxed)
        .saturating_sub(f0);
    Ok(BatchRow {
        scene: name.into(),
        backend: BatchBackend::Cpu,
        adapter,
        members: 1,
        cohorts: 0,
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

/// One member's timed steps: the thread that ran them, and that thread's
/// CPU clock and the wall clock before and after them. The window is taken
/// from the members' own clocks: a thread that merely watched them could
/// be scheduled late on a machine whose cores they keep busy, and see a
/// shorter window than they ran.
struct Span {
    thread: std::thread::ThreadId,
    cpu: (u64, u64),
    wall: (Instant, Instant),
}

impl Span {
    /// `steps` steps of `sim`, timed.
    fn of_steps(sim: &mut Simulation<'_>, steps: usize) -> Result<Span, Error> {
        let (c0, w0) = (thread_cpu_ns(), Instant::now());
        for _ in 0..steps {
            sim.step()?;
        }
        Ok(Span {
            thread: std::thread::current().id(),
            cpu: (c0, thread_cpu_ns()),
            wall: (w0, Instant::now()),
        })
    }

    /// The window from the first member's first timed step to the last
    /// member's last, in wall seconds, and the threads' CPU time in it, ns
    /// (per thread, from its first member's start to its last member's end:
    /// members driven by one thread share its clock).
    fn window(spans: &[Span]) -> (f64, u64) {
        let (Some(t0), Some(t1)) = (
            spans.iter().map(|s| s.wall.0).min(),
            spans.iter().map(|s| s.wall.1).max(),
        ) else {
            return (0.0, 0);
        };
        let mut threads: Vec<(std::thread::ThreadId, u64, u64)> = Vec::new();
        for s in spans {
            match threads.iter_mut().find(|t| t.0 == s.thread) {
                Some(t) => {
                    t.1 = t.1.min(s.cpu.0);
                    t.2 = t.2.max(s.cpu.1);
                }
                None => threads.push((s.thread, s.cpu.0, s.cpu.1)),
            }
        }
        let ns = threads.iter().map(|t| t.2.saturating_sub(t.1)).sum();
        ((t1 - t0).as_secs_f64(), ns)
    }
}

/// A member's warm-up steps, then `steps` timed ones. Members of a batch
/// step in lockstep (a round waits for every member), so their timed steps
/// start after the same round.
fn timed_steps(sim: Result<Simulation<'_>, Error>, steps: usize) -> Result<Span, Error> {
    let mut sim = sim?;
    for _ in 0..WARMUP {
        sim.step()?;
    }
    Span::of_steps(&mut sim, steps)
}

fn gpu_row(
    name: &str,
    scene: &Scene,
    ctx: &Arc<GpuContext>,
    members: usize,
    cohorts: usize,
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
    let (proxies, server) = serve_cohorts(ctx.clone(), fields, cohorts)?;
    let cohorts = server.servers();
    let spans = drive_collect(
        proxies,
        vec![(); members],
        driver_threads(members.div_ceil(cohorts)),
        |_, field| timed_steps(Simulation::with_field(scene.clone(), field), steps),
    )?
    .into_iter()
    .collect::<Result<Vec<Span>, Error>>()?;
    let (secs, member_ns) = Span::window(&spans);
    let stats = server.join()?;
    // Each cohort's warm-up rounds.
    let warm_rounds = (WARMUP as f64 + 1.0) * cohorts as f64;
    let timed_rounds = (stats.rounds as f64 - warm_rounds).max(1.0);
    Ok(BatchRow {
        scene: name.into(),
        backend: BatchBackend::Gpu,
        adapter: ctx.adapter().label(),
        members,
        cohorts,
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
    // Every member is made and warmed up before any is timed.
    let start = Barrier::new(jobs);
    let spans = std::thread::scope(|s| {
        let handles: Vec<_> = (0..jobs)
            .map(|_| {
                let (adapter, start) = (&adapter, &start);
                s.spawn(move || {
                    let make = || {
                        let field = cpu_field(scene)?;
                        if let Ok(mut a) = adapter.lock() {
                            *a = field.info().adapter;
                        }
                        let mut sim = Simulation::new(scene.clone(), field)?;
                        for _ in 0..WARMUP {
                            sim.step()?;
                        }
                        Ok::<_, Error>(sim)
                    };
                    // One thread per member: the steps run in a one-thread pool.
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(1)
                        .build()
                        .map_err(Error::ThreadPool);
                    // The barrier is met whatever failed, so that no thread
                    // waits forever.
                    match pool {
                        Ok(p) => p.install(|| {
                            let warm = make();
                            start.wait();
                            Span::of_steps(&mut warm?, steps)
                        }),
                        Err(e) => {
                            start.wait();
                            Err(e)
                        }
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .map_err(|_| Error::Other("a bench thread panicked".into()))?
            })
            .collect::<Result<Vec<Span>, Error>>()
    })?;
    let (secs, member_ns) = Span::window(&spans);
    let adapter = adapter.into_inner().unwrap_or_default();
    Ok(BatchRow {
        scene: name.into(),
        backend: BatchBackend::CpuCores,
        adapter: format!("{adapter}, {jobs} members at once"),
        members: jobs,
        cohorts: 0,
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
/// in each number of `cohorts` given, each member making `steps`
/// local-mode steps from the start pose, and one member on the CPU.
pub fn run_batch_bench(
    name: &str,
    scene: &Scene,
    sizes: &[usize],
    cohorts: &[usize],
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
        for &k in cohorts {
            eprintln!(
                "bench --batch: {name}, {b} members in {k} cohort(s) on {} …",
                ctx.adapter()
            );
            rows.push(gpu_row(name, scene, &ctx, b, k, steps)?);
        }
    }
    Ok(rows)
}

/// What the host alone allows a batch, whatever the GPU: the simulation
/// outside the field caps any backend at (CPU µs per step) / (µs outside the
/// field) times the CPU backend on the same cores; the members'
/// threads cap a batch at (CPU µs per step) / (member host µs per member-step)
/// times the CPU backend on the same cores, and the server threads (one per
/// cohort, each serving its share of the members) at cohorts · 10⁶ /
/// (server host µs per member-step) member-steps/s (less, counting the
/// submissions' host work, which depends on the driver).
fn ceilings(rows: &[BatchRow]) -> String {
    let Some(cpu) = rows.iter().find(|r| r.backend == BatchBackend::Cpu) else {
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
    let cores = rows.iter().find(|r| r.backend == BatchBackend::CpuCores);
    for r in rows.iter().filter(|r| r.backend == BatchBackend::Gpu) {
        if let Some(c) = cores {
            s.push_str(&format!(
                "\n- {} members on the GPU{}: {:.2}× the CPU backend on all {} cores ({:.0} against \
                 {:.0} member-steps/s)",
                r.members,
                in_cohorts(r),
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
            "\n- {} members{}: the host alone caps the batch at {:.1}× the CPU backend on the \
             same cores (members' threads) and at {:.0} member-steps/s (the server {}; \
             {:.0} counting submissions)",
            r.members,
            in_cohorts(r),
            cpu.member_host_us_per_member_step / r.member_host_us_per_member_step,
            r.cohorts.max(1) as f64 * 1e6 / r.server_host_us_per_member_step,
            if r.cohorts > 1 { "threads" } else { "thread" },
            r.cohorts.max(1) as f64 * 1e6
                / (r.server_host_us_per_member_step + r.server_submit_us_per_member_step)
        ));
    }
    s
}

/// ` in K cohorts` for a GPU row of more than one cohort.
fn in_cohorts(r: &BatchRow) -> String {
    if r.cohorts > 1 {
        format!(" in {} cohorts", r.cohorts)
    } else {
        String::new()
    }
}

/// The markdown table of `rows`, with each row's rate against the CPU row.
pub fn markdown(rows: &[BatchRow]) -> String {
    let cpu = rows
        .iter()
        .find(|r| r.backend == BatchBackend::Cpu)
        .map(|r| r.member_steps_per_second);
    let mut s = String::from(
        "| scene | backend | members | cohorts | member-steps/s | vs one CPU member | submissions per member-step | server host µs per member-step | server µs in submissions | member host µs per member-step |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let vs = cpu.map_or("—".into(), |c| {
            format!("{:.2}×", r.member_steps_per_second / c)
        });
        let (host, submit) = if r.backend == BatchBackend::Gpu {
            (
                format!("{:.1}", r.server_host_us_per_member_step),
                format!("{:.1}", r.server_submit_us_per_member_step),
            )
        } else {
            ("—".into(), "—".into())
        };
        let cohorts = if r.cohorts > 0 {
            r.cohorts.to_string()
        } else {
            "—".into()
        };
        s.push_str(&format!(
            "| {} | {} | {} | {cohorts} | {:.0} | {} | {:.3} | {host} | {submit} | {:.1} |\n",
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
