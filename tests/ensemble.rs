//! Ensembles seen whole (issue 12, items 5 and 7) through the binary:
//! `names` and common random numbers in the sweep file, paired differences
//! in `sweep.json`, `covsim plot` of a sweep directory, and `covsim report
//! --sweep`, whose numbers must equal those recomputed here from
//! `members.csv`.

use crate::trust_util;

use std::path::{Path, PathBuf};

use trust_util::*;

/// Three configurations named as the paper's trials, paired.
const TRIALS: &str = r#"
replicates = 4
combine = "zip"
names = ["control", "trial 1", "trial 2"]
[perturb]
position_sigma = 1.0
yaw_sigma_deg = 10.0
seed = 5
common = true
[time]
t_max = 400.0
stop_error = 1e-3
[[vary]]
key = "agents.1.gamma"
values = [[0, 0, 0, 0, 0], [1e-3, 1e-3, 1e-3, 1e-3, 1e-3], [0, 0, 0, 0, 0]]
[[vary]]
key = "agents.1.lambda0"
values = [0.5, 0.5, 1.0]
"#;

fn run_sweep(dir: &Path, body: &str) -> PathBuf {
    let sw = sweep_file(dir, body);
    let out = dir.join("out");
    let o = covsim(&[
        "sweep",
        sw.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "sweep: {}", stderr(&o));
    out
}

/// `members.csv` as (config, replicate, t_90, effort_1) rows.
fn members(dir: &Path) -> Vec<(usize, usize, Option<f64>, f64)> {
    let text = std::fs::read_to_string(dir.join("members.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (t90, e1) = (col("t_90"), col("effort_1"));
    lines
        .map(|l| {
            // The varied values are quoted lists: split outside quotes.
            let mut cells = Vec::new();
            let (mut cur, mut q) = (String::new(), false);
            for ch in l.chars() {
                match ch {
                    '"' => q = !q,
                    ',' if !q => cells.push(std::mem::take(&mut cur)),
                    c => cur.push(c),
                }
            }
            cells.push(cur);
            (
                cells[0].parse().unwrap(),
                cells[1].parse().unwrap(),
                cells[t90].parse().ok(),
                cells[e1].parse().unwrap(),
            )
        })
        .collect()
}

fn scene_positions(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| l.starts_with("position") || l.starts_with("attitude_deg"))
        .map(String::from)
        .collect()
}

#[test]
fn paired_sweeps_plot_and_report_with_the_numbers_of_their_members() {
    let tmp = tempfile::tempdir().unwrap();
    let out = run_sweep(tmp.path(), TRIALS);
    let runs = out.join("runs");

    // Common random numbers: replicate r starts alike in every
    // configuration, and replicates differ from each other.
    for r in 1..4 {
        let a = scene_positions(&runs.join(format!("0-{r}/scene.toml")));
        assert_eq!(a, scene_positions(&runs.join(format!("1-{r}/scene.toml"))));
        assert_eq!(a, scene_positions(&runs.join(format!("2-{r}/scene.toml"))));
        assert_ne!(a, scene_positions(&runs.join("0-0/scene.toml")));
    }
    assert_ne!(
        scene_positions(&runs.join("0-1/scene.toml")),
        scene_positions(&runs.join("0-2/scene.toml"))
    );

    // sweep.json: names, and paired differences equal to the mean of the
    // per-replicate differences of members.csv.
    let rows = members(&out);
    assert_eq!(rows.len(), 12);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(json["configs"][1]["name"], "trial 1");
    for d in json["t_90_differences"].as_array().unwrap() {
        let (a, b) = (
            d["a"].as_u64().unwrap() as usize,
            d["b"].as_u64().unwrap() as usize,
        );
        assert_eq!(d["paired"], true);
        let diffs: Vec<f64> = (0..4)
            .filter_map(|r| {
                let get = |c| rows.iter().find(|x| x.0 == c && x.1 == r).and_then(|x| x.2);
                Some(get(b)? - get(a)?)
            })
            .collect();
        assert_eq!(d["n"].as_u64().unwrap() as usize, diffs.len());
        let m = diffs.iter().sum::<f64>() / diffs.len() as f64;
        let got = d["mean_b_minus_a"].as_f64().unwrap();
        assert!((got - m).abs() < 1e-9 * m.abs().max(1.0), "{got} vs {m}");
        let [lo, hi] = [
            d["ci95"][0].as_f64().unwrap(),
            d["ci95"][1].as_f64().unwrap(),
        ];
        let (mn, mx) = diffs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                (l.min(x), h.max(x))
            });
        // A bootstrap interval of a mean lies within the values' range.
        assert!(
            mn <= lo && lo <= m && m <= hi && hi <= mx,
            "{mn} {lo} {m} {hi} {mx}"
        );
    }
    let o = covsim(&["collect", out.to_str().unwrap()]);
    let table = String::from_utf8_lossy(&o.stdout).to_string() + &stderr(&o);
    assert!(table.contains("\"trial 2\""), "{table}");
    assert!(table.contains("paired by replicate"), "{table}");

    // covsim plot of a sweep directory: the three figures.
    let o = covsim(&["plot", out.to_str().unwrap()]);
    assert!(o.status.success(), "plot: {}", stderr(&o));
    for name in ["times", "effort", "error"] {
        let p = out.join("plots").join(format!("{name}.png"));
        let img = image::open(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(img.width() >= 1200 && img.height() == 800);
        // Not a blank canvas: coloured pixels of the boxes, bands and dots.
        let rgb = img.to_rgb8();
        let coloured = rgb
            .pixels()
            .filter(|p| {
                let [r, g, b] = p.0;
                r.max(g).max(b) - r.min(g).min(b) > 60
            })
            .count();
        assert!(coloured > 2000, "{name}: {coloured} coloured pixels");
    }

    // covsim report --sweep: the mean t_90 of each trial, the paired
    // effort ratio and the ordering table, from the same members.
    let md_path = tmp.path().join("docs").join("ensembles.md");
    let o = covsim(&[
        "report",
        "--sweep",
        out.to_str().unwrap(),
        "--out",
        md_path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "report: {}", stderr(&o));
    let md = std::fs::read_to_string(&md_path).unwrap();
    for img in ["times", "effort", "error"] {
        assert!(md.contains(&format!("(img/ensembles/{img}.png)")));
        assert!(tmp
            .path()
            .join(format!("docs/img/ensembles/{img}.png"))
            .is_file());
    }
    assert!(md.contains("Does the paper's ordering hold?"));
    assert!(md.contains("confidence in the paper's order"));
    for c in 0..3 {
        let t: Vec<f64> = rows
            .iter()
            .filter(|x| x.0 == c)
            .filter_map(|x| x.2)
            .collect();
        let m = t.iter().sum::<f64>() / t.len() as f64;
        let name = ["control", "trial 1", "trial 2"][c];
        let line = md
            .lines()
            .find(|l| l.starts_with(&format!("| {name} | t_90 |")))
            .unwrap_or_else(|| panic!("no t_90 row of {name}:\n{md}"));
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        // | name | t_90 | paper | replicate 0 | n (missing) | mean [CI] | …
        let mean_cell = cells[6].split(' ').next().unwrap().replace(',', "");
        let got: f64 = mean_cell.parse().unwrap();
        let want = if m.abs() < 100.0 {
            (m * 10.0).round() / 10.0
        } else {
            m.round()
        };
        assert_eq!(got, want, "{line}");
    }
    // Agent 1's effort ratio, trial 1 / control, paired over the replicates.
    let e = |c| -> Vec<f64> {
        (0..4)
            .map(|r| rows.iter().find(|x| x.0 == c && x.1 == r).unwrap().3)
            .collect()
    };
    let ratio = e(1).iter().sum::<f64>() / e(0).iter().sum::<f64>();
    let line = md
        .lines()
        .find(|l| l.starts_with("| trial 1 / control |"))
        .unwrap_or_else(|| panic!("no effort ratio row:\n{md}"));
    assert!(
        line.contains(&format!("| {ratio:.3} |")),
        "{line} vs {ratio:.3}"
    );
}

#[test]
fn names_must_fit_the_configurations() {
    let tmp = tempfile::tempdir().unwrap();
    let sw = sweep_file(
        tmp.path(),
        "names = [\"a\"]\n[[vary]]\nkey = \"planner.u_max\"\nvalues = [1.0, 2.0]\n",
    );
    let o = covsim(&[
        "sweep",
        sw.to_str().unwrap(),
        "--out",
        tmp.path().join("o").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("names") && e.contains("1 names for 2 configurations"),
        "{e}"
    );
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    // A run directory is not a sweep: plot draws a run; report --sweep refuses.
    let o = covsim(&[
        "report",
        "--sweep",
        tmp.path().to_str().unwrap(),
        "--out",
        tmp.path().join("x.md").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("plan.json"), "{}", stderr(&o));
}

#[test]
fn the_paper_ensemble_holds_the_papers_three_trials() {
    use covsim::scene::Scene;
    let sw = covsim::sweep::Sweep::load(&scene("paper-ensemble.toml")).unwrap();
    assert_eq!((sw.replicates, sw.len()), (32, 96));
    assert!(sw.perturb.common);
    assert_eq!(sw.perturb.position_sigma, 1.0);
    assert_eq!(sw.perturb.yaw_sigma_deg, 10.0);
    assert_eq!(sw.names, ["control", "trial 1", "trial 2"]);
    // Each configuration is its trial's scene, stopped at 99.9 % or 20,000 s:
    // replicate 0 of each is the single run of docs/reproduction.md.
    let time = [
        ("time.t_max", toml::Value::Float(20000.0)),
        ("time.stop_error", toml::Value::Float(1e-3)),
    ];
    for (c, file) in [
        "paper-control.toml",
        "paper-trial1.toml",
        "paper-trial2.toml",
    ]
    .iter()
    .enumerate()
    {
        let want = Scene::load(&scene(file))
            .unwrap()
            .with_overrides(&time)
            .unwrap();
        let got = &sw.configs[c].scene;
        assert_eq!(got.agents, want.agents, "{file}");
        assert_eq!(got.time, want.time, "{file}");
        assert_eq!(got.planner, want.planner, "{file}");
        assert_eq!(got.domain, want.domain, "{file}");
        assert_eq!((got.seed, got.target), (want.seed, want.target), "{file}");
        assert_eq!(got.quadrature, want.quadrature, "{file}");
    }
}

#[test]
fn a_sweep_of_other_configurations_gets_a_report_without_the_paper() {
    let tmp = tempfile::tempdir().unwrap();
    let out = run_sweep(
        tmp.path(),
        "replicates = 3\n[perturb]\nposition_sigma = 1.0\n[time]\nt_max = 300.0\n[[vary]]\nkey = \"planner.u_max\"\nvalues = [1.0, 2.0]\n",
    );
    let md_path = tmp.path().join("r.md");
    let o = covsim(&[
        "report",
        "--sweep",
        out.to_str().unwrap(),
        "--out",
        md_path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "report: {}", stderr(&o));
    let md = std::fs::read_to_string(&md_path).unwrap();
    assert!(md.starts_with("# Ensemble report: out"), "{md}");
    assert!(!md.contains("paper"), "{md}");
    assert!(md.contains("## Ordering of the configurations"));
    assert!(md.contains("| t_90 | 1.0 | 2.0 |"), "{md}");
    assert!(md.contains("covsim sweep SWEEP.toml"));
    // The report's mean t_90 of each configuration is sweep.json's.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).unwrap()).unwrap();
    for c in 0..2 {
        let m = json["configs"][c]["metrics"][0]["mean"].as_f64().unwrap();
        let want = if m < 100.0 {
            format!("{m:.1}")
        } else {
            format!("{}", m.round())
        };
        let row = format!("| {} | t_90 |", ["1.0", "2.0"][c]);
        let line = md.lines().find(|l| l.starts_with(&row)).unwrap();
        assert!(line.contains(&format!("| {want} [")), "{line} vs {want}");
    }
}
