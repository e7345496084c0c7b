//! SHA-256 content digests, as lowercase hex (the text `sha256sum` prints):
//! of bytes, of a file (streamed), and of a set of files read once each
//! ([`FileDigests`]). A shared utility below every layer, like `atomic`.
//!
//! Used for what must not change unnoticed: the checksums of a run's
//! outputs in `summary.json` (`output::verify`) and the content hash of a
//! sweep member's scene and the files it references in `plan.json`
//! (`scene::Scene::content_hash`).

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

/// SHA-256 of `bytes`, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// SHA-256 of a file's bytes, hex, and its length in bytes.
pub fn file_sha256(path: &Path) -> std::io::Result<(u64, String)> {
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut len = 0u64;
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
        len += n as u64;
    }
    Ok((len, hex(&h.finalize())))
}

/// An incremental SHA-256 of several parts.
#[derive(Clone, Default)]
pub struct Hasher(Sha256);

impl Hasher {
    /// A new, empty hash.
    pub fn new() -> Hasher {
        Hasher::default()
    }

    /// Add `part`, preceded by its length, so that no two sequences of
    /// parts hash alike by shifting bytes from one part to the next.
    pub fn part(&mut self, part: &[u8]) -> &mut Hasher {
        self.0.update((part.len() as u64).to_le_bytes());
        self.0.update(part);
        self
    }

    /// The hash, hex.
    pub fn finish(&self) -> String {
        hex(&self.0.clone().finalize())
    }
}

/// The digests of files, each read once however often it is asked for
/// (the members of a sweep share their referenced files).
#[derive(Debug, Default)]
pub struct FileDigests(HashMap<PathBuf, String>);

impl FileDigests {
    /// An empty cache.
    pub fn new() -> FileDigests {
        FileDigests::default()
    }

    /// The SHA-256 of `path`'s bytes, hex.
    pub fn get(&mut self, path: &Path) -> std::io::Result<String> {
        if let Some(d) = self.0.get(path) {
            return Ok(d.clone());
        }
        let (_, d) = file_sha256(path)?;
        self.0.insert(path.to_path_buf(), d.clone());
        Ok(d)
    }

    /// Every file read so far and its digest, sorted by path.
    pub fn files(&self) -> Vec<(PathBuf, String)> {
        let mut v: Vec<_> = self.0.iter().map(|(p, d)| (p.clone(), d.clone())).collect();
        v.sort();
        v
    }
}

fn hex(b: &[u8]) -> String {
    use std::fmt::Write;
    b.iter()
        .fold(String::with_capacity(2 * b.len()), |mut s, x| {
            let _ = write!(s, "{x:02x}");
            s
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn digests_are_those_of_sha256sum() {
        // FIPS 180-2's examples.
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f");
        std::fs::write(&p, vec![7u8; 3 << 20]).unwrap();
        let (len, d) = file_sha256(&p).unwrap();
        assert_eq!(len, 3 << 20);
        assert_eq!(d, sha256_hex(&vec![7u8; 3 << 20]));
        let mut c = FileDigests::new();
        assert_eq!(c.get(&p).unwrap(), d);
        std::fs::write(&p, b"changed").unwrap();
        assert_eq!(c.get(&p).unwrap(), d, "read once");
        // Parts are length-prefixed.
        let a = Hasher::new().part(b"ab").part(b"c").finish();
        let b = Hasher::new().part(b"a").part(b"bc").finish();
        assert_ne!(a, b);
    }
}
