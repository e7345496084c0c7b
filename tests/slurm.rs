//! A sweep on a real Slurm (issue 12): `scripts/slurm-sweep.sh` submits an
//! array job of shards and a collect job; the collected tables equal those
//! of the same sweep run locally, but for wall times.
//!
//! Needs `sbatch` and a cluster that `scripts/start-slurm.sh` can start (a
//! single node on this machine, as root). Without them the test says why it
//! skips, unless `COVSIM_REQUIRE_SLURM=1` (as in CI), which makes it fail.

use crate::trust_util;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use trust_util::*;

fn skip(why: &str) {
    if std::env::var("COVSIM_REQUIRE_SLURM").as_deref() == Ok("1") {
        panic!("COVSIM_REQUIRE_SLURM=1 but {why}");
    }
    eprintln!("skipping the Slurm test: {why}");
}

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `members.csv` without `wall_seconds`.
fn members(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("members.csv"))
        .unwrap()
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string())
        .collect()
}

#[test]
fn an_array_job_collects_what_a_local_sweep_does() {
    let path = format!(
        "{}:/usr/sbin:/sbin",
        std::env::var("PATH").unwrap_or_default()
    );
    let has_sbatch = Command::new("sh")
        .args(["-c", "command -v sbatch"])
        .env("PATH", &path)
        .output()
        .is_ok_and(|o| o.status.success());
    if !has_sbatch {
        return skip("no sbatch on PATH (apt-get install slurmctld slurmd slurm-client munge)");
    }
    let start = Command::new(repo().join("scripts/start-slurm.sh"))
        .env("PATH", &path)
        .output()
        .expect("run scripts/start-slurm.sh");
    if !start.status.success() {
        return skip(&format!(
            "scripts/start-slurm.sh failed ({}): {}",
            start.status,
            String::from_utf8_lossy(&start.stderr).trim()
        ));
    }

    let tmp = tempfile::tempdir().unwrap();
    let sw = tmp.path().join("sweep.toml");
    std::fs::write(
        &sw,
        format!(
            "base = {:?}\nreplicates = 3\n[perturb]\nposition_sigma = 1.0\nyaw_sigma_deg = 10.0\n\
             [time]\nt_max = 200.0\n[[vary]]\nkey = \"planner.u_max\"\nvalues = [1.5, 2.0]\n",
            scene("quick.toml").display().to_string()
        ),
    )
    .unwrap();
    let (local, cluster) = (tmp.path().join("local"), tmp.path().join("cluster"));
    let o = covsim(&[
        "sweep",
        sw.to_str().unwrap(),
        "--out",
        local.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));

    let mut child = Command::new(repo().join("scripts/slurm-sweep.sh"))
        .args([
            sw.to_str().unwrap(),
            cluster.to_str().unwrap(),
            "3",
            "--wait",
        ])
        .env("PATH", &path)
        .env("COVSIM", env!("CARGO_BIN_EXE_covsim"))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(300) {
            let _ = child.kill();
            panic!("the Slurm jobs did not end within 300 s (squeue shows them)");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = child.wait_with_output().unwrap();
    let logs = || {
        let mut s = String::new();
        for e in std::fs::read_dir(cluster.join("slurm"))
            .into_iter()
            .flatten()
            .flatten()
        {
            s += &format!(
                "--- {}\n{}",
                e.path().display(),
                std::fs::read_to_string(e.path()).unwrap_or_default()
            );
        }
        s
    };
    assert!(
        out.status.success(),
        "slurm-sweep.sh: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        logs()
    );
    let shard_logs = std::fs::read_dir(cluster.join("slurm"))
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("sweep-"))
        .count();
    assert_eq!(shard_logs, 3, "one log per array task:\n{}", logs());
    assert!(logs().contains("(shard 2/3)"), "{}", logs());
    assert!(cluster.join("members.csv").exists(), "{}", logs());
    let rows = members(&local);
    assert_eq!(rows.len(), 1 + 6);
    assert_eq!(rows, members(&cluster), "{}", logs());
    assert_eq!(
        std::fs::read(local.join("sweep.json")).unwrap(),
        std::fs::read(cluster.join("sweep.json")).unwrap()
    );
}
