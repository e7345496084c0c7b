//! `covsim sweep` and `covsim collect` (issue 12) through the binary: a
//! member's result does not depend on `--jobs` or on sharding, `covsim run`
//! of a member's `scene.toml` reproduces it bit for bit, replicate 0 is the
//! scene as written, reruns skip finished members and resume interrupted
//! ones, a member another process holds is refused, levels not reached are
//! empty cells counted apart, and bad sweep files are one-line errors.

use crate::trust_util;

use std::path::Path;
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

/// `members.csv` without its last column (`wall_seconds`).
fn members_without_wall(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("members.csv"))
        .unwrap()
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string())
        .collect()
}

fn read(p: impl AsRef<Path>) -> Vec<u8> {
    std::fs::read(p.as_ref()).unwrap_or_else(|e| panic!("{}: {e}", p.as_ref().display()))
}

const TWO_CONFIGS: &str = r#"
replicates = 3
[perturb]
position_sigma = 1.0
yaw_sigma_deg = 10.0
seed = 3
[time]
t_max = 300.0
[[vary]]
key = "agents.1.gamma"
values = [[0, 0, 0, 0, 0], [1e-3, 1e-3, 1e-3, 1e-3, 1e-3]]
"#;

#[test]
fn members_do_not_depend_on_jobs_or_shards_and_covsim_run_reproduces_them() {
    let tmp = tempfile::tempdir().unwrap();
    let sw = sweep_file(tmp.path(), TWO_CONFIGS);
    let s = sw.to_str().unwrap();
    let (a, b, c) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("c"),
    );
    sweep_ok(&[s, "--out", a.to_str().unwrap(), "--jobs", "1"]);
    sweep_ok(&[s, "--out", b.to_str().unwrap(), "--jobs", "2"]);
    for shard in ["1/2", "0/2"] {
        sweep_ok(&[
            s,
            "--out",
            c.to_str().unwrap(),
            "--shard",
            shard,
            "--no-collect",
        ]);
    }
    assert!(!c.join("members.csv").exists());
    let o = covsim(&["collect", c.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));

    // members.csv: the issue's columns; the same rows whatever --jobs or shards.
    let rows = members_without_wall(&a);
    assert_eq!(
        rows[0],
        "config,replicate,agents.1.gamma,t_90,t_99,t_999,t_full,effort_1,effort_2,\
         weighted_effort_1,weighted_effort_2,min_separation_margin,collisions,\
         min_obstacle_clearance,obstacle_collisions"
    );
    assert_eq!(rows.len(), 1 + 6);
    assert_eq!(rows, members_without_wall(&b));
    assert_eq!(rows, members_without_wall(&c));
    assert_eq!(read(a.join("sweep.json")), read(b.join("sweep.json")));
    assert_eq!(read(a.join("sweep.json")), read(c.join("sweep.json")));
    for m in ["0-0", "0-1", "0-2", "1-0", "1-1", "1-2"] {
        for f in ["trajectory.csv", "metrics.csv", "field.npy"] {
            let (x, y) = (
                a.join("runs").join(m).join(f),
                c.join("runs").join(m).join(f),
            );
            assert!(
                read(&x) == read(&y),
                "{m}/{f} differs between --jobs 1 and shards"
            );
        }
    }

    // The perturbation moved replicates 1.., and differently per member.
    let start = |m: &str| {
        let t = std::fs::read_to_string(a.join("runs").join(m).join("trajectory.csv")).unwrap();
        t.lines()
            .nth(1)
            .unwrap()
            .split(',')
            .skip(3)
            .take(3)
            .collect::<Vec<_>>()
            .join(",")
    };
    assert_eq!(start("0-0"), "12,20,10");
    assert_eq!(start("1-0"), "12,20,10");
    assert_ne!(start("0-1"), start("0-0"));
    assert_ne!(start("0-1"), start("0-2"));
    assert_ne!(start("0-1"), start("1-1"));

    // Replicate 0 of configuration 0 is quick.toml itself.
    let plain = tmp.path().join("plain");
    run_ok(&scene("quick.toml"), &plain, &["--t-max", "300"]);
    for f in ["trajectory.csv", "metrics.csv", "field.npy"] {
        assert!(
            read(plain.join(f)) == read(a.join("runs/0-0").join(f)),
            "0-0/{f}"
        );
    }
    // covsim run of a member's scene.toml gives the member, bit for bit.
    // (summary.json too, but the wall time and the CPU adapter's thread
    // count: a member runs on one thread.)
    let again = tmp.path().join("again");
    run_ok(&a.join("runs/1-2/scene.toml"), &again, &[]);
    for f in ["trajectory.csv", "metrics.csv", "field.npy"] {
        assert!(
            read(again.join(f)) == read(a.join("runs/1-2").join(f)),
            "1-2/{f}"
        );
    }
    let strip = |d: &Path| {
        let mut s = summary(d);
        let o = s.as_object_mut().unwrap();
        assert!(o["adapter"].as_str().unwrap().contains(" threads, "));
        o.remove("wall_seconds");
        o.remove("adapter");
        s
    };
    assert_eq!(strip(&a.join("runs/1-2")), strip(&again));
    assert!(summary(&a.join("runs/1-2"))["adapter"]
        .as_str()
        .unwrap()
        .contains("(1 threads, "));
    // Between --jobs 1 and 2, summary.json differs in the wall time (and
    // the path of the scene) alone.
    let no_wall = |d: &Path| {
        let mut s = summary(d);
        let o = s.as_object_mut().unwrap();
        o.remove("wall_seconds");
        o.remove("scene");
        s
    };
    assert_eq!(no_wall(&a.join("runs/1-2")), no_wall(&b.join("runs/1-2")));

    // t_999 is never reached by 300 s: empty cells, counted as missing.
    let j: serde_json::Value = serde_json::from_slice(&read(a.join("sweep.json"))).unwrap();
    for (k, row) in rows[1..].iter().enumerate() {
        let cells: Vec<&str> = row.split(',').collect();
        // config, replicate, a quoted 5-element list (5 cells), t_90, t_99, t_999, t_full
        assert_eq!(
            &cells[0..2],
            &[&(k / 3).to_string()[..], &(k % 3).to_string()[..]]
        );
        assert!(!cells[7].is_empty(), "t_90 reached: {row}");
        assert_eq!(
            (cells[9], cells[10]),
            ("", ""),
            "t_999 and t_full empty: {row}"
        );
    }
    for c in 0..2 {
        let cfg = &j["configs"][c];
        assert_eq!(cfg["members"], 3);
        let m = &cfg["metrics"];
        assert_eq!(m[0]["metric"], "t_90");
        assert_eq!(
            (m[0]["n"].as_u64(), m[0]["missing"].as_u64()),
            (Some(3), Some(0))
        );
        assert_eq!(m[2]["metric"], "t_999");
        assert_eq!(
            (m[2]["n"].as_u64(), m[2]["missing"].as_u64()),
            (Some(0), Some(3))
        );
        assert!(m[2]["mean"].is_null());
        // The mean of t_90 is that of the column.
        let col: Vec<f64> = rows[1 + 3 * c..4 + 3 * c]
            .iter()
            .map(|r| r.split(',').nth(7).unwrap().parse().unwrap())
            .collect();
        let mean = col.iter().sum::<f64>() / 3.0;
        assert!((m[0]["mean"].as_f64().unwrap() - mean).abs() < 1e-9);
        let [lo, hi] = [
            m[0]["ci95"][0].as_f64().unwrap(),
            m[0]["ci95"][1].as_f64().unwrap(),
        ];
        assert!(lo <= mean && mean <= hi, "{lo} {mean} {hi}");
    }
    assert_eq!(j["t_90_differences"][0]["a"], 0);
    assert_eq!(j["t_90_differences"][0]["b"], 1);
    assert_eq!(j["unfinished"].as_array().unwrap().len(), 0);

    // A rerun does nothing new.
    let e = sweep_ok(&[s, "--out", a.to_str().unwrap()]);
    assert!(e.contains("0 ran, 0 resumed, 6 already done"), "{e}");
}

#[test]
fn an_interrupted_sweep_resumes_to_the_uninterrupted_result() {
    let tmp = tempfile::tempdir().unwrap();
    // Never at full coverage: every member runs to its horizon.
    let sw = sweep_file(
        tmp.path(),
        "replicates = 4\n[perturb]\nposition_sigma = 0.5\n[time]\nt_max = 3000.0\nstop_error = 0.0\n",
    );
    let s = sw.to_str().unwrap();
    let (r, i) = (tmp.path().join("ref"), tmp.path().join("int"));
    // Checkpoints every 100 s of the 3,000: the first lands while the
    // members still run, though it is written off the simulation's thread
    // (with the default 600 s a quick member could finish before its first
    // checkpoint was on disk, and the signal then found no member running).
    let every = ["--checkpoint-every", "100"];
    let with =
        |a: &[&str]| -> Vec<String> { a.iter().chain(&every).map(|x| x.to_string()).collect() };
    let ok = |a: &[&str]| {
        let args = with(a);
        sweep_ok(&args.iter().map(String::as_str).collect::<Vec<_>>())
    };
    ok(&[s, "--out", r.to_str().unwrap(), "--jobs", "2"]);

    let child = bin()
        .arg("sweep")
        .args(with(&[
            s,
            "--out",
            i.to_str().unwrap(),
            "--jobs",
            "2",
            "--quiet",
        ]))
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Once a member has checkpointed, interrupt.
    let t0 = Instant::now();
    let checkpointed = || {
        std::fs::read_dir(i.join("runs"))
            .map(|d| d.flatten().any(|e| e.path().join("checkpoint").exists()))
            .unwrap_or(false)
    };
    while !checkpointed() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no member checkpointed"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(
        !i.join("members.csv").exists(),
        "no collect after an interrupt"
    );
    let interrupted = ["0-0", "0-1", "0-2", "0-3"]
        .iter()
        .filter(|m| {
            let p = i.join("runs").join(m).join("summary.json");
            p.exists() && summary(&i.join("runs").join(m))["stop_reason"] == "interrupted"
        })
        .count();
    assert!(interrupted >= 1, "{err}");

    let e = ok(&[s, "--out", i.to_str().unwrap(), "--jobs", "2"]);
    assert!(e.contains(&format!("{interrupted} resumed")), "{e}");
    assert_eq!(members_without_wall(&r), members_without_wall(&i));
    for m in ["0-0", "0-1", "0-2", "0-3"] {
        for f in ["trajectory.csv", "metrics.csv", "field.npy"] {
            let (x, y) = (
                r.join("runs").join(m).join(f),
                i.join("runs").join(m).join(f),
            );
            assert!(read(&x) == read(&y), "{m}/{f} differs after the resume");
        }
    }
}

#[test]
fn a_member_another_process_holds_is_refused_and_the_rest_run() {
    let tmp = tempfile::tempdir().unwrap();
    let sw = sweep_file(
        tmp.path(),
        "replicates = 2\n[perturb]\nposition_sigma = 0.5\n[time]\nt_max = 100.0\n",
    );
    let s = sw.to_str().unwrap();
    let out = tmp.path().join("o");
    let held = out.join("runs/0-1");
    std::fs::create_dir_all(&held).unwrap();
    let lock = covsim::output::lock::RunLock::acquire(&held).unwrap();
    let o = sweep(&[s, "--out", out.to_str().unwrap()]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!(
            "error: member 0-1: {}: locked by pid {}",
            held.display(),
            std::process::id()
        )),
        "{err}"
    );
    assert!(out.join("runs/0-0/summary.json").exists());
    assert!(!held.join("summary.json").exists());
    drop(lock);
    let e = sweep_ok(&[s, "--out", out.to_str().unwrap()]);
    assert!(e.contains("1 ran, 0 resumed, 1 already done"), "{e}");
}

#[test]
fn bad_sweep_files_and_changed_sweeps_are_one_line_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("o");
    let o = out.to_str().unwrap();
    let fails = |body: &str, want: &str| {
        let sw = sweep_file(tmp.path(), body);
        let r = sweep(&[sw.to_str().unwrap(), "--out", o]);
        let err = stderr(&r);
        assert_eq!(r.status.code(), Some(2), "{body}: {err}");
        assert_eq!(err.lines().count(), 1, "{err}");
        let want = format!("error: {}: {want}", sw.display());
        assert!(err.starts_with(&want), "{body}:\n{err}\nwanted: {want}");
    };
    fails("replicate = 3\n", "replicate: unknown field `replicate`");
    fails(
        "[perturb]\nsigma = 1.0\n",
        "perturb.sigma: unknown field `sigma`",
    );
    fails("replicates = 0\n", "replicates: must be at least 1");
    fails(
        "combine = \"all\"\n",
        "combine: expected \"grid\", \"zip\", \"oat\" or \"lhs\", got \"all\"",
    );
    fails(
        "[[vary]]\nkey = \"planner.umax\"\nvalues = [1.0]\n",
        "vary[0].values[0]: ",
    );
    fails(
        "[[vary]]\nkey = \"agents.3.gamma\"\nvalues = [[0, 0, 0, 0, 0]]\n",
        "vary[0].values[0]: ",
    );
    fails(
        "[[vary]]\nkey = \"agents.1.gamma\"\nvalues = [[0, 0, 0, 0, 0], [1, 2]]\n",
        "vary[0].values[1]: ",
    );
    fails(
        "combine = \"zip\"\n[[vary]]\nkey = \"planner.u_max\"\nvalues = [1.0]\n[[vary]]\nkey = \"planner.hold_time\"\nvalues = [1.0, 2.0]\n",
        "vary[1].values: has 2 values",
    );
    fails("[time]\nt_max = -1.0\n", "time.t_max: ");
    fails(
        "replicates = 2\n[perturb]\nposition_sigma = 1e6\n",
        "perturb.position_sigma: member 0-1 (configuration 0, replicate 1): agent 1 found no start",
    );
    assert!(!out.exists(), "nothing written for a bad sweep file");

    // A directory of one sweep refuses another.
    let sw = sweep_file(tmp.path(), "[time]\nt_max = 50.0\n");
    sweep_ok(&[sw.to_str().unwrap(), "--out", o]);
    let other = sweep_file(
        tmp.path(),
        "replicates = 2\n[perturb]\nposition_sigma = 0.5\n[time]\nt_max = 50.0\n",
    );
    let r = sweep(&[other.to_str().unwrap(), "--out", o]);
    assert_eq!(r.status.code(), Some(2));
    assert!(
        stderr(&r).contains("sweep.toml: replicates: 2, but the sweep in")
            && stderr(&r).contains("another --out"),
        "{}",
        stderr(&r)
    );
    // A member whose scene changed under the sweep.
    let longer = sweep_file(tmp.path(), "[time]\nt_max = 60.0\n");
    let r = sweep(&[longer.to_str().unwrap(), "--out", o]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("quick.toml: time.t_max: 60.0, but the sweep in"),
        "{}",
        stderr(&r)
    );
    // collect of a folder that is not a sweep directory.
    let r = covsim(&["collect", tmp.path().to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("plan.json"), "{}", stderr(&r));
}
