//! Checkpoints and resume (issue 6): a run stopped (by its horizon, SIGINT,
//! or SIGKILL) and resumed gives, on the CPU, byte for byte the outputs of the
//! run done in one go; checkpoints of another scene, another version, or
//! corrupt ones are refused with exit 2 and the outputs left untouched.

use crate::trust_util;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use covsim::sim::checkpoint::Checkpoint;
use trust_util::*;

/// The quick scene with a higher target: no full coverage within the tests'
/// horizons, so every run goes to its `t_max`.
fn slow_scene(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scene("quick.toml")).unwrap();
    let text = text.replace("target = 0.5", "target = 2.0");
    assert!(text.contains("target = 2.0"));
    let p = dir.join("slow.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

#[test]
fn stopped_at_t_max_and_resumed_equals_one_go() {
    let tmp = tempfile::tempdir().unwrap();
    let q = scene("quick.toml");
    let one = tmp.path().join("one");
    run_ok(&q, &one, &["--t-max", "300"]);
    // 200.05 s ends at step 2001, between two records: its last row is not
    // one of the one-go run and must be dropped on resume.
    let split = tmp.path().join("split");
    run_ok(
        &q,
        &split,
        &["--t-max", "200.05", "--checkpoint-every", "37"],
    );
    let s = summary(&split);
    assert_eq!(s["stop_reason"], "t_max");
    assert_eq!(s["steps"], 2001);
    // A crash while appending leaves half a row after the checkpointed length.
    for f in ["metrics.csv", "trajectory.csv"] {
        use std::io::Write;
        let mut w = std::fs::OpenOptions::new()
            .append(true)
            .open(split.join(f))
            .unwrap();
        w.write_all(b"123.4,0.5,half a ro").unwrap();
    }
    resume_ok(&split, &["--t-max", "300"]);
    assert_same_outputs(&one, &split);
    // And a second resume of a finished run changes nothing.
    resume_ok(&split, &[]);
    assert_same_outputs(&one, &split);
}

#[test]
fn checkpoint_interval_does_not_change_the_outputs() {
    let tmp = tempfile::tempdir().unwrap();
    let q = scene("quick.toml");
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    run_ok(&q, &a, &["--t-max", "150"]);
    run_ok(&q, &b, &["--t-max", "150", "--checkpoint-every", "0.1"]);
    assert_same_outputs(&a, &b);
    assert!(a.join("checkpoint").is_file() && b.join("checkpoint").is_file());
}

/// Start a run of `scene` to `t_max` with frequent checkpoints, send
/// `signal` once its first checkpoint exists, and wait for it to end.
#[cfg(unix)]
fn run_and_signal(scene: &Path, out: &Path, t_max: &str, signal: &str) -> std::process::Output {
    let child = cpu_run(scene)
        .args(["--out", &out.display().to_string(), "--t-max", t_max])
        .args(["--checkpoint-every", "5"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start covsim");
    let t0 = Instant::now();
    while !out.join("checkpoint").exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no checkpoint appeared"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    let st = std::process::Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(st.success());
    child.wait_with_output().unwrap()
}

#[cfg(unix)]
#[test]
fn interrupted_and_killed_runs_resume_to_the_one_go_run() {
    let tmp = tempfile::tempdir().unwrap();
    let slow = slow_scene(tmp.path());
    let one = tmp.path().join("one");
    run_ok(&slow, &one, &["--t-max", "800"]);

    // SIGINT: finish the step, write everything, exit 130.
    let int = tmp.path().join("int");
    let o = run_and_signal(&slow, &int, "800", "-INT");
    assert_eq!(o.status.code(), Some(130), "stderr: {}", stderr(&o));
    assert!(stderr(&o).contains("interrupted at t ="), "{}", stderr(&o));
    let s = summary(&int);
    assert_eq!(s["stop_reason"], "interrupted");
    let t = s["sim_time"].as_f64().unwrap();
    assert!(t > 0.0 && t < 800.0, "sim_time {t}");
    assert_eq!(s["steps"].as_u64().unwrap(), (t / 0.1).round() as u64);
    // The last recorded row is the instant reached.
    let m = std::fs::read_to_string(int.join("metrics.csv")).unwrap();
    let last_t: f64 = m
        .lines()
        .last()
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    // (serde_json's default float parsing may be one ulp off.)
    assert!(
        (last_t - t).abs() < 1e-9,
        "last row at {last_t}, sim_time {t}"
    );
    assert!(int.join("field.npy").is_file() && int.join("checkpoint").is_file());
    resume_ok(&int, &[]); // the horizon comes from the checkpoint
    assert_same_outputs(&one, &int);

    // SIGTERM behaves the same.
    let term = tmp.path().join("term");
    let o = run_and_signal(&slow, &term, "800", "-TERM");
    assert_eq!(o.status.code(), Some(130), "stderr: {}", stderr(&o));
    assert_eq!(summary(&term)["stop_reason"], "interrupted");

    // SIGKILL: no chance to clean up; the last periodic checkpoint and the
    // CSVs cut back to it still give the one-go run.
    let kill = tmp.path().join("kill");
    let o = run_and_signal(&slow, &kill, "800", "-KILL");
    assert_eq!(o.status.code(), None, "killed by a signal");
    resume_ok(&kill, &[]);
    assert_same_outputs(&one, &kill);
}

/// A finished short run to resume from, and a pristine copy of it.
fn base_run(tmp: &Path) -> (PathBuf, PathBuf) {
    let dir = tmp.join("base");
    run_ok(&scene("quick.toml"), &dir, &["--t-max", "20"]);
    let copy = tmp.join("base-copy");
    copy_dir(&dir, &copy);
    (dir, copy)
}

fn resume_args(dir: &Path, extra: &[&str]) -> Vec<String> {
    let mut v = vec![
        "run".to_string(),
        "--resume".into(),
        dir.display().to_string(),
        "--backend".into(),
        "cpu".into(),
        "--quiet".into(),
        "--t-max".into(),
        "40".into(),
    ];
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

/// The outputs of `dir` are those of `copy` (a refused resume touches nothing).
fn assert_untouched(dir: &Path, copy: &Path) {
    for f in ["metrics.csv", "trajectory.csv", "summary.json", "field.npy"] {
        assert_eq!(
            std::fs::read(dir.join(f)).unwrap(),
            std::fs::read(copy.join(f)).unwrap(),
            "{f} was changed by a refused resume"
        );
    }
}

#[test]
fn checkpoint_of_another_scene_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, copy) = base_run(tmp.path());
    let text = std::fs::read_to_string(scene("quick.toml")).unwrap();
    let other = tmp.path().join("other.toml");
    std::fs::write(&other, text.replace("seed = 7", "seed = 8")).unwrap();
    let o = covsim(&{
        let mut a = resume_args(&dir, &[]);
        a.insert(1, other.display().to_string());
        a
    });
    let ck = dir.join("checkpoint").display().to_string();
    assert_refused(&o, &[&ck, "scene", "other.toml"], "other scene");
    assert_untouched(&dir, &copy);
    // The same parameters in another layout (a comment, the horizon) are the same scene.
    let same = tmp.path().join("same.toml");
    std::fs::write(
        &same,
        format!(
            "# a comment\n{}",
            text.replace("t_max = 5000.0", "t_max = 9000.0")
        ),
    )
    .unwrap();
    let o = covsim(&{
        let mut a = resume_args(&dir, &[]);
        a.insert(1, same.display().to_string());
        a
    });
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn checkpoint_under_another_quadrature_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, copy) = base_run(tmp.path());
    let text = std::fs::read_to_string(scene("quick.toml")).unwrap();
    let other = tmp.path().join("midpoint.toml");
    let changed = text.replace("target = 0.5", "target = 0.5\nquadrature = \"midpoint\"");
    assert_ne!(changed, text);
    std::fs::write(&other, changed).unwrap();
    let o = covsim(&{
        let mut a = resume_args(&dir, &[]);
        a.insert(1, other.display().to_string());
        a
    });
    let ck = dir.join("checkpoint").display().to_string();
    assert_refused(
        &o,
        &[&ck, "coverage.quadrature", "byparts", "midpoint"],
        "other quadrature",
    );
    assert_untouched(&dir, &copy);
}

#[test]
fn checkpoint_of_another_version_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, copy) = base_run(tmp.path());
    let p = dir.join("checkpoint");
    let mut ck = Checkpoint::read(&p).expect("a valid checkpoint");
    ck.version = "0.0.1-other".into();
    ck.write(&p).unwrap();
    let o = covsim(&resume_args(&dir, &[]));
    assert_refused(
        &o,
        &[&p.display().to_string(), "version", "0.0.1-other"],
        "version",
    );
    assert_untouched(&dir, &copy);
}

#[test]
fn corrupt_truncated_or_missing_checkpoints_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, copy) = base_run(tmp.path());
    let p = dir.join("checkpoint");
    let good = std::fs::read(&p).unwrap();
    let ckname = p.display().to_string();
    let mut cases: Vec<(&str, Vec<u8>, &str)> = Vec::new();
    for at in [good.len() / 2, 100, good.len() - 20] {
        let mut b = good.clone();
        b[at] ^= 0x40;
        cases.push(("flipped byte", b, "corrupt"));
    }
    cases.push(("truncated", good[..good.len() / 3].to_vec(), "truncated"));
    cases.push((
        "one byte short",
        good[..good.len() - 1].to_vec(),
        "truncated",
    ));
    cases.push(("trailing bytes", [&good[..], b"xx"].concat(), "corrupt"));
    cases.push(("empty", Vec::new(), "not a covsim checkpoint"));
    cases.push(("text", b"hello, world".to_vec(), "not a covsim checkpoint"));
    let mut fmt = good.clone();
    fmt[8] = 99;
    cases.push(("future format", fmt, "format"));
    for (what, bytes, needle) in cases {
        std::fs::write(&p, &bytes).unwrap();
        let o = covsim(&resume_args(&dir, &[]));
        assert_refused(&o, &[&ckname, needle], what);
        assert_untouched(&dir, &copy);
    }
    std::fs::remove_file(&p).unwrap();
    let o = covsim(&resume_args(&dir, &[]));
    assert_refused(&o, &[&ckname, "no checkpoint"], "missing");
    // A CSV cut below the checkpoint's length.
    std::fs::write(&p, &good).unwrap();
    std::fs::write(dir.join("metrics.csv"), b"t\n").unwrap();
    let o = covsim(&resume_args(&dir, &[]));
    assert_refused(&o, &[&ckname, "metrics.csv"], "cut csv");
    // No such run directory.
    let o = covsim(&resume_args(&tmp.path().join("nowhere"), &[]));
    assert_refused(&o, &["nowhere", "no such run directory"], "no dir");
}

#[test]
fn resume_to_a_horizon_before_the_checkpoint_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, copy) = base_run(tmp.path());
    let mut a = resume_args(&dir, &[]);
    let n = a.len();
    a[n - 1] = "5".into();
    let o = covsim(&a);
    assert_refused(
        &o,
        &["--t-max", "before the checkpoint"],
        "t_max in the past",
    );
    assert_untouched(&dir, &copy);
}
