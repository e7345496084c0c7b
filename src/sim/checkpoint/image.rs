//! A whole [`Simulation`] in bytes, between any two calls: what Python's
//! `pickle` of a `covsim.Simulation` carries.
//!
//! A checkpoint holds a run at a step boundary before the decision; a
//! simulation may also stand between [`Simulation::decide`] and
//! [`Simulation::advance`] (an external controller's commands in it). The
//! image is the checkpoint of the state before that decision and, when the
//! instant is decided, the decided state itself (commands as overridden),
//! its separation margin and its stop reason, so that the copy goes on
//! exactly where the original stood, bit for bit on the CPU backend.
//!
//! Layout: `"COVSIMIM"`, the checkpoint's file (u64 length, then its bytes,
//! [`Checkpoint::to_bytes`]), the interrupt flag, then a flag and, when set,
//! the decided state, the margin and the stop code (0 none, 1 full
//! coverage, 2 `t_max`, 3 interrupted).

use std::path::Path;

use super::codec::{decode_state, encode_state, Dec, Enc};
use super::Checkpoint;
use crate::error::Error;
use crate::sim::state::{SimState, StopReason};

/// Magic bytes of an image.
pub const MAGIC: &[u8; 8] = b"COVSIMIM";

/// The decision a simulation stands on, not yet advanced.
#[derive(Clone, Debug)]
pub struct Decided {
    /// The state after the decision (the commands of `[t, t + dt)`).
    pub state: SimState,
    /// The separation margin of the decision.
    pub margin: f64,
    /// The stop rule that held, if any.
    pub stopped: Option<StopReason>,
}

/// A simulation between two calls.
#[derive(Clone, Debug)]
pub struct SimImage {
    /// The state before the current instant's decision (or the current state
    /// when it is not decided), the field, the sums and the horizon.
    pub checkpoint: Checkpoint,
    /// Whether an interrupt was requested.
    pub interrupt: bool,
    /// The current instant's decision, when it is decided.
    pub decided: Option<Decided>,
}

fn stop_code(r: Option<StopReason>) -> u8 {
    match r {
        None => 0,
        Some(StopReason::FullCoverage) => 1,
        Some(StopReason::TMax) => 2,
        Some(StopReason::Interrupted) => 3,
    }
}

impl SimImage {
    /// The image as bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let ck = self.checkpoint.to_bytes();
        let mut e = Enc::default();
        e.0.extend_from_slice(MAGIC);
        e.u64(ck.len() as u64);
        e.0.extend_from_slice(&ck);
        e.bool(self.interrupt);
        e.bool(self.decided.is_some());
        if let Some(d) = &self.decided {
            encode_state(&mut e, &d.state);
            e.f64(d.margin);
            e.u8(stop_code(d.stopped));
        }
        e.0
    }

    /// An image from [`SimImage::to_bytes`]; `name` stands for the bytes in
    /// errors (every refusal is an [`Error::Input`]).
    pub fn from_bytes(bytes: &[u8], name: &Path) -> Result<SimImage, Error> {
        let bad =
            |m: String| Error::input(name, "-", format!("not a covsim simulation image: {m}"));
        if bytes.len() < 16 || &bytes[..8] != MAGIC {
            return Err(bad("no magic bytes".into()));
        }
        let mut d = Dec { b: &bytes[8..] };
        let n = d.len(1).map_err(bad)?;
        let checkpoint = Checkpoint::from_bytes(d.take(n).map_err(bad)?, name)?;
        let rest = (|| {
            let interrupt = d.bool()?;
            let decided = if d.bool()? {
                let state = decode_state(&mut d)?;
                let margin = d.f64()?;
                let stopped = match d.u8()? {
                    0 => None,
                    1 => Some(StopReason::FullCoverage),
                    2 => Some(StopReason::TMax),
                    3 => Some(StopReason::Interrupted),
                    c => return Err(format!("unknown stop code {c}")),
                };
                Some(Decided {
                    state,
                    margin,
                    stopped,
                })
            } else {
                None
            };
            if !d.b.is_empty() {
                return Err(format!("{} stray bytes at the end", d.b.len()));
            }
            Ok((interrupt, decided))
        })()
        .map_err(bad)?;
        Ok(SimImage {
            checkpoint,
            interrupt: rest.0,
            decided: rest.1,
        })
    }
}
