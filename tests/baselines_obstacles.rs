//! The baselines among obstacles (issue 28, docs/model.md §14): in a small
//! scene with a block between the agents, every baseline kind covers the
//! coverable set fully with no body ever overlapping a solid; the
//! lawnmower's lanes lie in the free space its agent reaches (the block
//! cuts them), and the run flies round the block rather than into it.

use crate::trust_util;

use std::path::Path;

use covsim::field::{open_backend, BackendKind};
use covsim::scene::{ControllerKind, Scene};
use covsim::sim::controller::Tables;
use covsim::sim::simulation::{Simulation, StopReason};
use covsim::sim::step::StepContext;
use trust_util::*;

/// `quick.toml` with a 8 × 12 × 14 m block between its two agents.
fn blocked(dir: &Path, kind: ControllerKind) -> Scene {
    let text = std::fs::read_to_string(scene("quick.toml")).unwrap();
    let p = dir.join(format!("blocked-{kind}.toml"));
    std::fs::write(
        &p,
        format!(
            "{text}\n[[obstacles]]\nbox = {{ min = [16.0, 14.0, 0.0], max = [24.0, 26.0, 14.0] }}\n\
             [controller]\nkind = \"{kind}\"\n"
        ),
    )
    .unwrap();
    Scene::load(&p).unwrap()
}

fn sim_of(sc: Scene) -> Simulation<'static> {
    let g = sc.domain.grid();
    let f = open_backend(BackendKind::Cpu, g, sc.target, sc.subdomain_side(), None).unwrap();
    Simulation::new(sc, f).unwrap()
}

#[test]
fn every_baseline_covers_a_scene_with_a_block_fully_without_touching_it() {
    let tmp = tempfile::tempdir().unwrap();
    for kind in ControllerKind::ALL {
        if kind == ControllerKind::Paper {
            continue; // tests/obstacles.rs
        }
        let mut sim = sim_of(blocked(tmp.path(), kind));
        let why = sim.run_until(|_| false).unwrap();
        let st = sim.state();
        let m = &st.monitors;
        eprintln!(
            "{kind}: stopped {why:?} at {:.1} s, t_90 {:?}, min clearance {:.3} m, contact filter {}",
            st.t, st.milestones.t_90, m.min_obstacle_clearance, m.contact_filter_steps
        );
        assert_eq!(why, StopReason::FullCoverage, "{kind} at {} s", st.t);
        assert_eq!(m.obstacle_collisions, 0, "{kind}");
        assert!(
            m.min_obstacle_clearance >= 0.0,
            "{kind}: {}",
            m.min_obstacle_clearance
        );
        assert_eq!(m.collisions, 0, "{kind}: {:?}", m.first_collision);
    }
}

#[test]
fn lawnmower_lanes_are_cut_by_the_block_and_lie_in_reachable_free_space() {
    let tmp = tempfile::tempdir().unwrap();
    let sc = blocked(tmp.path(), ControllerKind::Lawnmower);
    let w = sc.world().unwrap().unwrap();
    let ctx = StepContext::new(&sc);
    let Tables::Lawnmower(routes) = &ctx.control else {
        panic!("lawnmower tables");
    };
    let open = {
        let text = std::fs::read_to_string(scene("quick.toml")).unwrap();
        let p = tmp.path().join("open.toml");
        std::fs::write(&p, format!("{text}\n[controller]\nkind = \"lawnmower\"\n")).unwrap();
        StepContext::new(&Scene::load(&p).unwrap()).control
    };
    let Tables::Lawnmower(open) = open else {
        panic!("lawnmower tables");
    };
    let mut cut = 0;
    for (i, (r, o)) in routes.iter().zip(&open).enumerate() {
        assert!(r.lanes.len() >= o.lanes.len());
        cut += r.lanes.len() - o.lanes.len();
        for &(a, b) in &r.lanes {
            // Every point of every piece (sampled at h/4) is reachable free space.
            let n = 400;
            for k in 0..=n {
                let s = k as f64 / n as f64;
                let q = [0, 1, 2].map(|x| a[x] + s * (b[x] - a[x]));
                assert!(w.reaches_point(i, q), "agent {i}: {q:?} of {a:?}–{b:?}");
            }
        }
    }
    assert!(cut > 0, "the block cuts some lanes");
}
