//! `covsim sweep --backend gpu`: members batched on one GPU context
//! (`--gpu-batch`, one submission per round for all of them) each equal
//! `covsim run --backend gpu` of their `scene.toml` bit for bit on the same
//! adapter, and the batch really shared its submissions. Skips without an
//! adapter (unless `COVSIM_REQUIRE_GPU=1`).

mod trust_util;

use trust_util::*;

#[test]
fn batched_gpu_members_equal_their_solo_gpu_runs() {
    if covsim::field::gpu::test_adapter_or_skip().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let sw = tmp.path().join("sweep.toml");
    std::fs::write(
        &sw,
        format!(
            "base = {:?}\nreplicates = 3\n[perturb]\nposition_sigma = 1.0\n[time]\nt_max = 20.0\n",
            scene("quick.toml").display().to_string()
        ),
    )
    .unwrap();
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
}
