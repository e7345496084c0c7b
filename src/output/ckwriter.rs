//! Checkpoints written off the simulation's thread. A checkpoint of the
//! paper scene is 16 MB: serializing it, its CRC, the copy into the page
//! cache and the `fsync`s of it and of the CSV files it counts cost the run
//! ~30 ms each on one core (5 % of the control trial's first 3,000 s). The
//! run only copies the state and the field and hands them over; a thread of
//! its own does the rest, while the run steps on.
//!
//! The order on disk is the synchronous one: the CSV rows the checkpoint
//! counts are flushed to the OS before it is handed over, and put on disk
//! (`sync_data` of the same files) before the checkpoint is written
//! atomically beside its old version and renamed over it. So a crash at any
//! time leaves a whole checkpoint whose CSV bytes are on disk, as before.
//! At most one write is in flight: the next one, and the end of the run,
//! wait for it first and report its error.

use std::fs::File;
use std::path::PathBuf;
use std::thread::JoinHandle;

use crate::error::Error;
use crate::sim::checkpoint::Checkpoint;

/// Files to put on disk before the checkpoint that counts their bytes.
pub(crate) type SyncFiles = Vec<(File, PathBuf)>;

/// The checkpoint write in flight, if any.
#[derive(Default)]
pub(crate) struct CheckpointWriter {
    pending: Option<JoinHandle<Result<(), Error>>>,
}

impl CheckpointWriter {
    /// Wait for the write in flight, if any, and return its result.
    pub fn wait(&mut self) -> Result<(), Error> {
        match self.pending.take() {
            None => Ok(()),
            Some(h) => h
                .join()
                .unwrap_or_else(|_| Err(Error::Other("the checkpoint writer panicked".into()))),
        }
    }

    /// Write `ck` to `path` on a thread of its own, after `sync_data` of
    /// `files`, once the write in flight (whose error is returned) is done.
    pub fn submit(&mut self, ck: Checkpoint, path: PathBuf, files: SyncFiles) -> Result<(), Error> {
        self.wait()?;
        let job = move || {
            for (f, p) in &files {
                f.sync_data().map_err(|e| Error::io(p, e))?;
            }
            ck.write(&path)
        };
        let h = std::thread::Builder::new()
            .name("covsim-checkpoint".into())
            .spawn(job)
            .map_err(|e| Error::thread("cannot start the checkpoint writer", e))?;
        self.pending = Some(h);
        Ok(())
    }
}

impl Drop for CheckpointWriter {
    /// A run dropped mid-way still leaves its last checkpoint whole.
    fn drop(&mut self) {
        let _ = self.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::{open_backend, BackendKind};
    use crate::output::run::{run, RunOptions};
    use crate::scene::Scene;

    /// The end checkpoint of a short run of the quick scene.
    fn a_checkpoint(dir: &std::path::Path) -> Checkpoint {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/quick.toml");
        let sc = Scene::load(&path).unwrap();
        let grid = sc.domain.grid();
        let mut field =
            open_backend(BackendKind::Cpu, grid, sc.target, sc.subdomain_side(), None).unwrap();
        let mut opts = RunOptions::new(dir.join("run"));
        opts.quiet = true;
        opts.t_max = Some(20.0);
        let stop = std::sync::atomic::AtomicBool::new(false);
        run(&sc, field.as_mut(), &opts, &stop).unwrap();
        Checkpoint::read(&opts.out_dir.join("checkpoint")).unwrap()
    }

    #[test]
    fn the_writer_writes_the_bytes_of_a_direct_write_and_reports_failures() {
        let tmp = tempfile::tempdir().unwrap();
        let ck = a_checkpoint(tmp.path());
        let direct = tmp.path().join("direct");
        ck.write(&direct).unwrap();
        // Through the writer, after syncing a file: the same bytes.
        let mut w = CheckpointWriter::default();
        let csv = tmp.path().join("run/metrics.csv");
        let files = vec![(File::open(&csv).unwrap(), csv)];
        let via = tmp.path().join("via");
        let size = ck.field.len();
        w.submit(ck, via.clone(), files).unwrap();
        w.wait().unwrap();
        assert_eq!(
            std::fs::read(&via).unwrap(),
            std::fs::read(&direct).unwrap()
        );
        assert!(size > 0);
        // A write that fails is reported by the next wait (or submit), with
        // the file's name, once.
        let bad = tmp.path().join("no such dir/checkpoint");
        w.submit(Checkpoint::read(&via).unwrap(), bad, Vec::new())
            .unwrap();
        let e = w.wait().unwrap_err().to_string();
        assert!(e.contains("no such dir"), "{e}");
        w.wait().unwrap();
        let bad = tmp.path().join("no such dir/checkpoint");
        w.submit(Checkpoint::read(&via).unwrap(), bad, Vec::new())
            .unwrap();
        let e = w
            .submit(Checkpoint::read(&via).unwrap(), via.clone(), Vec::new())
            .unwrap_err()
            .to_string();
        assert!(e.contains("no such dir"), "{e}");
        drop(w);
        assert!(Checkpoint::read(&via).is_ok());
    }
}
