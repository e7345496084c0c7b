//! The sweep file: TOML, validated like a scene (unknown keys refused, every
//! error one line naming the file and the key).
//!
//! ```toml
//! base = "../paper-control.toml"  # a scene, relative to this file
//! replicates = 32                  # members per configuration (default 1)
//! combine = "grid"                 # or "zip" (default "grid")
//! names = ["control", "γ1 = 1e-4"] # optional, one per configuration (plots, tables)
//! [perturb]                        # replicates 1.. only; replicate 0 is the scene as written
//! position_sigma = 1.0             # m, per axis (default 0)
//! yaw_sigma_deg = 10.0             # degrees (default 0)
//! seed = 7                         # (default 1)
//! common = true                    # replicate r starts alike in every configuration
//! [time]                           # overrides of the base scene's [time]
//! t_max = 20000.0
//! stop_error = 1e-3
//! [[vary]]                         # one list of values per dotted scene key
//! key = "agents.1.gamma"
//! values = [[0, 0, 0, 0, 0], [1e-4, 0, 0, 0, 0]]
//! ```
//!
//! `grid` runs every combination of the `[[vary]]` lists (the first list
//! varies slowest); `zip` runs their elements side by side (the lists must
//! have one length). Keys are those of [`crate::scene::overrides`].

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::build::VaryKeys;
pub use super::build::{Combine, MAX_MEMBERS};
use crate::error::Error;
use crate::scene::overrides::inline;
use crate::scene::{parse_toml, Scene};

/// The file as written.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    base: Option<String>,
    replicates: Option<i64>,
    combine: Option<String>,
    names: Option<Vec<String>>,
    perturb: Option<PerturbKeys>,
    time: Option<TimeKeys>,
    vary: Option<Vec<VaryKeys>>,
    lhs: Option<LhsKeys>,
    fit: Option<super::fit::FitKeys>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct LhsKeys {
    samples: Option<i64>,
    seed: Option<i64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct PerturbKeys {
    position_sigma: Option<f64>,
    yaw_sigma_deg: Option<f64>,
    seed: Option<i64>,
    common: Option<bool>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct TimeKeys {
    t_max: Option<f64>,
    stop_error: Option<f64>,
}

/// The perturbation of replicates 1.. (docs: [`super::perturb`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Perturb {
    /// Standard deviation of each position coordinate, m.
    pub position_sigma: f64,
    /// Standard deviation of the yaw Ψ, degrees.
    pub yaw_sigma_deg: f64,
    /// Seed of the perturbations.
    pub seed: u64,
    /// Common random numbers: replicate `r` draws the same perturbation in
    /// every configuration (the generator is keyed by `(seed, r)`), so that
    /// configurations can be compared replicate by replicate (paired).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub common: bool,
}

/// One configuration: one value of every varied key, and the scene they give.
#[derive(Clone, Debug)]
pub struct Config {
    /// Its number, from 0.
    pub index: usize,
    /// The value of each varied key, in the order of [`Sweep::keys`].
    pub values: Vec<toml::Value>,
    /// The base scene with the `[time]` overrides and these values.
    pub scene: Scene,
    /// Keys left at the base scene's setting, which no value of the file
    /// names (`combine = "oat"`): labelled `base`.
    pub at_base: Vec<bool>,
}

impl Config {
    /// The values on one line each, as TOML (`[0.0001, 0.0]`).
    pub fn labels(&self) -> Vec<String> {
        self.values
            .iter()
            .zip(&self.at_base)
            .map(|(v, &b)| if b { "base".into() } else { inline(v) })
            .collect()
    }
}

/// A validated sweep.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// The sweep file.
    pub file: PathBuf,
    /// The base scene's file (relative to the sweep file's folder).
    pub base: PathBuf,
    /// Members per configuration.
    pub replicates: usize,
    /// How the lists combine.
    pub combine: Combine,
    /// The perturbation of replicates 1.. .
    pub perturb: Perturb,
    /// The varied keys, in file order.
    pub keys: Vec<String>,
    /// A name per configuration (`names = [...]`), or none.
    pub names: Vec<String>,
    /// The configurations, in order.
    pub configs: Vec<Config>,
    /// The base scene with the sweep's `[time]` overrides (what every
    /// configuration varies).
    pub base_scene: Scene,
    /// The factors of a one-at-a-time design and their levels' configurations.
    pub factors: Vec<super::design::Factor>,
    /// The axes of a Latin hypercube, one per key (`combine = "lhs"`).
    pub axes: Vec<super::design::Axis>,
    /// `[lhs] samples` and `seed`.
    pub lhs: Option<(usize, u64)>,
    /// `[fit]`: the targets and the refinement (`combine = "lhs"` only).
    pub fit: Option<super::fit::Fit>,
}

impl Sweep {
    /// Read and validate a sweep file; every configuration's scene is
    /// resolved and validated here, before anything runs.
    pub fn load(path: &Path) -> Result<Sweep, Error> {
        let text =
            std::fs::read_to_string(path).map_err(|e| Error::input(path, "-", e.to_string()))?;
        Sweep::parse(&text, path)
    }

    /// [`Sweep::load`] from text; `file` names it in errors and `base` is
    /// relative to its folder.
    pub fn parse(text: &str, file: &Path) -> Result<Sweep, Error> {
        let raw: SweepFile = parse_toml(text, file)?;
        let err = |key: &str, msg: String| Error::input(file, key, msg);
        let base_rel = raw.base.ok_or_else(|| {
            err(
                "base",
                "is required (a scene file, relative to this file)".into(),
            )
        })?;
        let base = file
            .parent()
            .unwrap_or_else(|| Path::new("."))
            .join(&base_rel);
        let base_text = std::fs::read_to_string(&base)
            .map_err(|e| err("base", format!("{}: {e}", base.display())))?;
        let base_scene = Scene::parse(&base_text, &base)?;

        let replicates = raw.replicates.unwrap_or(1);
        if replicates < 1 {
            return Err(err(
                "replicates",
                format!("must be at least 1, got {replicates}"),
            ));
        }
        let combine = match raw.combine.as_deref() {
            None | Some("grid") => Combine::Grid,
            Some("zip") => Combine::Zip,
            Some("oat") => Combine::Oat,
            Some("lhs") => Combine::Lhs,
            Some(o) => {
                return Err(err(
                    "combine",
                    format!("expected \"grid\", \"zip\", \"oat\" or \"lhs\", got {o:?}"),
                ))
            }
        };
        let p = raw.perturb.unwrap_or_default();
        let sigma = |key: &str, v: Option<f64>| match v.unwrap_or(0.0) {
            x if x.is_finite() && x >= 0.0 => Ok(x),
            x => Err(err(key, format!("must be a finite number ≥ 0, got {x}"))),
        };
        let seed = p.seed.unwrap_or(1);
        if seed < 0 {
            return Err(err(
                "perturb.seed",
                format!("must not be negative, got {seed}"),
            ));
        }
        let perturb = Perturb {
            position_sigma: sigma("perturb.position_sigma", p.position_sigma)?,
            yaw_sigma_deg: sigma("perturb.yaw_sigma_deg", p.yaw_sigma_deg)?,
            seed: seed as u64,
            common: p.common.unwrap_or(false),
        };
        if replicates > 1 && perturb.position_sigma == 0.0 && perturb.yaw_sigma_deg == 0.0 {
            return Err(err(
                "replicates",
                format!(
                    "{replicates} replicates with no perturbation (no [perturb], or both sigmas 0) are {replicates} identical runs, whose spread would read as a confidence interval; set [perturb] position_sigma or yaw_sigma_deg, or replicates = 1"
                ),
            ));
        }

        // [time] overrides, applied to every configuration first.
        let mut fixed: Vec<(String, toml::Value)> = Vec::new();
        let t = raw.time.unwrap_or_default();
        for (k, v) in [("t_max", t.t_max), ("stop_error", t.stop_error)] {
            if let Some(v) = v {
                fixed.push((format!("time.{k}"), toml::Value::Float(v)));
            }
        }

        let vary = raw.vary.unwrap_or_default();
        let mut keys = Vec::new();
        for (i, v) in vary.iter().enumerate() {
            let key = v.key.clone().ok_or_else(|| {
                err(
                    &format!("vary[{i}].key"),
                    "is required (a dotted scene key)".into(),
                )
            })?;
            if let Some((fk, _)) = fixed.iter().find(|(k, _)| *k == key) {
                return Err(err(
                    &format!("vary[{i}].key"),
                    format!(
                        "`{key}` is varied and also set in [time] ({fk}); give it in one place"
                    ),
                ));
            }
            if keys.contains(&key) {
                return Err(err(
                    &format!("vary[{i}].key"),
                    format!("`{key}` is varied twice"),
                ));
            }
            keys.push(key);
        }
        let fixed_scene = base_scene.with_overrides(&fixed).map_err(|e| {
            let key = match &e {
                Error::Input { key, .. } if key.starts_with("time.") => key.clone(),
                _ => "time".into(),
            };
            err(&key, e.to_string())
        })?;
        let lhs_keys = raw.lhs;
        if combine != Combine::Lhs && lhs_keys.is_some() {
            return Err(err("lhs", "is only for combine = \"lhs\"".into()));
        }
        let made = match combine {
            Combine::Grid | Combine::Zip => super::build::lists(&vary, &keys, combine, file)?,
            Combine::Oat => super::build::oat(&vary, &keys, &fixed_scene, file)?,
            Combine::Lhs => {
                let l = lhs_keys.unwrap_or_default();
                super::build::lhs(&vary, &keys, l.samples, l.seed, file)?
            }
        };
        let fit = match raw.fit {
            None => None,
            Some(_) if combine != Combine::Lhs => {
                return Err(err("fit", "is only for combine = \"lhs\"".into()))
            }
            Some(f) => Some(super::fit::Fit::from_keys(f, &made.axes, file)?),
        };
        let picks = &made.picks;
        let members = picks.len().saturating_mul(replicates as usize);
        if members > MAX_MEMBERS {
            return Err(err(
                "replicates",
                format!("{} configurations × {replicates} replicates = {members} members, more than {MAX_MEMBERS}", picks.len()),
            ));
        }

        let names = match raw.names {
            Some(n) => n,
            None => made.names.clone(),
        };
        if !names.is_empty() && names.len() != picks.len() {
            return Err(err(
                "names",
                format!(
                    "has {} names for {} configurations: give one per configuration or none",
                    names.len(),
                    picks.len()
                ),
            ));
        }
        if let Some(i) = names.iter().position(|n| n.trim().is_empty()) {
            return Err(err(&format!("names[{i}]"), "is empty".into()));
        }
        if let Some(i) = names
            .iter()
            .position(|n| n.chars().any(|c| c.is_control() || c == '"'))
        {
            return Err(err(
                &format!("names[{i}]"),
                format!(
                    "{:?} holds a control character or a quote; names are printed in tables and plots",
                    names[i]
                ),
            ));
        }
        for (i, n) in names.iter().enumerate() {
            if let Some(j) = names[..i].iter().position(|m| m == n) {
                return Err(err(
                    &format!("names[{i}]"),
                    format!("{n:?} is also names[{j}]; configurations need distinct names"),
                ));
            }
        }

        // Resolve every configuration now: a bad value fails before any run.
        let mut configs = Vec::with_capacity(picks.len());
        for (index, pick) in picks.iter().enumerate() {
            let ov: Vec<(String, toml::Value)> = pick
                .set
                .iter()
                .enumerate()
                .filter_map(|(k, v)| v.clone().map(|v| (keys[k].clone(), v)))
                .collect();
            let scene = fixed_scene.with_overrides(&ov).map_err(|e| {
                // Name the value in the sweep file whose override failed.
                let k = match &e {
                    Error::Input { key, .. } => keys.iter().position(|x| x == key),
                    _ => None,
                };
                match k.and_then(|k| pick.at[k].map(|j| (k, j))) {
                    Some((k, j)) => err(&format!("vary[{k}].values[{j}]"), e.to_string()),
                    None => err("vary", format!("configuration {index}: {e}")),
                }
            })?;
            configs.push(Config {
                index,
                values: pick.show.clone(),
                scene,
                at_base: pick
                    .set
                    .iter()
                    .zip(&pick.at)
                    .map(|(s, a)| s.is_none() && a.is_none())
                    .collect(),
            });
        }
        Ok(Sweep {
            file: file.to_path_buf(),
            base: PathBuf::from(base_rel),
            replicates: replicates as usize,
            combine,
            perturb,
            keys,
            names,
            configs,
            base_scene: fixed_scene,
            factors: made.factors,
            axes: made.axes,
            lhs: made.lhs,
            fit,
        })
    }

    /// Number of members (configurations × replicates).
    pub fn len(&self) -> usize {
        self.configs.len() * self.replicates
    }

    /// Whether the sweep has no members (never, for a validated one).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
