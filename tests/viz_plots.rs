//! `covsim plot`, `compare` and `report` on synthetic run directories with
//! known contents; reading a bad run directory gives input errors.

use crate::viz_common;

use covsim::output::reader::{read_metrics, read_summary, read_trajectory, Mode};
use covsim::viz::compare::{compare_runs, load_runs, markdown_table};
use covsim::viz::plots::{plot_run, RunData, FIGURES};
use covsim::viz::report::{write_report, PAPER};
use viz_common::*;

#[test]
fn run_directory_is_read_back() {
    let dir = tempfile::tempdir().unwrap();
    write_run(dir.path());
    let s = read_summary(dir.path()).unwrap();
    let [t90, t99, t999] = milestones();
    assert_eq!(
        (s.t_90, s.t_99, s.t_999, s.t_full),
        (Some(t90), Some(t99), Some(t999), None)
    );
    assert_eq!(s.agents.len(), N);
    assert_eq!(s.grid.shape, SHAPE);
    assert_eq!(s.target, TARGET);
    assert_eq!(s.agents_params[2].range, RANGE);
    let fr = s.effort_fractions();
    assert!((fr[0] - 1.0 / 1.5).abs() < 1e-12 && fr[2] == 1.0, "{fr:?}");

    let m = read_metrics(dir.path()).unwrap();
    assert_eq!(m.t.len(), T_END + 1);
    assert_eq!(m.n_agents(), N);
    assert_eq!(m.modes[1][40], Mode::parse(mode_at(1, 40)).unwrap());
    assert_eq!(m.effort[2][10], effort_rate(2) * 10.0);

    let tr = read_trajectory(dir.path()).unwrap();
    assert_eq!(tr.tracks.len(), N);
    assert_eq!(tr.tracks[0].pos[T_END], [28.0, 20.0, 10.0]);
    let (times, pairs, d) = tr.pairwise_distances();
    assert_eq!(times.len(), T_END + 1);
    assert_eq!(pairs, vec![(0, 1), (0, 2), (1, 2)]);
    for (p, &(i, j)) in pairs.iter().enumerate() {
        for t in [0, 37, T_END] {
            let (a, _) = pose(i, t);
            let (b, _) = pose(j, t);
            let want =
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            assert!((d[p][t] - want).abs() < 1e-9, "pair {p} at {t}");
        }
    }
}

#[test]
fn plot_writes_five_readable_figures() {
    let dir = tempfile::tempdir().unwrap();
    write_run(dir.path());
    let files = plot_run(dir.path()).unwrap();
    assert_eq!(files.len(), 5);
    for (f, name) in files.iter().zip(FIGURES) {
        assert_eq!(f, &dir.path().join("plots").join(format!("{name}.png")));
        let img = load_png(f);
        keep(f, &format!("plot_{name}.png"));
        assert_eq!(img.dimensions(), (1200, 800), "{name}");
        let colours = distinct_colors(&img);
        assert!(colours > 40, "{name}: only {colours} colours");
        let ink = non_white_fraction(&img);
        assert!(
            ink > 0.03 && ink < 0.9,
            "{name}: {ink} of the pixels are not white"
        );
    }
    // The mode raster is mostly mode colours: find all four.
    let img = load_png(&dir.path().join("plots/modes.png"));
    for m in Mode::ALL {
        let c = covsim::viz::plots::mode_color(m);
        assert!(
            img.pixels().filter(|p| p.0[..3] == [c.0, c.1, c.2]).count() > 500,
            "mode {m} missing from modes.png"
        );
    }
}

#[test]
fn compare_overlays_and_tabulates() {
    let root = tempfile::tempdir().unwrap();
    let a = root.path().join("run-a");
    let b = root.path().join("run-b");
    write_run(&a);
    write_run(&b);
    let out = root.path().join("cmp.png");
    let table = compare_runs(&[a.clone(), b.clone()], &out).unwrap();
    let img = load_png(&out);
    keep(&out, "compare.png");
    assert_eq!(img.dimensions(), (1600, 800));
    assert!(distinct_colors(&img) > 40);
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 4, "{table}");
    assert!(lines[0].starts_with("| run | t_90 (s) | t_99 (s) | t_999 (s) | t_full (s) |"));
    // t_90 = 10 ln 10 = 23.0 s, t_99 = 46.1, t_999 = 69.1, never full;
    // efforts 1 : 1.25 : 1.5 → 67 / 83 / 100 %; wall 1.5 s.
    assert_eq!(
        lines[2],
        "| run-a | 23.0 | 46.1 | 69.1 | — | 67 / 83 / 100 | 1.50 |"
    );
    assert!(lines[3].starts_with("| run-b |"));
    // Same names get the full path.
    let runs = load_runs(&[a.clone(), a.clone()]).unwrap();
    assert_eq!(runs[0].name, a.display().to_string());
    assert!(markdown_table(&runs).contains(&a.display().to_string()));
    // A bad directory among them is an input error.
    let e = compare_runs(&[a, root.path().join("missing")], &out).unwrap_err();
    assert!(e.is_input(), "{e}");
}

#[test]
fn report_against_the_paper() {
    let root = tempfile::tempdir().unwrap();
    let runs = root.path().join("runs");
    write_run(&runs.join("paper-control"));
    std::fs::write(
        runs.join("paper-control/scene.toml"),
        "[time]\ndt = 0.05\n[agent_defaults]\nhalf_angle_deg = 80.0\n",
    )
    .unwrap();
    let out = root.path().join("docs/reproduction.md");
    let outcome = write_report(&runs, &out).unwrap();
    let md = std::fs::read_to_string(&out).unwrap();
    keep(&out, "reproduction.md");
    // Paper numbers and ours, with the difference: 23.0 s vs 1,402 s is −98 %.
    assert!(
        md.contains("| control | γ = 0, Λ0 = 0.5 for all | 1,402 | 23.0 | -98 % |"),
        "{md}"
    );
    assert!(
        md.contains("| control | 90 / 93 / 90 | 67 / 83 / 100 | -23 / -10 / +10 |"),
        "{md}"
    );
    assert!(md.contains("19,292") && md.contains("27,398"));
    // Values from the run's scene.toml, defaults elsewhere.
    assert!(md.contains("| half-angle α (deg) | 80 | 90 |"), "{md}");
    assert!(md.contains("| time step dt (s) | 0.05 | 0.1 |"), "{md}");
    assert!(
        md.contains("| voxel edge h (m) | 1 (default) | 1 |"),
        "{md}"
    );
    // Missing trials and how to make them.
    assert_eq!(outcome.missing.len(), 2);
    assert!(md.contains(&format!(
        "covsim run scenes/paper-trial1.toml --out {}",
        runs.join("paper-trial1").display()
    )));
    // Figures copied beside the report and linked.
    for f in FIGURES {
        let p = root.path().join(format!("docs/img/paper-control-{f}.png"));
        assert!(p.is_file(), "{}", p.display());
        assert!(md.contains(&format!("img/paper-control-{f}.png")));
    }
    assert!(root.path().join("docs/img/compare.png").is_file());
    assert!(md.contains("![comparison of the trials](img/compare.png)"));
    assert_eq!(PAPER[0].t_90, 1402.0);
    // No runs at all still writes a report that says what to do.
    let empty = root.path().join("none");
    std::fs::create_dir_all(&empty).unwrap();
    let out2 = root.path().join("docs2/reproduction.md");
    let o = write_report(&empty, &out2).unwrap();
    assert_eq!(o.missing.len(), 3);
    let md = std::fs::read_to_string(&out2).unwrap();
    assert!(md.contains("*missing*") && md.contains("paper-control.toml"));
}

fn edit(dir: &std::path::Path, file: &str, f: impl Fn(String) -> String) {
    let p = dir.join(file);
    let s = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, f(s)).unwrap();
}

fn plot_err(dir: &std::path::Path) -> String {
    let e = plot_run(dir).unwrap_err();
    assert!(e.is_input(), "not an input error: {e}");
    let msg = e.to_string();
    assert!(!msg.contains('\n'), "one line: {msg}");
    msg
}

#[test]
fn bad_run_directories_are_input_errors() {
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("run");
    // Not there at all.
    assert!(plot_err(&dir).contains("no such run directory"));
    // Each file missing in turn.
    for f in ["summary.json", "metrics.csv", "trajectory.csv"] {
        write_run(&dir);
        std::fs::remove_file(dir.join(f)).unwrap();
        let msg = plot_err(&dir);
        assert!(msg.contains(f) && msg.contains("missing"), "{msg}");
    }
    // A key missing from summary.json.
    write_run(&dir);
    edit(&dir, "summary.json", |s| s.replace("\"t_99\"", "\"t_99x\""));
    let msg = plot_err(&dir);
    assert!(msg.contains("summary.json: t_99: missing"), "{msg}");
    // A key of the wrong type.
    write_run(&dir);
    edit(&dir, "summary.json", |s| {
        s.replace("\"wall_seconds\": 1.5", "\"wall_seconds\": \"slow\"")
    });
    assert!(plot_err(&dir).contains("wall_seconds"));
    // agents_params absent: the separation plot needs it.
    write_run(&dir);
    edit(&dir, "summary.json", |s| {
        let mut v: serde_json::Value = serde_json::from_str(&s).unwrap();
        v.as_object_mut().unwrap().remove("agents_params");
        v.to_string()
    });
    assert!(plot_err(&dir).contains("agents_params"));
    // Broken JSON.
    write_run(&dir);
    edit(&dir, "summary.json", |s| s[..s.len() / 2].to_string());
    assert!(plot_err(&dir).contains("JSON"));
    // A bad mode in metrics.csv names line and column.
    write_run(&dir);
    edit(&dir, "metrics.csv", |s| {
        s.replacen(",local,", ",hovering,", 1)
    });
    let msg = plot_err(&dir);
    assert!(
        msg.contains("metrics.csv: line 2, column mode_1") && msg.contains("hovering"),
        "{msg}"
    );
    // A missing column.
    write_run(&dir);
    edit(&dir, "metrics.csv", |s| s.replacen("error_norm", "err", 1));
    assert!(plot_err(&dir).contains("error_norm: column missing"));
    // A short row in trajectory.csv.
    write_run(&dir);
    edit(&dir, "trajectory.csv", |s| {
        let mut lines: Vec<String> = s.lines().map(String::from).collect();
        lines[5] = "3,1,local,1,2".into();
        lines.join("\n")
    });
    assert!(plot_err(&dir).contains("trajectory.csv: line 6"));
    // A non-number.
    write_run(&dir);
    edit(&dir, "trajectory.csv", |s| {
        s.replacen(",28,20,10,", ",28,abc,10,", 1)
    });
    assert!(plot_err(&dir).contains("column y"));
    // Header only.
    write_run(&dir);
    edit(&dir, "metrics.csv", |s| {
        s.lines().next().unwrap().to_string()
    });
    assert!(plot_err(&dir).contains("no data rows"));
    // Agent counts disagree.
    write_run(&dir);
    edit(&dir, "summary.json", |s| {
        let mut v: serde_json::Value = serde_json::from_str(&s).unwrap();
        v["agents"].as_array_mut().unwrap().pop();
        v["agents_params"].as_array_mut().unwrap().pop();
        v.to_string()
    });
    assert!(plot_err(&dir).contains("metrics.csv"));
    // RunData::load on a good directory still works after all that.
    write_run(&dir);
    assert_eq!(RunData::load(&dir).unwrap().name, "run");
}
