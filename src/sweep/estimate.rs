//! What a sweep's members will take on disk, printed before anything runs
//! and refused when the filesystem lacks it (`--ignore-disk` goes on).
//!
//! Per member, at most (every member running to its horizon):
//! `field.npy` and the checkpoint (4 bytes a voxel each, plus headers, the
//! subdomain sums and the state), and one `metrics.csv` row (about
//! 48 + 32 N bytes) and N `trajectory.csv` rows (about 260 bytes each) per
//! record interval. Measured: `quick` writes 93-byte metrics rows and
//! 215-byte trajectory rows, `paper-control` 111 and 247 bytes; members that
//! reach full coverage early take less (224 `quick` members took 173 MB,
//! 0.77 MB each, against this bound's 2.9 MB).

use std::path::Path;

use super::{MemberTask, Sweep, SweepOptions};
use crate::error::Error;
use crate::scene::Scene;

/// The most bytes one member of `scene` writes, recording every
/// `record_every` simulated seconds.
pub fn member_bytes(scene: &Scene, record_every: f64) -> u64 {
    let voxels = scene.domain.grid().len() as u64;
    let n = scene.agents.len() as u64;
    let subdomains = voxels / (scene.subdomain_side() as u64).pow(3).max(1);
    let field = 4 * voxels + 128;
    let checkpoint = 4 * voxels + 64 * subdomains + 2048 * n + 4096;
    let rows = (scene.time.t_max / record_every).ceil().max(0.0) as u64 + 2;
    let records = rows * ((48 + 32 * n) + 260 * n);
    field + checkpoint + records + 8192
}

/// Bytes free for this user on the filesystem holding `dir` (or its
/// nearest existing parent), where the system says (Unix's `statvfs`;
/// `None` elsewhere).
#[cfg(not(unix))]
pub fn free_bytes(_dir: &Path) -> Option<u64> {
    None
}

/// Bytes free for this user on the filesystem holding `dir` (or its
/// nearest existing parent), where the system says (Unix's `statvfs`;
/// `None` elsewhere).
#[cfg(unix)]
pub fn free_bytes(dir: &Path) -> Option<u64> {
    use std::os::unix::ffi::OsStrExt;
    let mut d = dir;
    while !d.exists() {
        d = d.parent()?;
    }
    let c = std::ffi::CString::new(d.as_os_str().as_bytes()).ok()?;
    let mut st = std::mem::MaybeUninit::<libc::statvfs>::uninit();
    // SAFETY: a valid C string and a pointer to writable memory of the right type.
    let r = unsafe { libc::statvfs(c.as_ptr(), st.as_mut_ptr()) };
    if r != 0 {
        return None;
    }
    // SAFETY: statvfs returned 0, so it filled the struct.
    let st = unsafe { st.assume_init() };
    // The field types differ between platforms (u32 on some 32-bit ones).
    #[allow(clippy::unnecessary_cast)]
    Some((st.f_bavail as u64).saturating_mul(st.f_frsize as u64))
}

/// `n` bytes for people.
pub fn human(n: u64) -> String {
    let x = n as f64;
    match n {
        0..=999_999 => format!("{:.0} kB", x / 1e3),
        1_000_000..=999_999_999 => format!("{:.1} MB", x / 1e6),
        _ => format!("{:.1} GB", x / 1e9),
    }
}

/// Print the plan's disk estimate for `tasks` (this shard's members) and
/// refuse when the filesystem of `out` lacks the space the members not
/// yet finished may take, unless `o.ignore_disk`.
pub fn check_disk(
    sweep: &Sweep,
    tasks: &[MemberTask],
    out: &Path,
    o: &SweepOptions,
) -> Result<(), Error> {
    let _ = sweep;
    let mut total = 0u64;
    let mut need = 0u64;
    let mut todo = 0usize;
    for t in tasks {
        let b = member_bytes(&t.scene, o.run.record_every);
        total += b;
        let done = crate::output::summary::Summary::read(&t.dir.join("summary.json"))
            .is_ok_and(|s| s.finished());
        if !done {
            need += b;
            todo += 1;
        }
    }
    let free = free_bytes(out);
    let free_text = free.map_or("free space unknown".into(), |f| {
        format!("{} free", human(f))
    });
    if !o.quiet {
        eprintln!(
            "plan: {} members, at most {} on disk ({} for the {todo} not finished; {free_text})",
            tasks.len(),
            human(total),
            human(need),
        );
    }
    match free {
        Some(f) if need > f && !o.ignore_disk => Err(Error::input(
            out,
            "--out",
            format!(
                "the {todo} members to run may write up to {} ({} each at most), the filesystem has {}; free space, use fewer members or a longer --record-every, or --ignore-disk to go on anyway",
                human(need),
                human(need / todo.max(1) as u64),
                human(f)
            ),
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_bounds_what_quick_writes() {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/quick.toml");
        let s = Scene::load(&p).unwrap();
        // quick: 32,000 voxels, 2 agents, 5,000 s recorded every second.
        let b = member_bytes(&s, 1.0);
        assert!(b > 2_600_000 && b < 3_600_000, "{b}");
        assert!(member_bytes(&s, 10.0) < b / 4);
        assert!(free_bytes(Path::new("/definitely/not/here")).is_some());
        assert_eq!(human(173_000_000), "173.0 MB");
    }
}
