//! `Simulation` as a library object: stepped in code it gives exactly what
//! `covsim run` writes, and a run resumed from a checkpoint's bytes continues
//! bit for bit.

use crate::trust_util;

use covsim::field::{open_backend, BackendKind, CoverageField};
use covsim::output::npy::read_f32;
use covsim::scene::Scene;
use covsim::sim::checkpoint::Checkpoint;
use covsim::sim::simulation::{Simulation, StopReason};
use trust_util::*;

fn cpu_field(sc: &Scene, initial: Option<Vec<f32>>) -> Box<dyn CoverageField> {
    open_backend(
        BackendKind::Cpu,
        sc.domain.grid(),
        sc.target,
        sc.subdomain_side(),
        initial,
    )
    .unwrap()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn a_simulation_stepped_in_code_equals_covsim_run() {
    let path = scene("quick.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let sc = Scene::parse(&text, &path).unwrap();
    let mut sim = Simulation::new(sc.clone(), cpu_field(&sc, None)).unwrap();
    assert_eq!((sim.time(), sim.steps()), (0.0, 0));
    assert_eq!(sim.error_norm(), 1.0);
    let mut seen_steps = 0;
    let reason = sim
        .run_until(|s| {
            seen_steps = s.steps();
            false
        })
        .unwrap();
    assert_eq!(reason, StopReason::FullCoverage);
    assert_eq!(sim.stop_reason(), Some(StopReason::FullCoverage));
    assert!(sim.error_norm() <= 1e-10);
    assert_eq!(seen_steps, sim.steps());

    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    run_ok(&path, &out, &[]);
    let (_, q) = read_f32(&out.join("field.npy")).unwrap();
    assert_eq!(bits(&q), bits(&sim.read_field().unwrap()), "fields differ");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["steps"].as_u64(), Some(sim.steps()));
    assert_eq!(s["t_full"].as_f64(), sim.state().milestones.t_full);
    assert_eq!(s["t_90"].as_f64(), sim.state().milestones.t_90);
    let mine = covsim::output::summary::Summary::of(&sim, 0.0, reason.into());
    assert_eq!(s["stop_reason"], mine.stop_reason.as_str());
    assert_eq!(s["stop_reason"], reason.as_str());
    // The enums serialize as the strings of 0.1.
    let json = serde_json::to_value(&mine).unwrap();
    assert_eq!(json["stop_reason"], "full_coverage");
    assert_eq!(json["backend"], "cpu");
    assert_eq!(
        s["agents"][0]["effort"].as_f64(),
        Some(mine.agents[0].effort)
    );
}

#[test]
fn a_simulation_resumed_from_checkpoint_bytes_continues_bit_for_bit() {
    let path = scene("quick.toml");
    let sc = Scene::load(&path).unwrap();
    // One go to 40 s, in code.
    let mut one = Simulation::new(sc.clone(), cpu_field(&sc, None)).unwrap();
    one.set_t_max(40.0);
    assert_eq!(one.run_until(|_| false).unwrap(), StopReason::TMax);
    // covsim run to 20 s, then the checkpoint's bytes into a new Simulation.
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    run_ok(&path, &out, &["--t-max", "20"]);
    let bytes = std::fs::read(out.join("checkpoint")).unwrap();
    let mut ck = Checkpoint::from_bytes(&bytes, std::path::Path::new("<bytes>")).unwrap();
    ck.check_scene(std::path::Path::new("<bytes>"), &sc)
        .unwrap();
    let mut field = cpu_field(&sc, Some(std::mem::take(&mut ck.field)));
    let mut two = Simulation::resume(
        sc.clone(),
        field.as_mut(),
        &ck,
        std::path::Path::new("<bytes>"),
    )
    .unwrap();
    assert!(
        (two.time() - 20.0).abs() < 1e-9,
        "resumed at {}",
        two.time()
    );
    two.set_t_max(40.0);
    assert_eq!(two.run_until(|_| false).unwrap(), StopReason::TMax);
    assert_eq!(two.steps(), one.steps());
    assert_eq!(two.agents(), one.agents(), "agents differ");
    assert_eq!(two.state().error.to_bits(), one.state().error.to_bits());
    assert_eq!(two.time().to_bits(), one.time().to_bits());
    assert_eq!(
        bits(&two.read_field().unwrap()),
        bits(&one.read_field().unwrap())
    );
    // Truncated bytes are refused, naming the source.
    let e = Checkpoint::from_bytes(&bytes[..bytes.len() / 2], std::path::Path::new("<bytes>"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("<bytes>") && e.contains("truncated"), "{e}");
}

#[test]
fn an_interrupt_ends_the_run_at_the_next_decision() {
    let sc = Scene::load(&scene("quick.toml")).unwrap();
    let mut sim = Simulation::new(sc.clone(), cpu_field(&sc, None)).unwrap();
    let r = sim.run_until(|s| s.steps() == 7).unwrap();
    assert_eq!(r, StopReason::Interrupted);
    assert_eq!(sim.steps(), 7);
    assert_eq!(sim.modes().len(), 2);
}

#[test]
fn the_readme_library_example_runs() {
    // The README's "As a library" snippet, as written there.
    fn example() -> Result<(), covsim::Error> {
        use covsim::field::{open_backend, BackendKind};
        use covsim::scene::Scene;
        use covsim::sim::simulation::Simulation;
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/quick.toml");
        let scene = Scene::load(&path)?;
        let field = open_backend(
            BackendKind::Cpu,
            scene.domain.grid(),
            scene.target,
            scene.subdomain_side(),
            scene.load_initial()?,
        )?;
        let mut sim = Simulation::new(scene, field)?;
        while sim.step()?.is_none() {
            assert!(sim.error_norm() <= 1.0 && sim.agents().len() == 2);
        }
        assert_eq!(sim.stop_reason(), Some(StopReason::FullCoverage));
        Ok(())
    }
    example().unwrap();
}

#[test]
fn an_overridden_command_is_the_one_applied_and_capped() {
    use covsim::model::kinematics::Command;
    let sc = Scene::load(&scene("quick.toml")).unwrap();
    let mut paper = Simulation::new(sc.clone(), cpu_field(&sc, None)).unwrap();
    let mut held = Simulation::new(sc.clone(), cpu_field(&sc, None)).unwrap();
    // Not before a decision.
    assert!(held.override_command(0, Command::default()).is_err());
    let start = held.agents()[0].p;
    // 10 steps: agent 2 covers 10 m of the 16 between them, short of contact.
    for _ in 0..10 {
        paper.decide().unwrap();
        paper.advance().unwrap();
        held.decide().unwrap();
        // Agent 1 hovers; agent 2 flies +x at 100 m/s, capped to max_speed.
        held.override_command(0, Command::default()).unwrap();
        held.override_command(
            1,
            Command {
                lin: [100.0, 0.0, 0.0],
                rates: [0.0; 3],
            },
        )
        .unwrap();
        assert_eq!(held.agents()[1].cmd.lin, [sc.agents[1].max_speed, 0.0, 0.0]);
        held.advance().unwrap();
        // Not twice per decision, not after the advance.
        assert!(held.override_command(0, Command::default()).is_err());
    }
    assert_eq!(held.agents()[0].p, start, "a zero command holds the agent");
    assert_eq!(held.agents()[0].effort, 0.0);
    // Agent 2's yaw is 180°: +x in its body frame is −x in the world.
    let moved = held.agents()[1].p[0] - sc.agents[1].position[0];
    let want = -10.0 * 0.1 * sc.agents[1].max_speed;
    assert!((moved - want).abs() < 1e-9, "moved {moved} m, want {want}");
    let e = held.agents()[1].effort;
    assert!((e + want).abs() < 1e-9, "effort {e}");
    // The paper's run moved agent 1 and is unaffected by the other's overrides.
    assert_ne!(paper.agents()[0].p, start);
    // No such agent; non-finite commands.
    held.decide().unwrap();
    assert!(held.override_command(2, Command::default()).is_err());
    let nan = Command {
        lin: [f64::NAN, 0.0, 0.0],
        rates: [0.0; 3],
    };
    assert!(held.override_command(0, nan).is_err());
}

#[test]
fn metrics_columns_hold_the_rows_of_metrics_csv_and_samples_read_the_field() {
    use covsim::output::columns::MetricsColumns;
    let path = scene("quick.toml");
    let sc = Scene::load(&path).unwrap();
    let mut sim = Simulation::new(sc.clone(), cpu_field(&sc, None)).unwrap();
    sim.set_t_max(5.0);
    let mut cols = MetricsColumns::new(2);
    // Record every 1 s (10 steps) and the last decision, as covsim run does.
    loop {
        let r = sim.decide().unwrap();
        if sim.steps().is_multiple_of(10) || r.is_some() {
            cols.record(sim.state(), sim.separation_margin());
        }
        if r.is_some() {
            break;
        }
        sim.advance().unwrap();
    }
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    run_ok(&path, &out, &["--t-max", "5"]);
    let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let rows: Vec<Vec<String>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), cols.len());
    assert_eq!(cols.len(), 6);
    for (r, row) in rows.iter().enumerate() {
        assert_eq!(row[0], format!("{}", cols.t[r]));
        assert_eq!(row[1], format!("{}", cols.error_norm[r]));
        assert_eq!(row[2], format!("{}", cols.min_separation_margin[r]));
        for i in 0..2 {
            let m = covsim::model::automaton::Mode::ALL[cols.mode[r * 2 + i] as usize];
            assert_eq!(row[3 + 2 * i], m.name());
            assert_eq!(row[4 + 2 * i], format!("{}", cols.effort[r * 2 + i]));
        }
    }
    // Samples are the field's values; an index outside is an error.
    let q = sim.read_field().unwrap();
    let idx = [0, 17, q.len() / 2, q.len() - 1];
    let s = sim.sample_field(&idx).unwrap();
    assert_eq!(s, idx.map(|i| q[i]).to_vec());
    assert!(q[q.len() / 2] >= 0.0);
    assert!(sim.sample_field(&[q.len()]).is_err());
}
