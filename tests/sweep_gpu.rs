//! `covsim sweep --backend gpu` (issue 12, before batching): each member runs
//! on its own GPU field, and equals `covsim run --backend gpu` of its
//! `scene.toml` bit for bit on the same adapter. Skips without an adapter
//! (unless `COVSIM_REQUIRE_GPU=1`).

mod trust_util;

use trust_util::*;

#[test]
fn gpu_members_equal_their_solo_gpu_runs() {
    if covsim::field::gpu::test_adapter_or_skip().is_none() {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let sw = tmp.path().join("sweep.toml");
    std::fs::write(
        &sw,
        format!(
            "base = {:?}\nreplicates = 2\n[perturb]\nposition_sigma = 1.0\n[time]\nt_max = 20.0\n",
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
        "--jobs",
        "2",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let member = out.join("runs/0-1");
    assert_eq!(summary(&member)["backend"], "gpu");
    let solo = tmp.path().join("solo");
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
    let rows = std::fs::read_to_string(out.join("members.csv")).unwrap();
    assert_eq!(rows.lines().count(), 1 + 2, "{rows}");
}
