//! The run-directory lock: one live process writes a run directory at a
//! time, whether `covsim run`, `covsim run --resume` or a sweep member.
//!
//! The lock is [`File::try_lock`] on `DIR/.covsim.lock` (an advisory
//! `flock(2)` on Linux, `LockFileEx` on Windows), held for as
//! long as the [`RunLock`] lives; the file names the holder (pid, host, start
//! time, command line) so that the refusal can say who it is. The kernel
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
        let text = holder_text();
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

/// `pid=… host=… since=… command=…`, one line.
fn holder_text() -> String {
    let since = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let command: Vec<String> = std::env::args().collect();
    format!(
        "pid={} host={} since={since} command={}\n",
        std::process::id(),
        hostname(),
        command.join(" ").replace('\n', " ")
    )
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

fn read_holder(f: &mut File) -> String {
    let mut s = String::new();
    let _ = f
        .seek(SeekFrom::Start(0))
        .and_then(|_| f.read_to_string(&mut s));
    s.lines()
        .next()
        .unwrap_or("")
        .trim()
        .chars()
        .take(400)
        .collect()
}

/// The value of `name=` in a holder line (values run to the next ` key=`;
/// the command runs to the end).
fn field<'a>(holder: &'a str, name: &str) -> Option<&'a str> {
    let start = holder.find(&format!("{name}="))? + name.len() + 1;
    let rest = &holder[start..];
    if name == "command" {
        return Some(rest);
    }
    Some(rest.split(' ').next().unwrap_or(""))
}

fn holder_alive(holder: &str) -> bool {
    let Some(pid) = field(holder, "pid").and_then(|p| p.parse::<i32>().ok()) else {
        return false; // empty or unreadable: nobody
    };
    if field(holder, "host") != Some(hostname().as_str()) {
        return true; // cannot tell; trust it
    }
    process_exists(pid)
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

fn locked(dir: &Path, holder: &str) -> Error {
    let who = match (field(holder, "pid"), field(holder, "host")) {
        (Some(pid), Some(host)) => {
            let cmd = field(holder, "command").unwrap_or("?");
            let since = field(holder, "since")
                .and_then(|s| s.parse::<u64>().ok())
                .map(|s| {
                    let now = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .map_or(s, |d| d.as_secs());
                    format!(" (running {} s)", now.saturating_sub(s))
                })
                .unwrap_or_default();
            format!("pid {pid} on {host}{since}: {cmd}")
        }
        _ => "a process that is starting or finishing".into(),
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

    #[test]
    fn a_dead_holders_text_is_not_a_lock() {
        let tmp = tempfile::tempdir().unwrap();
        // A holder line left by a process that no longer holds the flock.
        std::fs::write(
            tmp.path().join(FILE_NAME),
            format!(
                "pid=999999999 host={} since=0 command=covsim run x\n",
                hostname()
            ),
        )
        .unwrap();
        let _l = RunLock::acquire(tmp.path()).unwrap();
        let text = std::fs::read_to_string(tmp.path().join(FILE_NAME)).unwrap();
        assert!(
            text.starts_with(&format!("pid={} ", std::process::id())),
            "{text}"
        );
        // Another host's holder cannot be checked and is trusted.
        assert!(holder_alive(
            "pid=999999999 host=x-not-here since=0 command=c"
        ));
        let me = hostname();
        assert!(!holder_alive(&format!(
            "pid=999999999 host={me} since=0 command=c"
        )));
        let pid = std::process::id();
        assert!(holder_alive(&format!(
            "pid={pid} host={me} since=0 command=c"
        )));
        assert!(!holder_alive(""));
    }

    #[test]
    fn holder_fields_parse() {
        let h = "pid=12 host=n1 since=5 command=covsim run a b --out D";
        assert_eq!(field(h, "pid"), Some("12"));
        assert_eq!(field(h, "host"), Some("n1"));
        assert_eq!(field(h, "command"), Some("covsim run a b --out D"));
        let e = locked(Path::new("D"), h).to_string();
        assert!(e.starts_with("D: locked by pid 12 on n1 (running "), "{e}");
        assert!(e.contains(": covsim run a b --out D"), "{e}");
    }
}
