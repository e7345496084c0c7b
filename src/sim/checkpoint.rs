//! Checkpoints: everything a run needs to continue bit for bit on the CPU
//! backend, in one versioned binary file `OUT/checkpoint`.
//!
//! A checkpoint holds the state at a step boundary *before* that step's
//! decision phase: the [`SimState`] (every field of every agent, the monitors,
//! the milestones and the RNG's position), the field `Q`, the backend's
//! incremental sums where it keeps any, the byte lengths of `metrics.csv` and
//! `trajectory.csv` up to the last row the run had recorded *before* that step,
//! and what identifies the run (covsim version, a fingerprint of the scene's
//! resolved parameters, the gradient quadrature, the horizon and the record
//! interval). Format 2 added the quadrature; format 3 replaced the FNV-1a 64
//! checksum (a byte at a time: ~20 ms per 16 MB field, several per cent of
//! a run that checkpoints every 600 s) with CRC-32; format 4 added each
//! agent's geodesic path and the obstacle clearance monitors (issue 27);
//! format 5 appends the controller's own state
//! (`sim::controller::ControlState`: a lawnmower's segments, the random
//! waypoints' generator, issue 28). Files of formats 1 (version 0.1,
//! midpoint only) to 4 are refused by the format check.
//!
//! Layout (all integers and floats little-endian, floats as their IEEE bits):
//!
//! ```text
//! "COVSIMCK"                 8 bytes, magic
//! format                     u32 (FORMAT_VERSION)
//! version                    u16 length + UTF-8, the covsim version that wrote it
//! body_len                   u64, bytes of the body below
//! body                       meta, state, field, sums (see `encode_body`)
//! checksum                   u32, CRC-32 (IEEE, as zlib) of every byte before it
//! "END."                     4 bytes
//! ```
//!
//! Reading checks, in order: magic, format, version, length (truncation),
//! the body's structure, the checksum; then [`Checkpoint::check_scene`]
//! checks the scene fingerprint and every shape against the scene. Every
//! refusal is an [`Error::Input`] naming the file and what is wrong.

use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::Path;

use super::state::{AgentState, SimState};
use crate::error::Error;
use crate::field::{Backend, IncrementalSums, Subdomains};
use crate::model::quadrature::Quadrature;
use crate::scene::Scene;

/// File name of the checkpoint in a run directory.
pub const FILE_NAME: &str = "checkpoint";
/// Magic bytes at the start of every checkpoint.
pub const MAGIC: &[u8; 8] = b"COVSIMCK";
/// Version of the layout; bumped on any change of it.
pub const FORMAT_VERSION: u32 = 5;
const TRAILER: &[u8; 4] = b"END.";

/// The covsim version this build writes and accepts.
pub fn covsim_version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

/// A checkpoint in memory.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// covsim version that wrote it.
    pub version: String,
    /// [`scene_fingerprint`] of the scene it was written for.
    pub fingerprint: u64,
    /// The quadrature of the gradient terms the run used (format 2 on).
    pub quadrature: Quadrature,
    /// The scene file of the original run, as `summary.json` names it.
    pub scene_source: String,
    /// Backend that wrote it (stored as `"cpu"` or `"gpu"`).
    pub backend: Backend,
    /// Horizon of the run, s (after any `--t-max`).
    pub t_max: f64,
    /// Record interval of the run, s.
    pub record_every: f64,
    /// Wall time spent up to the checkpoint, s (over every resumption).
    pub wall_seconds: f64,
    /// Byte lengths of `metrics.csv` and `trajectory.csv` to keep on resume.
    pub csv_bytes: [u64; 2],
    /// State before the decision phase of step `state.steps`.
    pub state: SimState,
    /// `(nz, ny, nx)` of the field.
    pub shape: [usize; 3],
    /// `Q` at `state.t`, C order.
    pub field: Vec<f32>,
    /// The backend's incremental sums, when it keeps any.
    pub sums: Option<IncrementalSums>,
}

/// FNV-1a 64.
#[derive(Clone, Copy)]
struct Fnv(u64);

impl Fnv {
    fn new() -> Fnv {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn update(&mut self, bytes: &[u8]) {
        let mut h = self.0;
        for &b in bytes {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        self.0 = h;
    }
}

/// Fingerprint of a scene's resolved parameters: everything but the file's
/// location, the initial field's path (the checkpoint carries `Q`) and the
/// horizon `t_max` (a resumed run may go further); obstacle and region
/// files count by their contents (CRC-32), wherever they lie. A scene
/// without obstacles and region fingerprints as before they existed. Comments and layout of
/// the file do not change it. It hashes the scene's canonical serialization
/// (JSON of the resolved scene, fields in declaration order, floats exact),
/// not its `Debug` text.
pub fn scene_fingerprint(scene: &Scene) -> u64 {
    let mut s = scene.clone();
    s.source = Default::default();
    s.initial = None;
    s.time.t_max = 0.0;
    // Carried and checked on its own, for a message that names it.
    s.quadrature = Quadrature::default();
    // Obstacle and region files count by their contents, not their paths.
    let files: Vec<std::path::PathBuf> = scene
        .obstacle_files()
        .iter()
        .map(|p| p.to_path_buf())
        .collect();
    for o in &mut s.obstacles {
        match o {
            crate::scene::ObstacleSpec::Occupancy(p)
            | crate::scene::ObstacleSpec::Mesh { path: p, .. } => *p = Default::default(),
            crate::scene::ObstacleSpec::Shape(_) => {}
        }
    }
    if let Some(crate::scene::RegionSpec::Mask(p)) = &mut s.region {
        *p = Default::default();
    }
    let text = serde_json::to_string(&s).unwrap_or_else(|e| format!("unserializable scene: {e}"));
    let mut h = Fnv::new();
    h.update(text.as_bytes());
    for f in files {
        // A file that cannot be read fingerprints as its error (the world's
        // build refuses it anyway).
        let digest = match std::fs::read(&f) {
            Ok(b) => crc32fast::hash(&b).to_le_bytes().to_vec(),
            Err(e) => e.to_string().into_bytes(),
        };
        h.update(&digest);
    }
    h.0
}

mod codec;
pub mod image;
use codec::{decode_state, encode_state, Dec, Enc, R};

/// Writer that hashes (CRC-32) what goes through it.
struct HashWriter<'a, W: Write> {
    w: &'a mut W,
    h: crc32fast::Hasher,
}

impl<W: Write> HashWriter<'_, W> {
    fn put(&mut self, b: &[u8]) -> std::io::Result<()> {
        self.h.update(b);
        self.w.write_all(b)
    }
}

/// Reader that hashes (CRC-32) what comes through it.
struct HashReader<R: Read> {
    r: R,
    h: crc32fast::Hasher,
}

impl<Rd: Read> HashReader<Rd> {
    fn get(&mut self, b: &mut [u8]) -> std::io::Result<()> {
        self.r.read_exact(b)?;
        self.h.update(b);
        Ok(())
    }
}

/// What [`Checkpoint::meta_and_state`] encodes, decoded.
struct Head {
    fingerprint: u64,
    quadrature: Quadrature,
    scene_source: String,
    backend: Backend,
    t_max: f64,
    record_every: f64,
    wall_seconds: f64,
    csv_bytes: [u64; 2],
    state: SimState,
}

impl Checkpoint {
    fn meta_and_state(&self) -> Vec<u8> {
        let mut e = Enc::default();
        e.u64(self.fingerprint);
        e.u64(self.quadrature.code() as u64);
        e.str(&self.scene_source);
        e.str(self.backend.as_str());
        e.f64(self.t_max);
        e.f64(self.record_every);
        e.f64(self.wall_seconds);
        e.u64(self.csv_bytes[0]);
        e.u64(self.csv_bytes[1]);
        encode_state(&mut e, &self.state);
        e.0
    }

    fn sums_bytes(&self) -> Vec<u8> {
        let mut e = Enc::default();
        match &self.sums {
            None => e.bool(false),
            Some(s) => {
                e.bool(true);
                e.f64_vec(&s.error);
                e.f64_vec(&s.covered);
            }
        }
        e.0
    }

    /// Write to `path` atomically (temporary file, then rename).
    pub fn write(&self, path: &Path) -> Result<(), Error> {
        crate::atomic::write_atomic(path, |w| self.write_to(w))
    }

    /// The bytes of [`Checkpoint::write`]'s file, in memory (what
    /// [`Checkpoint::from_bytes`] reads).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(64 + 4 * self.field.len());
        // Writing into a Vec cannot fail.
        let _ = self.write_to(&mut out);
        out
    }

    /// The file's bytes into `w`.
    fn write_to(&self, w: &mut impl Write) -> std::io::Result<()> {
        let head = self.meta_and_state();
        let sums = self.sums_bytes();
        let field_bytes = 24 + 4 * self.field.len() as u64;
        let body_len = 8 + head.len() as u64 + field_bytes + sums.len() as u64;
        let mut hw = HashWriter {
            w,
            h: crc32fast::Hasher::new(),
        };
        hw.put(MAGIC)?;
        hw.put(&FORMAT_VERSION.to_le_bytes())?;
        let v = self.version.as_bytes();
        hw.put(&(v.len() as u16).to_le_bytes())?;
        hw.put(v)?;
        hw.put(&body_len.to_le_bytes())?;
        hw.put(&(head.len() as u64).to_le_bytes())?;
        hw.put(&head)?;
        for s in self.shape {
            hw.put(&(s as u64).to_le_bytes())?;
        }
        let mut buf = Vec::with_capacity(1 << 16);
        for chunk in self.field.chunks(1 << 14) {
            buf.clear();
            for v in chunk {
                buf.extend_from_slice(&v.to_le_bytes());
            }
            hw.put(&buf)?;
        }
        hw.put(&sums)?;
        let sum = hw.h.finalize();
        hw.w.write_all(&sum.to_le_bytes())?;
        hw.w.write_all(TRAILER)
    }

    /// Read and structurally check the checkpoint at `path` (magic, format,
    /// version, length, checksum). Scene checks: [`Checkpoint::check_scene`].
    pub fn read(path: &Path) -> Result<Checkpoint, Error> {
        let bad = |key: &str, msg: String| Error::input(path, key, msg);
        let meta = std::fs::metadata(path).map_err(|e| {
            bad(
                "-",
                format!("cannot read the checkpoint ({e}); was the run started with this covsim?"),
            )
        })?;
        if !meta.is_file() {
            return Err(bad("-", "is not a regular file".into()));
        }
        let f = File::open(path).map_err(|e| bad("-", e.to_string()))?;
        Checkpoint::read_from(BufReader::with_capacity(1 << 16, f), meta.len(), path)
    }

    /// [`Checkpoint::read`] of the checkpoint held in `bytes`; `name` stands
    /// for the file in errors.
    pub fn from_bytes(bytes: &[u8], name: &Path) -> Result<Checkpoint, Error> {
        Checkpoint::read_from(bytes, bytes.len() as u64, name)
    }

    /// Read a checkpoint of `file_len` bytes from `reader`; `path` names it in errors.
    fn read_from(reader: impl Read, file_len: u64, path: &Path) -> Result<Checkpoint, Error> {
        let bad = |key: &str, msg: String| Error::input(path, key, msg);
        let mut r = HashReader {
            r: reader,
            h: crc32fast::Hasher::new(),
        };
        let short = |what: &str| {
            bad(
                "-",
                format!("truncated ({file_len} bytes): ends inside the {what}"),
            )
        };
        let mut magic = [0u8; 8];
        r.get(&mut magic).map_err(|_| {
            bad(
                "format",
                format!("not a covsim checkpoint ({file_len} bytes, no magic)"),
            )
        })?;
        if &magic != MAGIC {
            return Err(bad(
                "format",
                "not a covsim checkpoint (wrong magic bytes)".into(),
            ));
        }
        let mut b4 = [0u8; 4];
        r.get(&mut b4).map_err(|_| short("header"))?;
        let format = u32::from_le_bytes(b4);
        if format != FORMAT_VERSION {
            return Err(bad(
                "format",
                format!("checkpoint format {format}, this covsim reads format {FORMAT_VERSION}"),
            ));
        }
        let mut b2 = [0u8; 2];
        r.get(&mut b2).map_err(|_| short("header"))?;
        let vlen = u16::from_le_bytes(b2) as usize;
        let mut vb = vec![0u8; vlen];
        r.get(&mut vb).map_err(|_| short("header"))?;
        let version = String::from_utf8_lossy(&vb).into_owned();
        let printable = version.len() <= 40
            && version
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || ".-+_".contains(c));
        if !printable {
            return Err(bad(
                "version",
                format!("corrupt: the version field holds {vlen} bytes that are not a version"),
            ));
        }
        if version != covsim_version() {
            return Err(bad(
                "version",
                format!(
                    "written by covsim {version}, this is covsim {}; resume with that version",
                    covsim_version()
                ),
            ));
        }
        let mut b8 = [0u8; 8];
        r.get(&mut b8).map_err(|_| short("header"))?;
        let body_len = u64::from_le_bytes(b8);
        let header_len = 8 + 4 + 2 + vlen as u64 + 8;
        // The trailer: checksum and "END.".
        let want = header_len
            .checked_add(body_len)
            .and_then(|x| x.checked_add(4 + TRAILER.len() as u64));
        match want {
            Some(w) if w == file_len => {}
            Some(w) if w > file_len => {
                return Err(bad(
                    "-",
                    format!("truncated: {file_len} bytes, the header announces {w}"),
                ))
            }
            _ => {
                return Err(bad(
                    "-",
                    format!(
                    "corrupt: {file_len} bytes do not match the announced body of {body_len} bytes"
                ),
                ))
            }
        }
        let corrupt = |m: String| bad("-", format!("corrupt: {m}"));
        // Meta and state.
        r.get(&mut b8).map_err(|_| short("state"))?;
        let head_len = u64::from_le_bytes(b8);
        if head_len > body_len {
            return Err(corrupt(format!("a state of {head_len} bytes")));
        }
        let mut head = vec![0u8; head_len as usize];
        r.get(&mut head).map_err(|_| short("state"))?;
        let mut d = Dec { b: &head };
        let decoded = (|| -> R<_> {
            let head = Head {
                fingerprint: d.u64()?,
                quadrature: {
                    let c = d.u64()?;
                    u32::try_from(c)
                        .ok()
                        .and_then(Quadrature::from_code)
                        .ok_or_else(|| format!("unknown quadrature code {c}"))?
                },
                scene_source: d.str()?,
                backend: {
                    let b = d.str()?;
                    Backend::parse(&b).ok_or_else(|| format!("unknown backend {b:?}"))?
                },
                t_max: d.f64()?,
                record_every: d.f64()?,
                wall_seconds: d.f64()?,
                csv_bytes: [d.u64()?, d.u64()?],
                state: decode_state(&mut d)?,
            };
            if !d.b.is_empty() {
                return Err(format!("{} stray bytes after the state", d.b.len()));
            }
            Ok(head)
        })()
        .map_err(corrupt)?;
        // Field.
        let mut shape = [0usize; 3];
        for s in &mut shape {
            r.get(&mut b8).map_err(|_| short("field"))?;
            *s = u64::from_le_bytes(b8) as usize;
        }
        let n = (shape[0] as u128) * (shape[1] as u128) * (shape[2] as u128);
        let left = body_len
            .checked_sub(8 + head_len + 24)
            .ok_or_else(|| corrupt(format!("a state of {head_len} bytes leaves no field")))?;
        if n * 4 > left as u128 {
            return Err(corrupt(format!(
                "a field of shape {shape:?} does not fit in the file"
            )));
        }
        let n = n as usize;
        let mut field = Vec::with_capacity(n);
        let mut buf = vec![0u8; 1 << 16];
        while field.len() < n {
            let k = (n - field.len()).min(1 << 14);
            let b = &mut buf[..4 * k];
            r.get(b).map_err(|_| short("field"))?;
            field.extend(
                b.chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
            );
        }
        // Sums: the rest of the body.
        let rest = left - 4 * n as u64;
        let mut sb = vec![0u8; rest as usize];
        r.get(&mut sb).map_err(|_| short("sums"))?;
        let mut d = Dec { b: &sb };
        let sums = (|| -> R<_> {
            if !d.bool()? {
                return Ok(None);
            }
            let error = d.f64_vec()?;
            let covered = d.f64_vec()?;
            if !d.b.is_empty() {
                return Err(format!("{} stray bytes after the sums", d.b.len()));
            }
            Ok(Some(IncrementalSums { error, covered }))
        })()
        .map_err(corrupt)?;
        let computed = r.h.finalize();
        let mut trailer = [0u8; 8];
        r.r.read_exact(&mut trailer).map_err(|_| short("trailer"))?;
        let stored = u32::from_le_bytes(trailer[..4].try_into().unwrap_or([0; 4]));
        if &trailer[4..] != TRAILER || stored != computed {
            return Err(bad(
                "checksum",
                format!("corrupt: checksum {stored:08x} stored, {computed:08x} computed"),
            ));
        }
        Ok(Checkpoint {
            version,
            fingerprint: decoded.fingerprint,
            quadrature: decoded.quadrature,
            scene_source: decoded.scene_source,
            backend: decoded.backend,
            t_max: decoded.t_max,
            record_every: decoded.record_every,
            wall_seconds: decoded.wall_seconds,
            csv_bytes: decoded.csv_bytes,
            state: decoded.state,
            shape,
            field,
            sums,
        })
    }

    /// Check that this checkpoint (read from `path`) belongs to `scene`:
    /// the fingerprint, the number of agents, the field's shape and values,
    /// the subdomain count of the sums, the clock and the finiteness of the state.
    pub fn check_scene(&self, path: &Path, scene: &Scene) -> Result<(), Error> {
        let bad = |key: &str, msg: String| Error::input(path, key, msg);
        let fp = scene_fingerprint(scene);
        if fp != self.fingerprint {
            return Err(bad(
                "scene",
                format!(
                    "written for another scene (fingerprint {:016x}), not {} ({fp:016x})",
                    self.fingerprint,
                    scene.source.display()
                ),
            ));
        }
        if self.quadrature != scene.quadrature {
            return Err(bad(
                "coverage.quadrature",
                format!(
                    "the checkpoint was written under quadrature {:?}, the scene asks for {:?}: a run cannot change quadrature midway",
                    self.quadrature.name(),
                    scene.quadrature.name()
                ),
            ));
        }
        let st = &self.state;
        let n = scene.agents.len();
        if st.agents.len() != n || st.monitors.in_contact.len() != n * n {
            return Err(bad(
                "state",
                format!(
                    "holds {} agents ({} contact flags), the scene has {n}",
                    st.agents.len(),
                    st.monitors.in_contact.len()
                ),
            ));
        }
        let g = scene.domain.grid();
        let want = [g.n[2], g.n[1], g.n[0]];
        if self.shape != want || self.field.len() != g.len() {
            return Err(bad(
                "field",
                format!(
                    "shape {:?}, the scene's grid is {want:?} (nz, ny, nx)",
                    self.shape
                ),
            ));
        }
        if let Some(i) = self.field.iter().position(|v| !v.is_finite() || *v < 0.0) {
            return Err(bad(
                "field",
                format!(
                    "value {} at flat index {i} is not a finite non-negative number",
                    self.field[i]
                ),
            ));
        }
        let m = Subdomains::new(&g, scene.subdomain_side()).len();
        if let Some(s) = &self.sums {
            if s.error.len() != m || s.covered.len() != m {
                return Err(bad(
                    "sums",
                    format!(
                        "{} / {} subdomain sums, the scene has {m} subdomains",
                        s.error.len(),
                        s.covered.len()
                    ),
                ));
            }
        }
        let dt = scene.time.dt;
        if st.t != st.steps as f64 * dt {
            return Err(bad(
                "state",
                format!("time {} s is not {} steps of {dt} s", st.t, st.steps),
            ));
        }
        let finite = [st.t, st.e0, st.error, self.record_every, self.t_max]
            .iter()
            .all(|v| v.is_finite())
            && st.agents.iter().all(agent_finite);
        if !(finite && self.record_every > 0.0 && self.t_max > 0.0) {
            return Err(bad("state", "holds non-finite or invalid numbers".into()));
        }
        if let Some(i) = st
            .agents
            .iter()
            .position(|a| a.waypoint.is_some_and(|w| w >= m))
        {
            return Err(bad(
                "state",
                format!("agent {} has a waypoint outside the subdomains", i + 1),
            ));
        }
        Ok(())
    }
}

fn agent_finite(a: &AgentState) -> bool {
    let scalars = [
        a.hold_clock,
        a.wait_clock,
        a.gamma_acc,
        a.effort,
        a.e_hat,
        a.stall_ref.1,
    ];
    a.p.iter()
        .chain(&a.att)
        .chain(&a.p_star)
        .chain(&a.att_star)
        .chain(&a.time_in_mode)
        .chain(&a.stall_ref.0)
        .chain(&a.cmd.lin)
        .chain(&a.cmd.rates)
        .chain(&a.terms)
        .chain(&scalars)
        .chain(a.path.iter().flatten())
        .all(|v| v.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_fingerprint_follows_the_parameters_not_the_file() {
        let base = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/quick.toml");
        let sc = Scene::load(&base).unwrap();
        let f = scene_fingerprint(&sc);
        let mut other = sc.clone();
        other.source = "elsewhere.toml".into();
        other.time.t_max *= 2.0;
        assert_eq!(
            scene_fingerprint(&other),
            f,
            "location and horizon are not the scene"
        );
        let mut g = sc.clone();
        g.agents[1].gains[3] = f64::from_bits(g.agents[1].gains[3].to_bits() + 1);
        assert_ne!(
            scene_fingerprint(&g),
            f,
            "one ulp of one gain is another scene"
        );
        let mut p = sc.clone();
        p.planner.orientation_grid[0] += 1;
        assert_ne!(scene_fingerprint(&p), f);
    }

    #[test]
    fn rng_position_round_trips() {
        let mut a = ChaCha8Rng::seed_from_u64(42);
        for _ in 0..37 {
            let _: u32 = a.random();
        }
        let mut e = Enc::default();
        e.0.extend_from_slice(&a.get_seed());
        e.u64(a.get_stream());
        e.u128(a.get_word_pos());
        let mut d = Dec { b: &e.0 };
        let seed: [u8; 32] = d.arr().unwrap();
        let mut b = ChaCha8Rng::from_seed(seed);
        b.set_stream(d.u64().unwrap());
        b.set_word_pos(d.u128().unwrap());
        for _ in 0..100 {
            assert_eq!(a.random::<u64>(), b.random::<u64>());
            assert_eq!(a.random_range(0..7usize), b.random_range(0..7usize));
        }
    }

    #[test]
    fn decoder_refuses_lengths_beyond_the_body() {
        let mut e = Enc::default();
        e.u64(u64::MAX);
        let mut d = Dec { b: &e.0 };
        assert!(d.len(1).is_err());
        let mut d = Dec { b: &[2u8] };
        assert!(d.bool().is_err());
    }
}
