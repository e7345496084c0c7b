//! Device faults (issue 6), as far as a machine without a GPU can tell:
//! `--backend gpu` either runs on an adapter or fails with one clear line and
//! exit 1 (never a panic, never exit 2); `--backend auto` always runs.

use crate::trust_util;

use trust_util::*;

#[test]
fn gpu_backend_runs_or_fails_cleanly() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("gpu");
    let o = covsim(&[
        "run",
        &scene("quick.toml").display().to_string(),
        "--backend",
        "gpu",
        "--quiet",
        "--t-max",
        "1",
        "--out",
        &out.display().to_string(),
    ]);
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{err}");
    match o.status.code() {
        Some(0) => assert_eq!(summary(&out)["backend"], "gpu"),
        Some(1) => {
            let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
            assert_eq!(lines.len(), 1, "{err}");
            assert!(lines[0].starts_with("error: gpu: "), "{err}");
        }
        c => panic!("exit {c:?}: {err}"),
    }
}

#[test]
fn auto_backend_always_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("auto");
    let o = covsim(&[
        "run",
        &scene("quick.toml").display().to_string(),
        "--backend",
        "auto",
        "--quiet",
        "--t-max",
        "1",
        "--out",
        &out.display().to_string(),
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let b = summary(&out)["backend"].as_str().unwrap().to_string();
    assert!(b == "cpu" || b == "gpu", "{b}");
}
