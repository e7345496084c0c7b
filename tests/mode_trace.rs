//! A scripted situation and its mode trace: one agent in a box that is fully
//! covered but for one subdomain far away. It must leave local mode at once
//! (`|ê| < ε1`), choose that subdomain (eq. 31), fly to its centroid (eq. 36),
//! turn to `Ω*` (eq. 37), resume local coverage there (`¬small ∧ at(Ω*)`),
//! and end with the whole box covered.
#![allow(clippy::needless_range_loop)] // index loops over x/y/z read like the math

use std::path::Path;

use covsim::field::{open_backend, BackendKind};
use covsim::model::automaton::Mode;
use covsim::scene::parse_scene;
use covsim::sim::state::SimState;
use covsim::sim::step::{advance, decide, StepContext};

const SCENE: &str = r#"
[domain]
min = [0.0, 0.0, 0.0]
max = [30.0, 10.0, 10.0]
[planner]
subdomain = 5.0
orientation_grid = [9, 18]
[agent_defaults]
range = 6.0
body_radius = 1.0
[[agents]]
position = [4.0, 5.0, 5.0]
"#;

#[test]
fn scripted_trace_local_global_local() {
    let scene = parse_scene(SCENE, Path::new("trace.toml")).unwrap();
    let grid = scene.domain.grid();
    // Covered everywhere except the subdomain x ∈ [25, 30), y, z ∈ [5, 10).
    let mut q = vec![0.5f32; grid.len()];
    for k in 5..10 {
        for j in 5..10 {
            for i in 25..30 {
                q[grid.index(i, j, k)] = 0.0;
            }
        }
    }
    let mut field = open_backend(
        BackendKind::Cpu,
        grid.clone(),
        0.5,
        scene.subdomain_side(),
        Some(q),
    )
    .unwrap();
    let ctx = StepContext::new(&scene);
    let e0 = field.recompute_error().unwrap();
    let mut st = SimState::new(&scene, e0);
    let mut trace: Vec<(Mode, f64, [f64; 3])> = vec![(Mode::Local, 0.0, st.agents[0].p)];
    for _ in 0..5000 {
        decide(&ctx, &mut st, field.as_mut()).unwrap();
        let a = &st.agents[0];
        if a.mode != trace.last().unwrap().0 {
            trace.push((a.mode, st.t, a.p));
        }
        if st.error_norm() <= 1e-10 {
            break;
        }
        advance(&ctx, &mut st, field.as_mut()).unwrap();
    }
    let modes: Vec<Mode> = trace.iter().map(|x| x.0).collect();
    assert_eq!(
        &modes[..3],
        &[Mode::Local, Mode::Global, Mode::Local],
        "trace {trace:?}"
    );
    // Left local mode in the first step: nothing to cover around it.
    assert_eq!(trace[1].1, 0.0);
    // The waypoint is the one uncovered subdomain's centroid, and local mode
    // resumed only once there (within ε2), after the ~22.5 m flight at 2 m/s.
    let w = [27.5, 7.5, 7.5];
    let p = trace[2].2;
    let d = ((p[0] - w[0]).powi(2) + (p[1] - w[1]).powi(2) + (p[2] - w[2]).powi(2)).sqrt();
    assert!(d < 0.1, "resumed local {d} m from the waypoint");
    assert!(
        trace[2].1 >= 22.5_f64.hypot(2.5f64.hypot(2.5)) / 2.0,
        "arrived too early: {}",
        trace[2].1
    );
    assert!(
        st.error_norm() <= 1e-10,
        "not covered: E/E0 = {}",
        st.error_norm()
    );
}
