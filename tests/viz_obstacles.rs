//! The pictures among obstacles (issue 27 item 8): the run directory records
//! what is solid and what is in the region (`voxels.npy`, checked by
//! `summary.json`'s checksums), `field.vti` carries `solid` and `region`
//! cell arrays, slices draw solids grey, and the 3-D view draws them as lit,
//! opaque faces.

use crate::trust_util;
use crate::vti_reader;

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
    let vti = vti_reader::read_vti(&out.join("field.vti")).unwrap();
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
    let vti = vti_reader::read_vti(&out.join("field.vti")).unwrap();
    assert!(vti.masks.is_empty());
    assert_eq!(voxels::read(&out, [20, 40, 40]).unwrap(), None);
}

fn scene_path(name: &str) -> PathBuf {
    trust_util::scene(name)
}

/// Run the building scene into `tmp/run`.
fn building_run(tmp: &Path) -> PathBuf {
    let p = scene(tmp);
    let out = tmp.join("run");
    run_ok(&p, &out, &[]);
    out
}

/// Check a slice picture of `run` at z = 4 m: every plot pixel over a solid
/// voxel is grey and no other plot pixel is, and the legend has its swatch.
fn check_grey_slice(run: &Path, png: &Path) {
    use covsim::viz::slice::{extract_slice, layout, voxel_of_pixel, Axis, SOLID_GREY};
    let img = image::open(png).unwrap().to_rgba8();
    let s = covsim::output::reader::read_summary(run).unwrap();
    let field = covsim::output::reader::read_field(run, Some(&s.grid)).unwrap();
    let v = voxels::read(run, s.grid.shape).unwrap();
    let slice = extract_slice(&field, &s.grid, Axis::Z, 4.0)
        .unwrap()
        .with_solids(v.as_ref());
    let lay = layout(&slice, img.width(), img.height());
    let [px0, py0, pw, ph] = lay.plot;
    let (mut grey, mut solid) = (0, 0);
    for py in py0 + 3..py0 + ph - 3 {
        for px in px0 + 3..px0 + pw - 3 {
            let (iu, iv) = voxel_of_pixel(&slice, &lay, px, py);
            let c = img.get_pixel(px, py).0;
            let is_grey = c[..3] == SOLID_GREY;
            // Footprint outlines and markers may be drawn over the field.
            if slice.is_solid(iu, iv) {
                solid += 1;
                grey += usize::from(is_grey);
            } else {
                assert!(!is_grey, "free voxel ({iu}, {iv}) drawn grey");
            }
        }
    }
    assert!(solid > 1000 && grey * 10 > solid * 9, "{grey} of {solid}");
    // The legend: a grey swatch below the colour bar.
    let [bx, by, bw, bh] = lay.colorbar;
    assert_eq!(img.get_pixel(bx + bw / 2, by + bh + 43).0[..3], SOLID_GREY);
}

#[test]
fn slices_draw_solid_voxels_grey_on_the_cpu_and_the_gpu() {
    let tmp = tempfile::tempdir().unwrap();
    let run = building_run(tmp.path());
    let png = tmp.path().join("z4.png");
    let o = covsim(&[
        "render",
        &run.display().to_string(),
        "--axis",
        "z",
        "--at",
        "4",
        "--out",
        &png.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    check_grey_slice(&run, &png);
    if covsim::field::gpu::test_adapter_or_skip().is_none() {
        return;
    }
    let gpng = tmp.path().join("z4_gpu.png");
    let o = covsim(&[
        "render",
        &run.display().to_string(),
        "--axis",
        "z",
        "--at",
        "4",
        "--gpu",
        "--out",
        &gpng.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    check_grey_slice(&run, &gpng);
}

/// Whether a pixel has the solids' warm grey (r ≥ g ≥ b, nearly equal),
/// unlike the viridis fog (blue above red) and the white background.
fn solid_like(c: [u8; 4]) -> bool {
    c[0] >= c[1] && c[1] >= c[2] && c[0] - c[2] < 45 && c[0] > 50 && c[0] < 250
}

#[test]
fn the_3d_view_draws_solids_as_lit_opaque_faces() {
    use covsim::viz::render3d::volume::{prepare, prepare_with};
    use covsim::viz::render3d::{camera_for, CameraSpec};
    let Some(sel) = covsim::field::gpu::test_adapter_or_skip() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let run = building_run(tmp.path());
    let s = covsim::output::reader::read_summary(&run).unwrap();
    let g = &s.grid;
    let field = covsim::output::reader::read_field(&run, Some(g)).unwrap();
    let v = voxels::read(&run, g.shape).unwrap().unwrap();
    // The faces are what is tested: a covered field draws no fog in front
    // of them (the run's own, 20 s in, has its shell uncovered).
    let covered: Vec<f32> = field.iter().map(|_| 2.0 * s.target as f32).collect();
    let vol = prepare_with(
        &covered,
        g.shape,
        g.min,
        g.voxel,
        s.target,
        1 << 22,
        Some(&v),
    )
    .unwrap();
    assert!(vol.is_solid(15, 10, 4) && !vol.is_solid(15, 10, 8) && !vol.is_solid(5, 10, 4));
    // Downsampled by 2: the building (6 × 8 × 8 voxels) stays solid.
    let half = prepare_with(&field, g.shape, g.min, g.voxel, s.target, 2000, Some(&v)).unwrap();
    assert_eq!(half.factor, 2);
    assert!(half.is_solid(7, 5, 2) && !half.is_solid(2, 5, 2));
    let size = (900u32, 700u32);
    let cam = camera_for(&CameraSpec::default(), g.min, g.max(), size).unwrap();
    let mut r =
        covsim::viz::render3d::gpu::Renderer3d::new(covsim::viz::gpu::open(&sel).unwrap()).unwrap();
    let style = covsim::viz::render3d::gpu::VolumeStyle::for_extent([30.0, 20.0, 12.0]);
    let rays = covsim::viz::render3d::gpu::Rays::Full;
    let img = r.render(&vol, &cam, &[], &style, size, rays).unwrap();
    let bare = prepare(&covered, g.shape, g.min, g.voxel, s.target, 1 << 22).unwrap();
    let fog = r.render(&bare, &cam, &[], &style, size, rays).unwrap();
    let px = |im: &image::RgbaImage, p: [f64; 3]| {
        let (x, y, _) = cam.project(p).unwrap();
        im.get_pixel(x as u32, y as u32).0
    };
    // The roof and the walls turned towards the camera: opaque, lit
    // differently by their normals; without the classes, no such face.
    let top = px(&img, [15.0, 10.0, 8.0]);
    let eye = cam.eye;
    let mut walls = Vec::new();
    for (p, outward) in [
        ([12.0, 10.0, 4.0], [-1.0, 0.0]),
        ([18.0, 10.0, 4.0], [1.0, 0.0]),
        ([15.0, 6.0, 4.0], [0.0, -1.0]),
        ([15.0, 14.0, 4.0], [0.0, 1.0]),
    ] {
        if (eye.x - p[0]) * outward[0] + (eye.y - p[1]) * outward[1] > 0.0 {
            walls.push(px(&img, p));
        }
    }
    assert_eq!(walls.len(), 2, "the default camera sees two walls");
    for c in std::iter::once(top).chain(walls.iter().copied()) {
        assert!(solid_like(c), "not a solid face: {c:?}");
    }
    let lum = |c: [u8; 4]| c[0] as i32 + c[1] as i32 + c[2] as i32;
    assert!((lum(top) - lum(walls[0])).abs() > 30, "{top:?} {walls:?}");
    assert!((lum(walls[0]) - lum(walls[1])).abs() > 30, "{walls:?}");
    assert!(!solid_like(px(&fog, [15.0, 10.0, 8.0])));
    // And the CLI draws it from the run directory.
    let png = tmp.path().join("v.png");
    let o = covsim(&[
        "render",
        &run.display().to_string(),
        "--view",
        "3d",
        "--size",
        "900x700",
        "--out",
        &png.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cli = image::open(&png).unwrap().to_rgba8();
    assert!(solid_like(px(&cli, [15.0, 10.0, 8.0])));
}
