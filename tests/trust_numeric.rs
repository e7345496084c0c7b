//! Numeric guards (issue 6): a non-finite command stops the run with a message
//! naming the agent, the time and the quantity, after writing what was
//! simulated, and nothing non-finite is written as data.

use crate::trust_util;

use trust_util::*;

#[test]
fn an_overflowing_gain_stops_the_run_with_a_named_non_finite_command() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(scene("quick.toml")).unwrap();
    // k_u a1 overflows to ∞; the speed cap then makes it ∞ · 0 = NaN.
    let text = text.replace(
        "gains = [0.15, 0.15, 0.15, 0.05, 0.05]",
        "gains = [1e308, 1e308, 1e308, 0.05, 0.05]",
    );
    assert!(text.contains("1e308"));
    // Agent 1 low enough that its footprint crosses the floor z = 0: the
    // first command is non-zero on the empty field (on a uniform field away
    // from the faces of D the by-parts gradient is exactly zero).
    let text = text.replacen(
        "position = [12.0, 20.0, 10.0]",
        "position = [12.0, 20.0, 3.0]",
        1,
    );
    assert!(text.contains("[12.0, 20.0, 3.0]"));
    let sc = tmp.path().join("overflow.toml");
    std::fs::write(&sc, text).unwrap();
    let out = tmp.path().join("out");
    let o = covsim(&[
        "run",
        &sc.display().to_string(),
        "--backend",
        "cpu",
        "--quiet",
        "--out",
        &out.display().to_string(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("error: non-finite command of agent 1 at t = 0 s"),
        "{err}"
    );
    // What was simulated is written, and validly.
    let s = summary(&out);
    assert_eq!(s["stop_reason"], "error");
    assert_eq!(s["sim_time"], 0.0);
    assert_eq!(s["steps"], 0);
    assert_eq!(s["error_norm_final"], 1.0);
    assert!(out.join("field.npy").is_file());
    // No row with a non-finite (empty) cell was recorded.
    for f in ["metrics.csv", "trajectory.csv"] {
        let t = std::fs::read_to_string(out.join(f)).unwrap();
        for line in t.lines().skip(1) {
            assert!(
                !line.split(',').any(str::is_empty),
                "{f} holds an empty cell: {line}"
            );
        }
    }
    // A failed run leaves no checkpoint to resume into the same failure.
    assert!(!out.join("checkpoint").exists());
}
