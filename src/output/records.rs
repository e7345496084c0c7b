//! `metrics.csv` and `trajectory.csv`, streamed as the run goes.
//!
//! The writer counts the bytes of every row, so that a checkpoint can store
//! how much of each file belongs to the run; a resumed run cuts the files
//! back to those lengths (dropping rows written after the checkpoint) and
//! appends from there.
//!
//! The rows are [`super::rows`]' serde types, written by the `csv` crate
//! into a buffer of this writer's, whose bytes go to the file and the count.

use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::rows::{self, AgentNo, Lenient, MetricsRow, ModeCell, Num, TrajectoryRow};
use crate::error::Error;
use crate::sim::state::SimState;

/// The two CSV streams of a run.
pub struct Records {
    metrics: BufWriter<File>,
    trajectory: BufWriter<File>,
    paths: [PathBuf; 2],
    bytes: [u64; 2],
    /// The rows of one record as the `csv` crate wrote them.
    scratch: Vec<u8>,
}

fn open(path: &Path, append: bool) -> Result<BufWriter<File>, Error> {
    let f = if append {
        OpenOptions::new().append(true).open(path)
    } else {
        File::create(path)
    }
    .map_err(|e| Error::io(path, e))?;
    Ok(BufWriter::with_capacity(1 << 16, f))
}

impl Records {
    /// Create (or, with `append`, reopen) the files in `dir` for `n` agents.
    pub fn create(dir: &Path, n: usize, append: bool) -> Result<Records, Error> {
        let mp = dir.join("metrics.csv");
        let tp = dir.join("trajectory.csv");
        let mut bytes = [0u64; 2];
        if append {
            for (b, p) in bytes.iter_mut().zip([&mp, &tp]) {
                *b = std::fs::metadata(p).map_err(|e| Error::io(p, e))?.len();
            }
        }
        let mut r = Records {
            metrics: open(&mp, append)?,
            trajectory: open(&tp, append)?,
            paths: [mp, tp],
            bytes,
            scratch: Vec::new(),
        };
        if !append {
            r.put(0, |w| w.write_record(MetricsRow::header(n)))?;
            r.put(1, |w| w.write_record(TrajectoryRow::columns()))?;
        }
        Ok(r)
    }

    /// Reopen the files in `dir` for appending after cutting them to the
    /// lengths `bytes` (metrics, trajectory) stored in `checkpoint`. A file
    /// that is missing or shorter than its length is an [`Error::Input`].
    pub fn resume(dir: &Path, bytes: [u64; 2], checkpoint: &Path) -> Result<Records, Error> {
        let mp = dir.join("metrics.csv");
        let tp = dir.join("trajectory.csv");
        for (p, &b) in [&mp, &tp].into_iter().zip(&bytes) {
            let name = p.file_name().unwrap_or_default().to_string_lossy();
            let f = OpenOptions::new().write(true).open(p).map_err(|e| {
                Error::input(
                    checkpoint,
                    "-",
                    format!("cannot reopen {} to append ({e})", p.display()),
                )
            })?;
            let len = f.metadata().map_err(|e| Error::io(p, e))?.len();
            if len < b {
                return Err(Error::input(
                    checkpoint,
                    "-",
                    format!(
                        "{name} has {len} bytes, fewer than the {b} the checkpoint recorded: it was cut or replaced"
                    ),
                ));
            }
            f.set_len(b).map_err(|e| Error::io(p, e))?;
            f.sync_all().map_err(|e| Error::io(p, e))?;
        }
        Ok(Records {
            metrics: open(&mp, true)?,
            trajectory: open(&tp, true)?,
            paths: [mp, tp],
            bytes,
            scratch: Vec::new(),
        })
    }

    /// Write what `write` gives the `csv` crate to file `which` (0 metrics,
    /// 1 trajectory), counting its bytes.
    fn put(
        &mut self,
        which: usize,
        write: impl FnOnce(&mut csv::Writer<&mut Vec<u8>>) -> csv::Result<()>,
    ) -> Result<(), Error> {
        let path = &self.paths[which];
        self.scratch.clear();
        let mut w = rows::writer(&mut self.scratch);
        write(&mut w)
            .map_err(std::io::Error::from)
            .and_then(|()| w.flush())
            .map_err(|e| Error::io(path, e))?;
        drop(w);
        let file = if which == 0 {
            &mut self.metrics
        } else {
            &mut self.trajectory
        };
        file.write_all(&self.scratch)
            .map_err(|e| Error::io(path, e))?;
        self.bytes[which] += self.scratch.len() as u64;
        Ok(())
    }

    /// Bytes written so far to `metrics.csv` and `trajectory.csv` (header included).
    pub fn bytes(&self) -> [u64; 2] {
        self.bytes
    }

    /// Append the rows of time `st.t` (state at `t`, command over `[t, t+dt)`).
    pub fn record(&mut self, st: &SimState, margin: f64) -> Result<(), Error> {
        let metrics = MetricsRow {
            t: Num(st.t),
            error_norm: Num(st.error_norm()),
            min_separation_margin: Lenient(margin),
            agents: st
                .agents
                .iter()
                .map(|a| (ModeCell(a.mode), Num(a.effort)))
                .collect(),
        };
        self.put(0, |w| w.serialize(&metrics))?;
        self.put(1, |w| {
            for (i, a) in st.agents.iter().enumerate() {
                let (p, att, c) = (a.p, a.att, &a.cmd);
                w.serialize(TrajectoryRow {
                    t: Num(st.t),
                    agent: AgentNo(i + 1),
                    mode: ModeCell(a.mode),
                    x: Num(p[0]),
                    y: Num(p[1]),
                    z: Num(p[2]),
                    phi: Num(att[0]),
                    theta: Num(att[1]),
                    psi: Num(att[2]),
                    u: Num(c.lin[0]),
                    v: Num(c.lin[1]),
                    w: Num(c.lin[2]),
                    q: Num(c.rates[0]),
                    r: Num(c.rates[1]),
                    s: Num(c.rates[2]),
                    e_hat: Lenient(a.e_hat),
                })?;
            }
            Ok(())
        })
    }

    /// Flush both files to the OS.
    pub fn flush(&mut self) -> Result<(), Error> {
        self.metrics
            .flush()
            .map_err(|e| Error::io(&self.paths[0], e))?;
        self.trajectory
            .flush()
            .map_err(|e| Error::io(&self.paths[1], e))
    }

    /// Flush both files to the OS and return handles to them, for a
    /// checkpoint writer to put them on disk before the checkpoint that
    /// counts their bytes ([`super::ckwriter`]).
    pub(crate) fn flush_for_sync(&mut self) -> Result<super::ckwriter::SyncFiles, Error> {
        self.flush()?;
        [&self.metrics, &self.trajectory]
            .into_iter()
            .zip(&self.paths)
            .map(|(w, p)| {
                let f = w.get_ref().try_clone().map_err(|e| Error::io(p, e))?;
                Ok((f, p.clone()))
            })
            .collect()
    }

    /// Flush both files and ask the OS to put them on disk (before a
    /// checkpoint that counts their bytes).
    pub fn sync(&mut self) -> Result<(), Error> {
        self.flush()?;
        for (w, p) in [
            (&self.metrics, &self.paths[0]),
            (&self.trajectory, &self.paths[1]),
        ] {
            w.get_ref().sync_data().map_err(|e| Error::io(p, e))?;
        }
        Ok(())
    }
}
