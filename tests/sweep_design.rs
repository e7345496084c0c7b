//! The designs of `covsim sweep` (issue 29): `combine = "oat"` (one factor
//! at a time around the base scene: member count, levels, centres, grouped
//! keys), `combine = "lhs"` (one setting per stratum of every factor, lists
//! balanced, seeds) and `[fit]` (stages, the best setting, the refinement's
//! boxes), on the quick scene.

use crate::trust_util;

use std::path::Path;

use covsim::sweep::{design::Axis, Combine, Sweep};
use trust_util::*;

fn load(dir: &Path, body: &str) -> Result<Sweep, covsim::Error> {
    Sweep::load(&sweep_file(dir, body))
}

const OAT: &str = r#"
replicates = 3
combine = "oat"
[perturb]
position_sigma = 1.0
seed = 5
common = true
[[vary]]
key = "planner.u_max"
values = [1.0, 2.0, 3.0]
[[vary]]
key = "planner.hold_time"
values = [5.0]
[[vary]]
factor = "start"
key = "agents.1.position"
values = [[12.0, 20.0, 10.0], [5.0, 5.0, 5.0], [30.0, 30.0, 10.0]]
labels = ["as written", "low", "high"]
[[vary]]
factor = "start"
key = "agents.2.position"
values = [[28.0, 20.0, 10.0], [15.0, 5.0, 5.0], [35.0, 10.0, 10.0]]
"#;

#[test]
fn one_at_a_time_moves_each_factor_alone_around_the_base() {
    let tmp = tempfile::tempdir().unwrap();
    let sw = load(tmp.path(), OAT).unwrap();
    assert_eq!(sw.combine, Combine::Oat);
    // u_max 2 and the written start are the base's: 1 + 2 + 1 + 2 configurations.
    assert_eq!(sw.configs.len(), 6);
    assert_eq!(sw.len(), 18);
    let base = &sw.base_scene;
    assert!(
        sw.configs[0].scene == *base,
        "configuration 0 is the base scene"
    );
    type Levels<'a> = Vec<(&'a str, usize, bool)>;
    let f: Vec<(&str, Levels)> = sw
        .factors
        .iter()
        .map(|f| {
            (
                f.name.as_str(),
                f.levels
                    .iter()
                    .map(|l| (l.label.as_str(), l.config, l.center))
                    .collect(),
            )
        })
        .collect();
    assert_eq!(
        f,
        vec![
            (
                "planner.u_max",
                vec![("1.0", 1, false), ("2.0", 0, true), ("3.0", 2, false)]
            ),
            // No listed value is the base's 1 s: the centre is labelled base.
            (
                "planner.hold_time",
                vec![("base", 0, true), ("5.0", 3, false)]
            ),
            (
                "start",
                vec![
                    ("as written", 0, true),
                    ("low", 4, false),
                    ("high", 5, false)
                ]
            ),
        ]
    );
    assert_eq!(sw.factors[2].keys, vec![2, 3]);
    // Each configuration differs from the base in its factor's keys alone.
    let u: Vec<f64> = sw.configs.iter().map(|c| c.scene.planner.u_max).collect();
    assert_eq!(u, [2.0, 1.0, 3.0, 2.0, 2.0, 2.0]);
    let h: Vec<f64> = sw
        .configs
        .iter()
        .map(|c| c.scene.planner.hold_time)
        .collect();
    assert_eq!(h, [1.0, 1.0, 1.0, 5.0, 1.0, 1.0]);
    let p1: Vec<[f64; 3]> = sw
        .configs
        .iter()
        .map(|c| c.scene.agents[0].position)
        .collect();
    let p2: Vec<[f64; 3]> = sw
        .configs
        .iter()
        .map(|c| c.scene.agents[1].position)
        .collect();
    assert_eq!(p1[4], [5.0, 5.0, 5.0]);
    assert_eq!(p2[4], [15.0, 5.0, 5.0]);
    assert_eq!(p1[5], [30.0, 30.0, 10.0]);
    assert_eq!(p2[5], [35.0, 10.0, 10.0]);
    for c in [0, 1, 2, 3] {
        assert_eq!(p1[c], base.agents[0].position);
        assert_eq!(p2[c], base.agents[1].position);
    }
    // Labels (members.csv): the base's value where the file names it.
    assert_eq!(
        sw.configs[0].labels()[..2],
        ["2.0".to_string(), "base".to_string()]
    );
    assert_eq!(
        sw.configs[3].labels()[..2],
        ["2.0".to_string(), "5.0".to_string()]
    );
    assert_eq!(sw.names[0], "base");
    assert_eq!(sw.names[4], "start = low");
    // The plan keeps the factors (the calibration report reads them).
    assert_eq!(sw.plan().factors, sw.factors);
    // Common random numbers: replicate 2 starts alike in every configuration
    // whose start is the base's.
    let m = sw.members();
    let a = sw.task(&m[2], tmp.path()).unwrap().scene.agents[1].position;
    let b = sw.task(&m[3 + 2], tmp.path()).unwrap().scene.agents[1].position;
    assert_eq!(a, b);
    assert_ne!(a, base.agents[1].position);
}

#[test]
fn one_at_a_time_refuses_what_it_cannot_mean() {
    let tmp = tempfile::tempdir().unwrap();
    let bad = |body: &str, want: &str| {
        let e = load(tmp.path(), body).unwrap_err().to_string();
        assert!(e.contains(want), "{want}: {e}");
    };
    let head = "combine = \"oat\"\n";
    bad(
        &format!("{head}[[vary]]\nkey = \"planner.u_max\"\nvalues = [2.0, 2.0]\n"),
        "vary[0].values[1]: gives the base scene, as values[0] does",
    );
    bad(
        &format!("{head}[[vary]]\nfactor = \"f\"\nkey = \"planner.u_max\"\nvalues = [1.0, 3.0]\n[[vary]]\nfactor = \"f\"\nkey = \"planner.hold_time\"\nvalues = [2.0]\n"),
        "vary[1].values: has 1 values",
    );
    bad(
        &format!("{head}[[vary]]\nkey = \"planner.u_max\"\nrange = [1.0, 3.0]\n"),
        "vary[0].range: is not a key of combine = \"oat\"",
    );
    bad(
        &format!(
            "{head}[[vary]]\nkey = \"planner.u_max\"\nvalues = [1.0, 3.0]\nlabels = [\"a\"]\n"
        ),
        "vary[0].labels: has 1 labels for 2 values",
    );
    bad(
        &format!("{head}[[vary]]\nkey = \"planner.u_max\"\nvalues = [1.0, -3.0]\n"),
        "vary[0].values[1]",
    );
    bad(
        "[[vary]]\nkey = \"planner.u_max\"\nvalues = [1.0]\nfactor = \"x\"\n",
        "vary[0].factor: is not a key of combine = \"grid\"",
    );
}

fn lhs(samples: usize, seed: u64) -> String {
    format!(
        r#"
combine = "lhs"
[lhs]
samples = {samples}
seed = {seed}
[[vary]]
key = "planner.u_max"
range = [1.0, 3.0]
[[vary]]
key = "planner.hold_time"
range = [0.1, 10.0]
log = true
[[vary]]
key = "planner.stall_rule"
values = ["on", "off", "strict"]
"#
    )
}

#[test]
fn a_latin_hypercube_puts_one_setting_in_every_stratum_of_every_factor() {
    let tmp = tempfile::tempdir().unwrap();
    let sw = load(tmp.path(), &lhs(12, 3)).unwrap();
    assert_eq!(sw.configs.len(), 12);
    let strata = |x: Vec<f64>| {
        let mut s: Vec<usize> = x.iter().map(|&u| (u * 12.0).floor() as usize).collect();
        s.sort_unstable();
        s
    };
    let all: Vec<usize> = (0..12).collect();
    let u: Vec<f64> = sw
        .configs
        .iter()
        .map(|c| (c.scene.planner.u_max - 1.0) / 2.0)
        .collect();
    assert_eq!(strata(u), all, "u_max");
    let h: Vec<f64> = sw
        .configs
        .iter()
        .map(|c| (c.scene.planner.hold_time / 0.1).ln() / 100f64.ln())
        .collect();
    assert_eq!(strata(h), all, "hold_time, on a log scale");
    let mut rules: Vec<&str> = sw
        .configs
        .iter()
        .map(|c| c.scene.planner.stall_rule.as_str())
        .collect();
    rules.sort_unstable();
    assert_eq!(
        rules,
        [["off"; 4], ["on"; 4], ["strict"; 4]].concat(),
        "a list, balanced"
    );
    // The axes invert the values.
    if let Axis::Range { .. } = &sw.axes[0] {
        let x = sw.axes[0].unit(sw.configs[0].scene.planner.u_max).unwrap();
        assert_eq!(
            sw.axes[0].at(x).as_float().unwrap(),
            sw.configs[0].scene.planner.u_max
        );
    } else {
        panic!("u_max is a range");
    }
    // Seeds: the same seed the same design, another seed another.
    let again = load(tmp.path(), &lhs(12, 3)).unwrap();
    let other = load(tmp.path(), &lhs(12, 4)).unwrap();
    let us = |s: &Sweep| {
        s.configs
            .iter()
            .map(|c| c.scene.planner.u_max)
            .collect::<Vec<_>>()
    };
    assert_eq!(us(&sw), us(&again));
    assert_ne!(us(&sw), us(&other));
    // Errors.
    let bad = |body: &str, want: &str| {
        let e = load(tmp.path(), body).unwrap_err().to_string();
        assert!(e.contains(want), "{want}: {e}");
    };
    bad(
        "combine = \"lhs\"\n[[vary]]\nkey = \"planner.u_max\"\nrange = [1.0, 3.0]\n",
        "lhs.samples: is required",
    );
    bad("combine = \"lhs\"\n[lhs]\nsamples = 4\n[[vary]]\nkey = \"planner.u_max\"\nrange = [3.0, 1.0]\n", "vary[0].range: expected [lo, hi]");
    bad("combine = \"lhs\"\n[lhs]\nsamples = 4\n[[vary]]\nkey = \"planner.u_max\"\nrange = [0.0, 1.0]\nlog = true\n", "lo > 0");
    bad(
        "combine = \"lhs\"\n[lhs]\nsamples = 4\n[[vary]]\nkey = \"planner.u_max\"\n",
        "give a range = [lo, hi] or a list of values",
    );
    bad("[lhs]\nsamples = 4\n", "lhs: is only for combine = \"lhs\"");
    bad(
        "combine = \"oat\"\n[fit]\nt_90 = 1.0\n",
        "fit: is only for combine = \"lhs\"",
    );
    bad(
        &format!("{}[fit]\nshrink = 2.0\nt_90 = 5.0\n", lhs(4, 1)),
        "fit.shrink",
    );
    bad(&format!("{}[fit]\nkeep = 2\n", lhs(4, 1)), "no target");
}

#[test]
fn a_fit_runs_its_stages_and_reports_the_best_setting() {
    let tmp = tempfile::tempdir().unwrap();
    let body = r#"
replicates = 1
combine = "lhs"
[lhs]
samples = 3
seed = 2
[time]
t_max = 400.0
stop_error = 0.1
[[vary]]
key = "planner.u_max"
range = [1.0, 4.0]
[[vary]]
key = "planner.waypoint"
values = ["recompute", "keep"]
[fit]
t_90 = 60.0
keep = 1
refine_samples = 2
shrink = 0.1
best_replicates = 2
"#;
    let sw = sweep_file(
        tmp.path(),
        &format!("{body}[perturb]\nposition_sigma = 0.5\nseed = 1\n"),
    );
    let out = tmp.path().join("fit");
    let o = covsim(&[
        "sweep",
        sw.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--jobs",
        "2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for d in ["lhs", "refine", "best"] {
        assert!(out.join(d).join("plan.json").is_file(), "{d}");
        assert!(out.join(d).join("members.csv").is_file(), "{d}");
    }
    let rep: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("fit.json")).unwrap()).unwrap();
    let settings = rep["settings"].as_array().unwrap();
    assert_eq!(settings.len(), 3 + 2);
    let d: Vec<f64> = settings
        .iter()
        .map(|s| s["score"]["distance"].as_f64().unwrap())
        .collect();
    assert!(d.windows(2).all(|w| w[0] <= w[1]), "best first: {d:?}");
    // The distance is |t_90 − 60| / 60 with one target.
    for s in settings {
        let r = &s["score"]["residuals"][0];
        let want = ((r["ours"].as_f64().unwrap() - 60.0) / 60.0).abs();
        assert!((s["score"]["distance"].as_f64().unwrap() - want).abs() < 1e-12);
    }
    // The refinement stays within 0.1 of the range around the best LHS
    // setting, and keeps its list value.
    let lhs_best = settings.iter().find(|s| s["stage"] == "lhs").unwrap();
    let u = |s: &serde_json::Value| s["values"][0].as_str().unwrap().parse::<f64>().unwrap();
    for s in settings.iter().filter(|s| s["stage"] == "refine") {
        assert!(
            (u(s) - u(lhs_best)).abs() <= 0.3 + 1e-9,
            "{} vs {}",
            u(s),
            u(lhs_best)
        );
        assert_eq!(s["values"][1], lhs_best["values"][1]);
    }
    // The best setting ran with best_replicates, at the top setting's values.
    let best = &rep["best"];
    assert_eq!(best["members"], 2);
    assert_eq!(best["values"], settings[0]["values"]);
    assert!(std::fs::read_to_string(out.join("best.toml"))
        .unwrap()
        .contains("replicates = 2"));
    // A rerun runs nothing again.
    let o = covsim(&[
        "sweep",
        sw.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        !stderr(&o).contains(" 1 ran") && stderr(&o).contains("0 ran"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn collect_of_a_fit_run_by_shards_collects_its_stages() {
    // scripts/slurm-sweep.sh's collect job runs `covsim collect DIR` on the
    // fit's top folder once every shard has ended; each shard stops at a
    // stage the others have not finished.
    let tmp = tempfile::tempdir().unwrap();
    let body = r#"
replicates = 1
combine = "lhs"
[lhs]
samples = 3
seed = 2
[time]
t_max = 200.0
stop_error = 0.1
[[vary]]
key = "planner.u_max"
range = [1.0, 4.0]
[fit]
t_90 = 60.0
keep = 1
refine_samples = 2
best_replicates = 1
[perturb]
position_sigma = 0.5
seed = 1
"#;
    let sw = sweep_file(tmp.path(), body);
    let out = tmp.path().join("fit");
    for shard in ["0/2", "1/2"] {
        let o = covsim(&[
            "sweep",
            sw.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
            "--no-collect",
            "--shard",
            shard,
        ]);
        assert!(o.status.success(), "{shard}: {}", stderr(&o));
    }
    let o = covsim(&["collect", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("## stage lhs"), "{text}");
    assert!(out.join("lhs").join("members.csv").is_file());
    assert!(
        stderr(&o).contains("run the same sweep again"),
        "{}",
        stderr(&o)
    );
}
