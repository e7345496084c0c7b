//! The controller kinds (docs/model.md §14, `[controller]`): every kind
//! covers the small scenes fully with no collision, under the same step
//! (caps, contact filter, deadlock rule, stop rules); `kind = "paper"`
//! written out is the default run bit for bit; every baseline stopped and
//! resumed from its checkpoint is the run done in one go; and the kinds do
//! what their laws say, step by step (lanes flown straight at the designed
//! speed, random waypoints inside `D` with a scan at each, no local mode
//! without ζ0, Lloyd's agents in their own cells).

use crate::trust_util;

use covsim::field::cpu::CpuField;
use covsim::model::automaton::Mode;
use covsim::scene::overrides::Value;
use covsim::scene::{Controller, ControllerKind, Scene};
use covsim::sim::controller::Tables;
use covsim::sim::simulation::{Simulation, StopReason};
use trust_util::*;

fn with_kind(name: &str, kind: ControllerKind) -> Scene {
    Scene::load(&scene(name))
        .unwrap()
        .with_overrides(&[("controller.kind", Value::String(kind.name().into()))])
        .unwrap()
}

fn simulation(s: Scene) -> Simulation<'static> {
    let g = s.domain.grid();
    let f = CpuField::new(g, s.target, s.subdomain_side(), None).unwrap();
    Simulation::new(s, Box::new(f)).unwrap()
}

#[test]
fn every_kind_covers_the_small_scenes_fully_without_collision() {
    for name in ["quick.toml", "crowded.toml"] {
        for kind in ControllerKind::ALL {
            let mut sim = simulation(with_kind(name, kind));
            let why = sim.run_until(|_| false).unwrap();
            let st = sim.state();
            let m = &st.monitors;
            eprintln!(
                "{name} {kind}: full coverage at {:.1} s, t_90 {:?}, margin {:.3} m, contact filter {}, reselections {}",
                st.t, st.milestones.t_90, m.min_separation_margin, m.contact_filter_steps, m.waypoint_reselections
            );
            assert_eq!(why, StopReason::FullCoverage, "{name} {kind} at {} s", st.t);
            assert!(st.milestones.t_full.is_some());
            assert_eq!(m.collisions, 0, "{name} {kind}: {:?}", m.first_collision);
            assert!(m.min_separation_margin > 0.0, "{name} {kind}");
            // The caps hold for every kind.
            for (ag, a) in st.agents.iter().zip(&sim.scene().agents) {
                let v = ag.cmd.lin.iter().map(|x| x * x).sum::<f64>().sqrt();
                assert!(v <= a.max_speed + 1e-9);
                assert!(ag.cmd.rates.iter().all(|r| r.abs() <= a.max_rate + 1e-12));
                if kind != ControllerKind::Paper {
                    assert_eq!(
                        ag.time_in_mode[Mode::Local.index()],
                        0.0,
                        "{kind} has no local mode"
                    );
                }
            }
        }
    }
}

#[test]
fn kind_paper_written_out_is_the_default_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(scene("quick.toml")).unwrap();
    let p = tmp.path().join("paper.toml");
    std::fs::write(
        &p,
        format!("{text}\n[controller]\nkind = \"paper\"\n[controller.lloyd]\ngain = 2.0\n"),
    )
    .unwrap();
    let explicit = Scene::load(&p).unwrap();
    assert_eq!(explicit.controller, Controller::Paper);
    assert_eq!(
        covsim::sim::checkpoint::scene_fingerprint(&explicit),
        covsim::sim::checkpoint::scene_fingerprint(&Scene::load(&scene("quick.toml")).unwrap()),
        "the paper's kind leaves the fingerprint alone"
    );
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    run_ok(&scene("quick.toml"), &a, &["--t-max", "200"]);
    run_ok(&p, &b, &["--t-max", "200"]);
    assert_same_outputs_but(&a, &b, &["scene", "wall_seconds"]);
    assert_eq!(summary(&a)["controller"], "paper");
}

#[test]
fn every_baseline_resumes_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(scene("quick.toml")).unwrap();
    for kind in &ControllerKind::ALL[1..] {
        // A higher target keeps every kind busy past the split.
        let body = text.replace("target = 0.5", "target = 1.5");
        let p = tmp.path().join(format!("{kind}.toml"));
        std::fs::write(&p, format!("{body}\n[controller]\nkind = \"{kind}\"\n")).unwrap();
        let one = tmp.path().join(format!("{kind}-one"));
        run_ok(&p, &one, &["--t-max", "400"]);
        let split = tmp.path().join(format!("{kind}-split"));
        run_ok(&p, &split, &["--t-max", "173.3"]);
        resume_ok(&split, &["--t-max", "400"]);
        assert_same_outputs(&one, &split);
        assert_eq!(summary(&one)["controller"], kind.name());
    }
}

#[test]
fn the_lawnmower_flies_its_lanes_straight_at_the_designed_speed() {
    let s = with_kind("quick.toml", ControllerKind::Lawnmower);
    let mut sim = simulation(s);
    let Tables::Lawnmower(routes) = covsim::sim::step::StepContext::new(sim.scene()).control else {
        panic!("lawnmower tables");
    };
    let mut on_lane = 0;
    let mut last: Vec<[f64; 3]> = sim.agents().iter().map(|a| a.p).collect();
    while sim.step().unwrap().is_none() && sim.time() < 400.0 {
        for (i, ag) in sim.agents().iter().enumerate() {
            let r = &routes[i];
            let dp: Vec<f64> = (0..3).map(|a| ag.p[a] - last[i][a]).collect();
            let moved = dp.iter().map(|x| x * x).sum::<f64>().sqrt();
            // Along a lane: one axis only, at the lane speed (or less, landing).
            if ag.mode == Mode::Global && moved > 0.0 {
                let axes = dp.iter().filter(|x| x.abs() > 1e-9).count();
                if axes == 1 {
                    on_lane += 1;
                }
                assert!(
                    moved <= r.swath.speed * 0.1 + 1e-9,
                    "agent {i} at {} s moved {moved} m",
                    sim.time()
                );
            }
            if ag.mode == Mode::Scan {
                assert_eq!(moved, 0.0, "turns are flown on the spot");
            }
            last[i] = ag.p;
        }
    }
    assert!(on_lane > 2000, "{on_lane} agent-steps along one axis");
    // Every lane lies inside D and the slabs do not overlap.
    for (i, r) in routes.iter().enumerate() {
        for l in &r.lanes {
            assert!((0..3).all(|a| l.0[a] >= 0.0 && l.0[a] <= [40.0, 40.0, 20.0][a]));
        }
        let xs: Vec<f64> = r.lanes.iter().map(|l| l.0[0]).collect();
        let side = if i == 0 {
            xs.iter().all(|&x| x <= 20.0)
        } else {
            xs.iter().all(|&x| x >= 20.0)
        };
        assert!(side, "agent {i}'s lanes stay in its slab: {xs:?}");
    }
}

#[test]
fn random_waypoints_lie_in_d_and_lloyd_agents_keep_their_cells() {
    for kind in [
        ControllerKind::Random,
        ControllerKind::Lloyd,
        ControllerKind::GlobalOnly,
    ] {
        let mut sim = simulation(with_kind("crowded.toml", kind));
        let mut targets = std::collections::HashSet::new();
        let mut scans = 0;
        let mut checked = 0;
        while sim.step().unwrap().is_none() && sim.time() < 200.0 {
            let pre = sim.state_before_decision().unwrap();
            for (i, ag) in sim.agents().iter().enumerate() {
                assert!(
                    (0..3).all(|a| ag.p_star[a] >= 0.0 && ag.p_star[a] <= [30.0, 30.0, 15.0][a])
                );
                targets.insert((i, ag.p_star.map(f64::to_bits)));
                scans += (ag.mode == Mode::Scan) as usize;
                if kind == ControllerKind::Lloyd && ag.p_star != pre.agents[i].p_star {
                    // A new target is in the agent's own cell at the decision:
                    // no other agent is nearer to it.
                    let d = |j: usize| {
                        (0..3)
                            .map(|a| (ag.p_star[a] - pre.agents[j].p[a]).powi(2))
                            .sum::<f64>()
                    };
                    assert!(
                        (0..pre.agents.len()).all(|j| d(i) <= d(j) + 1e-9),
                        "agent {i}'s target at {} s lies in another's cell",
                        sim.time()
                    );
                    checked += 1;
                }
            }
        }
        if kind == ControllerKind::Lloyd {
            assert!(checked > 50, "{checked} new Lloyd targets checked");
        }
        assert!(
            targets.len() > 20,
            "{kind}: {} targets in 200 s",
            targets.len()
        );
        if kind != ControllerKind::Lloyd {
            assert!(scans > 0, "{kind} scans at its waypoints");
        }
    }
}
