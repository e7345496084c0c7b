//! The run-directory lock: one live process writes a run directory at a
//! time, whether `covsim run`, `covsim run --resume` or a sweep member.
//!
//! The lock is [`File::try_lock`] on `DIR/.covsim.lock` (an advisory
//! `flock(2)` on Linux, `LockFileEx` on Windows), held for as
//! long as the [`RunLock`] lives; the file names the holder (a [`Holder`]:
//! pid, host, start time, command line, one line of JSON) so that the
//! refusal can say who it is. The kernel
//! drops the lock when its holder dies, however it dies, so a lock left by a
//! dead process is never in the way; only the holder's text stays in the
//! file until the next run overwrites it. On Linux, NFS (v4, or v3 with
//! `lockd`) turns `flock` into a byte-range lock that the server enforces,
//! so two sweeps on different nodes of a cluster exclude each other too.
//!
//! Where the filesystem cannot lock (`ENOLCK`, `EOPNOTSUPP`), the file is a
//! pid file instead: a holder on this host that no longer exists is taken
//! over; one on another host is trusted and named.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::Error;

/// Name of the lock file inside a run directory.
pub const FILE_NAME: &str = ".covsim.lock";

/// A held run-directory lock; dropping it releases the directory.
#[derive(Debug)]
pub struct RunLock {
    dir: PathBuf,
    file: File,
}

impl RunLock {
    /// Lock `dir` (which must exist) for this process, or fail with
    /// [`Error::Locked`] naming the live holder.
    pub fn acquire(dir: &Path) -> Result<RunLock, Error> {
        let path = dir.join(FILE_NAME);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(locked(dir, &read_holder(&mut file)));
            }
            Err(std::fs::TryLockError::Error(e)) if cannot_lock(&e) => {
                // No locks here: a pid file, checked by hand.
                let holder = read_holder(&mut file);
                if holder_alive(&holder) {
                    return Err(locked(dir, &holder));
                }
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(Error::io(&path, e)),
        }
        let text = Holder::me().to_line();
        (|| {
            file.set_len(0)?;
            file.seek(SeekFrom::Start(0))?;
            file.write_all(text.as_bytes())?;
            file.flush()
        })()
        .map_err(|e| Error::io(&path, e))?;
        Ok(RunLock {
            dir: dir.to_path_buf(),
            file,
        })
    }

    /// The locked directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Leave the file (removing it would let two processes lock two
        // different files of one name) but not the holder's name in it.
        let _ = self.file.set_len(0);
        // Closing the descriptor releases the lock.
    }
}

/// The filesystem has no locks (`ENOLCK`, `EOPNOTSUPP`, `ENOSYS` on Unix).
fn cannot_lock(e: &std::io::Error) -> bool {
    #[cfg(unix)]
    if matches!(
        e.raw_os_error(),
        Some(libc::ENOLCK) | Some(libc::EOPNOTSUPP) | Some(libc::ENOSYS)
    ) {
        return true;
    }
    e.kind() == std::io::ErrorKind::Unsupported
}

/// Who holds a run directory: the lock file's text, one line of JSON,
/// written by the holder and read back by the refusal of the next.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Holder {
    /// Its process id.
    pub pid: u32,
    /// Its host ([`hostname`]).
    pub host: String,
    /// When it took the lock, s since the Unix epoch.
    pub since: u64,
    /// Its command line, on one line.
    pub command: String,
}

impl Holder {
    /// This process, now.
    pub fn me() -> Holder {
        let since = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let command: Vec<String> = std::env::args().collect();
        Holder {
            pid: std::process::id(),
            host: hostname(),
            since,
            command: command.join(" ").replace(['\n', '\r'], " "),
        }
    }

    /// The lock file's text.
    pub fn to_line(&self) -> String {
        let mut s = serde_json::to_string(self).unwrap_or_default();
        s.push('\n');
        s
    }

    /// The holder a lock file's text names (`None`: empty or unreadable,
    /// nobody).
    pub fn parse(text: &str) -> Option<Holder> {
        serde_json::from_str(text.lines().next()?).ok()
    }
}

/// This machine's name, as `gethostname(2)` gives it (`COMPUTERNAME`
/// off Unix).
pub fn hostname() -> String {
    #[cfg(unix)]
    {
        let mut buf = [0u8; 256];
        // SAFETY: the buffer is valid for its length; gethostname NUL-terminates
        // within it when the name fits, and we stop at the first NUL.
        let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
        if r != 0 {
            return "?".into();
        }
        let n = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }
    #[cfg(not(unix))]
    {
        std::env::var("COMPUTERNAME").unwrap_or_else(|_| "?".into())
    }
}

/// The holder `f` names, if any (at most 64 KiB of it read).
fn read_holder(f: &mut File) -> Option<Holder> {
    let mut s = String::new();
    let _ = f
        .seek(SeekFrom::Start(0))
        .and_then(|_| f.take(1 << 16).read_to_string(&mut s));
    Holder::parse(&s)
}

fn holder_alive(holder: &Option<Holder>) -> bool {
    let Some(h) = holder else {
        return false; // empty or unreadable: nobody
    };
    if h.host != hostname() {
        return true; // cannot tell; trust it
    }
    i32::try_from(h.pid).is_ok_and(process_exists)
}

/// Whether process `pid` of this host exists (signal 0); off Unix it
/// cannot be told, and the holder is trusted.
fn process_exists(pid: i32) -> bool {
    #[cfg(unix)]
    {
        // SAFETY: signal 0 only checks that the process exists.
        let r = unsafe { libc::kill(pid, 0) };
        r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
    }
    #[cfg(not(unix))]
    {
        let _ = pid;
        true
    }
}

fn locked(dir: &Path, holder: &Option<Holder>) -> Error {
    let who = match holder {
        Some(h) => {
            let now = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(h.since, |d| d.as_secs());
            let cmd: String = h.command.chars().take(400).collect();
            format!(
                "pid {} on {} (running {} s): {cmd}",
                h.pid,
                h.host,
                now.saturating_sub(h.since)
            )
        }
        None => "a process that is starting or finishing".into(),
    };
    Error::Locked {
        dir: dir.to_path_buf(),
        holder: who,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_and_names_the_holder_until_the_first_drops() {
        let tmp = tempfile::tempdir().unwrap();
        let a = RunLock::acquire(tmp.path()).unwrap();
        let e = RunLock::acquire(tmp.path()).unwrap_err();
        let msg = e.to_string();
        assert!(e.is_input(), "{msg}");
        assert!(
            msg.contains(&format!("pid {} on {}", std::process::id(), hostname())),
            "{msg}"
        );
        assert!(!msg.contains('\n'), "{msg}");
        drop(a);
        // Released: the file stays, empty, and the directory can be locked again.
        assert_eq!(
            std::fs::read_to_string(tmp.path().join(FILE_NAME)).unwrap(),
            ""
        );
        let b = RunLock::acquire(tmp.path()).unwrap();
        assert_eq!(b.dir(), tmp.path());
    }

    fn holder(pid: u32, host: &str) -> Option<Holder> {
        Some(Holder {
            pid,
            host: host.into(),
            since: 0,
            command: "c".into(),
        })
    }

    #[test]
    fn a_dead_holders_text_is_not_a_lock() {
        let tmp = tempfile::tempdir().unwrap();
        // A holder line left by a process that no longer holds the flock.
        let dead = Holder {
            command: "covsim run x".into(),
            ..holder(999_999_999, &hostname()).unwrap()
        };
        std::fs::write(tmp.path().join(FILE_NAME), dead.to_line()).unwrap();
        let _l = RunLock::acquire(tmp.path()).unwrap();
        let text = std::fs::read_to_string(tmp.path().join(FILE_NAME)).unwrap();
        assert!(
            text.starts_with(&format!("{{\"pid\":{},", std::process::id())),
            "{text}"
        );
        assert_eq!(Holder::parse(&text).unwrap().pid, std::process::id());
        // Another host's holder cannot be checked and is trusted.
        assert!(holder_alive(&holder(999_999_999, "x-not-here")));
        let me = hostname();
        assert!(!holder_alive(&holder(999_999_999, &me)));
        assert!(holder_alive(&holder(std::process::id(), &me)));
        assert!(!holder_alive(&None));
        assert_eq!(Holder::parse(""), None);
        assert_eq!(Holder::parse("pid=12 host=n1"), None);
    }

    #[test]
    fn the_refusal_names_the_holder() {
        let h = Holder {
            pid: 12,
            host: "n1".into(),
            since: 5,
            command: "covsim run a b --out D".into(),
        };
        assert_eq!(Holder::parse(&h.to_line()), Some(h.clone()));
        let e = locked(Path::new("D"), &Some(h)).to_string();
        assert!(e.starts_with("D: locked by pid 12 on n1 (running "), "{e}");
        assert!(e.contains(": covsim run a b --out D"), "{e}");
    }
}
