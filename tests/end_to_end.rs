//! End to end through the binary: `quick.toml` and a crowded scene reach full
//! coverage, `E/E0` never increases, no pair ever touches, every mode of the
//! automaton is visited, and the output files have the columns of docs/model.md §10.
#![allow(clippy::needless_range_loop)] // index loops over x/y/z read like the math

use crate::common;
use crate::vti_reader;

use std::path::Path;
use std::process::Command;

fn run_scene(name: &str, out: &Path) -> serde_json::Value {
    let status = Command::new(env!("CARGO_BIN_EXE_covsim"))
        .args([
            "run",
            common::scene_path(name).to_str().unwrap(),
            "--backend",
            "cpu",
            "--quiet",
            "--out",
        ])
        .arg(out)
        .status()
        .expect("run covsim");
    assert!(status.success(), "covsim run {name} failed: {status}");
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn check_run(name: &str) {
    let dir = tempfile::tempdir().unwrap();
    let s = run_scene(name, dir.path());
    // Full coverage in finite time, and the milestones in order.
    let t = |k: &str| {
        s[k].as_f64()
            .unwrap_or_else(|| panic!("{name}: {k} is null"))
    };
    assert!(t("t_90") <= t("t_99") && t("t_99") <= t("t_999") && t("t_999") <= t("t_full"));
    assert!(s["error_norm_final"].as_f64().unwrap() <= 1e-10);
    assert_eq!(s["stop_reason"], "full_coverage");
    // Safety.
    assert_eq!(s["collisions"], 0, "{name}: collisions");
    assert!(s["min_separation_margin"].as_f64().unwrap() > 0.0);
    assert_eq!(s["error_rises"], 0);
    // Every mode visited by some agent.
    for m in ["local", "global", "scan", "hold"] {
        let total: f64 = s["agents"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a["time_in_mode"][m].as_f64().unwrap())
            .sum();
        assert!(total > 0.0, "{name}: mode {m} never visited");
    }
    // E/E0 never increases, row by row of metrics.csv.
    let metrics = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
    let mut lines = metrics.lines();
    let header = lines.next().unwrap();
    assert!(header.starts_with("t,error_norm,min_separation_margin,mode_1,effort_1"));
    let mut prev = f64::INFINITY;
    let mut rows = 0;
    for l in lines {
        let e: f64 = l.split(',').nth(1).unwrap().parse().unwrap();
        assert!(
            e <= prev * (1.0 + 1e-12) + 1e-300,
            "{name}: E/E0 rose from {prev} to {e}"
        );
        let margin: f64 = l.split(',').nth(2).unwrap().parse().unwrap();
        assert!(margin > 0.0, "{name}: contact in metrics row {l}");
        prev = e;
        rows += 1;
    }
    assert!(rows > 10);
    // trajectory.csv has the documented columns and one row per agent per record.
    let traj = std::fs::read_to_string(dir.path().join("trajectory.csv")).unwrap();
    assert_eq!(
        traj.lines().next().unwrap(),
        "t,agent,mode,x,y,z,phi,theta,psi,u,v,w,q,r,s,e_hat"
    );
    let n = s["agents"].as_array().unwrap().len();
    assert_eq!(traj.lines().count() - 1, rows * n);
    // field.npy: float32 (nz, ny, nx), every voxel covered.
    let (shape, q) = covsim::output::npy::read_f32(&dir.path().join("field.npy")).unwrap();
    let g = &s["grid"]["shape"];
    assert_eq!(
        shape,
        (0..3)
            .map(|k| g[k].as_u64().unwrap() as usize)
            .collect::<Vec<_>>()
    );
    // E/E0 ≤ stop_error allows a voxel a deficit w with h³·w³ ≤ stop_error·E0.
    let target = s["target"].as_f64().unwrap();
    let h = s["grid"]["voxel"].as_f64().unwrap();
    let e0 = q.len() as f64 * h.powi(3) * target.powi(3);
    let slack = (1e-10 * e0 / h.powi(3)).cbrt();
    let worst = q
        .iter()
        .map(|&v| target - v as f64)
        .fold(f64::MIN, f64::max);
    assert!(
        worst <= slack,
        "{name}: a voxel {worst} below C* at full coverage (allowed {slack})"
    );
}

#[test]
fn quick_scene_reaches_full_coverage_safely() {
    check_run("quick.toml");
}

#[test]
fn crowded_scene_reaches_full_coverage_safely() {
    check_run("crowded.toml");
}

#[test]
fn snapshots_and_vti_export_from_the_cli() {
    let dir = tempfile::tempdir().unwrap();
    let status = Command::new(env!("CARGO_BIN_EXE_covsim"))
        .args([
            "run",
            common::scene_path("quick.toml").to_str().unwrap(),
            "--backend",
            "cpu",
            "--quiet",
        ])
        .args([
            "--t-max",
            "20",
            "--snapshot-every",
            "5",
            "--export",
            "vti",
            "--out",
        ])
        .arg(dir.path())
        .status()
        .unwrap();
    assert!(status.success());
    // t = 0, 5, 10, 15 and the last step (t = 20).
    let mut snaps: Vec<String> = std::fs::read_dir(dir.path().join("snapshots"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    snaps.sort();
    assert_eq!(snaps.len(), 5, "{snaps:?}");
    // The last snapshot and the VTI hold exactly the final field.
    let (_, q) = covsim::output::npy::read_f32(&dir.path().join("field.npy")).unwrap();
    let (_, last) =
        covsim::output::npy::read_f32(&dir.path().join("snapshots").join(&snaps[4])).unwrap();
    assert_eq!(q, last);
    let vti = vti_reader::read_vti(&dir.path().join("field.vti")).unwrap();
    assert_eq!(vti.name, "coverage");
    assert_eq!(vti.cells, [40, 40, 20]);
    assert_eq!(vti.values, q);
    assert!(q.iter().any(|&v| v > 0.0));
}

#[test]
fn probing_adapters_without_a_runtime_dir_prints_nothing_alarming() {
    // The Vulkan/EGL loaders complain about a missing XDG_RUNTIME_DIR while
    // `--backend auto` probes; covsim gives them a private one.
    let dir = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_covsim"))
        .args([
            "run",
            &common::scene_path("quick.toml").display().to_string(),
        ])
        .args(["--quiet", "--t-max", "5", "--out"])
        .arg(dir.path())
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
    assert!(!err.to_lowercase().contains("error"), "{err}");
}
