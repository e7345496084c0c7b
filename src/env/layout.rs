//! The observation and the global state as flat `f32` vectors: their parts,
//! in order, and true bounds for every component.
//!
//! Observation of agent `i` (each part's bounds hold for every state):
//!
//! | part | size | what | bounds |
//! |---|---|---|---|
//! | `position` | 3 | `(p − D.min)/(D.max − D.min)` | `[0, 1]` |
//! | `attitude` | 6 | `sin, cos` of `Φ`, `Θ`, `Ψ` | `[−1, 1]` |
//! | `mode` | 4 | one-hot over local, global, scan, hold | `[0, 1]` |
//! | `terms` | 7 | `tanh` of `ê, a0 … a5` over their reference scales ([`super::spec::TermScales`]) | `[−1, 1]` |
//! | `time` | 1 | the share of the episode's steps left | `[0, 1]` |
//! | `neighbours` | `4k` | the `k` nearest others: body-frame offset over `R_i`, flag `d ≤ R_i` | `±diag(D)/R_i`, `[0, 1]` |
//! | `patch` | `C p³` | per channel ([`PATCH_CHANNELS`], [`patch_channels`]), `p³` samples on a body-frame cube of half-side `R_i` | `[0, 1]` |
//!
//! The global state (centralised critics): every agent's `position`,
//! `attitude`, `mode` and `terms`, agent after agent, then `time`, then
//! `coverage`: `∫_{D_j} min(Q, C*) / (C* |D_j|)` of every subdomain `j`,
//! in `[0, 1]`.

/// The patch's channels of a scene without obstacles or region, in order:
/// each is `p³` samples in `[0, 1]`. `coverage`: `min(Q, C*)/C*` (1 outside
/// the domain: nothing to cover).
pub const PATCH_CHANNELS: [&str; 1] = ["coverage"];

/// The patch's channels among obstacles (a scene with `[[obstacles]]` or a
/// `[coverage] region`), in order, each `p³` samples in `[0, 1]`:
/// `coverage` reads `min(Q, C*)/C*` on the voxels that carry error and 1
/// wherever there is nothing to cover (outside the domain, solid voxels,
/// voxels outside the region or uncoverable: as `E` counts them); `solid`
/// reads 1 on a solid voxel or outside the domain (where no agent can go),
/// else 0.
pub const PATCH_CHANNELS_CLUTTER: [&str; 2] = ["coverage", "solid"];

/// The patch's channels of a scene: [`PATCH_CHANNELS_CLUTTER`] when it has
/// obstacles or a region, else [`PATCH_CHANNELS`].
pub fn patch_channels(clutter: bool) -> &'static [&'static str] {
    if clutter {
        &PATCH_CHANNELS_CLUTTER
    } else {
        &PATCH_CHANNELS
    }
}

/// Parts of a flat vector, with the bounds of every component.
#[derive(Clone, Debug, PartialEq)]
pub struct ObsLayout {
    /// `(name, start, length)` of each part, in order.
    pub parts: Vec<(&'static str, usize, usize)>,
    /// Lower bound of every component.
    pub low: Vec<f32>,
    /// Upper bound of every component.
    pub high: Vec<f32>,
}

impl ObsLayout {
    fn build(parts: &[(&'static str, usize, f32, f32)]) -> ObsLayout {
        let mut out = ObsLayout {
            parts: Vec::new(),
            low: Vec::new(),
            high: Vec::new(),
        };
        for &(name, len, lo, hi) in parts {
            out.parts.push((name, out.low.len(), len));
            out.low.extend(std::iter::repeat_n(lo, len));
            out.high.extend(std::iter::repeat_n(hi, len));
        }
        out
    }

    /// The observation of one agent: `k` neighbour slots whose offsets are
    /// bounded by `±reach` (the domain's diagonal over the smallest range),
    /// and `channels` cubes of `patch³` ([`patch_channels`]).
    pub fn observation(k: usize, patch: usize, channels: usize, reach: f32) -> ObsLayout {
        let mut l = ObsLayout::build(&[
            ("position", 3, 0.0, 1.0),
            ("attitude", 6, -1.0, 1.0),
            ("mode", 4, 0.0, 1.0),
            ("terms", 7, -1.0, 1.0),
            ("time", 1, 0.0, 1.0),
            ("neighbours", 4 * k, -reach, reach),
            ("patch", channels * patch.pow(3), 0.0, 1.0),
        ]);
        let at = l.start("neighbours");
        for j in 0..k {
            // The in-range flag of slot j.
            l.low[at + 4 * j + 3] = 0.0;
            l.high[at + 4 * j + 3] = 1.0;
        }
        l
    }

    /// The global state of `n` agents and `subdomains` subdomains.
    pub fn state(n: usize, subdomains: usize) -> ObsLayout {
        let mut parts = Vec::new();
        for _ in 0..n {
            parts.extend([
                ("position", 3, 0.0, 1.0),
                ("attitude", 6, -1.0, 1.0),
                ("mode", 4, 0.0, 1.0),
                ("terms", 7, -1.0, 1.0),
            ]);
        }
        parts.push(("time", 1, 0.0, 1.0));
        parts.push(("coverage", subdomains, 0.0, 1.0));
        ObsLayout::build(&parts)
    }

    /// Components in all.
    pub fn len(&self) -> usize {
        self.low.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.low.is_empty()
    }

    /// Where the first part called `name` starts (0 when there is none).
    pub fn start(&self, name: &str) -> usize {
        self.parts.iter().find(|p| p.0 == name).map_or(0, |p| p.1)
    }

    /// The per-agent components of the state (position, attitude, mode,
    /// terms): the first four parts of the observation.
    pub const AGENT_PART: usize = 3 + 6 + 4 + 7;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_tile_the_vector_and_flags_are_bounded_by_one() {
        let l = ObsLayout::observation(2, 3, PATCH_CHANNELS.len(), 12.5);
        let mut at = 0;
        for &(_, start, len) in &l.parts {
            assert_eq!(start, at);
            at += len;
        }
        assert_eq!(at, l.len());
        assert_eq!(l.len(), 3 + 6 + 4 + 7 + 1 + 8 + 27);
        let nb = l.start("neighbours");
        assert_eq!(
            l.high[nb..nb + 8],
            [12.5, 12.5, 12.5, 1.0, 12.5, 12.5, 12.5, 1.0]
        );
        assert_eq!(l.low[nb + 3], 0.0);
        assert!(l
            .low
            .iter()
            .zip(&l.high)
            .all(|(a, b)| a < b && a.is_finite() && b.is_finite()));
        assert_eq!(l.start("time"), ObsLayout::AGENT_PART);
        let two = ObsLayout::observation(2, 3, patch_channels(true).len(), 12.5);
        assert_eq!(two.len(), l.len() + 27);
        let s = ObsLayout::state(3, 10);
        assert_eq!(s.len(), 3 * ObsLayout::AGENT_PART + 1 + 10);
    }
}
