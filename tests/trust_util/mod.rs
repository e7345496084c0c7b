//! Helpers of the trust and hostile-input tests: running the binary and
//! comparing run directories.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `covsim` binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_covsim"))
}

/// Path of a shipped scene.
pub fn scene(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenes")
        .join(name)
}

/// Write `dir/sweep.toml`: `body` under a `base` naming the shipped `quick.toml`.
pub fn sweep_file(dir: &Path, body: &str) -> PathBuf {
    let p = dir.join("sweep.toml");
    let base = scene("quick.toml");
    std::fs::write(
        &p,
        format!("base = {:?}\n{body}", base.display().to_string()),
    )
    .unwrap();
    p
}

/// Run `covsim` with `args`; the output.
pub fn covsim<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    bin().args(args).output().expect("start covsim")
}

/// Stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The command `covsim run SCENE --backend cpu --quiet`, for more arguments.
pub fn cpu_run(scene: &Path) -> Command {
    let mut c = bin();
    c.args([
        "run",
        &scene.display().to_string(),
        "--backend",
        "cpu",
        "--quiet",
    ]);
    c
}

/// `covsim run SCENE --backend cpu --quiet --out OUT EXTRA…`, asserting exit 0.
pub fn run_ok(scene: &Path, out: &Path, extra: &[&str]) {
    let mut args: Vec<String> = vec![
        "run".into(),
        scene.display().to_string(),
        "--backend".into(),
        "cpu".into(),
        "--quiet".into(),
        "--out".into(),
        out.display().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let o = covsim(&args);
    assert!(
        o.status.success(),
        "covsim {args:?} failed ({:?}): {}",
        o.status,
        stderr(&o)
    );
}

/// `covsim run --resume DIR --backend cpu --quiet EXTRA…`, asserting exit 0.
pub fn resume_ok(dir: &Path, extra: &[&str]) {
    let mut args: Vec<String> = vec![
        "run".into(),
        "--resume".into(),
        dir.display().to_string(),
        "--backend".into(),
        "cpu".into(),
        "--quiet".into(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    let o = covsim(&args);
    assert!(
        o.status.success(),
        "covsim {args:?} failed ({:?}): {}",
        o.status,
        stderr(&o)
    );
}

/// `summary.json` of a run directory, parsed.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is valid JSON")
}

/// Assert that two run directories hold the same outputs: `field.npy`,
/// `trajectory.csv`, `metrics.csv` byte for byte, and `summary.json` in
/// every key but `wall_seconds`.
pub fn assert_same_outputs(a: &Path, b: &Path) {
    assert_same_outputs_but(a, b, &["wall_seconds"]);
}

/// [`assert_same_outputs`], `summary.json` in every key but `keys` (each
/// present in both).
pub fn assert_same_outputs_but(a: &Path, b: &Path, keys: &[&str]) {
    for f in ["field.npy", "trajectory.csv", "metrics.csv"] {
        let x = std::fs::read(a.join(f)).unwrap_or_else(|e| panic!("{}: {e}", a.join(f).display()));
        let y = std::fs::read(b.join(f)).unwrap_or_else(|e| panic!("{}: {e}", b.join(f).display()));
        if x != y {
            let at = x
                .iter()
                .zip(&y)
                .position(|(p, q)| p != q)
                .unwrap_or(x.len().min(y.len()));
            panic!(
                "{f} differs between {} and {} ({} vs {} bytes, first difference at byte {at})",
                a.display(),
                b.display(),
                x.len(),
                y.len()
            );
        }
    }
    let (mut x, mut y) = (summary(a), summary(b));
    for s in [&mut x, &mut y] {
        let o = s.as_object_mut().expect("summary is an object");
        for k in keys {
            assert!(o.remove(*k).is_some(), "summary has {k}");
        }
    }
    assert_eq!(x, y, "summary.json differs (but {keys:?})");
}

/// Assert a refusal: exit 2, exactly one line on stderr, starting with
/// `error: `, containing every one of `needles`, and no panic.
pub fn assert_refused(o: &Output, needles: &[&str], what: &str) {
    let err = stderr(o);
    assert!(!err.contains("panicked"), "{what}: panicked: {err}");
    assert_eq!(
        o.status.code(),
        Some(2),
        "{what}: exit status {:?}, stderr: {err}",
        o.status
    );
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(
        lines.len(),
        1,
        "{what}: expected one line on stderr, got: {err}"
    );
    assert!(lines[0].starts_with("error: "), "{what}: {err}");
    for n in needles {
        assert!(lines[0].contains(n), "{what}: `{n}` missing from: {err}");
    }
}
