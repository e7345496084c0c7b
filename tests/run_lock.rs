//! The run-directory lock (issue 12), tried as a new user would: two
//! `covsim run` into one directory half a second apart. Before the lock,
//! both exited 0 and left `summary.json` of one scene, `scene.toml` of the
//! other and a `trajectory.csv` mixing the rows of both.

use crate::trust_util;

use std::path::Path;
use std::time::{Duration, Instant};

use trust_util::*;

/// Wait until `dir`'s lock file names `pid` (the first run holds it).
fn wait_for_holder(dir: &Path, pid: u32) {
    let t0 = Instant::now();
    let want = format!("{{\"pid\":{pid},");
    loop {
        let text = std::fs::read_to_string(dir.join(".covsim.lock")).unwrap_or_default();
        if text.starts_with(&want) {
            return;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the first run never took the lock (lock file: {text:?})"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_second_run_into_a_locked_directory_exits_2_naming_the_holder() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path().join("D");
    let pc = scene("paper-control.toml");
    let first = bin()
        .args(["run", pc.to_str().unwrap(), "--out", d.to_str().unwrap()])
        .args(["--t-max", "3000", "--backend", "cpu", "--quiet"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    wait_for_holder(&d, first.id());
    if let Some(rest) = Duration::from_millis(500).checked_sub(started.elapsed()) {
        std::thread::sleep(rest);
    }
    let q = scene("quick.toml");
    let second = covsim(&[
        "run",
        q.to_str().unwrap(),
        "--out",
        d.to_str().unwrap(),
        "--backend",
        "cpu",
        "--quiet",
    ]);
    let err = stderr(&second);
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.starts_with(&format!(
            "error: {}: locked by pid {} on ",
            d.display(),
            first.id()
        )),
        "{err}"
    );
    assert!(
        err.contains("paper-control.toml"),
        "the holder's command: {err}"
    );
    // --resume is refused too, once there is a checkpoint to resume.
    let t0 = Instant::now();
    while !d.join("checkpoint").exists() && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let third = covsim(&["run", "--resume", d.to_str().unwrap(), "--quiet"]);
    assert_eq!(third.status.code(), Some(2), "{}", stderr(&third));
    assert!(
        stderr(&third).contains("locked by pid"),
        "{}",
        stderr(&third)
    );

    let out = first.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // D holds paper-control's run alone.
    let s = summary(&d);
    assert!(s["scene"].as_str().unwrap().ends_with("paper-control.toml"));
    assert_eq!(s["steps"], 30000);
    assert_eq!(
        std::fs::read_to_string(d.join("scene.toml")).unwrap(),
        std::fs::read_to_string(&pc).unwrap()
    );
    let traj = std::fs::read_to_string(d.join("trajectory.csv")).unwrap();
    let mut agents = std::collections::BTreeSet::new();
    let mut rows = 0;
    for l in traj.lines().skip(1) {
        agents.insert(l.split(',').nth(1).unwrap().to_string());
        rows += 1;
    }
    assert_eq!(agents.len(), 3, "agents in trajectory.csv: {agents:?}");
    // One row per agent per recorded second, 0..=3000 s.
    assert_eq!(rows, 3 * 3001);
    // Released: the directory can be run into again, and says no holder.
    assert_eq!(std::fs::read_to_string(d.join(".covsim.lock")).unwrap(), "");
}
