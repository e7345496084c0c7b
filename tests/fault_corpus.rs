//! The fault corpus of issue 32: each case a careful but unlucky user hit,
//! run through the binary as they ran it. **37 cases** here, plus the 3
//! signal cases of `tests/fault_signals.rs` (`timeout 1.5`, 2 and 5
//! SIGTERMs 1 ms apart): 40 in all.
//!
//! - Sweeps that changed (6): an edited base scene, a changed initial
//!   field, another `--record-every`, another `--checkpoint-every`, a
//!   `runs/` without `plan.json`, another sweep file after `plan.json` was
//!   deleted. Each exits 2 naming the key, flag or file, and runs nothing.
//! - Finished members that are not what they were (6): 200 bytes of
//!   `field.npy` changed, `field.npy` cut, `field.npy` deleted,
//!   `metrics.csv` deleted: the rerun runs each again and says so; then
//!   `collect` and `render` refuse a corrupt member (exit 2, the file and the
//!   way to recover).
//! - No silent overwrite (6): `covsim run --out` over a finished run, over an
//!   interrupted one, and `--overwrite` replacing it; a sweep into a run
//!   directory; a run into a sweep directory, with and without `--overwrite`.
//! - Bounded checks (5): `covsim check` with `range = 1000` and `1e9`, with
//!   40,000 agents (each must finish, where they hung or took seconds), one
//!   agent over the cap, a field over the machine's memory.
//! - Nonsense refused (10): `replicates = 3` without `[perturb]`, `dt = 1e9`,
//!   `dt = 1e-9`, `max_speed·dt` over `R/2`, `max_rate·dt` over `α/2`,
//!   `--t-max` under `dt`, `[time] t_max` with a varied `time.t_max`, duplicate
//!   names, a name with a newline, a name with a quote.
//! - Messages and exit codes (4): an `--out` that is a file, an `--out` that
//!   cannot be created, agents counted from 1 in an overlap message, every
//!   member's error shown with `--quiet` when the collect fails too.
//!
//! Besides (not counted): every shipped scene and sweep file still
//! validates under the new rules.

use crate::trust_util;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use trust_util::*;

fn sweep(args: &[&str]) -> std::process::Output {
    let mut a = vec!["sweep"];
    a.extend_from_slice(args);
    a.push("--quiet");
    covsim(&a)
}

fn sweep_ok(args: &[&str]) -> String {
    let o = sweep(args);
    assert!(o.status.success(), "covsim sweep {args:?}: {}", stderr(&o));
    stderr(&o)
}

/// A copy of `quick.toml` in `dir` (name `name`), with `edit` applied.
fn quick_copy(dir: &Path, name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(scene("quick.toml")).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, edit(text)).unwrap();
    p
}

/// A sweep of two replicates of `base` (a path relative to `dir`), 60 s each.
fn small_sweep(dir: &Path, base: &str, extra: &str) -> PathBuf {
    let p = dir.join("sweep.toml");
    std::fs::write(
        &p,
        format!(
            "base = {base:?}\nreplicates = 2\n[perturb]\nposition_sigma = 0.5\n[time]\nt_max = 60.0\n{extra}"
        ),
    )
    .unwrap();
    p
}

/// The names and modification times of the members' files under `dir/runs`.
fn snapshot(dir: &Path) -> Vec<(PathBuf, std::time::SystemTime)> {
    let mut v = Vec::new();
    for m in std::fs::read_dir(dir.join("runs")).unwrap() {
        for f in std::fs::read_dir(m.unwrap().path()).unwrap() {
            let f = f.unwrap();
            if f.file_name() == ".covsim.lock" {
                continue; // a run that skips still takes the lock
            }
            v.push((f.path(), f.metadata().unwrap().modified().unwrap()));
        }
    }
    v.sort();
    v
}

#[test]
fn a_changed_sweep_runs_nothing_and_names_the_difference() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let write_initial = |v: f32| {
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        let mut h = "{'descr': '<f4', 'fortran_order': False, 'shape': (20, 40, 40), }".to_string();
        while !(10 + h.len() + 1).is_multiple_of(64) {
            h.push(' ');
        }
        h.push('\n');
        b.extend_from_slice(&(h.len() as u16).to_le_bytes());
        b.extend_from_slice(h.as_bytes());
        for _ in 0..32_000 {
            b.extend_from_slice(&v.to_le_bytes());
        }
        std::fs::write(d.join("initial.npy"), b).unwrap();
    };
    write_initial(0.0);
    quick_copy(d, "base.toml", |t| {
        t.replace("target = 0.5", "target = 0.5\ninitial = \"initial.npy\"")
    });
    let sw = small_sweep(d, "base.toml", "");
    let (s, out) = (sw.to_str().unwrap(), d.join("out"));
    let o = out.to_str().unwrap();
    sweep_ok(&[s, "--out", o]);
    let plan = std::fs::read_to_string(out.join("plan.json")).unwrap();
    assert!(
        plan.contains("\"format\": 2") && plan.contains("\"scenes\""),
        "{plan}"
    );
    let before = snapshot(&out);
    let refused = |args: &[&str], needles: &[&str], what: &str| {
        let o = sweep(args);
        assert_refused(&o, needles, what);
        assert_eq!(snapshot(&out), before, "{what}: a member was touched");
    };

    // 1. The base scene edited (range 6.0 -> 6.5).
    let base = d.join("base.toml");
    let text = std::fs::read_to_string(&base).unwrap();
    std::fs::write(&base, text.replace("range = 6.0", "range = 6.5")).unwrap();
    refused(
        &[s, "--out", o],
        &[
            "base.toml",
            "agent_defaults.range",
            "6.5",
            "6.0",
            "another --out",
        ],
        "edited base scene",
    );
    std::fs::write(&base, &text).unwrap();
    // 2. The initial field changed.
    write_initial(0.25);
    refused(
        &[s, "--out", o],
        &["initial.npy", "coverage.initial", "changed"],
        "changed initial field",
    );
    write_initial(0.0);
    // 3. Another --record-every; 4. another --checkpoint-every.
    refused(
        &[s, "--out", o, "--record-every", "2"],
        &["--record-every", "1 s"],
        "record interval",
    );
    refused(
        &[s, "--out", o, "--checkpoint-every", "30"],
        &["--checkpoint-every"],
        "checkpoint interval",
    );
    // The same command still skips everything.
    let e = sweep_ok(&[s, "--out", o]);
    assert!(e.contains("2 already done"), "{e}");
    // 5. runs/ without plan.json.
    std::fs::rename(out.join("plan.json"), d.join("plan.json.bak")).unwrap();
    refused(
        &[s, "--out", o],
        &["plan.json", "missing", "recover"],
        "no plan",
    );
    // 6. ... and so another sweep file is refused too.
    let other = d.join("other.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(&sw)
            .unwrap()
            .replace("60.0", "70.0"),
    )
    .unwrap();
    refused(
        &[other.to_str().unwrap(), "--out", o],
        &["plan.json", "missing"],
        "another sweep, no plan",
    );
    std::fs::rename(d.join("plan.json.bak"), out.join("plan.json")).unwrap();
    refused(
        &[other.to_str().unwrap(), "--out", o],
        &["time.t_max", "70"],
        "another sweep",
    );
}

#[test]
fn corrupt_finished_members_are_run_again_and_refused_by_readers() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let sw = small_sweep(d, &scene("quick.toml").display().to_string(), "");
    let (s, out) = (sw.to_str().unwrap(), d.join("out"));
    let o = out.to_str().unwrap();
    sweep_ok(&[s, "--out", o]);
    let m = out.join("runs/0-1");
    let good = std::fs::read(m.join("field.npy")).unwrap();
    let good_metrics = std::fs::read(m.join("metrics.csv")).unwrap();
    let corrupt = |b: &[u8]| {
        let mut b = b.to_vec();
        for x in &mut b[1000..1200] {
            *x ^= 0x5a;
        }
        b
    };
    // Four ways a finished member stops being what it was.
    type Damage<'a> = Box<dyn Fn(&Path) + 'a>;
    let cases: Vec<(&str, Damage, &str)> = vec![
        (
            "200 bytes changed",
            Box::new(|m: &Path| std::fs::write(m.join("field.npy"), corrupt(&good)).unwrap()),
            "field.npy: its SHA-256 differs",
        ),
        (
            "cut",
            Box::new(|m: &Path| std::fs::write(m.join("field.npy"), &good[..5000]).unwrap()),
            "field.npy: 5000 bytes",
        ),
        (
            "field deleted",
            Box::new(|m: &Path| std::fs::remove_file(m.join("field.npy")).unwrap()),
            "field.npy: missing",
        ),
        (
            "metrics deleted",
            Box::new(|m: &Path| std::fs::remove_file(m.join("metrics.csv")).unwrap()),
            "metrics.csv: missing",
        ),
    ];
    for (what, damage, line) in &cases {
        damage(&m);
        let e = sweep_ok(&[s, "--out", o]);
        assert!(
            e.contains(&format!("0-1: run again: {line}")),
            "{what}: {e}"
        );
        assert!(e.contains("1 already done"), "{what}: {e}");
        assert_eq!(std::fs::read(m.join("field.npy")).unwrap(), good, "{what}");
        assert_eq!(std::fs::read(m.join("metrics.csv")).unwrap(), good_metrics);
    }
    // The readers refuse a corrupt member, naming the file and the remedy.
    std::fs::write(m.join("field.npy"), corrupt(&good)).unwrap();
    let field = m.join("field.npy").display().to_string();
    let o2 = covsim(&["collect", o]);
    assert_refused(&o2, &[&field, "SHA-256", "redoes this member"], "collect");
    let o2 = covsim(&["render", m.to_str().unwrap(), "--axis", "z", "--at", "10"]);
    assert_refused(&o2, &[&field, "SHA-256"], "render");
    std::fs::remove_file(m.join("metrics.csv")).unwrap();
    let o2 = covsim(&["plot", m.to_str().unwrap()]);
    assert_refused(&o2, &["metrics.csv", "missing"], "plot");
}

#[test]
fn runs_and_sweeps_never_overwrite_each_other() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let q = scene("quick.toml");
    let run = d.join("run");
    run_ok(&q, &run, &["--t-max", "30"]);
    let args = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = ["run", q.to_str().unwrap(), "--backend", "cpu", "--quiet"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        v.extend([
            "--out".into(),
            run.display().to_string(),
            "--t-max".into(),
            "20".into(),
        ]);
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    let field = std::fs::read(run.join("field.npy")).unwrap();
    // 1. Over a finished run.
    assert_refused(
        &covsim(&args(&[])),
        &["holds a finished run", "--overwrite"],
        "finished",
    );
    assert_eq!(std::fs::read(run.join("field.npy")).unwrap(), field);
    // 2. Over an interrupted run: the message names --resume.
    let mut s = summary(&run);
    s["stop_reason"] = "interrupted".into();
    std::fs::write(run.join("summary.json"), s.to_string()).unwrap();
    let o = covsim(&args(&[]));
    assert_refused(
        &o,
        &["interrupted", "--resume", "--overwrite"],
        "interrupted",
    );
    // 3. --overwrite replaces it.
    let o = covsim(&args(&["--overwrite"]));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&run)["sim_time"], 20.0);
    // 4. A sweep into the run directory.
    let sw = small_sweep(d, &q.display().to_string(), "");
    let o = sweep(&[sw.to_str().unwrap(), "--out", run.to_str().unwrap()]);
    assert_refused(&o, &["holds a covsim run, not a sweep"], "sweep into run");
    assert!(!run.join("runs").exists() && !run.join("plan.json").exists());
    // 5, 6. A run into a sweep directory, with and without --overwrite.
    let sdir = d.join("sweep");
    sweep_ok(&[sw.to_str().unwrap(), "--out", sdir.to_str().unwrap()]);
    for extra in [vec![], vec!["--overwrite"]] {
        let mut a = args(&extra);
        let i = a.iter().position(|x| x == "--out").unwrap();
        a[i + 1] = sdir.display().to_string();
        assert_refused(&covsim(&a), &["holds a sweep"], "run into sweep");
    }
    assert!(sdir.join("plan.json").is_file());
}

/// `covsim check FILE`, which must end within `limit` (a hang is the fault).
fn check_within(file: &Path, limit: Duration) -> std::process::Output {
    let mut child = bin()
        .args(["check", &file.display().to_string()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > limit {
            child.kill().unwrap();
            panic!(
                "covsim check {} did not end within {limit:?}",
                file.display()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

/// A scene of `n` agents on a 10 m lattice (body radius 3.5 m, R 10 m).
fn lattice(dir: &Path, n: usize) -> PathBuf {
    let side = (n as f64).cbrt().ceil() as usize;
    let l = side * 10;
    let mut s = format!(
        "[domain]\nmin = [0.0, 0.0, 0.0]\nmax = [{l}.0, {l}.0, {l}.0]\nvoxel = 5.0\n[time]\nt_max = 10.0\n[planner]\nsubdomain = 10.0\n[agent_defaults]\nrange = 10.0\nbody_radius = 3.5\n"
    );
    'o: for i in 0..side {
        for j in 0..side {
            for k in 0..side {
                if (i * side + j) * side + k >= n {
                    break 'o;
                }
                s.push_str(&format!(
                    "[[agents]]\nposition = [{}.0, {}.0, {}.0]\n",
                    5 + 10 * i,
                    5 + 10 * j,
                    5 + 10 * k
                ));
            }
        }
    }
    let p = dir.join(format!("lattice-{n}.toml"));
    std::fs::write(&p, s).unwrap();
    p
}

#[test]
fn checks_end_whatever_the_range_and_the_number_of_agents() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // 1, 2. A large range: the bound is a continuum integral, not a voxel sum.
    for r in ["1000.0", "1e9"] {
        let p = quick_copy(d, &format!("r{r}.toml"), |t| {
            t.replace("range = 6.0", &format!("range = {r}"))
        });
        let o = check_within(&p, Duration::from_secs(60));
        assert!(o.status.success(), "range {r}: {}", stderr(&o));
    }
    // 3. 40,000 agents: the separation check goes through a grid.
    let p = lattice(d, 40_000);
    let o = check_within(&p, Duration::from_secs(120));
    assert!(o.status.success(), "40k agents: {}", stderr(&o));
    // 4. Over the cap, with the estimate.
    let p = lattice(d, covsim::scene::MAX_AGENTS + 1);
    let o = check_within(&p, Duration::from_secs(120));
    assert_refused(&o, &["agents", "50001 agents", "pairs"], "cap");
    // 5. A field (within the 12 GiB cap) over this machine's memory.
    let avail = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| {
            let l = m
                .lines()
                .find(|l| l.starts_with("MemAvailable:"))?
                .to_string();
            l.split_whitespace().nth(1)?.parse::<u64>().ok()
        })
        .map(|kb| kb * 1024);
    let big = quick_copy(d, "big.toml", |t| {
        t.replace("max = [40.0, 40.0, 20.0]", "max = [2000.0, 1500.0, 1000.0]")
    });
    let need = 8 * 3_000_000_000u64;
    match avail {
        Some(a) if a < need => {
            let out = d.join("big-out");
            let o = covsim(&[
                "run",
                big.to_str().unwrap(),
                "--backend",
                "cpu",
                "--quiet",
                "--out",
                out.to_str().unwrap(),
            ]);
            assert_refused(&o, &["big.toml", "GiB", "--ignore-memory"], "memory");
        }
        _ => {
            eprintln!("skipping the memory case: this machine has more than {need} bytes available")
        }
    }
}

#[test]
fn nonsense_is_refused_naming_the_key() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let q = scene("quick.toml").display().to_string();
    // Scenes.
    let scenes: Vec<(&str, &str, &str, Vec<&str>)> = vec![
        (
            "dt = 1e9",
            "dt = 0.1",
            "dt = 1e9",
            vec!["time.dt", "horizon"],
        ),
        (
            "dt = 1e-9",
            "dt = 0.1",
            "dt = 1e-9",
            vec!["time.dt", "steps", "1e10"],
        ),
        (
            "max_speed·dt > R/2",
            "dt = 0.1",
            "dt = 0.5",
            vec!["time.dt", "max_speed·dt", "R/2"],
        ),
        (
            "max_rate·dt > α/2",
            "range = 6.0",
            "range = 6.0\nmax_rate = 20.0",
            vec!["time.dt", "max_rate·dt"],
        ),
    ];
    for (i, (what, old, new, needles)) in scenes.into_iter().enumerate() {
        let p = quick_copy(d, &format!("nonsense{i}.toml"), |t| t.replace(old, new));
        let ps = p.display().to_string();
        let mut all = vec![ps.as_str()];
        all.extend(&needles);
        assert_refused(&covsim(&["check", &ps]), &all, what);
    }
    // --t-max below dt.
    let out = d.join("o").display().to_string();
    let o = covsim(&[
        "run",
        &q,
        "--t-max",
        "0.05",
        "--backend",
        "cpu",
        "--quiet",
        "--out",
        &out,
    ]);
    assert_refused(&o, &["--t-max", "less than one step"], "--t-max < dt");
    // Sweep files.
    let sweeps: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "replicates without [perturb]",
            format!("base = {q:?}\nreplicates = 3\n"),
            vec!["replicates", "identical"],
        ),
        (
            "[time] and a varied time key",
            format!("base = {q:?}\n[time]\nt_max = 100.0\n[[vary]]\nkey = \"time.t_max\"\nvalues = [50.0, 60.0]\n"),
            vec!["vary[0].key", "time.t_max", "[time]"],
        ),
        (
            "duplicate names",
            format!("base = {q:?}\nnames = [\"a\", \"a\"]\n[[vary]]\nkey = \"planner.u_max\"\nvalues = [1.0, 2.0]\n"),
            vec!["names[1]", "names[0]"],
        ),
        (
            "a name with a newline",
            format!("base = {q:?}\nnames = [\"a\\nb\", \"c\"]\n[[vary]]\nkey = \"planner.u_max\"\nvalues = [1.0, 2.0]\n"),
            vec!["names[0]", "control character"],
        ),
        (
            "a name with a quote",
            format!("base = {q:?}\nnames = [\"a\\\"b\", \"c\"]\n[[vary]]\nkey = \"planner.u_max\"\nvalues = [1.0, 2.0]\n"),
            vec!["names[0]", "quote"],
        ),
    ];
    for (i, (what, text, needles)) in sweeps.into_iter().enumerate() {
        let p = d.join(format!("sweep{i}.toml"));
        std::fs::write(&p, text).unwrap();
        let out = d.join(format!("s{i}"));
        let o = sweep(&[p.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        let ps = p.display().to_string();
        let mut all = vec![ps.as_str()];
        all.extend(&needles);
        assert_refused(&o, &all, what);
        assert!(!out.exists(), "{what}: the sweep wrote {}", out.display());
    }
}

#[test]
fn unusable_outputs_exit_2_and_agents_count_from_1() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let q = scene("quick.toml").display().to_string();
    let file = d.join("a-file");
    std::fs::write(&file, "x").unwrap();
    for out in [
        file.display().to_string(),
        "/proc/covsim-cannot-be-here/x".into(),
    ] {
        let o = covsim(&["run", &q, "--backend", "cpu", "--quiet", "--out", &out]);
        assert_refused(&o, &[&out, "--out"], &out);
    }
    let p = quick_copy(d, "overlap.toml", |t| {
        t.replace(
            "position = [28.0, 20.0, 10.0]",
            "position = [13.0, 20.0, 10.0]",
        )
    });
    let o = covsim(&["check", p.to_str().unwrap()]);
    assert_refused(&o, &["agents.2.position: overlaps agent 1"], "overlap");
}

#[test]
fn member_errors_are_shown_even_when_the_collect_fails() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let sw = small_sweep(d, &scene("quick.toml").display().to_string(), "");
    let out = d.join("out");
    let held = out.join("runs/0-1");
    std::fs::create_dir_all(&held).unwrap();
    let lock = covsim::output::lock::RunLock::acquire(&held).unwrap();
    // A collect that cannot write members.csv.
    std::fs::create_dir_all(out.join("members.csv/x")).unwrap();
    let o = sweep(&[sw.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    drop(lock);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("0-1: error: "), "the member's own line: {err}");
    assert!(err.contains("error: collect: "), "{err}");
    assert!(err.contains("error: member 0-1: "), "{err}");
}

#[test]
fn every_shipped_scene_and_sweep_still_validates() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut n = 0;
    for dir in ["scenes", "scenes/sweeps"] {
        for e in std::fs::read_dir(root.join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_none_or(|x| x != "toml") {
                continue;
            }
            let text = std::fs::read_to_string(&p).unwrap();
            if text.lines().any(|l| l.starts_with("base = ")) {
                covsim::sweep::Sweep::load(&p).unwrap_or_else(|e| panic!("{e}"));
            } else {
                covsim::scene::Scene::load(&p).unwrap_or_else(|e| panic!("{e}"));
            }
            n += 1;
        }
    }
    assert!(n >= 11, "{n} files");
}
