//! Checksums of a run's outputs, and their verification.
//!
//! When a run ends it records the size and SHA-256 of every output file it
//! wrote ([`CHECKED`]) in `summary.json` (`files`), after they are on disk:
//! `sha256sum DIR/field.npy` prints the same digest. Whatever reads a run
//! directory checks the files it reads against that record first
//! ([`check_read`]): `collect`, `plot`, `render`, `report`, and a sweep's
//! rerun, which checks every file of a finished member ([`verify_all`]) and
//! redoes the member when one is missing, cut, or changed. A reader refuses
//! a corrupt file with an input error (exit 2) naming it and the way to
//! recover ([`recovery`]). Summaries written before the record existed have
//! none, and their files are read unchecked.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use super::summary::FileCheck;
use super::summary::Summary;
use crate::error::Error;

/// `voxels.npy`, each voxel's class among obstacles (written by
/// `output::voxels`, whose `FILE` it is).
pub const VOXELS_NPY: &str = "voxels.npy";

/// The output files whose checksums `summary.json` records, when written.
pub const CHECKED: [&str; 5] = [
    "field.npy",
    "metrics.csv",
    "trajectory.csv",
    "field.vti",
    VOXELS_NPY,
];

/// The checksums of the [`CHECKED`] files present in `dir`.
pub fn checksums(dir: &Path) -> Result<BTreeMap<String, FileCheck>, Error> {
    let mut out = BTreeMap::new();
    for name in CHECKED {
        let p = dir.join(name);
        if !p.is_file() {
            continue;
        }
        let (bytes, sha256) = crate::digest::file_sha256(&p).map_err(|e| Error::io(&p, e))?;
        out.insert(name.to_string(), FileCheck { bytes, sha256 });
    }
    Ok(out)
}

/// A file that does not match its record.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Corrupt {
    /// The file.
    pub file: PathBuf,
    /// What is wrong with it (`missing`, `cut to N of M bytes`, …).
    pub what: String,
}

/// Check `dir/name` against `summary`'s record of it (nothing to check
/// when the summary records no such file).
pub fn verify_file(dir: &Path, summary: &Summary, name: &str) -> Result<(), Corrupt> {
    let Some(want) = summary.files.get(name) else {
        return Ok(());
    };
    let p = dir.join(name);
    let bad = |what: String| Corrupt {
        file: p.clone(),
        what,
    };
    let got = match crate::digest::file_sha256(&p) {
        Ok(g) => g,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(bad("missing, though summary.json lists it".into()))
        }
        Err(e) => return Err(bad(format!("unreadable ({e})"))),
    };
    if got.0 != want.bytes {
        return Err(bad(format!(
            "{} bytes, summary.json recorded {} (cut or grown since the run wrote it)",
            got.0, want.bytes
        )));
    }
    if got.1 != want.sha256 {
        return Err(bad(
            "its SHA-256 differs from the one summary.json recorded (changed since the run wrote it)"
                .into(),
        ));
    }
    Ok(())
}

/// Check every file `summary` records.
pub fn verify_all(dir: &Path, summary: &Summary) -> Result<(), Corrupt> {
    for name in summary.files.keys() {
        verify_file(dir, summary, name)?;
    }
    Ok(())
}

/// Whether `dir` is a sweep member's directory (`SWEEP/runs/<member>/`
/// with `SWEEP/plan.json`).
pub fn sweep_of_member(dir: &Path) -> Option<PathBuf> {
    let runs = dir.parent()?;
    let sweep = runs.parent()?;
    (runs.file_name()? == "runs" && sweep.join("plan.json").is_file()).then(|| sweep.to_path_buf())
}

/// How to recover a run directory whose outputs are corrupt.
pub fn recovery(dir: &Path) -> String {
    match sweep_of_member(dir) {
        Some(sweep) => format!(
            "run the sweep into {} again (the same `covsim sweep` command): it redoes this member",
            sweep.display()
        ),
        None => format!(
            "run it again with `covsim run {} --out {} --overwrite`",
            dir.join("scene.toml").display(),
            dir.display()
        ),
    }
}

/// Before reading `dir/name`: check it against `dir/summary.json`'s record
/// (when there is a summary and it records the file). A mismatch is an
/// input error naming the file and how to recover.
pub fn check_read(dir: &Path, name: &str) -> Result<(), Error> {
    let sp = dir.join("summary.json");
    if !sp.is_file() {
        return Ok(());
    }
    let summary = Summary::read(&sp)?;
    check_read_with(dir, &summary, name)
}

/// [`check_read`] with the summary already read.
pub fn check_read_with(dir: &Path, summary: &Summary, name: &str) -> Result<(), Error> {
    verify_file(dir, summary, name).map_err(|c| corrupt_error(dir, &c))
}

/// The input error of a corrupt file of run directory `dir`.
pub fn corrupt_error(dir: &Path, c: &Corrupt) -> Error {
    Error::input(
        &c.file,
        "-",
        format!("{}; to recover, {}", c.what, recovery(dir)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_changed_cut_or_missing_file_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(d.join("metrics.csv"), b"t,E\n0,1\n").unwrap();
        std::fs::write(d.join("field.npy"), vec![1u8; 1000]).unwrap();
        let files = checksums(d).unwrap();
        assert_eq!(
            files.keys().collect::<Vec<_>>(),
            ["field.npy", "metrics.csv"]
        );
        let text = crate::output::summary::tests::WRITTEN;
        let mut s = Summary::parse(Path::new("s.json"), text).unwrap();
        s.files = files;
        assert_eq!(verify_all(d, &s), Ok(()));
        let mut b = vec![1u8; 1000];
        b[500] = 2;
        std::fs::write(d.join("field.npy"), &b).unwrap();
        let e = verify_all(d, &s).unwrap_err();
        assert!(e.what.contains("SHA-256"), "{e:?}");
        std::fs::write(d.join("field.npy"), &b[..999]).unwrap();
        assert!(verify_file(d, &s, "field.npy")
            .unwrap_err()
            .what
            .contains("999 bytes"));
        std::fs::remove_file(d.join("metrics.csv")).unwrap();
        let e = verify_file(d, &s, "metrics.csv").unwrap_err();
        assert!(e.what.contains("missing"), "{e:?}");
        assert!(recovery(d).contains("--overwrite"));
        // Not recorded: nothing to check.
        assert_eq!(verify_file(d, &s, "trajectory.csv"), Ok(()));
    }
}
