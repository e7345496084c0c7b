//! Motion among obstacles and what can be covered (issue 27 items 5, 6, 9):
//! an agent inside a U reaches a waypoint behind it; a small obstacle scene
//! reaches full coverage of its coverable set with no body ever overlapping
//! a solid; a run with obstacles resumes bit for bit; the clearance monitor
//! agrees with a brute-force distance over the recorded trajectory.

use crate::trust_util;

use std::path::{Path, PathBuf};

use covsim::field::{open_backend, BackendKind};
use covsim::model::automaton::Mode;
use covsim::scene::Scene;
use covsim::sim::simulation::Simulation;
use trust_util::*;

/// Write a `.npy` of booleans, shape (nz, ny, nx).
fn write_mask(p: &Path, n: [usize; 3], on: impl Fn(usize, usize, usize) -> bool) {
    let mut h = format!(
        "{{'descr': '|b1', 'fortran_order': False, 'shape': ({}, {}, {}), }}",
        n[2], n[1], n[0]
    );
    while !(10 + h.len() + 1).is_multiple_of(64) {
        h.push(' ');
    }
    h.push('\n');
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend_from_slice(&(h.len() as u16).to_le_bytes());
    b.extend_from_slice(h.as_bytes());
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                b.push(u8::from(on(i, j, k)));
            }
        }
    }
    std::fs::write(p, b).unwrap();
}

/// A 60 × 40 × 10 m box; a U of 1 m walls (x from 20 to 36, y from 8 to 32,
/// full height) open towards −x; the agent deep in its pocket, facing its
/// back wall; the region only behind the back wall, which it cannot see.
fn u_scene(dir: &Path) -> PathBuf {
    write_mask(&dir.join("behind.npy"), [60, 40, 10], |i, j, _| {
        (44..50).contains(&i) && (16..24).contains(&j)
    });
    let text = r#"seed = 5
[domain]
min = [0.0, 0.0, 0.0]
max = [60.0, 40.0, 10.0]
[coverage]
region = "behind.npy"
[time]
t_max = 200.0
[planner]
subdomain = 10.0
orientation_grid = [5, 12]
[agent_defaults]
range = 10.0
body_radius = 1.5
[[agents]]
position = [31.0, 20.0, 5.0]
[[obstacles]]
box = { min = [35.0, 8.0, 0.0], max = [36.0, 32.0, 10.0] }
[[obstacles]]
box = { min = [20.0, 8.0, 0.0], max = [36.0, 9.0, 10.0] }
[[obstacles]]
box = { min = [20.0, 31.0, 0.0], max = [36.0, 32.0, 10.0] }
"#;
    let p = dir.join("u.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn sim_of(p: &Path) -> Simulation<'static> {
    let sc = Scene::load(p).unwrap();
    let g = sc.domain.grid();
    let f = open_backend(BackendKind::Cpu, g, sc.target, sc.subdomain_side(), None).unwrap();
    Simulation::new(sc, f).unwrap()
}

#[test]
fn an_agent_in_a_u_reaches_its_waypoint_behind_it() {
    let tmp = tempfile::tempdir().unwrap();
    let mut sim = sim_of(&u_scene(tmp.path()));
    let w = sim.scene().world().unwrap().unwrap();
    let c = w.counts();
    assert!(c.coverable > 0 && c.coverable <= 6 * 8 * 10, "{c:?}");
    // Straight at the waypoint means into the back wall: the path goes out
    // of the U's mouth (x < 20) and round an arm.
    let mut left_the_pocket = false;
    let mut reached = None;
    let mut waypoint = None;
    while sim.time() < 200.0 {
        if sim.step().unwrap().is_some() {
            break;
        }
        let a = &sim.agents()[0];
        if a.mode == Mode::Global && a.waypoint.is_some() {
            waypoint = Some(a.p_star);
        }
        left_the_pocket |= a.p[0] < 20.0;
        if reached.is_none() && matches!(a.mode, Mode::Scan | Mode::Hold) {
            reached = Some(sim.time());
        }
        assert!(!(a.p[0] > 35.0 - 1.5 && a.p[0] < 36.0 + 1.5 && (8.0..32.0).contains(&a.p[1])));
    }
    let wp = waypoint.expect("a waypoint was chosen");
    assert!(wp[0] > 36.0, "the waypoint lies behind the U: {wp:?}");
    let t = reached.expect("the agent reached its waypoint");
    eprintln!(
        "U: waypoint {wp:?} reached at {t} s, min clearance {}",
        sim.state().monitors.min_obstacle_clearance
    );
    // Out of the pocket and round an arm: about 50 m at 2 m/s, and the
    // turns; far less than a wall-hugging search.
    assert!(t < 90.0, "reached at {t} s");
    assert!(left_the_pocket);
    let m = &sim.state().monitors;
    assert!(
        m.min_obstacle_clearance > 0.0,
        "{}",
        m.min_obstacle_clearance
    );
    assert_eq!(m.obstacle_collisions, 0);
    // It covers what it came for.
    assert!(sim.error_norm() < 1e-10, "E/E0 = {}", sim.error_norm());
}

/// A 40 × 40 × 20 m box with a building, a ball and a tower, two agents.
fn small_scene(dir: &Path) -> PathBuf {
    let text = r#"seed = 2
[domain]
min = [0.0, 0.0, 0.0]
max = [40.0, 40.0, 20.0]
[time]
t_max = 3000.0
[planner]
subdomain = 10.0
orientation_grid = [7, 16]
[agent_defaults]
range = 10.0
body_radius = 1.0
gains = [0.15, 0.15, 0.15, 0.05, 0.05]
[[agents]]
position = [5.0, 5.0, 5.0]
[[agents]]
position = [35.0, 35.0, 5.0]
attitude_deg = [0.0, 0.0, 180.0]
[[obstacles]]
box = { min = [15.0, 15.0, 0.0], max = [25.0, 25.0, 12.0] }
[[obstacles]]
sphere = { centre = [35.0, 8.0, 15.0], radius = 5.0 }
[[obstacles]]
cylinder = { base = [8.0, 30.0, 0.0], radius = 3.0, height = 15.0 }
"#;
    let p = dir.join("small.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// The distance from `p` to the nearest solid cube, by brute force.
fn brute_clearance(sc: &Scene, p: [f64; 3]) -> f64 {
    let w = sc.world().unwrap().unwrap();
    let g = sc.domain.grid();
    let mut best = f64::INFINITY;
    for idx in w.clutter().solid().ones() {
        let v = [
            idx % g.n[0],
            (idx / g.n[0]) % g.n[1],
            idx / (g.n[0] * g.n[1]),
        ];
        let c = g.centre(v[0], v[1], v[2]);
        let d2: f64 = (0..3)
            .map(|a| ((p[a] - c[a]).abs() - g.h / 2.0).max(0.0).powi(2))
            .sum();
        best = best.min(d2.sqrt());
    }
    best
}

#[test]
fn a_small_obstacle_scene_reaches_full_coverage_of_its_coverable_set() {
    let tmp = tempfile::tempdir().unwrap();
    let p = small_scene(tmp.path());
    let out = tmp.path().join("run");
    run_ok(&p, &out, &["--record-every", "0.1"]);
    let s = summary(&out);
    assert_eq!(s["stop_reason"], "full_coverage", "{s}");
    assert!(s["t_full"].is_number());
    assert_eq!(s["obstacle_collisions"], 0);
    assert_eq!(s["collisions"], 0);
    let clear = s["min_obstacle_clearance"].as_f64().unwrap();
    assert!(clear > 0.0, "{clear}");
    let (cov, unc) = (
        s["coverable_voxels"].as_u64().unwrap(),
        s["uncoverable_voxels"].as_u64().unwrap(),
    );
    assert!(cov > 25_000 && unc > 0 && unc < 2_000, "{cov} {unc}");
    // The monitor is the exact minimum over the recorded poses (it sees
    // every step; the record every 0.1 s is every step here).
    let sc = Scene::load(&p).unwrap();
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let mut min = f64::INFINITY;
    for line in text.lines().skip(1) {
        let f: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().unwrap_or(f64::NAN))
            .collect();
        min = min.min(brute_clearance(&sc, [f[3], f[4], f[5]]) - 1.0);
    }
    assert!(
        (min - clear).abs() < 1e-9,
        "brute force {min} vs monitor {clear}"
    );
}

#[test]
fn a_run_with_obstacles_resumes_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let p = small_scene(tmp.path());
    let one = tmp.path().join("one");
    let two = tmp.path().join("two");
    run_ok(&p, &one, &["--t-max", "160", "--record-every", "0.5"]);
    run_ok(&p, &two, &["--t-max", "70", "--record-every", "0.5"]);
    // The copied scene names its files absolutely (none here) and resumes
    // from its own directory.
    resume_ok(&two, &["--t-max", "160"]);
    assert_same_outputs(&one, &two);
    // A checkpoint of the scene without its obstacles is refused.
    let other = tmp.path().join("other.toml");
    let text = std::fs::read_to_string(&p).unwrap();
    let cut = text.split("[[obstacles]]").next().unwrap().to_string();
    std::fs::write(&other, cut).unwrap();
    let o = covsim(&[
        "run",
        "--resume",
        &two.display().to_string(),
        &other.display().to_string(),
        "--backend",
        "cpu",
        "--quiet",
    ]);
    assert_refused(&o, &["another scene"], "resume without obstacles");
}

#[test]
fn sweeps_can_vary_obstacle_keys_and_files() {
    let tmp = tempfile::tempdir().unwrap();
    let p = small_scene(tmp.path());
    let sc = Scene::load(&p).unwrap();
    let base = sc.world().unwrap().unwrap().counts();
    // A taller building: more solid, and the fingerprint follows.
    let v = toml::Value::Array(vec![25.0.into(), 25.0.into(), 18.0.into()]);
    let taller = sc.with_overrides(&[("obstacles.1.box.max", v)]).unwrap();
    let c = taller.world().unwrap().unwrap().counts();
    assert_eq!(c.solid, base.solid + 10 * 10 * 6);
    use covsim::sim::checkpoint::scene_fingerprint;
    assert_ne!(scene_fingerprint(&taller), scene_fingerprint(&sc));
    // A file: the occupancy's contents, not its path, are the scene.
    write_mask(&tmp.path().join("a.npy"), [40, 40, 20], |i, j, k| {
        i < 2 && j < 2 && k < 2
    });
    std::fs::copy(tmp.path().join("a.npy"), tmp.path().join("b.npy")).unwrap();
    let with = |f: &str| {
        let text =
            std::fs::read_to_string(&p).unwrap() + &format!("[[obstacles]]\noccupancy = \"{f}\"\n");
        let q = tmp.path().join(format!("{f}.toml"));
        std::fs::write(&q, text).unwrap();
        Scene::load(&q).unwrap()
    };
    let (a, b) = (with("a.npy"), with("b.npy"));
    assert_eq!(scene_fingerprint(&a), scene_fingerprint(&b));
    assert_eq!(a.world().unwrap().unwrap().counts().solid, base.solid + 8);
    let ov = toml::Value::String(tmp.path().join("b.npy").display().to_string());
    let moved = a.with_overrides(&[("obstacles.4.occupancy", ov)]).unwrap();
    assert_eq!(scene_fingerprint(&moved), scene_fingerprint(&a));
    // A sweep over the building's height runs both members.
    let sweep = tmp.path().join("sweep.toml");
    std::fs::write(
        &sweep,
        "base = \"small.toml\"\n[time]\nt_max = 20.0\n[[vary]]\nkey = \"obstacles.1.box.max\"\nvalues = [[25.0, 25.0, 12.0], [25.0, 25.0, 18.0]]\n",
    )
    .unwrap();
    let out = tmp.path().join("sw");
    let o = covsim(&[
        "sweep",
        &sweep.display().to_string(),
        "--out",
        &out.display().to_string(),
        "--jobs",
        "1",
        "--backend",
        "cpu",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("members.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(csv.lines().next().unwrap().contains("obstacle_collisions"));
}

/// Per agent, the steps of `trajectory.csv` (every step recorded):
/// `(mode, [u, v, w])`.
fn commands(text: &str) -> Vec<Vec<(String, [f64; 3])>> {
    let mut out: Vec<Vec<(String, [f64; 3])>> = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let a: usize = f[1].parse().unwrap();
        if out.len() < a {
            out.resize(a, Vec::new());
        }
        let c = [9, 10, 11].map(|k| f[k].parse::<f64>().unwrap());
        out[a - 1].push((f[2].to_string(), c));
    }
    out
}

/// The share of local-mode steps (local before and after) where a
/// commanded velocity component above `thr` m/s in magnitude flips sign
/// (above `thr` on both sides), and how many such steps there are.
pub fn chatter(text: &str, thr: f64) -> (f64, usize) {
    let (mut flips, mut steps) = (0usize, 0usize);
    for track in commands(text) {
        for w in track.windows(2) {
            let ((m0, c0), (m1, c1)) = (&w[0], &w[1]);
            if m0 != "local" || m1 != "local" {
                continue;
            }
            steps += 1;
            flips += (0..3).any(|k| c0[k] * c1[k] < 0.0 && c0[k].abs() > thr && c1[k].abs() > thr)
                as usize;
        }
    }
    (flips as f64 / steps.max(1) as f64, steps)
}

#[test]
fn local_mode_among_obstacles_neither_chatters_nor_presses_on_the_solids() {
    // docs/model.md §13 (barrier in local mode), docs/convergence.md (no
    // chatter): the small scene's first 300 s, every step recorded.
    let tmp = tempfile::tempdir().unwrap();
    let p = small_scene(tmp.path());
    let out = tmp.path().join("run");
    run_ok(&p, &out, &["--record-every", "0.1", "--t-max", "300"]);
    let text = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let (share, steps) = chatter(&text, 0.2);
    eprintln!("local-mode steps {steps}, flips {:.2} %", 100.0 * share);
    assert!(steps > 500, "{steps}");
    assert!(share <= 0.05, "{:.2} % of local steps flip", 100.0 * share);
    // The local barrier keeps agents off the contact filter's limit
    // (0.1 m): they slow down before, towards h√3/2 + 0.1 m.
    let s = summary(&out);
    let clear = s["min_obstacle_clearance"].as_f64().unwrap();
    eprintln!("min clearance {clear:.3} m");
    assert!(clear > 0.3, "{clear}");
}
