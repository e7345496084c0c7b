//! The pictures among obstacles (issue 27 item 8): the run directory records
//! what is solid and what is in the region (`voxels.npy`, checked by
//! `summary.json`'s checksums), `field.vti` carries `solid` and `region`
//! cell arrays, slices draw solids grey, and the 3-D view draws them as lit,
//! opaque faces.

mod trust_util;

use std::path::{Path, PathBuf};

use covsim::output::voxels::{self, VoxelClass};
use covsim::scene::Scene;
use trust_util::*;

/// A 30 × 20 × 12 m box at 1 m voxels: a building (x 12..18, y 6..14, up to
/// 8 m) whose surface layer (2 m) is the region; one agent west of it.
fn scene(dir: &Path) -> PathBuf {
    let text = r#"seed = 3
[domain]
min = [0.0, 0.0, 0.0]
max = [30.0, 20.0, 12.0]
[coverage]
region = "surface"
surface_depth = 2.0
[time]
t_max = 20.0
[planner]
subdomain = 2.0
orientation_grid = [5, 12]
[agent_defaults]
range = 8.0
body_radius = 1.0
[[agents]]
position = [5.0, 10.0, 6.0]
[[obstacles]]
box = { min = [12.0, 6.0, 0.0], max = [18.0, 14.0, 8.0] }
"#;
    let p = dir.join("building.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// Whether voxel (i, j, k)'s centre lies in the building.
fn in_building(i: usize, j: usize, k: usize) -> bool {
    (12..18).contains(&i) && (6..14).contains(&j) && k < 8
}

#[test]
fn the_run_directory_records_solid_and_region_and_vti_carries_them() {
    let tmp = tempfile::tempdir().unwrap();
    let p = scene(tmp.path());
    let out = tmp.path().join("run");
    run_ok(&p, &out, &["--export", "vti"]);
    let s = summary(&out);
    // Checked like the other outputs.
    let rec = &s["files"]["voxels.npy"];
    let bytes = std::fs::metadata(out.join("voxels.npy")).unwrap().len();
    assert_eq!(rec["bytes"].as_u64(), Some(bytes), "{s}");
    let v = voxels::read(&out, [12, 20, 30]).unwrap().unwrap();
    // Solid exactly the building; the region its 2 m shell, free only.
    let sc = Scene::load(&p).unwrap();
    let w = sc.world().unwrap().unwrap();
    let mut shell = 0;
    for k in 0..12 {
        for j in 0..20 {
            for i in 0..30 {
                let idx = (k * 20 + j) * 30 + i;
                assert_eq!(v.solid(idx), in_building(i, j, k), "({i}, {j}, {k})");
                assert_eq!(v.class(idx).in_region(), w.region().get(idx));
                assert_eq!(v.coverable(idx), w.clutter().active().get(idx));
                shell += usize::from(v.class(idx).in_region());
            }
        }
    }
    assert_eq!(v.count(VoxelClass::Solid), 6 * 8 * 8);
    assert_eq!(
        v.count(VoxelClass::Solid),
        s["solid_voxels"].as_u64().unwrap() as usize
    );
    assert_eq!(
        v.count(VoxelClass::Uncoverable),
        s["uncoverable_voxels"].as_u64().unwrap() as usize
    );
    // The voxels just outside a face are in the shell; 3 m out they are not.
    assert!(v.class((4 * 20 + 10) * 30 + 11).in_region());
    assert!(!v.class((4 * 20 + 10) * 30 + 8).in_region());
    assert!(shell > 300, "{shell}");
    // field.vti: coverage, then solid and region as UInt8 0/1 cell arrays.
    let vti = covsim::viz::vti::read_vti(&out.join("field.vti")).unwrap();
    let names: Vec<&str> = vti.masks.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        (vti.name.as_str(), names),
        ("coverage", vec!["solid", "region"])
    );
    for (idx, &q) in vti.values.iter().enumerate() {
        assert_eq!(vti.masks[0].1[idx], u8::from(v.solid(idx)));
        assert_eq!(vti.masks[1].1[idx], u8::from(v.class(idx).in_region()));
        if v.solid(idx) {
            assert_eq!(q, 0.0, "solid voxels hold exactly 0");
        }
    }
    // A corrupted voxels.npy is refused by its readers, naming it.
    let f = out.join("voxels.npy");
    let mut b = std::fs::read(&f).unwrap();
    let last = b.len() - 1;
    b[last] ^= 1;
    std::fs::write(&f, &b).unwrap();
    let e = voxels::read(&out, [12, 20, 30]).unwrap_err().to_string();
    assert!(e.contains("voxels.npy") && e.contains("SHA-256"), "{e}");
}

#[test]
fn a_scene_without_obstacles_writes_no_voxels_and_only_coverage() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    run_ok(
        &scene_path("quick.toml"),
        &out,
        &["--t-max", "2", "--export", "vti"],
    );
    assert!(!out.join("voxels.npy").exists());
    let s = summary(&out);
    assert!(s["files"].get("voxels.npy").is_none());
    let vti = covsim::viz::vti::read_vti(&out.join("field.vti")).unwrap();
    assert!(vti.masks.is_empty());
    assert_eq!(voxels::read(&out, [20, 40, 40]).unwrap(), None);
}

fn scene_path(name: &str) -> PathBuf {
    trust_util::scene(name)
}
