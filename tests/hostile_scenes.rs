//! Hostile input (issue 6): malformed scenes, initial fields and command
//! lines. Each is refused by `covsim check` and `covsim run` with exit 2 and
//! one line on stderr, starting with `error: `, that names the file and the
//! key; nothing panics, and huge grids are refused before any allocation.
//! A property test mutates a valid scene at random: the parser never panics.

use crate::trust_util;

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use trust_util::*;

/// A small valid scene.
const BASE: &str = r#"seed = 3

[domain]
min = [0.0, 0.0, 0.0]
max = [20.0, 20.0, 10.0]
voxel = 1.0

[coverage]
target = 0.5

[time]
dt = 0.1
t_max = 100.0
stop_error = 1e-10

[planner]
subdomain = 5.0
orientation_grid = [5, 8]
theta_max_deg = 89.0

[agent_defaults]
range = 6.0
body_radius = 1.0
gains = [0.15, 0.15, 0.15, 0.05, 0.05]

[[agents]]
position = [5.0, 10.0, 5.0]
attitude_deg = [0.0, 0.0, 0.0]

[[agents]]
position = [15.0, 10.0, 5.0]
attitude_deg = [0.0, 0.0, 180.0]
"#;

/// `BASE` with the exact line `old` replaced by `new` (which may be empty or
/// hold several lines).
fn with(old: &str, new: &str) -> String {
    let mut found = false;
    let out: Vec<String> = BASE
        .lines()
        .map(|l| {
            if l == old && !found {
                found = true;
                new.to_string()
            } else {
                l.to_string()
            }
        })
        .collect();
    assert!(found, "no line `{old}` in BASE");
    out.join("\n") + "\n"
}

/// Every malformed scene: (name, text, substrings the error must hold besides the file).
fn cases() -> Vec<(&'static str, String, Vec<&'static str>)> {
    let v = |x: &[&'static str]| x.to_vec();
    vec![
        // Types.
        (
            "voxel string",
            with("voxel = 1.0", r#"voxel = "one""#),
            v(&["domain.voxel", "string"]),
        ),
        ("seed float", with("seed = 3", "seed = 1.5"), v(&["seed"])),
        (
            "seed negative",
            with("seed = 3", "seed = -4"),
            v(&["seed", "negative"]),
        ),
        (
            "seed overflow",
            with("seed = 3", "seed = 99999999999999999999"),
            v(&["line 1"]),
        ),
        (
            "domain not a table",
            with("[domain]", "domain = 3\n[domainx]"),
            v(&["domain"]),
        ),
        (
            "agents not tables",
            BASE.split("[[agents]]")
                .next()
                .unwrap()
                .replace("seed = 3", "seed = 3\nagents = 5"),
            v(&["agents", "integer"]),
        ),
        (
            "min of strings",
            with("min = [0.0, 0.0, 0.0]", r#"min = ["a", "b", "c"]"#),
            v(&["domain.min"]),
        ),
        (
            "grid of floats",
            with("orientation_grid = [5, 8]", "orientation_grid = [5, 8.5]"),
            v(&["planner.orientation_grid"]),
        ),
        (
            "bool target",
            with("target = 0.5", "target = true"),
            v(&["coverage.target"]),
        ),
        (
            "unknown quadrature",
            with("target = 0.5", "target = 0.5\nquadrature = \"simpson\""),
            v(&["coverage.quadrature", "simpson", "byparts", "midpoint"]),
        ),
        (
            "unknown controller",
            with(
                "seed = 3",
                "seed = 3\n[controller]\nkind = \"boustrophedon\"",
            ),
            v(&[
                "controller.kind",
                "boustrophedon",
                "lawnmower",
                "lloyd",
                "global_only",
            ]),
        ),
        (
            "unknown controller key",
            with(
                "seed = 3",
                "seed = 3\n[controller]\nkind = \"lloyd\"\nperiod = 2.0",
            ),
            v(&["controller", "period"]),
        ),
        (
            "unknown lawnmower key",
            with(
                "seed = 3",
                "seed = 3\n[controller.lawnmower]\nlane_width = 2.0",
            ),
            v(&["controller.lawnmower", "lane_width"]),
        ),
        (
            "negative lane spacing",
            with(
                "seed = 3",
                "seed = 3\n[controller.lawnmower]\nlane_spacing = -2.0",
            ),
            v(&["controller.lawnmower.lane_spacing", "positive"]),
        ),
        (
            "lawnmower faster than the airframe",
            with("seed = 3", "seed = 3\n[controller.lawnmower]\nspeed = 40.0"),
            v(&["controller.lawnmower.speed", "max_speed"]),
        ),
        (
            "lloyd gain that overshoots",
            with("seed = 3", "seed = 3\n[controller.lloyd]\ngain = 50.0"),
            v(&["controller.lloyd.gain", "overshoot"]),
        ),
        (
            "lloyd period zero",
            with("seed = 3", "seed = 3\n[controller.lloyd]\nperiod = 0.0"),
            v(&["controller.lloyd.period"]),
        ),
        (
            "random seed negative",
            with("seed = 3", "seed = 3\n[controller.random]\nseed = -1"),
            v(&["controller.random.seed", "negative"]),
        ),
        (
            "controller kind not a string",
            with("seed = 3", "seed = 3\n[controller]\nkind = 4"),
            v(&["controller.kind"]),
        ),
        (
            "quadrature not a string",
            with("target = 0.5", "target = 0.5\nquadrature = 1"),
            v(&["coverage.quadrature"]),
        ),
        (
            "syntax",
            with("min = [0.0, 0.0, 0.0]", "min = [0.0, 0.0"),
            v(&["line"]),
        ),
        (
            "duplicate key",
            with("voxel = 1.0", "voxel = 1.0\nvoxel = 2.0"),
            v(&["line"]),
        ),
        // Ranges.
        (
            "target zero",
            with("target = 0.5", "target = 0"),
            v(&["coverage.target", "positive"]),
        ),
        (
            "target negative",
            with("target = 0.5", "target = -1.0"),
            v(&["coverage.target"]),
        ),
        ("dt zero", with("dt = 0.1", "dt = 0.0"), v(&["time.dt"])),
        (
            "dt negative",
            with("dt = 0.1", "dt = -0.1"),
            v(&["time.dt"]),
        ),
        (
            "t_max zero",
            with("t_max = 100.0", "t_max = 0.0"),
            v(&["time.t_max"]),
        ),
        (
            "stop_error negative",
            with("stop_error = 1e-10", "stop_error = -1.0"),
            v(&["time.stop_error"]),
        ),
        (
            "voxel negative",
            with("voxel = 1.0", "voxel = -1.0"),
            v(&["domain.voxel"]),
        ),
        (
            "max below min",
            with("max = [20.0, 20.0, 10.0]", "max = [20.0, -20.0, 10.0]"),
            v(&["domain.max"]),
        ),
        (
            "grid zero",
            with("orientation_grid = [5, 8]", "orientation_grid = [0, 8]"),
            v(&["planner.orientation_grid[0]"]),
        ),
        (
            "grid huge",
            with(
                "orientation_grid = [5, 8]",
                "orientation_grid = [5, 100000]",
            ),
            v(&["planner.orientation_grid[1]"]),
        ),
        (
            "theta_max 90",
            with("theta_max_deg = 89.0", "theta_max_deg = 90.0"),
            v(&["planner.theta_max_deg"]),
        ),
        (
            "range negative",
            with("range = 6.0", "range = -6.0"),
            v(&["agent_defaults.range"]),
        ),
        (
            "body radius zero",
            with("body_radius = 1.0", "body_radius = 0.0"),
            v(&["agent_defaults.body_radius"]),
        ),
        (
            "half angle zero",
            with("range = 6.0", "range = 6.0\nhalf_angle_deg = 0.0"),
            v(&["agent_defaults.half_angle_deg"]),
        ),
        (
            "half angle 200",
            with("range = 6.0", "range = 6.0\nhalf_angle_deg = 200.0"),
            v(&["agent_defaults.half_angle_deg"]),
        ),
        (
            "gain negative",
            with(
                "gains = [0.15, 0.15, 0.15, 0.05, 0.05]",
                "gains = [0.15, -0.15, 0.15, 0.05, 0.05]",
            ),
            v(&["agent_defaults.gains[1]"]),
        ),
        (
            "eps zero",
            with("range = 6.0", "range = 6.0\neps = [0.05, 0.0, 0.01]"),
            v(&["agent_defaults.eps[1]"]),
        ),
        (
            "lambda0 negative",
            with("range = 6.0", "range = 6.0\nlambda0 = -1.0"),
            v(&["agent_defaults.lambda0"]),
        ),
        (
            "max_speed zero",
            with("range = 6.0", "range = 6.0\nmax_speed = 0.0"),
            v(&["agent_defaults.max_speed"]),
        ),
        (
            "rz beyond range",
            with("range = 6.0", "range = 6.0\nrz = 100.0"),
            v(&["rz"]),
        ),
        (
            "rz inside bodies",
            with("range = 6.0", "range = 6.0\nrz = 1.5"),
            v(&["rz"]),
        ),
        (
            "pitch beyond theta_max",
            with(
                "attitude_deg = [0.0, 0.0, 0.0]",
                "attitude_deg = [0.0, 95.0, 0.0]",
            ),
            v(&["agents.1.attitude_deg"]),
        ),
        (
            "yaw beyond 180",
            with(
                "attitude_deg = [0.0, 0.0, 180.0]",
                "attitude_deg = [0.0, 0.0, 720.0]",
            ),
            v(&["agents.2.attitude_deg"]),
        ),
        (
            "hold_time negative",
            with(
                "theta_max_deg = 89.0",
                "theta_max_deg = 89.0\nhold_time = -1.0",
            ),
            v(&["planner.hold_time"]),
        ),
        // Non-finite values.
        (
            "target nan",
            with("target = 0.5", "target = nan"),
            v(&["coverage.target", "finite"]),
        ),
        (
            "target inf",
            with("target = 0.5", "target = inf"),
            v(&["coverage.target", "finite"]),
        ),
        ("dt -inf", with("dt = 0.1", "dt = -inf"), v(&["time.dt"])),
        (
            "t_max inf",
            with("t_max = 100.0", "t_max = inf"),
            v(&["time.t_max"]),
        ),
        (
            "voxel nan",
            with("voxel = 1.0", "voxel = nan"),
            v(&["domain.voxel"]),
        ),
        (
            "min nan",
            with("min = [0.0, 0.0, 0.0]", "min = [nan, 0.0, 0.0]"),
            v(&["domain.min[0]"]),
        ),
        (
            "max inf",
            with("max = [20.0, 20.0, 10.0]", "max = [20.0, 20.0, inf]"),
            v(&["domain.max[2]"]),
        ),
        (
            "position nan",
            with("position = [5.0, 10.0, 5.0]", "position = [5.0, nan, 5.0]"),
            v(&["agents.1.position[1]"]),
        ),
        (
            "attitude inf",
            with(
                "attitude_deg = [0.0, 0.0, 0.0]",
                "attitude_deg = [0.0, 0.0, inf]",
            ),
            v(&["agents.1.attitude_deg[2]"]),
        ),
        (
            "gain nan",
            with(
                "gains = [0.15, 0.15, 0.15, 0.05, 0.05]",
                "gains = [0.15, 0.15, 0.15, nan, 0.05]",
            ),
            v(&["agent_defaults.gains[3]"]),
        ),
        (
            "range inf",
            with("range = 6.0", "range = inf"),
            v(&["agent_defaults.range"]),
        ),
        (
            "subdomain nan",
            with("subdomain = 5.0", "subdomain = nan"),
            v(&["planner.subdomain"]),
        ),
        (
            "u_max inf",
            with("theta_max_deg = 89.0", "theta_max_deg = 89.0\nu_max = inf"),
            v(&["planner.u_max"]),
        ),
        (
            "theta_max nan",
            with("theta_max_deg = 89.0", "theta_max_deg = nan"),
            v(&["planner.theta_max_deg"]),
        ),
        (
            "stall_distance nan",
            with(
                "theta_max_deg = 89.0",
                "theta_max_deg = 89.0\nstall_distance = nan",
            ),
            v(&["planner.stall_distance"]),
        ),
        // Unknown keys.
        (
            "unknown top-level key",
            with("seed = 3", "seed = 3\ncolour = 3"),
            v(&["colour"]),
        ),
        (
            "unknown section",
            with("[coverage]", "[extra]\nx = 1\n[coverage]"),
            v(&["extra"]),
        ),
        (
            "unknown key in domain",
            with("voxel = 1.0", "voxel = 1.0\nvoxels = 2.0"),
            v(&["domain", "voxels"]),
        ),
        (
            "unknown key in time",
            with("dt = 0.1", "dt = 0.1\nsteps = 10"),
            v(&["time", "steps"]),
        ),
        (
            "unknown key in defaults",
            with("range = 6.0", "range = 6.0\nspeed = 3.0"),
            v(&["agent_defaults", "speed"]),
        ),
        (
            "unknown key in agent",
            with(
                "attitude_deg = [0.0, 0.0, 0.0]",
                "attitude_deg = [0.0, 0.0, 0.0]\nvelocity = 2.0",
            ),
            v(&["agents", "velocity"]),
        ),
        (
            "misspelt key in planner",
            with("subdomain = 5.0", "subdomain = 5.0\nhold_tim = 2.0"),
            v(&["planner", "hold_tim"]),
        ),
        (
            "position in defaults",
            with("range = 6.0", "range = 6.0\nposition = [1.0, 1.0, 1.0]"),
            v(&["agent_defaults.position"]),
        ),
        // Missing required keys.
        (
            "no min",
            with("min = [0.0, 0.0, 0.0]", ""),
            v(&["domain.min", "required"]),
        ),
        (
            "no max",
            with("max = [20.0, 20.0, 10.0]", ""),
            v(&["domain.max", "required"]),
        ),
        (
            "no position",
            with("position = [15.0, 10.0, 5.0]", ""),
            v(&["agents.2.position", "required"]),
        ),
        (
            "no agents",
            BASE.split("[[agents]]").next().unwrap().to_string(),
            v(&["agents", "required"]),
        ),
        ("empty file", String::new(), v(&["domain.min", "required"])),
        // Vectors of the wrong length.
        (
            "min of 2",
            with("min = [0.0, 0.0, 0.0]", "min = [0.0, 0.0]"),
            v(&["domain.min", "3"]),
        ),
        (
            "max of 4",
            with("max = [20.0, 20.0, 10.0]", "max = [20.0, 20.0, 10.0, 1.0]"),
            v(&["domain.max", "3"]),
        ),
        (
            "position of 2",
            with("position = [5.0, 10.0, 5.0]", "position = [5.0, 10.0]"),
            v(&["agents.1.position"]),
        ),
        (
            "gains of 4",
            with(
                "gains = [0.15, 0.15, 0.15, 0.05, 0.05]",
                "gains = [0.15, 0.15, 0.15, 0.05]",
            ),
            v(&["agent_defaults.gains", "5"]),
        ),
        (
            "grid of 3",
            with("orientation_grid = [5, 8]", "orientation_grid = [5, 8, 2]"),
            v(&["planner.orientation_grid"]),
        ),
        (
            "gamma of 0",
            with("range = 6.0", "range = 6.0\ngamma = []"),
            v(&["agent_defaults.gamma"]),
        ),
        // Geometry.
        (
            "agent outside",
            with(
                "position = [5.0, 10.0, 5.0]",
                "position = [25.0, 10.0, 5.0]",
            ),
            v(&["agents.1.position", "outside"]),
        ),
        (
            "agent below",
            with(
                "position = [5.0, 10.0, 5.0]",
                "position = [5.0, 10.0, -0.5]",
            ),
            v(&["agents.1.position", "outside"]),
        ),
        (
            "agents overlap",
            with(
                "position = [15.0, 10.0, 5.0]",
                "position = [6.5, 10.0, 5.0]",
            ),
            v(&["agents.2.position", "overlaps"]),
        ),
        (
            "subdomain too large",
            with("subdomain = 5.0", "subdomain = 10.0"),
            v(&["planner.subdomain", "range"]),
        ),
        (
            "subdomain not whole voxels",
            with("subdomain = 5.0", "subdomain = 2.5"),
            v(&["planner.subdomain"]),
        ),
        (
            "extent not whole subdomains",
            with("max = [20.0, 20.0, 10.0]", "max = [22.0, 20.0, 10.0]"),
            v(&["planner.subdomain"]),
        ),
        (
            "extent not whole voxels",
            with("voxel = 1.0", "voxel = 0.3"),
            v(&["domain.voxel", "whole"]),
        ),
        (
            "large extent, fractional voxel",
            with("max = [20.0, 20.0, 10.0]", "max = [200000.5, 20.0, 10.0]"),
            v(&["domain.voxel", "whole"]),
        ),
        // Huge grids, refused before allocating, with the bytes needed.
        (
            "huge grid",
            with("min = [0.0, 0.0, 0.0]", "min = [0.0, 0.0, 0.0]")
                .replace(
                    "max = [20.0, 20.0, 10.0]",
                    "max = [1000000.0, 1000000.0, 1000.0]",
                )
                .replace("voxel = 1.0", "voxel = 0.01"),
            v(&["domain.voxel", "4000000000000000000000 bytes"]),
        ),
        (
            "grid beyond every integer",
            with("voxel = 1.0", "voxel = 1e-300").replace("subdomain = 5.0", "subdomain = 1e-300"),
            v(&["domain.voxel", "bytes"]),
        ),
        (
            "grid just over the limit",
            with("max = [20.0, 20.0, 10.0]", "max = [2000.0, 2000.0, 1000.0]"),
            v(&["domain.voxel", "16000000000 bytes"]),
        ),
    ]
}

fn check_args(p: &Path) -> Vec<String> {
    vec!["check".into(), p.display().to_string()]
}

fn run_args(p: &Path, out: &Path) -> Vec<String> {
    vec![
        "run".into(),
        p.display().to_string(),
        "--t-max".into(),
        "1".into(),
        "--backend".into(),
        "cpu".into(),
        "--quiet".into(),
        "--out".into(),
        out.display().to_string(),
    ]
}

#[test]
fn the_base_scene_is_valid() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("base.toml");
    std::fs::write(&p, BASE).unwrap();
    let o = covsim(&check_args(&p));
    assert!(o.status.success(), "{}", stderr(&o));
    let o = covsim(&run_args(&p, &tmp.path().join("out")));
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn malformed_scenes_are_refused_with_one_line_naming_file_and_key() {
    let tmp = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (i, (name, text, needles)) in cases().into_iter().enumerate() {
        let p = tmp.path().join(format!("case{i}.toml"));
        std::fs::write(&p, &text).unwrap();
        let file = p.display().to_string();
        let mut all = vec![file.as_str()];
        all.extend(needles.iter().copied());
        for args in [
            check_args(&p),
            run_args(&p, &tmp.path().join(format!("out{i}"))),
        ] {
            let o = covsim(&args);
            let r = std::panic::catch_unwind(|| assert_refused(&o, &all, name));
            if r.is_err() {
                failures.push(format!("{name} ({}): {}", args[0], stderr(&o).trim()));
            }
        }
    }
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn unreadable_scene_files_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("missing.toml");
    let binary = tmp.path().join("binary.toml");
    std::fs::write(&binary, [0xff, 0xfe, 0x00, 0x80, b'\n']).unwrap();
    let dir = tmp.path().join("a-dir.toml");
    std::fs::create_dir(&dir).unwrap();
    for p in [&missing, &binary, &dir] {
        for args in [check_args(p), run_args(p, &tmp.path().join("out"))] {
            let o = covsim(&args);
            assert_refused(&o, &[&p.display().to_string()], &format!("{args:?}"));
        }
    }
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

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[test]
fn bad_initial_fields_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let n = 20 * 20 * 10;
    let good = vec![0.1f32; n];
    let mut nan = good.clone();
    nan[17] = f32::NAN;
    let mut neg = good.clone();
    neg[3] = -1.0;
    let shape = "{'descr': '<f4', 'fortran_order': False, 'shape': (10, 20, 20), }";
    write_npy(&d.join("nan.npy"), shape, &f32_bytes(&nan));
    write_npy(&d.join("neg.npy"), shape, &f32_bytes(&neg));
    write_npy(
        &d.join("shape.npy"),
        "{'descr': '<f4', 'fortran_order': False, 'shape': (20, 20, 10), }",
        &f32_bytes(&good),
    );
    write_npy(
        &d.join("fortran.npy"),
        "{'descr': '<f4', 'fortran_order': True, 'shape': (10, 20, 20), }",
        &f32_bytes(&good),
    );
    write_npy(
        &d.join("f64.npy"),
        "{'descr': '<f8', 'fortran_order': False, 'shape': (10, 20, 20), }",
        &vec![0u8; n * 8],
    );
    write_npy(
        &d.join("lying.npy"),
        "{'descr': '<f4', 'fortran_order': False, 'shape': (100000000000, 100000000000, 10), }",
        &f32_bytes(&good),
    );
    write_npy(&d.join("short.npy"), shape, &f32_bytes(&good[..n / 2]));
    std::fs::write(d.join("text.npy"), "not an array\n").unwrap();
    std::fs::create_dir(d.join("dir.npy")).unwrap();
    let cases: Vec<(&str, &str)> = vec![
        ("missing.npy", "missing.npy"),
        ("nan.npy", "flat index 17"),
        ("neg.npy", "flat index 3"),
        ("shape.npy", "shape"),
        ("fortran.npy", "Fortran"),
        ("f64.npy", "float32"),
        ("lying.npy", "shape"),
        ("short.npy", "short.npy"),
        ("text.npy", "not a .npy"),
        ("dir.npy", "regular file"),
        ("/dev/zero", "regular file"),
    ];
    for (file, needle) in cases {
        let text = BASE.replace(
            "target = 0.5",
            &format!("target = 0.5\ninitial = \"{file}\""),
        );
        let p = d.join(format!("scene-{}.toml", file.replace('/', "_")));
        std::fs::write(&p, text).unwrap();
        let ps = p.display().to_string();
        for args in [check_args(&p), run_args(&p, &d.join("out"))] {
            let o = covsim(&args);
            assert_refused(&o, &[&ps, "coverage.initial", needle], file);
        }
    }
    // The good one is accepted.
    write_npy(&d.join("good.npy"), shape, &f32_bytes(&good));
    let p = d.join("scene-good.toml");
    std::fs::write(
        &p,
        BASE.replace("target = 0.5", "target = 0.5\ninitial = \"good.npy\""),
    )
    .unwrap();
    let o = covsim(&run_args(&p, &d.join("out-good")));
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn bad_command_lines_are_refused_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let p: PathBuf = tmp.path().join("base.toml");
    std::fs::write(&p, BASE).unwrap();
    let ps = p.display().to_string();
    let out = tmp.path().join("out").display().to_string();
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (vec!["run", &ps, "--t-max", "-1"], vec!["--t-max", "-1"]),
        (vec!["run", &ps, "--t-max=-1"], vec!["--t-max"]),
        (vec!["run", &ps, "--t-max", "0"], vec!["--t-max"]),
        (vec!["run", &ps, "--t-max", "inf"], vec!["--t-max"]),
        (vec!["run", &ps, "--t-max", "abc"], vec!["--t-max"]),
        (
            vec!["run", &ps, "--record-every", "nan"],
            vec!["--record-every", "NaN"],
        ),
        (
            vec!["run", &ps, "--record-every", "-2"],
            vec!["--record-every"],
        ),
        (
            vec!["run", &ps, "--checkpoint-every", "0"],
            vec!["--checkpoint-every"],
        ),
        (
            vec!["run", &ps, "--backend", "quantum"],
            vec!["--backend", "quantum"],
        ),
        (vec!["run", &ps, "--frobnicate"], vec!["--frobnicate"]),
        (vec!["run"], vec!["required"]),
        (
            vec!["run", "/nonexistent/scene.toml"],
            vec!["/nonexistent/scene.toml"],
        ),
        (
            vec!["check", "/nonexistent/scene.toml"],
            vec!["/nonexistent/scene.toml"],
        ),
        (
            vec!["run", "--resume", &out, "--out", &out],
            vec!["--resume", "--out"],
        ),
        (vec!["frobnicate"], vec!["frobnicate"]),
    ];
    for (args, needles) in cases {
        let mut a = args.clone();
        if a[0] == "run" && !a.contains(&"--out") && !a.contains(&"--resume") && a.len() > 1 {
            a.extend(["--out", &out, "--quiet"]);
        }
        let o = covsim(&a);
        assert_refused(&o, &needles, &format!("{args:?}"));
    }
    // --help and --version still print normally and succeed.
    for a in [["--help"], ["--version"]] {
        let o = covsim(&a);
        assert!(o.status.success(), "{a:?}: {}", stderr(&o));
        assert!(!o.stdout.is_empty());
    }
}

/// Replacement tokens for numbers and values in the property test.
fn token() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|x| format!("{x:?}")),
        any::<i64>().prop_map(|x| x.to_string()),
        (-1e3f64..1e3).prop_map(|x| format!("{x:?}")),
        Just("nan".to_string()),
        Just("-inf".to_string()),
        Just("inf".to_string()),
        Just("1e308".to_string()),
        Just("-0.0".to_string()),
        Just("0".to_string()),
        Just("\"text\"".to_string()),
        Just("[]".to_string()),
        Just("[1.0]".to_string()),
        Just("[1, 2, 3, 4, 5, 6]".to_string()),
        Just("true".to_string()),
        Just("{ a = 1 }".to_string()),
        Just("1979-05-27".to_string()),
        Just("\"é😀\"".to_string()),
        "[a-z_]{1,8}".prop_map(|s| s),
    ]
}

#[derive(Clone, Debug)]
enum Mutation {
    DeleteLine(usize),
    DuplicateLine(usize),
    ReplaceValue(usize, String),
    ReplaceNumber(usize, usize, String),
    InsertKey(usize, String, String),
    Truncate(usize),
    InsertChar(usize, char),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::DeleteLine),
        any::<usize>().prop_map(Mutation::DuplicateLine),
        (any::<usize>(), token()).prop_map(|(i, t)| Mutation::ReplaceValue(i, t)),
        (any::<usize>(), any::<usize>(), token())
            .prop_map(|(i, k, t)| Mutation::ReplaceNumber(i, k, t)),
        (any::<usize>(), "[a-z_]{1,10}", token())
            .prop_map(|(i, k, t)| Mutation::InsertKey(i, k, t)),
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), any::<char>()).prop_map(|(i, c)| Mutation::InsertChar(i, c)),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let n = lines.len().max(1);
    match m {
        Mutation::DeleteLine(i) => {
            if !lines.is_empty() {
                lines.remove(i % n);
            }
        }
        Mutation::DuplicateLine(i) => {
            if !lines.is_empty() {
                let l = lines[i % n].clone();
                lines.insert(i % n, l);
            }
        }
        Mutation::ReplaceValue(i, t) => {
            if let Some(l) = lines.get_mut(i % n) {
                if let Some(eq) = l.find('=') {
                    *l = format!("{}= {t}", &l[..eq]);
                }
            }
        }
        Mutation::ReplaceNumber(i, k, t) => {
            if let Some(l) = lines.get_mut(i % n) {
                // The k-th run of digits, dots, signs and exponents.
                let b = l.as_bytes();
                let mut runs = Vec::new();
                let mut s = None;
                for (j, &c) in b.iter().enumerate() {
                    let num = c.is_ascii_digit() || c == b'.' || c == b'-' || c == b'e';
                    match (num, s) {
                        (true, None) => s = Some(j),
                        (false, Some(a)) => {
                            runs.push((a, j));
                            s = None
                        }
                        _ => {}
                    }
                }
                if let Some(a) = s {
                    runs.push((a, b.len()));
                }
                if !runs.is_empty() {
                    let (a, e) = runs[k % runs.len()];
                    *l = format!("{}{t}{}", &l[..a], &l[e..]);
                }
            }
        }
        Mutation::InsertKey(i, k, t) => lines.insert(i % (lines.len() + 1), format!("{k} = {t}")),
        Mutation::Truncate(i) => {
            let t = lines.join("\n");
            let mut cut = i % (t.len() + 1);
            while !t.is_char_boundary(cut) {
                cut -= 1;
            }
            return t[..cut].to_string();
        }
        Mutation::InsertChar(i, c) => {
            let mut t = lines.join("\n");
            let mut at = i % (t.len() + 1);
            while !t.is_char_boundary(at) {
                at -= 1;
            }
            t.insert(at, *c);
            return t;
        }
    }
    lines.join("\n") + "\n"
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Random mutations of a valid scene never panic the parser; whatever it
    /// accepts is a usable scene.
    #[test]
    fn mutated_scenes_never_panic(ms in proptest::collection::vec(mutation(), 1..5)) {
        let mut text = BASE.to_string();
        for m in &ms {
            text = apply(&text, m);
        }
        let path = Path::new("mutated.toml");
        match covsim::scene::parse_scene(&text, path) {
            Ok(sc) => {
                prop_assert!(!sc.agents.is_empty());
                prop_assert!(sc.time.dt > 0.0 && sc.time.dt.is_finite());
                prop_assert!(sc.target > 0.0 && sc.target.is_finite());
                let g = sc.domain.grid();
                prop_assert!(!g.is_empty());
                prop_assert!((g.len() as u64) * 4 <= covsim::scene::MAX_FIELD_BYTES);
                prop_assert!(sc.subdomain_side() >= 1);
                for a in &sc.agents {
                    prop_assert!(a.position.iter().all(|x| x.is_finite()));
                    prop_assert!(a.range > 0.0 && a.range.is_finite());
                }
            }
            Err(e) => {
                prop_assert!(e.is_input(), "not an input error: {e}");
                let msg = e.to_string();
                prop_assert!(msg.starts_with("mutated.toml: "), "{msg}");
                prop_assert!(!msg.contains('\n'), "multi-line: {msg}");
            }
        }
    }

    /// Arbitrary text never panics the parser either.
    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,200}") {
        let r = covsim::scene::parse_scene(&text, Path::new("any.toml"));
        if let Err(e) = r {
            prop_assert!(!e.to_string().contains('\n'));
        }
    }
}
