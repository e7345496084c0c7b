//! `covsim bench`: a fixed matrix of scenes on every available backend —
//! local-mode steps per second, the cost of a waypoint selection and of an
//! orientation search, simulated seconds per wall second, and GPU/CPU ratios
//! measured in the same run. Markdown on stdout, JSON on request.

pub mod batch;
pub mod command;
pub mod members;

pub use command::{bench, BatchBenchOptions, BenchMode, BenchReport};

use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;

use crate::error::Error;
use crate::field::{open_backend_with, Backend, CoverageField};
use crate::model::planner::{best_orientation, choose_waypoint};
use crate::model::quadrature::Quadrature;
use crate::model::sensing::Sensor;
use crate::scene::{ControllerKind, Scene};
use crate::sim::state::SimState;
use crate::sim::step::{advance, augmentation_balls, decide, StepContext};

/// The scenes of the matrix, relative to the `scenes/` folder.
pub const MATRIX: [&str; 4] = [
    "paper-control.toml",
    "paper-control-fine.toml",
    "swarm-64.toml",
    "swarm-256.toml",
];

/// Scenes with obstacles (issue 27), timed after the matrix when they are
/// in the scenes folder: each on the CPU backend and, in the same run, as
/// its open-box twin (the same agents with neither obstacles nor region;
/// the row's `vs_open_box`).
pub const OBSTACLE_SCENES: [&str; 2] = ["urban.toml", "cave.toml"];

/// The suffix of an obstacle scene's open-box twin row.
pub const OPEN_BOX: &str = " (open box)";

/// One scene on one backend.
#[derive(Clone, Debug, Serialize)]
pub struct BenchRow {
    /// Scene file name.
    pub scene: String,
    /// `cpu` or `gpu`.
    pub backend: Backend,
    /// Quadrature of the gradient terms (`byparts`, `midpoint`).
    pub quadrature: String,
    /// Adapter or CPU name.
    pub adapter: String,
    /// Agents.
    pub agents: usize,
    /// Voxels in the domain.
    pub voxels: usize,
    /// Median steps per wall second in local mode (from the start pose).
    pub steps_per_second: f64,
    /// Simulated seconds per wall second.
    pub sim_seconds_per_second: f64,
    /// Median wall time of one waypoint selection (subdomain sums + eq. 31), ms.
    pub waypoint_ms: f64,
    /// Median wall time of one orientation search (eq. 32, the whole grid), ms.
    pub orientation_ms: f64,
    /// Steps timed.
    pub steps: usize,
    /// For a scene with obstacles: its time per step over that of its
    /// open-box twin (same backend and quadrature, same run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_open_box: Option<f64>,
    /// A baseline's row (`--controllers`): its controller kind.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub controller: Option<String>,
    /// A baseline's row: its time per step over that of the scene's
    /// `paper` row (same backend and quadrature, same run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vs_paper: Option<f64>,
}

/// The scene whose rows `--controllers` repeats under each kind.
pub const CONTROLLER_SCENE: &str = "paper-control.toml";

/// Options of `covsim bench`.
#[derive(Clone, Debug)]
pub struct BenchOptions {
    /// Backends to try.
    pub backends: Vec<Backend>,
    /// Quadratures to time each scene and backend with.
    pub quadratures: Vec<Quadrature>,
    /// Folder of the matrix's scenes.
    pub scenes_dir: PathBuf,
    /// Only these scenes (file names), if not empty.
    pub only: Vec<String>,
    /// Wall seconds to spend timing steps per scene and backend.
    pub seconds: f64,
    /// Baseline kinds timed on [`CONTROLLER_SCENE`] after its `paper` row,
    /// in the same run (none: the matrix as before).
    pub controllers: Vec<ControllerKind>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// The row of `scene` (named `label`) timed on `info`'s backend with `quad`:
/// `(steps/s, waypoint ms, orientation ms, steps)` from [`bench_one`] or
/// [`bench_interleaved`], and the controller kind when the row is one of
/// `--controllers`.
fn row(
    label: &str,
    scene: &Scene,
    info: &crate::field::BackendInfo,
    quad: Quadrature,
    (sps, wp, os, steps): (f64, f64, f64, usize),
    ctrl: Option<ControllerKind>,
) -> BenchRow {
    BenchRow {
        scene: label.to_string(),
        backend: info.backend,
        quadrature: quad.name().into(),
        adapter: info.adapter.clone(),
        agents: scene.agents.len(),
        voxels: scene.domain.grid().len(),
        steps_per_second: sps,
        sim_seconds_per_second: sps * scene.time.dt,
        waypoint_ms: wp,
        orientation_ms: os,
        steps,
        vs_open_box: None,
        controller: ctrl.map(|k| k.name().to_string()),
        vs_paper: None,
    }
}

/// Time one scene on one field.
fn bench_one(
    scene: &Scene,
    field: &mut dyn CoverageField,
    seconds: f64,
) -> Result<(f64, f64, f64, usize), Error> {
    let ctx = StepContext::new(scene);
    let e0 = field.recompute_error()?;
    let mut st = SimState::new(scene, e0);
    // Warm up (pipelines, caches), then batches of steps.
    for _ in 0..3 {
        decide(&ctx, &mut st, field)?;
        advance(&ctx, &mut st, field)?;
    }
    let mut rates = Vec::new();
    let mut steps = 0;
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < seconds || rates.len() < 3 {
        let t0 = Instant::now();
        let n = 20;
        for _ in 0..n {
            decide(&ctx, &mut st, field)?;
            advance(&ctx, &mut st, field)?;
        }
        rates.push(n as f64 / t0.elapsed().as_secs_f64());
        steps += n;
        if rates.len() >= 200 {
            break;
        }
    }
    let (wp, os) = search_costs(scene, field, &ctx, &st)?;
    Ok((median(rates), wp, os, steps))
}

/// Several scenes timed together (the `--controllers` rows): each warmed
/// up, then one batch of 20 steps of each in turn, for `seconds` per scene
/// in all, so that a shared machine's load falls on every scene alike.
fn bench_interleaved(
    scenes: &[&Scene],
    fields: &mut [Box<dyn CoverageField>],
    seconds: f64,
) -> Result<Vec<(f64, f64, f64, usize)>, Error> {
    let mut runs = Vec::new();
    for (s, f) in scenes.iter().zip(fields.iter_mut()) {
        let ctx = StepContext::new(s);
        let e0 = f.recompute_error()?;
        let mut st = SimState::new(s, e0);
        for _ in 0..3 {
            decide(&ctx, &mut st, f.as_mut())?;
            advance(&ctx, &mut st, f.as_mut())?;
        }
        runs.push((ctx, st, Vec::new(), 0usize));
    }
    let budget = seconds * scenes.len() as f64;
    let start = Instant::now();
    let mut rounds = 0;
    while (start.elapsed().as_secs_f64() < budget || rounds < 3) && rounds < 200 {
        for ((ctx, st, rates, steps), f) in runs.iter_mut().zip(fields.iter_mut()) {
            let t0 = Instant::now();
            let n = 20;
            for _ in 0..n {
                decide(ctx, st, f.as_mut())?;
                advance(ctx, st, f.as_mut())?;
            }
            rates.push(n as f64 / t0.elapsed().as_secs_f64());
            *steps += n;
        }
        rounds += 1;
    }
    let mut out = Vec::new();
    for (((ctx, st, rates, steps), f), s) in runs.into_iter().zip(fields.iter_mut()).zip(scenes) {
        let (wp, os) = search_costs(s, f.as_mut(), &ctx, &st)?;
        out.push((median(rates), wp, os, steps));
    }
    Ok(out)
}

/// Median wall times (ms) of agent 1's waypoint selection and orientation
/// search at its pose.
fn search_costs(
    scene: &Scene,
    field: &mut dyn CoverageField,
    ctx: &StepContext,
    st: &SimState,
) -> Result<(f64, f64), Error> {
    let a = &scene.agents[0];
    let balls = augmentation_balls(scene, &st.agents, 0);
    let mut wp = Vec::new();
    let mut os = Vec::new();
    for _ in 0..5 {
        let t0 = Instant::now();
        let sums = field.subdomain_sums(&balls)?;
        let ag = &st.agents[0];
        let j = choose_waypoint(
            ag.p,
            &ctx.centroids,
            &sums,
            a.lambda0,
            a.lambda1,
            ag.gamma_acc,
            |_| true,
        );
        wp.push(t0.elapsed().as_secs_f64() * 1e3);
        let p = j.map_or(ag.p, |j| ctx.centroids[j]);
        let sensor = Sensor { p, ..ag.sensor(a) };
        let t1 = Instant::now();
        let scores = field.orientation_scores(&sensor, &balls, &ctx.candidates)?;
        let _ = best_orientation(&ctx.candidates, &scores);
        os.push(t1.elapsed().as_secs_f64() * 1e3);
    }
    Ok((median(wp), median(os)))
}

/// The scene as the open box: the same agents with neither obstacles nor
/// region.
pub fn open_box(scene: &Scene) -> Scene {
    let mut s = scene.clone();
    s.obstacles.clear();
    s.region = None;
    s
}

/// Run the matrix, then the obstacle scenes that exist.
pub fn run_bench(opts: &BenchOptions) -> Result<Vec<BenchRow>, Error> {
    let mut rows = Vec::new();
    let wanted = |name: &str| opts.only.is_empty() || opts.only.iter().any(|o| o == name);
    let names = MATRIX.iter().chain(OBSTACLE_SCENES.iter().filter(|n| {
        // Obstacle scenes are optional unless asked for by name.
        !opts.only.is_empty() || opts.scenes_dir.join(n).exists()
    }));
    for &name in names {
        if !wanted(name) {
            continue;
        }
        let scene = Scene::load(&opts.scenes_dir.join(name))?;
        let clutter = scene.clutter()?;
        let mut variants = vec![(name.to_string(), scene.clone(), clutter.clone(), None)];
        if clutter.is_some() {
            variants.push((format!("{name}{OPEN_BOX}"), open_box(&scene), None, None));
        }
        if name == CONTROLLER_SCENE {
            for &k in opts
                .controllers
                .iter()
                .filter(|&&k| k != ControllerKind::Paper)
            {
                let s = scene.with_overrides(&[(
                    "controller.kind",
                    crate::scene::overrides::Value::String(k.name().into()),
                )])?;
                variants.push((format!("{name} [{k}]"), s, clutter.clone(), Some(k)));
            }
        }
        for (&kind, &quad) in opts
            .backends
            .iter()
            .flat_map(|k| opts.quadratures.iter().map(move |q| (k, q)))
        {
            let first = rows.len();
            if variants.iter().any(|v| v.3.is_some()) {
                // The kinds on one scene: timed together, batch by batch.
                let mut fields = Vec::new();
                for (label, scene, clutter, _) in &variants {
                    let mut f = open_backend_with(
                        kind.into(),
                        scene.domain.grid(),
                        scene.target,
                        scene.subdomain_side(),
                        None,
                        clutter.clone(),
                    )
                    .map_err(|e| Error::Other(format!("bench: {label}: {e}")))?;
                    f.set_quadrature(quad);
                    fields.push(f);
                }
                let info = fields[0].info();
                eprintln!(
                    "bench: {name} under {} kinds, interleaved, on {} ({}), {quad} …",
                    variants.len(),
                    info.backend,
                    info.adapter
                );
                let scenes: Vec<&Scene> = variants.iter().map(|v| &v.1).collect();
                let res = bench_interleaved(&scenes, &mut fields, opts.seconds)?;
                for ((label, scene, _, ctrl), (sps, wp, os, steps)) in variants.iter().zip(res) {
                    rows.push(row(label, scene, &info, quad, (sps, wp, os, steps), *ctrl));
                }
                for k in first + 1..rows.len() {
                    rows[k].vs_paper =
                        Some(rows[first].steps_per_second / rows[k].steps_per_second);
                }
                continue;
            }
            for (label, scene, clutter, ctrl) in &variants {
                let grid = scene.domain.grid();
                let mut field = match open_backend_with(
                    kind.into(),
                    grid.clone(),
                    scene.target,
                    scene.subdomain_side(),
                    None,
                    clutter.clone(),
                ) {
                    Ok(f) => f,
                    Err(e) => {
                        eprintln!("bench: {label}: skipping {kind:?}: {e}");
                        continue;
                    }
                };
                field.set_quadrature(quad);
                let info = field.info();
                eprintln!(
                    "bench: {label} on {} ({}), {quad} …",
                    info.backend, info.adapter
                );
                let (sps, wp, os, steps) = bench_one(scene, field.as_mut(), opts.seconds)?;
                rows.push(row(label, scene, &info, quad, (sps, wp, os, steps), *ctrl));
            }
            // The obstacle scene's row, then its twin's: the ratio.
            if rows.len() == first + 2 && variants.len() == 2 {
                let ratio = rows[first + 1].steps_per_second / rows[first].steps_per_second;
                rows[first].vs_open_box = Some(ratio);
            }
        }
    }
    Ok(rows)
}

/// The markdown table of `rows`, with GPU/CPU ratios per scene.
pub fn markdown(rows: &[BenchRow]) -> String {
    let mut s = String::from(
        "| scene | agents | voxels | backend | quadrature | steps/s | sim s / wall s | waypoint ms | orientation ms | GPU/CPU steps | time per step vs midpoint | vs open box |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let cpu = rows.iter().find(|c| {
            c.scene == r.scene && c.backend == Backend::Cpu && c.quadrature == r.quadrature
        });
        let ratio = match (r.backend, cpu) {
            (Backend::Gpu, Some(c)) => format!("{:.2}×", r.steps_per_second / c.steps_per_second),
            _ => "—".into(),
        };
        let mid = rows
            .iter()
            .find(|c| c.scene == r.scene && c.backend == r.backend && c.quadrature == "midpoint");
        let vs_mid = match mid {
            Some(m) if r.quadrature != "midpoint" => {
                format!("{:.2}×", m.steps_per_second / r.steps_per_second)
            }
            _ => "—".into(),
        };
        let vs_open = r
            .vs_open_box
            .map_or("—".to_string(), |x| format!("{x:.2}×"));
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.0} | {:.1} | {:.2} | {:.2} | {} | {} | {} |\n",
            r.scene,
            r.agents,
            r.voxels,
            r.backend,
            r.quadrature,
            r.steps_per_second,
            r.sim_seconds_per_second,
            r.waypoint_ms,
            r.orientation_ms,
            ratio,
            vs_mid,
            vs_open
        ));
    }
    if rows.iter().any(|r| r.vs_paper.is_some()) {
        s.push_str(
            "\n| baseline on paper-control | backend | quadrature | steps/s | time per step vs paper |\n|---|---|---|---|---|\n",
        );
        for r in rows.iter().filter(|r| r.vs_paper.is_some()) {
            s.push_str(&format!(
                "| {} | {} | {} | {:.0} | {:.2}× |\n",
                r.controller.as_deref().unwrap_or("?"),
                r.backend,
                r.quadrature,
                r.steps_per_second,
                r.vs_paper.unwrap_or(f64::NAN)
            ));
        }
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

/// The rows as pretty JSON, as `covsim bench --json` writes them.
pub fn json_text<T: serde::Serialize>(rows: &[T]) -> Result<String, Error> {
    Ok(serde_json::to_string_pretty(rows)?)
}
