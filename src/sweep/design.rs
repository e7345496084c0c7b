//! The designs behind `combine = "oat"` and `combine = "lhs"`: which
//! values of the `[[vary]]` keys make each configuration.
//!
//! - **One at a time** (`oat`): the base scene is configuration 0; every
//!   other configuration moves one *factor* (a `[[vary]]` entry, or the
//!   entries that share a `factor = "name"`, moved together level by level)
//!   to one of its levels, the other factors staying at the base. A level
//!   whose scene equals the base scene is the factor's centre: it is
//!   configuration 0, not run again. Configurations: `1 + Σ_f (levels of f
//!   that are not its centre)`.
//! - **Latin hypercube** (`lhs`): `samples` settings. For each factor the
//!   unit interval is cut into `samples` strata and every stratum holds one
//!   setting: factor `k`'s setting `i` is `(π_k(i) + u) / samples`, with
//!   `π_k` a permutation and `u` uniform in `[0, 1)`, both from a ChaCha8
//!   generator keyed by `(seed, k)`. A `range = [lo, hi]` maps it linearly
//!   (logarithmically with `log = true`); a `values` list takes element
//!   `⌊x · len⌋`, so that each element is taken `samples / len` times when
//!   `len` divides `samples`.
//!
//! Both are pure functions of the file, tested below and in `tests/sweep.rs`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// One factor of a one-at-a-time design and where its levels went.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Factor {
    /// Its name (`factor = "..."`, else its key).
    pub name: String,
    /// The sweep's keys it moves (indices into the sweep's keys).
    pub keys: Vec<usize>,
    /// Its levels, in file order.
    pub levels: Vec<Level>,
}

/// One level of a factor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Level {
    /// How tables print it (`labels = [...]`, else the values).
    pub label: String,
    /// The configuration that runs it (0 for the centre).
    pub config: usize,
    /// Whether it is the base scene's setting.
    pub center: bool,
}

/// The unit-cube points of a Latin hypercube: `out[i][k]` is setting `i`'s
/// coordinate on factor `k`, in `[0, 1)`, one per stratum
/// `[j / samples, (j + 1) / samples)` of every factor.
pub fn latin_hypercube(samples: usize, factors: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut out = vec![vec![0.0; factors]; samples];
    for k in 0..factors {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&seed.to_le_bytes());
        key[8..16].copy_from_slice(&(k as u64).to_le_bytes());
        key[24..].copy_from_slice(b"covsim-l");
        let mut rng = ChaCha8Rng::from_seed(key);
        // Fisher–Yates.
        let mut perm: Vec<usize> = (0..samples).collect();
        for i in (1..samples).rev() {
            let j = rng.random_range(0..=i);
            perm.swap(i, j);
        }
        for (i, row) in out.iter_mut().enumerate() {
            let u: f64 = rng.random();
            row[k] = ((perm[i] as f64 + u) / samples as f64).min(1.0 - f64::EPSILON);
        }
    }
    out
}

/// How an LHS factor maps the unit interval.
#[derive(Clone, Debug, PartialEq)]
pub enum Axis {
    /// `[lo, hi]`, linear or logarithmic.
    Range {
        /// Low end.
        lo: f64,
        /// High end.
        hi: f64,
        /// Map `ln lo .. ln hi`.
        log: bool,
    },
    /// Element `⌊x · len⌋` of a list.
    Values(Vec<toml::Value>),
}

impl Axis {
    /// The value at unit coordinate `x ∈ [0, 1)`.
    pub fn at(&self, x: f64) -> toml::Value {
        match self {
            Axis::Range { lo, hi, log } => toml::Value::Float(if *log {
                (lo.ln() + x * (hi.ln() - lo.ln())).exp()
            } else {
                lo + x * (hi - lo)
            }),
            Axis::Values(v) => {
                let j = ((x * v.len() as f64) as usize).min(v.len() - 1);
                v[j].clone()
            }
        }
    }

    /// The unit coordinate of `v` on a range (the inverse of [`Axis::at`]);
    /// `None` for a list.
    pub fn unit(&self, v: f64) -> Option<f64> {
        match self {
            Axis::Range { lo, hi, log } => Some(if *log {
                (v.ln() - lo.ln()) / (hi.ln() - lo.ln())
            } else {
                (v - lo) / (hi - lo)
            }),
            Axis::Values(_) => None,
        }
    }
}

/// A level's label: the value as TOML, a string without its quotes.
pub fn plain(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        o => crate::scene::overrides::inline(o),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_stratum_of_every_factor_holds_one_setting() {
        for (n, d, seed) in [(1, 1, 0), (7, 3, 1), (64, 5, 9), (100, 2, 3)] {
            let pts = latin_hypercube(n, d, seed);
            assert_eq!(pts.len(), n);
            for k in 0..d {
                let mut strata: Vec<usize> = pts
                    .iter()
                    .map(|p| {
                        assert!((0.0..1.0).contains(&p[k]));
                        (p[k] * n as f64) as usize
                    })
                    .collect();
                strata.sort_unstable();
                assert_eq!(strata, (0..n).collect::<Vec<_>>(), "n {n} factor {k}");
            }
            assert_eq!(pts, latin_hypercube(n, d, seed), "same seed, same design");
        }
        // Factors are permuted independently, and seeds differ.
        let a = latin_hypercube(32, 2, 1);
        let order = |k: usize| {
            let mut idx: Vec<usize> = (0..32).collect();
            idx.sort_by(|&i, &j| a[i][k].total_cmp(&a[j][k]));
            idx
        };
        assert_ne!(order(0), order(1));
        assert_ne!(a, latin_hypercube(32, 2, 2));
    }

    #[test]
    fn axes_map_the_unit_interval() {
        let r = Axis::Range {
            lo: 1.0,
            hi: 5.0,
            log: false,
        };
        assert_eq!(r.at(0.5), toml::Value::Float(3.0));
        assert_eq!(r.unit(2.0), Some(0.25));
        let l = Axis::Range {
            lo: 1.0,
            hi: 100.0,
            log: true,
        };
        assert!((l.at(0.5).as_float().unwrap() - 10.0).abs() < 1e-12);
        let v = Axis::Values(vec!["a".into(), "b".into(), "c".into()]);
        assert_eq!(v.at(0.0), "a".into());
        assert_eq!(v.at(0.34), "b".into());
        assert_eq!(v.at(0.999), "c".into());
        // A list over 6 strata: each value twice.
        let pts = latin_hypercube(6, 1, 4);
        let mut got: Vec<String> = pts.iter().map(|p| plain(&v.at(p[0]))).collect();
        got.sort();
        assert_eq!(got, ["a", "a", "b", "b", "c", "c"]);
    }
}
