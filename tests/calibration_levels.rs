//! Issue 29's levels that validation used to refuse: `planner.hold_time =
//! 0` (every hold then lasts exactly one step: the guards run once per
//! decision) and the unbounded speed cap `max_speed = inf` (no cap at all;
//! the dt rule's speed part has nothing to check). Both run `quick.toml` to
//! full coverage; a negative hold time and a `-inf` or `nan` cap are still
//! refused, naming the key.

use crate::trust_util;

use covsim::field::cpu::CpuField;
use covsim::model::automaton::Mode;
use covsim::scene::overrides::Value;
use covsim::scene::Scene;
use covsim::sim::simulation::{Simulation, StopReason};
use trust_util::*;

fn quick(key: &str, v: f64) -> Result<Scene, covsim::Error> {
    Scene::load(&scene("quick.toml"))
        .unwrap()
        .with_overrides(&[(key, Value::Float(v))])
}

fn simulation(s: Scene) -> Simulation<'static> {
    let g = s.domain.grid();
    let f = CpuField::new(g, s.target, s.subdomain_side(), None).unwrap();
    Simulation::new(s, Box::new(f)).unwrap()
}

#[test]
fn hold_time_zero_holds_one_step() {
    let sc = quick("planner.hold_time", 0.0).expect("t_h* = 0 is a level of issue 29");
    assert_eq!(sc.planner.hold_time, 0.0);
    let dt = sc.time.dt;
    let mut sim = simulation(sc);
    let n = sim.state().agents.len();
    // Each agent's consecutive steps in hold, and the longest run.
    let mut run = vec![0usize; n];
    let mut longest = 0;
    let mut holds = 0;
    let why = sim
        .run_until(|s| {
            for (i, ag) in s.state().agents.iter().enumerate() {
                if ag.mode == Mode::Hold {
                    if run[i] == 0 {
                        holds += 1;
                    }
                    run[i] += 1;
                    longest = longest.max(run[i]);
                } else {
                    run[i] = 0;
                }
            }
            false
        })
        .unwrap();
    assert_eq!(why, StopReason::FullCoverage);
    assert!(holds > 0, "the automaton held at least once");
    assert_eq!(longest, 1, "a hold of t_h* = 0 lasts one step of {dt} s");
    let held: f64 = sim
        .state()
        .agents
        .iter()
        .map(|a| a.time_in_mode[Mode::Hold.index()])
        .sum();
    assert!(
        (held - holds as f64 * dt).abs() < 1e-6,
        "{held} s in {holds} holds"
    );
}

#[test]
fn an_unbounded_speed_cap_runs_and_caps_nothing() {
    let sc = quick("agent_defaults.max_speed", f64::INFINITY).expect("max_speed = inf");
    assert!(sc.agents.iter().all(|a| a.max_speed == f64::INFINITY));
    // dt = 0.4 s would move a 10 m/s agent 4 m > R/2 = 3 m a step: refused
    // with a cap, accepted without one.
    assert!(quick("time.dt", 0.4).is_err());
    let fast = Scene::load(&scene("quick.toml")).unwrap().with_overrides(&[
        ("agent_defaults.max_speed", Value::Float(f64::INFINITY)),
        ("time.dt", Value::Float(0.4)),
    ]);
    assert!(fast.is_ok(), "{:?}", fast.err());
    let mut sim = simulation(sc);
    let why = sim.run_until(|_| false).unwrap();
    assert_eq!(why, StopReason::FullCoverage);
    assert_eq!(sim.state().monitors.collisions, 0);
}

#[test]
fn negative_hold_times_and_other_infinite_caps_are_refused() {
    for (key, v) in [
        ("planner.hold_time", -1.0),
        ("agent_defaults.max_speed", f64::NEG_INFINITY),
        ("agent_defaults.max_speed", f64::NAN),
        ("agent_defaults.max_speed", 0.0),
    ] {
        let e = quick(key, v).expect_err(key).to_string();
        assert!(
            e.contains(key.rsplit('.').next().unwrap()),
            "{key} = {v}: {e}"
        );
    }
}
