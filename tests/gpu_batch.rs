//! Many simulations batched on one GPU context (`field::gpu::batch`): each
//! member, run as a coroutine of a driver thread (`drive`) or on a thread of
//! its own against a `BatchedField`, ends bit for bit where it ends alone on
//! a GPU field of its own, and the server put the members' queries of a
//! step into one submission.
//!
//! Without an adapter the test prints why it skips; with `COVSIM_REQUIRE_GPU=1`
//! it fails.

use crate::trust_util;

use covsim::field::gpu::batch::{drive_collect, serve, serve_cohorts, BatchStats};
use covsim::field::gpu::{
    test_adapter_or_skip, AdapterSelector, GpuContext, GpuField, GpuOptions, WorkgroupSpread,
};
use covsim::field::CoverageField;
use covsim::model::quadrature::Quadrature;
use covsim::model::sensing::Sensor;
use covsim::scene::Scene;
use covsim::sim::simulation::Simulation;
use trust_util::scene;

/// Steps each member runs (quick scene, dt = 0.1: 60 s, with waypoint
/// selections, so sums and orientation scores go through the batch too).
const STEPS: usize = 600;

/// The members: the quick scene with the first agent started at several
/// places, so that their fields differ.
fn members() -> Vec<Scene> {
    let path = scene("quick.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let base = Scene::parse(&text, &path).unwrap();
    (0..4)
        .map(|k| {
            let mut s = base.clone();
            s.agents[0].position[1] += 2.5 * k as f64;
            s.agents[1].position[2] -= 1.5 * k as f64;
            s
        })
        .collect()
}

/// Where a member ended: the field's bits and the agents' positions and
/// attitudes as bits, and the modes it went through.
#[derive(Debug, PartialEq)]
struct End {
    field: Vec<u32>,
    agents: Vec<u64>,
    modes: Vec<String>,
}

fn run(sc: Scene, field: &mut dyn CoverageField) -> End {
    let mut sim = Simulation::with_field(sc, field).unwrap();
    let mut modes = Vec::new();
    for _ in 0..STEPS {
        assert!(sim.step().unwrap().is_none());
        let m = format!("{:?}", sim.modes());
        if modes.last() != Some(&m) {
            modes.push(m);
        }
    }
    let agents = sim
        .agents()
        .iter()
        .flat_map(|a| a.p.iter().chain(&a.att).map(|x| x.to_bits()))
        .collect();
    End {
        field: sim
            .read_field()
            .unwrap()
            .iter()
            .map(|x| x.to_bits())
            .collect(),
        agents,
        modes,
    }
}

fn solo(sc: &Scene, sel: &AdapterSelector) -> End {
    solo_with(sc, sel, &GpuOptions::default())
}

fn solo_with(sc: &Scene, sel: &AdapterSelector, opts: &GpuOptions) -> End {
    let mut f = GpuField::with_options(
        sc.domain.grid(),
        sc.target,
        sc.subdomain_side(),
        None,
        sel,
        opts,
    )
    .unwrap();
    run(sc.clone(), &mut f)
}

#[test]
fn batched_members_equal_their_solo_gpu_runs() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let scenes = members();
    let alone: Vec<End> = scenes.iter().map(|s| solo(s, &sel)).collect();

    // Driven by three threads (two members share one), on a thread each,
    // and in two cohorts of two members, each with its server and its
    // rounds, one driver each.
    for (how, label) in [
        (How::Drivers(3), "3 drivers"),
        (How::Threads, "a thread each"),
        (How::Cohorts(2, 1), "2 cohorts"),
    ] {
        let t0 = std::time::Instant::now();
        let (batched, stats) = batched(&plain(&scenes), &sel, how, run);
        let wall = t0.elapsed().as_secs_f64();
        eprintln!(
            "{} members ({label}), {STEPS} steps: {} submissions, {:.2} queries each",
            scenes.len(),
            stats.rounds,
            stats.mean_batch()
        );
        for (k, a) in alone.iter().enumerate() {
            eprintln!("member {k}: modes {:?}", a.modes);
        }
        // Some member selected waypoints (sums and scores went through the batch).
        assert!(
            alone.iter().any(|a| a.modes.len() > 2),
            "no member left local mode: {:?}",
            alone.iter().map(|a| &a.modes).collect::<Vec<_>>()
        );
        for (k, (a, b)) in alone.iter().zip(&batched).enumerate() {
            assert_eq!(a.modes, b.modes, "member {k} ({label}): modes differ");
            assert_eq!(a.agents, b.agents, "member {k} ({label}): agents differ");
            assert!(a.field == b.field, "member {k} ({label}): field differs");
        }
        assert_ne!(alone[0].field, alone[1].field, "the members were the same");
        // One submission per step for all members of a cohort (plus the
        // start and the rounds where some member selects a waypoint while
        // another waits).
        let per_round = scenes.len() as f64 / how.cohorts() as f64;
        assert!(
            stats.mean_batch() > 0.9 * per_round,
            "mean batch {:.2} of {per_round} members ({label})",
            stats.mean_batch(),
        );
        // The server's host time was counted (on Unix, where its thread clock
        // is read), and is a part of the run's.
        assert!(
            (stats.host_nanos > 0 && stats.submit_nanos > 0 || cfg!(not(unix)))
                && ((stats.host_nanos + stats.submit_nanos) as f64) < 1e9 * wall,
            "server host time {} ns and {} ns in submissions over {wall} s",
            stats.host_nanos,
            stats.submit_nanos
        );
    }
}

/// Members that differ in what one dispatch shares: another quadrature,
/// another time step (a `local_terms` and a `deposit` dispatch each per
/// kind), another grid and a hardware GPU's workgroup spread (groups of
/// their own, in the same submission: the latter is the path a hardware
/// GPU takes, workgroups per subdomain and up to 256 per agent), and a
/// field that alone was split into chunk bindings.
fn mixed() -> Vec<(Scene, GpuOptions)> {
    let mut m: Vec<(Scene, GpuOptions)> = members()
        .into_iter()
        .map(|s| (s, GpuOptions::default()))
        .collect();
    m[1].0.quadrature = Quadrature::Midpoint;
    m[2].0.time.dt = 0.05;
    m[3].0.domain.max[0] += 10.0;
    let first = m[0].0.clone();
    m.push((
        first.clone(),
        GpuOptions {
            spread: Some(WorkgroupSpread::HARDWARE),
            ..GpuOptions::default()
        },
    ));
    // In the hardware spread's group too, with wider sensing: its agents
    // take more workgroups than the other member's, whose agents then exit
    // the dispatch's extra ones (AgentRec::wg).
    let mut wide = first.clone();
    for a in &mut wide.agents {
        a.range *= 1.5;
    }
    m.push((
        wide,
        GpuOptions {
            spread: Some(WorkgroupSpread::HARDWARE),
            ..GpuOptions::default()
        },
    ));
    m.push((
        first,
        GpuOptions {
            // Four z-slabs of the 40 x 40 x 20 grid per binding.
            max_binding_bytes: Some(40 * 40 * 4 * 4),
            ..GpuOptions::default()
        },
    ));
    m
}

/// How the members of a batch run.
#[derive(Clone, Copy)]
enum How {
    /// As coroutines of this many driver threads (`drive`).
    Drivers(usize),
    /// Each on a thread of its own.
    Threads,
    /// In this many cohorts (`serve_cohorts`: a server and rounds each),
    /// as coroutines of this many driver threads per cohort.
    Cohorts(usize, usize),
}

impl How {
    fn cohorts(self) -> usize {
        match self {
            How::Cohorts(k, _) => k,
            _ => 1,
        }
    }
}

/// Run `scenes` batched on one context, each field made with its options,
/// each simulation through `f`, as `how` says.
fn batched<T: Send>(
    scenes: &[(Scene, GpuOptions)],
    sel: &AdapterSelector,
    how: How,
    f: impl Fn(Scene, &mut dyn CoverageField) -> T + Sync,
) -> (Vec<T>, BatchStats) {
    let ctx = GpuContext::new(sel).unwrap();
    let fields = scenes
        .iter()
        .map(|(s, o)| {
            GpuField::on(
                ctx.clone(),
                s.domain.grid(),
                s.target,
                s.subdomain_side(),
                None,
                o,
            )
            .unwrap()
        })
        .collect();
    let (proxies, server) = serve_cohorts(ctx.clone(), fields, how.cohorts()).unwrap();
    assert_eq!(server.servers(), how.cohorts());
    let items: Vec<Scene> = scenes.iter().map(|(s, _)| s.clone()).collect();
    let ends: Vec<T> = match how {
        How::Drivers(threads) | How::Cohorts(_, threads) => {
            drive_collect(proxies, items, threads, |s, field| f(s, field))
                .expect("every member started")
        }
        How::Threads => std::thread::scope(|scope| {
            let f = &f;
            let handles: Vec<_> = proxies
                .into_iter()
                .zip(items)
                .map(|(mut p, s)| scope.spawn(move || f(s, &mut p)))
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        }),
    };
    (ends, server.join().unwrap())
}

/// `scenes` with the default options.
fn plain(scenes: &[Scene]) -> Vec<(Scene, GpuOptions)> {
    scenes
        .iter()
        .map(|s| (s.clone(), GpuOptions::default()))
        .collect()
}

#[test]
fn mixed_members_equal_their_solo_gpu_runs() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let scenes = mixed();
    let alone: Vec<End> = scenes.iter().map(|(s, o)| solo_with(s, &sel, o)).collect();
    let (together, stats) = batched(&scenes, &sel, How::Drivers(3), run);
    let mean = stats.mean_batch();
    eprintln!(
        "mixed batch: {} rounds, {mean:.2} queries each",
        stats.rounds
    );
    for (k, (a, b)) in alone.iter().zip(&together).enumerate() {
        assert_eq!(a.modes, b.modes, "member {k}: modes differ");
        assert_eq!(a.agents, b.agents, "member {k}: agents differ");
        assert!(a.field == b.field, "member {k}: field differs");
    }
    // The kinds did make a difference: the midpoint member and the one with
    // the shorter step end elsewhere than the first.
    let first = solo(&members()[1], &sel);
    assert_ne!(
        first.agents, alone[1].agents,
        "the quadrature changed nothing"
    );
    let second = solo(&members()[2], &sel);
    assert_ne!(
        second.agents, alone[2].agents,
        "the time step changed nothing"
    );
    // The hardware spread sums in another order: it changes the bits.
    assert_ne!(alone[4].field, alone[0].field, "the spread changed nothing");
    assert!(
        mean > 6.5,
        "the seven members did not share rounds: {mean:.2}"
    );
}

/// More members than a CPU adapter puts in one group (16): the batch is
/// split into groups of one submission, and every member still ends where
/// it ends alone.
#[test]
fn a_batch_of_several_groups_equals_its_solo_runs() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let base = members().remove(0);
    let scenes: Vec<Scene> = (0..18)
        .map(|k| {
            let mut s = base.clone();
            s.agents[0].position[0] += 0.7 * k as f64;
            s.time.t_max = 10.0;
            s
        })
        .collect();
    let short = |sc: Scene, f: &mut dyn CoverageField| {
        let mut sim = Simulation::with_field(sc, f).unwrap();
        for _ in 0..100 {
            assert!(sim.step().unwrap().is_none());
        }
        let field: Vec<u32> = sim
            .read_field()
            .unwrap()
            .iter()
            .map(|x| x.to_bits())
            .collect();
        let agents: Vec<u64> = sim
            .agents()
            .iter()
            .flat_map(|a| a.p.iter().map(|x| x.to_bits()))
            .collect();
        (field, agents)
    };
    let alone: Vec<_> = scenes
        .iter()
        .map(|s| {
            let mut f =
                GpuField::new(s.domain.grid(), s.target, s.subdomain_side(), None, &sel).unwrap();
            short(s.clone(), &mut f)
        })
        .collect();
    let (together, stats) = batched(&plain(&scenes), &sel, How::Drivers(2), short);
    for (k, (a, b)) in alone.iter().zip(&together).enumerate() {
        assert!(a == b, "member {k} differs from its solo run");
    }
    assert_ne!(alone[0], alone[17], "the members were the same");
    assert!(
        stats.mean_batch() > 17.0,
        "the members did not share rounds: {:.2}",
        stats.mean_batch()
    );
    // In three cohorts of six (their servers submitting on one queue from
    // three threads), each cohort with rounds of its own.
    let (cohorts, split) = batched(&plain(&scenes), &sel, How::Cohorts(3, 2), short);
    for (k, (a, b)) in alone.iter().zip(&cohorts).enumerate() {
        assert!(a == b, "member {k} differs from its solo run in 3 cohorts");
    }
    assert!(
        split.mean_batch() > 5.5 && split.mean_batch() <= 6.0,
        "rounds of {:.2} members, not six",
        split.mean_batch()
    );
    assert_eq!(split.queries, stats.queries, "the same queries in all");
}

/// A member records its deposits on its own thread: a deposit the field
/// refuses fails at once, and leaves the field and the batch usable.
#[test]
fn a_refused_batched_deposit_fails_at_once() {
    let Some(sel) = test_adapter_or_skip() else {
        return;
    };
    let sc = members().remove(0);
    let ctx = GpuContext::new(&sel).unwrap();
    let field = GpuField::on(
        ctx.clone(),
        sc.domain.grid(),
        sc.target,
        sc.subdomain_side(),
        None,
        &GpuOptions::default(),
    )
    .unwrap();
    let (mut proxies, server) = serve(ctx.clone(), vec![field]).unwrap();
    let mut p = proxies.remove(0);
    let e0 = p.recompute_error().unwrap();
    // More agents than one dispatch may hold: the field refuses the deposit.
    let limit = ctx.limits().max_compute_workgroups_per_dimension as usize;
    let sensor = Sensor {
        p: [5.0, 5.0, 5.0],
        theta: 0.0,
        psi: 0.0,
        range: 2.0,
        half_angle: 0.5,
    };
    let err = p
        .deposit(&vec![sensor; limit + 1], 0.1)
        .unwrap_err()
        .to_string();
    assert!(err.contains("dispatch limit"), "{err}");
    // The field was left as it was, and a batched query still goes through.
    assert_eq!(p.local_terms(&[]).unwrap().error, e0);
    assert!(p.deposit(&[sensor], 0.1).is_ok());
    assert!(p.local_terms(&[]).unwrap().error < e0);
    drop(p);
    let stats = server.join().unwrap();
    assert_eq!(
        stats.rounds, 3,
        "the full re-sum and two queries, one round each"
    );
}

/// `covsim bench --batch` gives the CPU backend on every core (one member
/// per core, stepped at once) beside the GPU rows, and each GPU row's rate
/// as a multiple of it: the comparison issue 12 asks for on a real GPU.
#[test]
fn bench_batch_compares_the_gpu_with_every_core() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("batch.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_covsim"))
        .args([
            "bench",
            "--batch",
            "2",
            "--scenes",
            "quick",
            "--batch-steps",
            "2",
        ])
        .arg("--scenes-dir")
        .arg(scene("quick.toml").parent().unwrap())
        .arg("--json")
        .arg(&json)
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let cores = std::thread::available_parallelism().unwrap().get() as u64;
    let row = rows
        .iter()
        .find(|r| r["backend"] == "cpu-cores")
        .expect("no cpu-cores row");
    assert_eq!(row["members"], cores);
    assert!(row["member_steps_per_second"].as_f64().unwrap() > 0.0);
    let gpu = rows.iter().any(|r| r["backend"] == "gpu");
    assert_eq!(
        stdout.contains(&format!("× the CPU backend on all {cores} cores")),
        gpu,
        "{stdout}"
    );
}
