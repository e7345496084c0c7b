//! `[controller]`: which law flies the agents (docs/model.md §14). `kind`
//! picks one of [`ControllerKind::ALL`] (default `"paper"`, the hybrid
//! automaton of Fig. 2); each baseline kind has a table of its own keys
//! (`[controller.lawnmower]`, `[controller.random]`, `[controller.lloyd]`),
//! validated whatever the kind, so that one scene can carry every kind's
//! settings and a sweep can vary `controller.kind` alone.

use serde::Deserialize;

use crate::error::Error;
use std::path::Path;

/// `[controller]` as written.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerKeys {
    /// One of [`ControllerKind::ALL`]'s names. Default `"paper"`.
    pub kind: Option<String>,
    /// `[controller.lawnmower]`.
    pub lawnmower: Option<LawnmowerKeys>,
    /// `[controller.random]`.
    pub random: Option<RandomKeys>,
    /// `[controller.lloyd]`.
    pub lloyd: Option<LloydKeys>,
}

/// `[controller.lawnmower]`: every key defaults to the swath design of
/// `model::lawnmower` (computed from the sensing function at set-up).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LawnmowerKeys {
    /// Distance between neighbouring lanes of a layer, m.
    pub lane_spacing: Option<f64>,
    /// Distance between layers, m.
    pub layer_spacing: Option<f64>,
    /// Speed along the lanes, m/s.
    pub speed: Option<f64>,
}

/// `[controller.random]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomKeys {
    /// Seed of the waypoint draws. Default: the scene's `seed`.
    pub seed: Option<i64>,
    /// Longest stay at a waypoint, s. Default 60.
    pub max_dwell: Option<f64>,
}

/// `[controller.lloyd]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LloydKeys {
    /// `k_p` of `ṗ = k_p (c_i − p_i)`, 1/s. Default 1.
    pub gain: Option<f64>,
    /// Gain of the attitude law towards the direction of greatest need, 1/s. Default 1.
    pub attitude_gain: Option<f64>,
    /// Seconds between two voxel assignments (rounded to whole steps). Default 1.
    pub period: Option<f64>,
    /// Radius `ρ` of the limited-range cell `V_i ∩ B(p_i, ρ)`, m. Default:
    /// each agent's range `R_i`.
    pub radius: Option<f64>,
}

/// The controller kinds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper's hybrid automaton (Fig. 2).
    Paper,
    /// Boustrophedon lanes, one slab per agent.
    Lawnmower,
    /// Uniform random waypoints with a scan by eq. 32 at each.
    Random,
    /// The automaton without its local mode ζ0.
    GlobalOnly,
    /// Lloyd's centroidal law on the need `(C* − Q)+`.
    Lloyd,
}

impl ControllerKind {
    /// Every kind, in the order of the study.
    pub const ALL: [ControllerKind; 5] = [
        ControllerKind::Paper,
        ControllerKind::Lawnmower,
        ControllerKind::Random,
        ControllerKind::GlobalOnly,
        ControllerKind::Lloyd,
    ];

    /// The spelling of scene files and `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Paper => "paper",
            ControllerKind::Lawnmower => "lawnmower",
            ControllerKind::Random => "random",
            ControllerKind::GlobalOnly => "global_only",
            ControllerKind::Lloyd => "lloyd",
        }
    }

    /// The kind named `s` (exact spelling).
    pub fn parse(s: &str) -> Option<ControllerKind> {
        ControllerKind::ALL.into_iter().find(|k| k.name() == s)
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The lawnmower's settings; `None` takes the swath design's value.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct LawnmowerParams {
    /// Lane spacing, m.
    pub lane_spacing: Option<f64>,
    /// Layer spacing, m.
    pub layer_spacing: Option<f64>,
    /// Lane speed, m/s.
    pub speed: Option<f64>,
}

/// The random controller's settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RandomParams {
    /// Seed of the waypoint draws.
    pub seed: u64,
    /// Longest stay at a waypoint, s.
    pub max_dwell: f64,
}

/// Lloyd's settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LloydParams {
    /// `k_p`, 1/s.
    pub gain: f64,
    /// Attitude gain, 1/s.
    pub attitude_gain: f64,
    /// Seconds between voxel assignments.
    pub period: f64,
    /// Radius of the limited-range cell, m; `None`: each agent's range.
    pub radius: Option<f64>,
}

/// The resolved `[controller]`: the kind and its settings.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Controller {
    /// The paper's automaton (the default).
    #[default]
    Paper,
    /// The lawnmower.
    Lawnmower(LawnmowerParams),
    /// Random waypoints.
    Random(RandomParams),
    /// The automaton without ζ0.
    GlobalOnly,
    /// Lloyd.
    Lloyd(LloydParams),
}

impl Controller {
    /// The kind.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Controller::Paper => ControllerKind::Paper,
            Controller::Lawnmower(_) => ControllerKind::Lawnmower,
            Controller::Random(_) => ControllerKind::Random,
            Controller::GlobalOnly => ControllerKind::GlobalOnly,
            Controller::Lloyd(_) => ControllerKind::Lloyd,
        }
    }

    /// Whether this is the paper's automaton (left out of the scene's
    /// fingerprint, so that paper scenes keep theirs).
    pub fn is_paper(&self) -> bool {
        *self == Controller::Paper
    }
}

fn positive(file: &Path, key: &str, v: f64) -> Result<f64, Error> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(Error::input(
            file,
            key,
            format!("must be a positive finite number, got {v}"),
        ))
    }
}

fn positive_opt(file: &Path, key: &str, v: Option<f64>) -> Result<Option<f64>, Error> {
    v.map(|x| positive(file, key, x)).transpose()
}

/// Validate `[controller]` read from `file`. `seed` is the scene's (the
/// random kind's default), `dt` the step and `max_speed` the slowest
/// agent's cap (a lawnmower speed above it is refused).
pub fn resolve(
    keys: Option<ControllerKeys>,
    file: &Path,
    seed: u64,
    dt: f64,
    max_speed: f64,
) -> Result<Controller, Error> {
    let k = keys.unwrap_or_default();
    // Every table is checked, whichever kind runs.
    let lm = k.lawnmower.unwrap_or_default();
    let lawnmower = LawnmowerParams {
        lane_spacing: positive_opt(file, "controller.lawnmower.lane_spacing", lm.lane_spacing)?,
        layer_spacing: positive_opt(file, "controller.lawnmower.layer_spacing", lm.layer_spacing)?,
        speed: positive_opt(file, "controller.lawnmower.speed", lm.speed)?,
    };
    if let Some(v) = lawnmower.speed {
        if v > max_speed {
            return Err(Error::input(
                file,
                "controller.lawnmower.speed",
                format!("{v} m/s exceeds the slowest agent's max_speed {max_speed} m/s"),
            ));
        }
    }
    let rk = k.random.unwrap_or_default();
    let rseed = match rk.seed {
        None => seed,
        Some(s) if s >= 0 => s as u64,
        Some(s) => {
            return Err(Error::input(
                file,
                "controller.random.seed",
                format!("must not be negative, got {s}"),
            ))
        }
    };
    let random = RandomParams {
        seed: rseed,
        max_dwell: positive(
            file,
            "controller.random.max_dwell",
            rk.max_dwell.unwrap_or(60.0),
        )?,
    };
    let lk = k.lloyd.unwrap_or_default();
    let lloyd = LloydParams {
        gain: positive(file, "controller.lloyd.gain", lk.gain.unwrap_or(1.0))?,
        attitude_gain: positive(
            file,
            "controller.lloyd.attitude_gain",
            lk.attitude_gain.unwrap_or(1.0),
        )?,
        period: positive(file, "controller.lloyd.period", lk.period.unwrap_or(1.0))?,
        radius: positive_opt(file, "controller.lloyd.radius", lk.radius)?,
    };
    if lloyd.gain * dt > 1.0 {
        return Err(Error::input(
            file,
            "controller.lloyd.gain",
            format!(
                "k_p dt = {} exceeds 1: the step would overshoot the centroid",
                lloyd.gain * dt
            ),
        ));
    }
    let kind = match k.kind.as_deref() {
        None => ControllerKind::Paper,
        Some(name) => ControllerKind::parse(name).ok_or_else(|| {
            Error::input(
                file,
                "controller.kind",
                format!(
                    "unknown controller {name:?}; expected one of {}",
                    ControllerKind::ALL
                        .map(|k| format!("{:?}", k.name()))
                        .join(", ")
                ),
            )
        })?,
    };
    Ok(match kind {
        ControllerKind::Paper => Controller::Paper,
        ControllerKind::Lawnmower => Controller::Lawnmower(lawnmower),
        ControllerKind::Random => Controller::Random(random),
        ControllerKind::GlobalOnly => Controller::GlobalOnly,
        ControllerKind::Lloyd => Controller::Lloyd(lloyd),
    })
}
