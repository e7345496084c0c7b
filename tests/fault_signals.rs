//! The fault corpus of issue 32, part 1: signals, with real processes.
//!
//! GNU `timeout`, Slurm's time limit and many CI runners signal a process
//! and then its group, so a run gets two SIGTERMs (or more) in quick
//! succession. However many arrive, a run finishes its step, writes every
//! output and a checkpoint (even before its first periodic one), and exits
//! 130; resuming it ends bit for bit where the uninterrupted run ends.
//!
//! Three cases (counted in `tests/fault_corpus.rs`'s total): `timeout 1.5
//! covsim run …`, two SIGTERMs 1 ms apart, five SIGTERMs 1 ms apart. Each
//! lands before the run's first periodic checkpoint, so the checkpoint the
//! resume reads is the one the signal made it write.

#![cfg(unix)]

use crate::trust_util;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use trust_util::*;

/// The horizon of every run here, s: 80,000 steps of the slow scene, a
/// few seconds, more than the 1.5 s the signals wait.
const T_MAX: &str = "8000";
/// The checkpoint interval, s: the first periodic checkpoint would come
/// after the signals, so the one the resume reads is the signal's.
const CK_EVERY: &str = "7000";

/// The quick scene with a target it cannot reach within [`T_MAX`], so
/// that every run goes to its horizon.
fn slow_scene(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scene("quick.toml")).unwrap();
    let text = text.replace("target = 0.5", "target = 100.0");
    assert!(text.contains("target = 100.0"));
    let p = dir.join("slow.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// `PROGRAM… covsim run SCENE --backend cpu --quiet --out OUT --t-max
/// T_MAX`: `c` is the program to start (`covsim` itself, or `timeout 1.5`).
fn run_cmd(mut c: Command, scene: &Path, out: &Path) -> Command {
    let bin = env!("CARGO_BIN_EXE_covsim");
    if c.get_program() != bin {
        c.arg(bin);
    }
    c.args(["run", &scene.display().to_string(), "--backend", "cpu"])
        .args(["--quiet", "--out", &out.display().to_string()])
        .args(["--t-max", T_MAX, "--checkpoint-every", CK_EVERY])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

/// What an interrupted run must leave: a summary
/// saying so, `field.npy`, a checkpoint, and a resume that ends where the
/// one-go run `one` ends.
fn assert_resumable(what: &str, out: &Path, one: &Path) {
    for f in ["summary.json", "field.npy", "checkpoint", "metrics.csv"] {
        assert!(out.join(f).is_file(), "{what}: no {f} in {}", out.display());
    }
    let s = summary(out);
    assert_eq!(s["stop_reason"], "interrupted", "{what}: {s}");
    let t = s["sim_time"].as_f64().unwrap();
    assert!(
        t > 0.0 && t < CK_EVERY.parse().unwrap(),
        "{what}: interrupted at t = {t} s, not before the first periodic checkpoint"
    );
    resume_ok(out, &[]);
    assert_eq!(summary(out)["stop_reason"], "t_max", "{what}");
    assert_same_outputs(one, out);
}

/// Wait until the run in `out` is stepping (its records are open), and a
/// little more.
fn wait_started(out: &Path) {
    let t0 = Instant::now();
    while !out.join("metrics.csv").exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the run never started"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    std::thread::sleep(Duration::from_millis(100));
}

/// Send `n` SIGTERMs to a running `covsim run`, 1 ms apart.
fn n_sigterms(n: usize, scene: &Path, out: &Path) -> std::process::Output {
    let child = run_cmd(Command::new(env!("CARGO_BIN_EXE_covsim")), scene, out)
        .spawn()
        .expect("start covsim");
    wait_started(out);
    for _ in 0..n {
        // SAFETY: signalling our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        std::thread::sleep(Duration::from_millis(1));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn repeated_sigterms_and_timeout_leave_a_resumable_run() {
    let tmp = tempfile::tempdir().unwrap();
    let slow = slow_scene(tmp.path());
    let one = tmp.path().join("one");
    run_ok(
        &slow,
        &one,
        &["--t-max", T_MAX, "--checkpoint-every", CK_EVERY],
    );
    assert_eq!(summary(&one)["stop_reason"], "t_max");

    for n in [2, 5] {
        let what = format!("{n} SIGTERMs 1 ms apart");
        let out = tmp.path().join(format!("term{n}"));
        let o = n_sigterms(n, &slow, &out);
        assert_eq!(o.status.code(), Some(130), "{what}: {}", stderr(&o));
        assert!(stderr(&o).contains("interrupted at t ="), "{}", stderr(&o));
        assert_resumable(&what, &out, &one);
    }

    // GNU timeout: SIGTERM to the child, then to its own process group
    // (the child included); timeout itself exits 124.
    if Command::new("timeout").arg("--version").output().is_ok() {
        let out = tmp.path().join("timeout");
        let mut c = Command::new("timeout");
        c.arg("1.5");
        let o = run_cmd(c, &slow, &out).output().expect("start timeout");
        assert_eq!(o.status.code(), Some(124), "timeout: {}", stderr(&o));
        assert_resumable("timeout 1.5", &out, &one);
    } else {
        eprintln!("skipping the `timeout` case: no GNU timeout on this machine");
    }
}
