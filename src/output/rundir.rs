//! What an output directory holds, and whether a run or a sweep may write
//! into it: nothing is overwritten unless asked.
//!
//! - `covsim run --out DIR` into a directory that holds a run (finished,
//!   interrupted, or killed before its first checkpoint) is refused: the
//!   message says `--resume DIR` continues it and `--overwrite` replaces it
//!   ([`claim_for_run`]; `--overwrite` removes the run's outputs,
//!   [`RUN_OUTPUTS`], and its snapshots). A sweep directory is never a run's
//!   `--out`, with or without `--overwrite`.
//! - `covsim sweep --out DIR` into a plain run directory is refused, and so
//!   is a `DIR/runs/` without `DIR/plan.json`: nothing then says which sweep
//!   its members belong to ([`check_sweep_out`]).
//! - An `--out` that is a file, or cannot be created or written (a
//!   read-only filesystem), is an input error (exit 2), not a failure of
//!   the run ([`open_out`]).

use std::path::Path;

use super::summary::Summary;
use crate::error::Error;

/// The files a run writes into its directory (besides `snapshots/`).
pub const RUN_OUTPUTS: [&str; 8] = [
    "summary.json",
    "metrics.csv",
    "trajectory.csv",
    "field.npy",
    "field.vti",
    super::voxels::FILE,
    "checkpoint",
    "scene.toml",
];

/// What a directory holds.
#[derive(Clone, Debug, PartialEq)]
pub enum Holds {
    /// Nothing of covsim's (or it does not exist).
    Nothing,
    /// A run that ended by its own rules, at this time (s).
    Finished(f64),
    /// A run stopped by a signal or an error, at this time (s).
    Stopped(f64),
    /// A run with records but no summary: killed (SIGKILL, a crash) or
    /// still running; resumable when it has a checkpoint.
    Unfinished {
        /// Whether `checkpoint` exists.
        checkpoint: bool,
    },
    /// A sweep (`plan.json` or `runs/`).
    Sweep,
}

/// What `dir` holds (see [`Holds`]).
pub fn holds(dir: &Path) -> Holds {
    if dir.join("plan.json").exists() || dir.join("runs").is_dir() {
        return Holds::Sweep;
    }
    let sp = dir.join("summary.json");
    if sp.exists() {
        return match Summary::read(&sp) {
            Ok(s) if s.finished() => Holds::Finished(s.sim_time),
            Ok(s) => Holds::Stopped(s.sim_time),
            // A summary that does not parse: the run is there, its end unknown.
            Err(_) => Holds::Stopped(f64::NAN),
        };
    }
    let run_files = ["metrics.csv", "trajectory.csv", "field.npy", "checkpoint"];
    if run_files.iter().any(|f| dir.join(f).exists()) {
        return Holds::Unfinished {
            checkpoint: dir.join("checkpoint").exists(),
        };
    }
    Holds::Nothing
}

/// Create `dir` (and its parents) for writing: an `--out` that is a file,
/// or that cannot be created or written, is an input error naming it.
pub fn open_out(dir: &Path) -> Result<(), Error> {
    let bad = |msg: String| Error::input(dir, "--out", msg);
    if dir.exists() && !dir.is_dir() {
        return Err(bad("is not a directory (choose another --out)".into()));
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| bad(format!("cannot be created: {e} (choose another --out)")))?;
    // Writable? Probe with the lock file, which a run creates anyway.
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join(super::lock::FILE_NAME))
        .map(drop)
        .map_err(|e| bad(format!("cannot be written: {e} (choose another --out)")))
}

/// May a new run write into `dir` (which this process has locked)? A run
/// there is refused unless `overwrite`, which removes its outputs; a sweep
/// is always refused.
pub fn claim_for_run(dir: &Path, overwrite: bool) -> Result<(), Error> {
    let d = dir.display();
    let err = |msg: String| Err(Error::input(dir, "--out", msg));
    let t = |t: f64| {
        if t.is_finite() {
            format!(" at t = {t:.1} s")
        } else {
            String::new()
        }
    };
    let what = match holds(dir) {
        Holds::Nothing => return Ok(()),
        Holds::Sweep => {
            return err(
                "holds a sweep (plan.json, runs/), not a run: choose another --out (a run never replaces a sweep)"
                    .into(),
            )
        }
        Holds::Finished(at) => format!("holds a finished run (ended{})", t(at)),
        Holds::Stopped(at) => format!(
            "holds an interrupted run (stopped{}): `covsim run --resume {d}` continues it",
            t(at)
        ),
        Holds::Unfinished { checkpoint: true } => format!(
            "holds a run that was killed or is still running: `covsim run --resume {d}` continues it from its checkpoint"
        ),
        Holds::Unfinished { checkpoint: false } => {
            "holds a run that was killed before its first checkpoint".into()
        }
    };
    if !overwrite {
        return err(format!("{what}; --overwrite replaces it"));
    }
    remove_run(dir)
}

/// Remove a run's outputs from `dir`: [`RUN_OUTPUTS`] and `snapshots/`.
/// Other files (the lock, the user's own) stay.
pub fn remove_run(dir: &Path) -> Result<(), Error> {
    for f in RUN_OUTPUTS {
        let p = dir.join(f);
        match std::fs::remove_file(&p) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(Error::io(&p, e)),
            _ => {}
        }
    }
    let snaps = dir.join("snapshots");
    if snaps.is_dir() {
        std::fs::remove_dir_all(&snaps).map_err(|e| Error::io(&snaps, e))?;
    }
    Ok(())
}

/// May a sweep write into `dir`? Not into a plain run directory, and not
/// into a `runs/` that no `plan.json` describes.
pub fn check_sweep_out(dir: &Path) -> Result<(), Error> {
    let err = |msg: String| Err(Error::input(dir, "--out", msg));
    match holds(dir) {
        Holds::Finished(_) | Holds::Stopped(_) | Holds::Unfinished { .. } => {
            return err(
                "holds a covsim run, not a sweep: choose another --out (a sweep never mixes its members into a run directory)"
                    .into(),
            )
        }
        Holds::Sweep | Holds::Nothing => {}
    }
    let has_members = std::fs::read_dir(dir.join("runs"))
        .is_ok_and(|rd| rd.flatten().any(|e| e.path().join("scene.toml").exists()));
    if has_members && !dir.join("plan.json").exists() {
        return Err(Error::input(
            dir.join("plan.json"),
            "-",
            format!(
                "missing, but {} holds members: nothing says which sweep they belong to. To recover, put back the plan.json of the sweep that wrote them (its members' scene.toml and this sweep file then decide), or choose another --out",
                dir.join("runs").display()
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_and_sweeps_are_told_apart() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path().join("x");
        assert_eq!(holds(&d), Holds::Nothing);
        open_out(&d).unwrap();
        assert_eq!(holds(&d), Holds::Nothing, "the lock file alone is nothing");
        claim_for_run(&d, false).unwrap();
        std::fs::write(d.join("metrics.csv"), "t\n").unwrap();
        assert_eq!(holds(&d), Holds::Unfinished { checkpoint: false });
        let e = claim_for_run(&d, false).unwrap_err().to_string();
        assert!(e.contains("--overwrite"), "{e}");
        assert!(check_sweep_out(&d).is_err());
        std::fs::create_dir(d.join("snapshots")).unwrap();
        claim_for_run(&d, true).unwrap();
        assert_eq!(holds(&d), Holds::Nothing);
        assert!(!d.join("snapshots").exists());
        std::fs::create_dir_all(d.join("runs/0-0")).unwrap();
        assert!(check_sweep_out(&d).is_ok(), "no member yet");
        std::fs::write(d.join("runs/0-0/scene.toml"), "").unwrap();
        assert_eq!(holds(&d), Holds::Sweep);
        assert!(claim_for_run(&d, true).is_err(), "never over a sweep");
        let e = check_sweep_out(&d).unwrap_err().to_string();
        assert!(e.contains("plan.json") && e.contains("recover"), "{e}");
        // A file as --out.
        let f = tmp.path().join("file");
        std::fs::write(&f, "x").unwrap();
        let e = open_out(&f).unwrap_err();
        assert!(
            e.is_input() && e.to_string().contains("not a directory"),
            "{e}"
        );
    }
}
