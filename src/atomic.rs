//! Atomic file writes: write to a temporary file beside the target, flush,
//! then rename, so that a crash never leaves a half-written output. The
//! temporary file's name holds the process id and a counter, so that
//! processes (e.g. the shards of a sweep writing `plan.json`) or threads
//! writing one target at once never share one: the last rename wins, and
//! every reader sees one whole version.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::Error;

/// Write `path` atomically with `fill`, which receives a buffered writer.
pub fn write_atomic(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), Error> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let tmp: PathBuf = {
        let mut name = path.file_name().unwrap_or_default().to_os_string();
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        name.push(format!(".{}-{n}.tmp", std::process::id()));
        path.with_file_name(name)
    };
    let res = (|| {
        let f = File::create(&tmp)?;
        let mut w = BufWriter::new(f);
        fill(&mut w)?;
        w.flush()?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    res.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e)
    })
}
