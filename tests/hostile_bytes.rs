//! Hostile bytes for the binary readers: mutated and random checkpoints and
//! `.npy` files give an error that names the file, never a panic. Half of
//! the mutated checkpoints get their checksum recomputed, so that the
//! structural checks behind it are reached too. Each property states how many
//! cases ran.

use crate::trust_util;

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

use covsim::sim::checkpoint::Checkpoint;
use proptest::prelude::*;
use trust_util::*;

const CASES: u32 = 400;

/// A real checkpoint and `field.npy` of the quick scene (2 s).
fn originals() -> &'static (Vec<u8>, Vec<u8>) {
    static BYTES: OnceLock<(Vec<u8>, Vec<u8>)> = OnceLock::new();
    BYTES.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join("run");
        run_ok(&scene("quick.toml"), &out, &["--t-max", "2"]);
        (
            std::fs::read(out.join("checkpoint")).unwrap(),
            std::fs::read(out.join("field.npy")).unwrap(),
        )
    })
}

/// `bytes` with `edits` (position fraction, value) written, cut to `keep`
/// (fraction of the length, 1 = all).
fn mutate(bytes: &[u8], edits: &[(f64, u8)], keep: f64) -> Vec<u8> {
    let mut b = bytes.to_vec();
    for &(at, v) in edits {
        let i = ((at * b.len() as f64) as usize).min(b.len() - 1);
        b[i] = v;
    }
    let n = ((keep * b.len() as f64) as usize).min(b.len());
    b.truncate(n);
    b
}

static CK_CASES: AtomicUsize = AtomicUsize::new(0);
static NPY_CASES: AtomicUsize = AtomicUsize::new(0);
static RANDOM_CASES: AtomicUsize = AtomicUsize::new(0);

fn edits() -> impl Strategy<Value = Vec<(f64, u8)>> {
    // Bias towards the header, where the structure is.
    proptest::collection::vec((prop_oneof![0.0..0.01f64, 0.0..1.0f64], any::<u8>()), 1..6)
}

fn keep() -> impl Strategy<Value = f64> {
    prop_oneof![Just(1.0), 0.0..1.0f64]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, ..ProptestConfig::default() })]

    #[test]
    fn mutated_checkpoints_are_refused_or_read_never_panic(
        e in edits(), k in keep(), fix_checksum in any::<bool>()
    ) {
        CK_CASES.fetch_add(1, Ordering::Relaxed);
        let (ck, _) = originals();
        let mut b = mutate(ck, &e, k);
        if fix_checksum && b.len() >= 8 && b.len() == ck.len() {
            // The trailer: CRC-32 of every byte before it, then "END.".
            let n = b.len() - 8;
            let h = crc32fast::hash(&b[..n]);
            b[n..n + 4].copy_from_slice(&h.to_le_bytes());
        }
        let name = Path::new("mutated-checkpoint");
        match Checkpoint::from_bytes(&b, name) {
            Ok(c) => prop_assert!(c.field.iter().all(|v| v.is_finite()) || fix_checksum),
            Err(err) => {
                prop_assert!(err.is_input(), "{err}");
                let m = err.to_string();
                prop_assert!(m.starts_with("mutated-checkpoint: "), "{m}");
                prop_assert!(!m.contains('\n'), "{m}");
            }
        }
    }

    #[test]
    fn mutated_npy_files_are_refused_or_read_never_panic(e in edits(), k in keep()) {
        NPY_CASES.fetch_add(1, Ordering::Relaxed);
        let (_, npy) = originals();
        let b = mutate(npy, &e, k);
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("mutated.npy");
        std::fs::write(&p, &b).unwrap();
        if let Ok((shape, data)) = covsim::output::npy::read_f32(&p) {
            let n: usize = shape.iter().product();
            prop_assert_eq!(n, data.len());
        }
    }

    #[test]
    fn random_bytes_are_refused(b in proptest::collection::vec(any::<u8>(), 0..400)) {
        RANDOM_CASES.fetch_add(1, Ordering::Relaxed);
        let e = Checkpoint::from_bytes(&b, Path::new("random")).unwrap_err();
        prop_assert!(e.is_input() && e.to_string().starts_with("random: "), "{e}");
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("random.npy");
        std::fs::write(&p, &b).unwrap();
        prop_assert!(covsim::output::npy::read_f32(&p).is_err());
    }
}

#[test]
fn the_properties_ran_their_cases() {
    // Runs after (or alongside) the properties in this binary: run them here
    // again if the harness scheduled this first, then count.
    mutated_checkpoints_are_refused_or_read_never_panic();
    mutated_npy_files_are_refused_or_read_never_panic();
    random_bytes_are_refused();
    let (c, n, r) = (
        CK_CASES.load(Ordering::Relaxed),
        NPY_CASES.load(Ordering::Relaxed),
        RANDOM_CASES.load(Ordering::Relaxed),
    );
    eprintln!("hostile bytes: {c} checkpoint, {n} npy and {r} random cases");
    assert!(c >= CASES as usize && n >= CASES as usize && r >= CASES as usize);
}

/// The trailer is a CRC-32 of every byte before it, then `END.`: a byte of
/// the field changed is refused for its checksum, and read (with just that
/// value changed) once the CRC-32 is recomputed. Fails when the checksum,
/// its place or its width changes, and so keeps the properties above honest
/// (their recomputed checksums reach the checks behind it).
#[test]
fn a_field_edit_with_its_checksum_recomputed_is_read() {
    let (ck, _) = originals();
    let name = Path::new("edited");
    let before = Checkpoint::from_bytes(ck, name).unwrap();
    let mut b = ck.clone();
    let at = b.len() * 3 / 5; // in the field, the bulk of the file
    b[at] ^= 0x01;
    let e = Checkpoint::from_bytes(&b, name).unwrap_err();
    assert!(e.to_string().contains("checksum"), "{e}");
    let n = b.len() - 8;
    let h = crc32fast::hash(&b[..n]);
    b[n..n + 4].copy_from_slice(&h.to_le_bytes());
    let after = Checkpoint::from_bytes(&b, name).unwrap();
    let changed = (before.field.iter().zip(&after.field))
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count();
    assert_eq!(changed, 1);
}
