//! The `plot`, `compare`, `render` and `report` subcommands of the binary:
//! exit 0 on a good run directory, exit 2 with one line naming the file on a
//! bad or incomplete one.

use crate::viz_common;

use std::process::{Command, Output};
use viz_common::*;

fn covsim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_covsim"))
        .args(args)
        .output()
        .expect("run covsim")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn assert_exit2(o: &Output, needle: &str) {
    let e = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {e}");
    assert!(e.contains(needle), "{needle:?} not in {e:?}");
    assert_eq!(e.trim_end().lines().count(), 1, "one line: {e:?}");
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn plot_and_render_on_a_good_run() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    write_run(&run);
    let r = run.to_str().unwrap();
    let o = covsim(&["plot", r]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["error", "effort", "separation", "modes", "trajectories"] {
        assert!(run.join(format!("plots/{f}.png")).is_file());
    }
    let o = covsim(&["render", r, "--axis", "z", "--at", "10"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        load_png(&run.join("slice_z_10.png")).dimensions(),
        (1200, 800)
    );
    let out = dir.path().join("x.png");
    let o = covsim(&[
        "render",
        r,
        "--axis",
        "x",
        "--at",
        "20.5",
        "--out",
        out.to_str().unwrap(),
        "--size",
        "900x600",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(load_png(&out).dimensions(), (900, 600));
}

#[test]
fn compare_prints_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    write_run(&a);
    write_run(&b);
    let out = dir.path().join("cmp.png");
    let o = covsim(&[
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.starts_with("| run | t_90 (s) |"), "{table}");
    assert!(
        table.contains("| a | 23.0 | 46.1 | 69.1 | — | 67 / 83 / 100 |"),
        "{table}"
    );
    assert!(out.is_file());
}

#[test]
fn report_command() {
    let dir = tempfile::tempdir().unwrap();
    write_run(&dir.path().join("runs/paper-trial2"));
    let out = dir.path().join("docs/reproduction.md");
    let o = covsim(&[
        "report",
        "--runs",
        dir.path().join("runs").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(&out).unwrap();
    assert!(
        md.contains("| trial 2 | Λ0 = 1 for agent 1 | 1,722 | 23.0 |"),
        "{md}"
    );
    assert!(stderr(&o).contains("paper-control"));
    assert!(dir.path().join("docs/img/paper-trial2-modes.png").is_file());
}

#[test]
fn bad_run_directories_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let r = run.to_str().unwrap();
    assert_exit2(&covsim(&["plot", r]), "no such run directory");
    assert_exit2(
        &covsim(&["render", r, "--axis", "z", "--at", "1"]),
        "no such run directory",
    );
    write_run(&run);
    std::fs::remove_file(run.join("trajectory.csv")).unwrap();
    assert_exit2(&covsim(&["plot", r]), "trajectory.csv");
    write_run(&run);
    std::fs::remove_file(run.join("field.npy")).unwrap();
    assert_exit2(
        &covsim(&["render", r, "--axis", "y", "--at", "3"]),
        "field.npy",
    );
    write_run(&run);
    std::fs::write(run.join("summary.json"), "{}").unwrap();
    assert_exit2(&covsim(&["plot", r]), "summary.json");
    assert_exit2(
        &covsim(&["render", r, "--axis", "z", "--at", "1"]),
        "summary.json",
    );
    write_run(&run);
    assert_exit2(&covsim(&["render", r, "--axis", "z", "--at", "99"]), "--at");
    assert_exit2(
        &covsim(&["render", r, "--axis", "z", "--at", "1", "--frames"]),
        "snapshots",
    );
    assert_exit2(
        &covsim(&["compare", r, dir.path().join("nope").to_str().unwrap()]),
        "nope",
    );
    // clap's own usage errors are exit 2 as well.
    let o = covsim(&["render", r, "--axis", "w", "--at", "1"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn corrupt_summary_json_is_one_line_naming_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let r = run.to_str().unwrap();
    let file = run.join("summary.json");
    let good = summary_json();
    let cases: Vec<(String, String)> = vec![
        // Truncated anywhere: at a quarter, half, three quarters, one byte short.
        (
            good[..good.len() / 4].into(),
            "summary.json: -: not valid JSON".into(),
        ),
        (
            good[..good.len() / 2].into(),
            "summary.json: -: not valid JSON".into(),
        ),
        (
            good[..3 * good.len() / 4].into(),
            "summary.json: -: not valid JSON".into(),
        ),
        (
            good.trim_end()[..good.trim_end().len() - 1].into(),
            "not valid JSON: EOF".into(),
        ),
        // Malformed: a key of the wrong type, deep inside.
        (
            good.replacen("\"mode_switches\": 10", "\"mode_switches\": \"ten\"", 1),
            "summary.json: agents.1.mode_switches: invalid type".into(),
        ),
        (
            good.replace("\"voxel\": 2", "\"voxel\": -2"),
            "summary.json: grid.voxel: must be positive".into(),
        ),
        (
            "[1, 2, 3]".into(),
            "summary.json: -: expected a JSON object".into(),
        ),
        (
            "\u{0}\u{1}binary".into(),
            "summary.json: -: not valid JSON".into(),
        ),
    ];
    for (text, needle) in &cases {
        write_run(&run);
        std::fs::write(&file, text).unwrap();
        let o = covsim(&["plot", r]);
        assert_exit2(&o, needle);
        assert!(
            stderr(&o).contains(file.to_str().unwrap()),
            "{}",
            stderr(&o)
        );
        assert!(!run.join("plots").exists(), "no figure from a bad summary");
    }
    // Not UTF-8 at all.
    write_run(&run);
    std::fs::write(&file, [0xff, 0xfe, 0x7b]).unwrap();
    assert_exit2(&covsim(&["plot", r]), "summary.json: -: not UTF-8 text");
}
