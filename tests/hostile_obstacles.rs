//! Hostile obstacles and regions (issue 27, "Bad input"): each refused by
//! `covsim check` and `covsim run` with exit 2 and one line naming the file
//! and the key, and `run` writes nothing. Property tests mutate occupancy,
//! mask and mesh files at random: building the world never panics, and what
//! it refuses names the scene and the key.

use crate::trust_util;

use std::path::Path;

use proptest::prelude::*;
use trust_util::*;

/// A small valid scene with one box; `{EXTRA}` is replaced by more keys.
const BASE: &str = r#"seed = 3

[domain]
min = [0.0, 0.0, 0.0]
max = [20.0, 20.0, 10.0]

[coverage]
target = 0.5

[time]
t_max = 50.0

[planner]
subdomain = 5.0
orientation_grid = [5, 8]

[agent_defaults]
range = 6.0
body_radius = 1.0

[[agents]]
position = [3.0, 10.0, 5.0]

[[agents]]
position = [17.0, 10.0, 5.0]

[[obstacles]]
box = { min = [8.0, 8.0, 0.0], max = [12.0, 12.0, 6.0] }
"#;

fn scene_with(extra: &str) -> String {
    format!("{BASE}{extra}\n")
}

fn coverage(key: &str) -> String {
    BASE.replace("target = 0.5", &format!("target = 0.5\n{key}"))
}

/// Write a `.npy` with a raw header dict and raw data.
fn write_npy(p: &Path, dict: &str, data: &[u8]) {
    let mut h = dict.to_string();
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend_from_slice(&(h.len() as u16).to_le_bytes());
    b.extend_from_slice(h.as_bytes());
    b.extend_from_slice(data);
    std::fs::write(p, b).unwrap();
}

const SHAPE: &str = "'shape': (10, 20, 20), }";

/// A unit cube mesh as OBJ text, moved to `at`.
fn cube_obj(at: [f64; 3], s: f64) -> String {
    let mut t = String::new();
    for k in 0..8 {
        t.push_str(&format!(
            "v {} {} {}\n",
            at[0] + s * (k & 1) as f64,
            at[1] + s * ((k >> 1) & 1) as f64,
            at[2] + s * ((k >> 2) & 1) as f64
        ));
    }
    for f in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        t.push_str(&format!("f {} {} {} {}\n", f[0], f[1], f[2], f[3]));
    }
    t
}

fn files(d: &Path) {
    let n = 10 * 20 * 20;
    let mut occ = vec![0u8; n];
    occ[5 * 400 + 16 * 20 + 15] = 1;
    write_npy(
        &d.join("occ.npy"),
        &format!("{{'descr': '|u1', 'fortran_order': False, {SHAPE}"),
        &occ,
    );
    write_npy(
        &d.join("occ-shape.npy"),
        "{'descr': '|u1', 'fortran_order': False, 'shape': (20, 20, 10), }",
        &occ,
    );
    write_npy(
        &d.join("occ-f4.npy"),
        &format!("{{'descr': '<f4', 'fortran_order': False, {SHAPE}"),
        &vec![0u8; 4 * n],
    );
    write_npy(
        &d.join("occ-short.npy"),
        &format!("{{'descr': '|b1', 'fortran_order': False, {SHAPE}"),
        &occ[..n / 2],
    );
    write_npy(
        &d.join("empty-region.npy"),
        &format!("{{'descr': '|b1', 'fortran_order': False, {SHAPE}"),
        &vec![0u8; n],
    );
    // A region voxel only inside the box: nothing free is left in it.
    let mut inside = vec![0u8; n];
    inside[2 * 400 + 10 * 20 + 10] = 1;
    write_npy(
        &d.join("solid-region.npy"),
        &format!("{{'descr': '|b1', 'fortran_order': False, {SHAPE}"),
        &inside,
    );
    let right: Vec<u8> = (0..n).map(|i| u8::from(i % 20 >= 10)).collect();
    write_npy(
        &d.join("right.npy"),
        &format!("{{'descr': '|b1', 'fortran_order': False, {SHAPE}"),
        &right,
    );
    std::fs::write(d.join("cube.obj"), cube_obj([14.0, 2.0, 1.0], 2.0)).unwrap();
    std::fs::write(d.join("empty.obj"), "").unwrap();
    std::fs::write(d.join("faceless.obj"), "v 0 0 0\nv 1 0 0\n# no faces\n").unwrap();
    std::fs::write(d.join("garbage.obj"), "f 1 2 x\nv a b c\n").unwrap();
    std::fs::write(d.join("garbage.stl"), "solid x\nfacet normal oops\n").unwrap();
    std::fs::write(d.join("mesh.ply"), "ply\n").unwrap();
    // A binary STL whose header announces 10⁸ triangles (5 GB): refused
    // from its 84-byte header, before anything is read.
    let mut stl = vec![0u8; 80];
    stl.extend_from_slice(&100_000_000u32.to_le_bytes());
    std::fs::write(d.join("huge.stl"), stl).unwrap();
    // A sparse 3 GB OBJ: refused by its size alone (about 10⁸ triangles).
    let f = std::fs::File::create(d.join("huge.obj")).unwrap();
    f.set_len(3 << 30).unwrap();
}

/// (name, scene text, substrings of the error besides the file).
fn cases() -> Vec<(&'static str, String, Vec<&'static str>)> {
    let v = |x: &[&'static str]| x.to_vec();
    vec![
        (
            "box wholly outside",
            scene_with("[[obstacles]]\nbox = { min = [30.0, 0.0, 0.0], max = [40.0, 5.0, 5.0] }"),
            v(&["obstacles[1].box", "wholly outside"]),
        ),
        (
            "sphere wholly outside",
            scene_with("[[obstacles]]\nsphere = { centre = [-10.0, 5.0, 5.0], radius = 3.0 }"),
            v(&["obstacles[1].sphere", "wholly outside"]),
        ),
        (
            "two shapes",
            scene_with(
                "[[obstacles]]\nbox = { min = [1.0, 1.0, 1.0], max = [2.0, 2.0, 2.0] }\nsphere = { centre = [5.0, 5.0, 5.0], radius = 1.0 }",
            ),
            v(&["obstacles[1]", "2 shapes"]),
        ),
        ("no shape", scene_with("[[obstacles]]\nscale = 2.0"), v(&["obstacles[1]"])),
        (
            "unknown key",
            scene_with("[[obstacles]]\ncone = { apex = [1.0, 1.0, 1.0] }"),
            v(&["obstacles[1]", "cone"]),
        ),
        (
            "unknown box key",
            scene_with("[[obstacles]]\nbox = { min = [1.0, 1.0, 1.0], max = [2.0, 2.0, 2.0], tilt = 3 }"),
            v(&["obstacles[1].box", "tilt"]),
        ),
        (
            "offset without mesh",
            scene_with("[[obstacles]]\nbox = { min = [1.0, 1.0, 1.0], max = [2.0, 2.0, 2.0] }\noffset = [1.0, 0.0, 0.0]"),
            v(&["obstacles[1].offset", "mesh"]),
        ),
        (
            "inverted box",
            scene_with("[[obstacles]]\nbox = { min = [3.0, 1.0, 1.0], max = [2.0, 2.0, 2.0] }"),
            v(&["obstacles[1].box.max"]),
        ),
        (
            "negative radius",
            scene_with("[[obstacles]]\ncylinder = { base = [3.0, 3.0, 0.0], radius = -1.0, height = 3.0 }"),
            v(&["obstacles[1].cylinder.radius", "positive"]),
        ),
        (
            "missing height",
            scene_with("[[obstacles]]\ncylinder = { base = [3.0, 3.0, 0.0], radius = 1.0 }"),
            v(&["obstacles[1].cylinder.height", "required"]),
        ),
        (
            "agent inside a solid",
            BASE.replace("position = [17.0, 10.0, 5.0]", "position = [10.0, 10.0, 3.0]"),
            v(&["agents.2.position", "agent 2"]),
        ),
        (
            "agent within r of a solid",
            BASE.replace("position = [17.0, 10.0, 5.0]", "position = [12.6, 10.0, 3.0]"),
            v(&["agents.2.position", "agent 2", "body radius"]),
        ),
        (
            "occupancy of the wrong shape",
            scene_with("[[obstacles]]\noccupancy = \"occ-shape.npy\""),
            v(&["obstacles[1].occupancy", "shape"]),
        ),
        (
            "occupancy of the wrong dtype",
            scene_with("[[obstacles]]\noccupancy = \"occ-f4.npy\""),
            v(&["obstacles[1].occupancy", "bool"]),
        ),
        (
            "occupancy cut short",
            scene_with("[[obstacles]]\noccupancy = \"occ-short.npy\""),
            v(&["obstacles[1].occupancy", "occ-short.npy"]),
        ),
        (
            "occupancy missing",
            scene_with("[[obstacles]]\noccupancy = \"nowhere.npy\""),
            v(&["obstacles[1].occupancy", "nowhere.npy"]),
        ),
        (
            "mesh missing",
            scene_with("[[obstacles]]\nmesh = \"nowhere.obj\""),
            v(&["obstacles[1].mesh", "nowhere.obj"]),
        ),
        (
            "mesh empty",
            scene_with("[[obstacles]]\nmesh = \"empty.obj\""),
            v(&["obstacles[1].mesh", "empty"]),
        ),
        (
            "mesh without faces",
            scene_with("[[obstacles]]\nmesh = \"faceless.obj\""),
            v(&["obstacles[1].mesh", "no triangles"]),
        ),
        (
            "mesh unparsable obj",
            scene_with("[[obstacles]]\nmesh = \"garbage.obj\""),
            v(&["obstacles[1].mesh", "garbage.obj"]),
        ),
        (
            "mesh unparsable stl",
            scene_with("[[obstacles]]\nmesh = \"garbage.stl\""),
            v(&["obstacles[1].mesh", "STL"]),
        ),
        (
            "mesh of another format",
            scene_with("[[obstacles]]\nmesh = \"mesh.ply\""),
            v(&["obstacles[1].mesh", ".obj or .stl"]),
        ),
        (
            "mesh of 1e8 triangles (STL header)",
            scene_with("[[obstacles]]\nmesh = \"huge.stl\""),
            v(&["obstacles[1].mesh", "100000000 triangles"]),
        ),
        (
            "mesh of ~1e8 triangles (OBJ size)",
            scene_with("[[obstacles]]\nmesh = \"huge.obj\""),
            v(&["obstacles[1].mesh", "about 161061273 triangles"]),
        ),
        (
            "mesh wholly outside",
            scene_with("[[obstacles]]\nmesh = \"cube.obj\"\noffset = [100.0, 0.0, 0.0]"),
            v(&["obstacles[1].mesh", "wholly outside"]),
        ),
        (
            "mesh scale zero",
            scene_with("[[obstacles]]\nmesh = \"cube.obj\"\nscale = 0.0"),
            v(&["obstacles[1].scale", "positive"]),
        ),
        (
            "empty region mask",
            coverage("region = \"empty-region.npy\""),
            v(&["coverage.region", "no free voxel"]),
        ),
        (
            "region only inside a solid",
            coverage("region = \"solid-region.npy\""),
            v(&["coverage.region", "no free voxel"]),
        ),
        (
            "region of the wrong shape",
            coverage("region = \"occ-shape.npy\""),
            v(&["coverage.region", "shape"]),
        ),
        (
            "unknown region",
            coverage("region = \"everything\""),
            v(&["coverage.region", "everything"]),
        ),
        (
            "depth without surface",
            coverage("surface_depth = 2.0"),
            v(&["coverage.surface_depth", "surface"]),
        ),
        (
            "negative depth",
            coverage("region = \"surface\"\nsurface_depth = -1.0"),
            v(&["coverage.surface_depth", "positive"]),
        ),
        (
            "nothing coverable: the region is sealed off",
            // A wall across the domain; the agents on one side, the region
            // on the other.
            BASE.replace(
                "[[obstacles]]\nbox = { min = [8.0, 8.0, 0.0], max = [12.0, 12.0, 6.0] }",
                "[[obstacles]]\nbox = { min = [5.5, 0.0, 0.0], max = [6.5, 20.0, 10.0] }",
            )
            .replace("position = [17.0, 10.0, 5.0]", "position = [3.0, 3.0, 3.0]")
            .replace("target = 0.5", "target = 0.5\nregion = \"right.npy\""),
            v(&["coverage.region", "can be covered"]),
        ),
    ]
}

fn args(cmd: &str, p: &Path, out: &Path) -> Vec<String> {
    let mut a = vec![cmd.to_string(), p.display().to_string()];
    if cmd == "run" {
        for x in ["--t-max", "1", "--backend", "cpu", "--quiet", "--out"] {
            a.push(x.into());
        }
        a.push(out.display().to_string());
    }
    a
}

#[test]
fn the_base_scene_and_its_files_are_valid() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    files(d);
    for (i, extra) in [
        "",
        "[[obstacles]]\noccupancy = \"occ.npy\"",
        "[[obstacles]]\nmesh = \"cube.obj\"",
        "[[obstacles]]\nmesh = \"cube.obj\"\noffset = [-5.0, 10.0, 0.0]\nscale = 1.5",
        "[[obstacles]]\nsphere = { centre = [0.0, 0.0, 0.0], radius = 3.0 }",
    ]
    .iter()
    .enumerate()
    {
        let p = d.join(format!("ok{i}.toml"));
        std::fs::write(&p, scene_with(extra)).unwrap();
        let o = covsim(&args("check", &p, d));
        assert!(o.status.success(), "{extra}: {}", stderr(&o));
        let text = String::from_utf8_lossy(&o.stdout).to_string();
        assert!(
            text.contains("coverable") && text.contains("uncoverable"),
            "{text}"
        );
        if extra.contains("sphere") {
            assert!(text.contains("clipped"), "{text}");
        }
    }
}

#[test]
fn hostile_obstacles_are_refused_with_one_line_naming_file_and_key() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    files(d);
    let mut failures = Vec::new();
    for (i, (name, text, needles)) in cases().into_iter().enumerate() {
        let p = d.join(format!("case{i}.toml"));
        std::fs::write(&p, &text).unwrap();
        let file = p.display().to_string();
        let mut all = vec![file.as_str()];
        all.extend(needles.iter().copied());
        let out = d.join(format!("out{i}"));
        for cmd in ["check", "run"] {
            let o = covsim(&args(cmd, &p, &out));
            let r = std::panic::catch_unwind(|| assert_refused(&o, &all, name));
            if r.is_err() {
                failures.push(format!("{name} ({cmd}): {}", stderr(&o).trim()));
            }
        }
        if out.exists() {
            failures.push(format!("{name}: run left {}", out.display()));
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

/// `bytes` with `edits` (position fraction, value) written and cut to `keep`.
fn mutate(bytes: &[u8], edits: &[(f64, u8)], keep: f64) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for &(at, v) in edits {
        if b.is_empty() {
            break;
        }
        let i = ((at * b.len() as f64) as usize).min(b.len() - 1);
        b[i] = v;
    }
    let n = ((keep * b.len() as f64) as usize).min(b.len());
    b.truncate(n);
    b
}

/// Build the world of `BASE` plus one obstacle entry (or region key) naming
/// `file` holding `bytes`: a panic fails the property, an error must name
/// the scene and a key.
fn build_with(file: &str, bytes: &[u8], entry: &str) -> Result<(), TestCaseError> {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join(file), bytes).unwrap();
    let p = tmp.path().join("s.toml");
    let text = if entry.starts_with("region") {
        coverage(entry)
    } else {
        scene_with(entry)
    };
    std::fs::write(&p, &text).unwrap();
    let sc = covsim::scene::Scene::load(&p).unwrap();
    if let Err(e) = sc.world() {
        prop_assert!(e.is_input(), "{e}");
        let m = e.to_string();
        prop_assert!(m.starts_with(&p.display().to_string()), "{m}");
        prop_assert!(!m.contains('\n'), "{m}");
    }
    Ok(())
}

fn edits() -> impl Strategy<Value = Vec<(f64, u8)>> {
    proptest::collection::vec((prop_oneof![0.0..0.05f64, 0.0..1.0f64], any::<u8>()), 1..6)
}

fn keep() -> impl Strategy<Value = f64> {
    prop_oneof![Just(1.0), 0.0..1.0f64]
}

fn npy_bytes() -> Vec<u8> {
    let tmp = tempfile::tempdir().unwrap();
    files(tmp.path());
    std::fs::read(tmp.path().join("occ.npy")).unwrap()
}

fn binary_stl() -> Vec<u8> {
    let mut b = vec![0u8; 80];
    let tris: [[[f32; 3]; 3]; 4] = [
        [[14.0, 2.0, 1.0], [16.0, 2.0, 1.0], [14.0, 4.0, 1.0]],
        [[14.0, 2.0, 1.0], [14.0, 4.0, 1.0], [14.0, 2.0, 3.0]],
        [[14.0, 2.0, 1.0], [14.0, 2.0, 3.0], [16.0, 2.0, 1.0]],
        [[16.0, 2.0, 1.0], [14.0, 2.0, 3.0], [14.0, 4.0, 1.0]],
    ];
    b.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in tris {
        b.extend_from_slice(&[0u8; 12]);
        for v in t {
            for x in v {
                b.extend_from_slice(&x.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    b
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 150, ..ProptestConfig::default() })]

    #[test]
    fn mutated_occupancy_and_masks_never_panic(e in edits(), k in keep(), region in any::<bool>()) {
        let b = mutate(&npy_bytes(), &e, k);
        let entry = if region { "region = \"m.npy\"" } else { "[[obstacles]]\noccupancy = \"m.npy\"" };
        build_with("m.npy", &b, entry)?;
    }

    #[test]
    fn mutated_obj_meshes_never_panic(e in edits(), k in keep()) {
        let b = mutate(cube_obj([14.0, 2.0, 1.0], 2.0).as_bytes(), &e, k);
        build_with("m.obj", &b, "[[obstacles]]\nmesh = \"m.obj\"")?;
    }

    #[test]
    fn mutated_stl_meshes_never_panic(e in edits(), k in keep()) {
        let b = mutate(&binary_stl(), &e, k);
        build_with("m.stl", &b, "[[obstacles]]\nmesh = \"m.stl\"")?;
    }

    #[test]
    fn random_bytes_as_meshes_never_panic(b in proptest::collection::vec(any::<u8>(), 0..300), stl in any::<bool>()) {
        let f = if stl { "r.stl" } else { "r.obj" };
        build_with(f, &b, &format!("[[obstacles]]\nmesh = \"{f}\""))?;
    }
}
