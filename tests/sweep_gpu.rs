//! `covsim sweep --backend gpu`: members batched on one GPU context
//! (`--gpu-batch`, one submission per round for all of them) each equal
//! `covsim run --backend gpu` of their `scene.toml` bit for bit on the same
//! adapter, also in cohorts (`--gpu-cohorts`), and the batch really shared
//! its submissions. Skips without an
//! adapter (unless `COVSIM_REQUIRE_GPU=1`).

use crate::trust_util;

use trust_util::*;

/// A sweep file in `dir`: quick × 3 replicates, perturbed, to `t_max`.
fn quick_sweep(dir: &std::path::Path, t_max: f64) -> std::path::PathBuf {
    let sw = dir.join("sweep.toml");
    std::fs::write(
        &sw,
        format!(
            "base = {:?}\nreplicates = 3\n[perturb]\nposition_sigma = 1.0\n[time]\nt_max = {t_max:?}\n",
            scene("quick.toml").display().to_string()
        ),
    )
    .unwrap();
    sw
}

#[test]
fn batched_gpu_members_equal_their_solo_gpu_runs() {
    if covsim::field::gpu::test_adapter_or_skip().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let sw = quick_sweep(tmp.path(), 20.0);
    let out = tmp.path().join("o");
    let o = covsim(&[
        "sweep",
        sw.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--backend",
        "gpu",
        "--gpu-batch",
        "3",
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    // "gpu batch: 3 members, S submissions (Q queries each)"
    let line = err
        .lines()
        .find(|l| l.starts_with("gpu batch: 3 members"))
        .unwrap_or_else(|| panic!("no batch line in {err}"));
    let q: f64 = line
        .split('(')
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{line}"));
    assert!(q > 2.5, "the members did not share submissions: {line}");
    for r in 0..3 {
        let member = out.join(format!("runs/0-{r}"));
        assert_eq!(summary(&member)["backend"], "gpu");
        let solo = tmp.path().join(format!("solo-{r}"));
        let o = covsim(&[
            "run",
            member.join("scene.toml").to_str().unwrap(),
            "--backend",
            "gpu",
            "--quiet",
            "--out",
            solo.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_same_outputs(&member, &solo);
    }
    let rows = std::fs::read_to_string(out.join("members.csv")).unwrap();
    assert_eq!(rows.lines().count(), 1 + 3, "{rows}");
    // In two cohorts (a server and rounds each): the same members.
    let split = tmp.path().join("cohorts");
    let o = covsim(&[
        "sweep",
        sw.to_str().unwrap(),
        "--out",
        split.to_str().unwrap(),
        "--backend",
        "gpu",
        "--gpu-batch",
        "3",
        "--gpu-cohorts",
        "2",
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.lines()
            .any(|l| l.starts_with("gpu batch: 3 members in 2 cohorts")),
        "{err}"
    );
    for r in 0..3 {
        let m = format!("runs/0-{r}");
        // Each summary names its own scene.toml.
        assert_same_outputs_but(&out.join(&m), &split.join(&m), &["wall_seconds", "scene"]);
    }
}

/// A GPU sweep interrupted (SIGTERM, as Slurm preempts) checkpoints its
/// running members through the batch (each member's field read back in a
/// round with the others) and exits 130; the same command resumes them,
/// and every member ends bit for bit where an uninterrupted GPU sweep ends.
#[test]
fn an_interrupted_gpu_sweep_resumes_bit_for_bit() {
    if covsim::field::gpu::test_adapter_or_skip().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let sw = quick_sweep(tmp.path(), 120.0);
    let s = sw.to_str().unwrap();
    let args = |out: &std::path::Path| -> Vec<String> {
        [
            "sweep",
            s,
            "--out",
            out.to_str().unwrap(),
            "--backend",
            "gpu",
            "--checkpoint-every",
            "10",
            "--quiet",
        ]
        .iter()
        .map(|a| a.to_string())
        .collect()
    };
    let whole = tmp.path().join("whole");
    let o = covsim(&args(&whole));
    assert!(o.status.success(), "{}", stderr(&o));

    let cut = tmp.path().join("cut");
    let child = bin()
        .args(args(&cut))
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    let checkpointed = || {
        std::fs::read_dir(cut.join("runs"))
            .map(|d| d.flatten().any(|e| e.path().join("checkpoint").exists()))
            .unwrap_or(false)
    };
    while !checkpointed() {
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(120),
            "no member checkpointed"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(0) {
        // The sweep ended before the signal landed: nothing to resume.
        eprintln!("the sweep finished before the signal; resume not exercised");
    } else {
        assert_eq!(out.status.code(), Some(130), "{err}");
        let o = covsim(&args(&cut));
        let e = stderr(&o);
        assert!(o.status.success(), "{e}");
        // "… members: 0 ran, N resumed, …" with N >= 1.
        let resumed: usize = e
            .split(" resumed")
            .next()
            .and_then(|h| h.rsplit(' ').next())
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("{e}"));
        assert!(resumed >= 1, "{e}");
    }
    for r in 0..3 {
        let m = format!("runs/0-{r}");
        for f in ["trajectory.csv", "metrics.csv", "field.npy"] {
            let (x, y) = (whole.join(&m).join(f), cut.join(&m).join(f));
            assert!(
                std::fs::read(&x).unwrap() == std::fs::read(&y).unwrap(),
                "{m}/{f} differs after the resume"
            );
        }
    }
}
