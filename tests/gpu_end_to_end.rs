//! End to end on the GPU backend: `quick.toml` on both backends gives the same
//! field and trajectory over a short horizon (before f32 rounding grows into a
//! different flight), and a full `covsim run --backend gpu` reaches full
//! coverage without a collision, like the CPU.

use crate::common;

use std::path::Path;
use std::process::Command;

use covsim::field::{open_backend, BackendKind, CoverageField};
use covsim::scene::Scene;
use covsim::sim::state::SimState;
use covsim::sim::step::{advance, decide, StepContext};

fn simulate(scene: &Scene, field: &mut dyn CoverageField, steps: usize) -> SimState {
    let ctx = StepContext::new(scene);
    let e0 = field.local_terms(&[]).unwrap().error;
    let mut st = SimState::new(scene, e0);
    for _ in 0..steps {
        decide(&ctx, &mut st, field).unwrap();
        advance(&ctx, &mut st, field).unwrap();
    }
    st
}

#[test]
#[allow(clippy::needless_range_loop)]
fn quick_scene_matches_the_cpu_over_a_short_horizon() {
    if covsim::field::gpu::test_adapter_or_skip().is_none() {
        return;
    }
    let scene = Scene::load(&common::scene_path("quick.toml")).unwrap();
    let grid = scene.domain.grid();
    let open =
        |k| open_backend(k, grid.clone(), scene.target, scene.subdomain_side(), None).unwrap();
    let (mut cpu, mut gpu) = (open(BackendKind::Cpu), open(BackendKind::Gpu));
    // Half a second (5 steps). The horizon is short on purpose: at 1 m voxels
    // the local law's quadrature bias (docs/model.md §5) swings with the apex's
    // sub-voxel offset, so the GPU's f32 terms (parity ~1e-5 of the sums)
    // grow about tenfold per step into a different flight after ~8 steps.
    let (sc, sg) = (
        simulate(&scene, cpu.as_mut(), 5),
        simulate(&scene, gpu.as_mut(), 5),
    );
    let (qc, qg) = (cpu.read_field().unwrap(), gpu.read_field().unwrap());
    let worst = qc
        .iter()
        .zip(&qg)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    let peak = qc.iter().cloned().fold(0.0f32, f32::max);
    eprintln!("after 0.5 s: worst |Q_cpu − Q_gpu| = {worst:e} (peak Q {peak})");
    assert!(peak > 0.2, "too little coverage to compare");
    assert!(
        worst <= 1e-5 * peak,
        "fields differ by {worst} (peak {peak})"
    );
    for (a, b) in sc.agents.iter().zip(&sg.agents) {
        assert_eq!(a.mode, b.mode);
        let e = covsim::model::control::attitude_error(a.att, b.att);
        for k in 0..3 {
            assert!(
                (a.p[k] - b.p[k]).abs() < 1e-4,
                "positions {:?} vs {:?}",
                a.p,
                b.p
            );
            assert!(e[k].abs() < 1e-4, "attitudes {:?} vs {:?}", a.att, b.att);
        }
    }
    assert!(
        (sc.error - sg.error).abs() <= 1e-6 * sc.error,
        "E {} vs {}",
        sc.error,
        sg.error
    );
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn quick_scene_reaches_full_coverage_on_the_gpu() {
    if covsim::field::gpu::test_adapter_or_skip().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    let status = Command::new(env!("CARGO_BIN_EXE_covsim"))
        .args([
            "run",
            common::scene_path("quick.toml").to_str().unwrap(),
            "--backend",
            "gpu",
            "--quiet",
            "--out",
        ])
        .arg(out)
        .status()
        .unwrap();
    assert!(status.success());
    let s = summary(out);
    assert_eq!(s["backend"], "gpu");
    assert!(s["adapter"].as_str().unwrap().len() > 3);
    assert_eq!(s["stop_reason"], "full_coverage");
    assert!(s["t_full"].as_f64().is_some());
    assert_eq!(s["collisions"], 0);
    assert!(s["min_separation_margin"].as_f64().unwrap() > 0.0);
    assert_eq!(s["error_rises"], 0);
}
