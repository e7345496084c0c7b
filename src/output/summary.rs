//! `summary.json`: the run's result in one file, and the one type for it.
//!
//! [`Summary`] is written by `covsim run` ([`Summary::write`]) and read back
//! by `plot`, `compare`, `render`, `report` and `study` ([`Summary::read`]).
//!
//! - **Writing** is serde's pretty JSON of the struct, in field order, plus a
//!   newline; the spelling of every key and value is part of the file format
//!   (docs/model.md §10) and does not change.
//! - **Reading** accepts every summary covsim has written. Keys added during
//!   0.1 (`contact_filter_steps`, `waypoint_reselections`) and in 0.2
//!   (`quadrature`, `controller`; the obstacle keys `min_obstacle_clearance`,
//!   `obstacle_collisions`, `solid_voxels`, `outside_region_voxels`,
//!   `coverable_voxels`, `uncoverable_voxels`) take a default when absent; every other key must be
//!   present, `null` where the writer puts `null`. Unknown keys are ignored.
//!   The values are then checked ([`Summary::check`]): a positive voxel, shape
//!   and `C*`, one `agents_params` entry per agent, and so on.
//! - **Errors** are [`Error::Input`] naming the file, the key as a path
//!   (`agents.2.time_in_mode.scan`, agents counted from 1; `grid.voxel`) or `-`, and the problem:
//!   one line, never a panic.

use std::path::Path;

use serde::{Deserialize, Deserializer, Serialize};

use crate::atomic::write_atomic;
use crate::error::Error;
use crate::scene::Scene;
use crate::sim::state::SimState;

/// Seconds in each mode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimeInMode {
    /// ζ0.
    pub local: f64,
    /// ζ1.
    pub global: f64,
    /// ζ2.
    pub scan: f64,
    /// ζ3.
    pub hold: f64,
}

impl TimeInMode {
    /// The seconds in mode index order (local, global, scan, hold: that of
    /// [`crate::model::automaton::Mode::ALL`]).
    pub fn seconds(&self) -> [f64; 4] {
        [self.local, self.global, self.scan, self.hold]
    }
}

/// One agent's totals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentSummary {
    /// `∫ |u|+|v|+|w|+|r|+|s| dt`.
    pub effort: f64,
    /// `Γ_i` (eq. 30).
    pub weighted_effort: f64,
    /// Seconds per mode.
    pub time_in_mode: TimeInMode,
    /// Mode changes.
    pub mode_switches: u64,
}

/// Grid description, for readers of `field.npy`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridSummary {
    /// Lower corner, m.
    pub min: [f64; 3],
    /// Voxel edge, m.
    pub voxel: f64,
    /// `(nz, ny, nx)`.
    pub shape: [usize; 3],
}

impl GridSummary {
    /// Upper corner of the domain, m.
    pub fn max(&self) -> [f64; 3] {
        [
            self.min[0] + self.shape[2] as f64 * self.voxel,
            self.min[1] + self.shape[1] as f64 * self.voxel,
            self.min[2] + self.shape[0] as f64 * self.voxel,
        ]
    }

    /// Voxel count along world axis `a` (0 = x, 1 = y, 2 = z).
    pub fn n(&self, a: usize) -> usize {
        self.shape[2 - a]
    }
}

/// Per-agent sensor and body parameters, for renderers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentParamsSummary {
    /// `R`, m.
    pub range: f64,
    /// `r`, m.
    pub body_radius: f64,
    /// `α`, degrees.
    pub half_angle_deg: f64,
}

/// How a run ended (`summary.json`'s `stop_reason`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopStatus {
    /// `E/E0 ≤ time.stop_error`.
    FullCoverage,
    /// The horizon was reached.
    TMax,
    /// Stopped by a signal (or `Simulation::interrupt`).
    Interrupted,
    /// An error ended it; what was simulated was written.
    Error,
}

impl StopStatus {
    /// The spelling of `summary.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            StopStatus::FullCoverage => "full_coverage",
            StopStatus::TMax => "t_max",
            StopStatus::Interrupted => "interrupted",
            StopStatus::Error => "error",
        }
    }
}

impl From<crate::sim::simulation::StopReason> for StopStatus {
    fn from(r: crate::sim::simulation::StopReason) -> StopStatus {
        use crate::sim::simulation::StopReason as R;
        match r {
            R::FullCoverage => StopStatus::FullCoverage,
            R::TMax => StopStatus::TMax,
            R::Interrupted => StopStatus::Interrupted,
        }
    }
}

/// The whole `summary.json` (see the module documentation for how it is
/// read and written).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// `"cpu"` or `"gpu"`.
    pub backend: crate::field::Backend,
    /// Adapter or CPU name.
    pub adapter: String,
    /// Scene file.
    pub scene: String,
    /// covsim version.
    pub version: String,
    /// Steps taken.
    pub steps: u64,
    /// Simulated time reached, s.
    pub sim_time: f64,
    /// Wall time, s.
    pub wall_seconds: f64,
    /// `E/E0` at the end.
    pub error_norm_final: f64,
    /// First time `E/E0 ≤ 0.1`.
    #[serde(deserialize_with = "present")]
    pub t_90: Option<f64>,
    /// First time `E/E0 ≤ 0.01`.
    #[serde(deserialize_with = "present")]
    pub t_99: Option<f64>,
    /// First time `E/E0 ≤ 0.001`.
    #[serde(deserialize_with = "present")]
    pub t_999: Option<f64>,
    /// First time `E/E0 ≤ 1e-10`.
    #[serde(deserialize_with = "present")]
    pub t_full: Option<f64>,
    /// `min d_ij − r_i − r_j` over time and pairs (`null` with one agent).
    #[serde(deserialize_with = "present")]
    pub min_separation_margin: Option<f64>,
    /// Collision events.
    pub collisions: u64,
    /// First collision: `{t, pair}`.
    #[serde(deserialize_with = "present")]
    pub first_collision: Option<serde_json::Value>,
    /// Agent-steps in which the contact filter changed a displacement
    /// (0 when read from a summary written before the key existed).
    #[serde(default)]
    pub contact_filter_steps: u64,
    /// Waypoints given up because a neighbour sat on them (0 when read from a
    /// summary written before the key existed).
    #[serde(default)]
    pub waypoint_reselections: u64,
    /// Min over time and agents of the distance from the agent's centre to
    /// the nearest solid voxel's cube, less its body radius (`null` without
    /// obstacles, and when read from a summary written before the key).
    #[serde(default)]
    pub min_obstacle_clearance: Option<f64>,
    /// Agent-steps at which that clearance was negative.
    #[serde(default)]
    pub obstacle_collisions: u64,
    /// Solid voxels (`null` for a scene without obstacles and region).
    #[serde(default)]
    pub solid_voxels: Option<u64>,
    /// Free voxels outside the region of interest (they carry no error).
    #[serde(default)]
    pub outside_region_voxels: Option<u64>,
    /// Region voxels that can be covered: `E`, `t_90 … t_full` and the stop
    /// rule are over them.
    #[serde(default)]
    pub coverable_voxels: Option<u64>,
    /// Region voxels that cannot be covered (sealed, hidden, out of reach).
    #[serde(default)]
    pub uncoverable_voxels: Option<u64>,
    /// Rises of `E` beyond float tolerance.
    pub error_rises: u64,
    /// First rise: `{t, amount}`.
    #[serde(deserialize_with = "present")]
    pub first_error_rise: Option<serde_json::Value>,
    /// Why the run stopped: `"full_coverage"`, `"t_max"`, `"interrupted"`, `"error"`.
    pub stop_reason: StopStatus,
    /// `C*`.
    pub target: f64,
    /// Quadrature of the gradient terms (`"byparts"`, `"midpoint"`); empty
    /// when read from a summary written before 0.2, whose runs all used the
    /// midpoint rule.
    #[serde(default)]
    pub quadrature: String,
    /// The controller kind (`"paper"`, `"lawnmower"`, …, docs/model.md
    /// §14); `"paper"` when read from a summary written before the key existed.
    #[serde(default = "paper_kind")]
    pub controller: String,
    /// The grid of `field.npy`.
    pub grid: GridSummary,
    /// Agent parameters.
    pub agents_params: Vec<AgentParamsSummary>,
    /// Per-agent totals.
    pub agents: Vec<AgentSummary>,
    /// The size and SHA-256 of each output file as written
    /// (`field.npy`, `metrics.csv`, `trajectory.csv`, `field.vti`), which
    /// the readers check ([`super::verify`]); empty when read from a
    /// summary written before the key existed.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub files: std::collections::BTreeMap<String, FileCheck>,
}

/// One output file's size and digest, as `summary.json` records it
/// (`files`; checked by [`super::verify`]).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileCheck {
    /// Length in bytes.
    pub bytes: u64,
    /// SHA-256 of the bytes, lowercase hex.
    pub sha256: String,
}

fn paper_kind() -> String {
    "paper".into()
}

impl Summary {
    /// The summary of state `st` of `scene` run on `backend`/`adapter`.
    pub fn new(
        scene: &Scene,
        st: &SimState,
        backend: crate::field::Backend,
        adapter: &str,
        wall: f64,
        stop_reason: StopStatus,
    ) -> Summary {
        let g = scene.domain.grid();
        let m = &st.monitors;
        // The world is built before any run starts; a summary cannot fail.
        let counts = scene.world().ok().flatten().map(|w| w.counts());
        Summary {
            backend,
            adapter: adapter.into(),
            scene: scene.source.display().to_string(),
            version: env!("CARGO_PKG_VERSION").into(),
            steps: st.steps,
            sim_time: st.t,
            wall_seconds: wall,
            error_norm_final: st.error_norm(),
            t_90: st.milestones.t_90,
            t_99: st.milestones.t_99,
            t_999: st.milestones.t_999,
            t_full: st.milestones.t_full,
            min_separation_margin: m
                .min_separation_margin
                .is_finite()
                .then_some(m.min_separation_margin),
            collisions: m.collisions,
            first_collision: m
                .first_collision
                .map(|(t, i, j)| serde_json::json!({"t": t, "pair": [i, j]})),
            contact_filter_steps: m.contact_filter_steps,
            waypoint_reselections: m.waypoint_reselections,
            min_obstacle_clearance: m
                .min_obstacle_clearance
                .is_finite()
                .then_some(m.min_obstacle_clearance),
            obstacle_collisions: m.obstacle_collisions,
            solid_voxels: counts.map(|c| c.solid as u64),
            outside_region_voxels: counts.map(|c| c.outside_region as u64),
            coverable_voxels: counts.map(|c| c.coverable as u64),
            uncoverable_voxels: counts.map(|c| c.uncoverable as u64),
            error_rises: m.error_rises,
            first_error_rise: m
                .first_error_rise
                .map(|(t, a)| serde_json::json!({"t": t, "amount": a})),
            stop_reason,
            target: scene.target,
            quadrature: scene.quadrature.name().into(),
            controller: scene.controller.kind().name().into(),
            grid: GridSummary {
                min: g.min,
                voxel: g.h,
                shape: [g.n[2], g.n[1], g.n[0]],
            },
            agents_params: scene
                .agents
                .iter()
                .map(|a| AgentParamsSummary {
                    range: a.range,
                    body_radius: a.body_radius,
                    half_angle_deg: a.half_angle.to_degrees(),
                })
                .collect(),
            agents: st
                .agents
                .iter()
                .map(|a| AgentSummary {
                    effort: a.effort,
                    weighted_effort: a.gamma_acc,
                    time_in_mode: TimeInMode {
                        local: a.time_in_mode[0],
                        global: a.time_in_mode[1],
                        scan: a.time_in_mode[2],
                        hold: a.time_in_mode[3],
                    },
                    mode_switches: a.mode_switches,
                })
                .collect(),
            files: Default::default(),
        }
    }

    /// The summary of `sim` so far, for `wall` seconds of wall time, ended
    /// by `stop_reason`.
    pub fn of(
        sim: &crate::sim::simulation::Simulation,
        wall: f64,
        stop_reason: StopStatus,
    ) -> Summary {
        let info = sim.backend();
        Summary::new(
            sim.scene(),
            sim.state(),
            info.backend,
            &info.adapter,
            wall,
            stop_reason,
        )
    }

    /// Whether the run ended by its own rules (full coverage or the
    /// horizon), not by a signal or an error.
    pub fn finished(&self) -> bool {
        matches!(
            self.stop_reason,
            StopStatus::FullCoverage | StopStatus::TMax
        )
    }

    /// Write `summary.json` atomically.
    pub fn write(&self, path: &Path) -> Result<(), Error> {
        let text = serde_json::to_string_pretty(self)?;
        write_atomic(path, |w| {
            use std::io::Write;
            w.write_all(text.as_bytes())?;
            w.write_all(b"\n")
        })
    }

    /// Read a `summary.json` file (see the module documentation).
    pub fn read(path: &Path) -> Result<Summary, Error> {
        let text = std::fs::read_to_string(path).map_err(|e| match e.kind() {
            std::io::ErrorKind::InvalidData => Error::input(path, "-", "not UTF-8 text"),
            _ => Error::io(path, e),
        })?;
        Summary::parse(path, &text)
    }

    /// Parse the text of a `summary.json`; `path` names it in errors.
    pub fn parse(path: &Path, text: &str) -> Result<Summary, Error> {
        if !text.trim_start().starts_with('{') {
            // serde would take a list for the struct's fields in order.
            if let Ok(v) = serde_json::from_str::<serde_json::Value>(text) {
                let found = match v {
                    serde_json::Value::Array(_) => "a list",
                    serde_json::Value::String(_) => "a string",
                    serde_json::Value::Number(_) => "a number",
                    serde_json::Value::Bool(_) => "a boolean",
                    _ => "null",
                };
                return Err(Error::input(
                    path,
                    "-",
                    format!("expected a JSON object at the top level, found {found}"),
                ));
            }
        }
        let mut de = serde_json::Deserializer::from_str(text);
        let s: Summary =
            serde_path_to_error::deserialize(&mut de).map_err(|e| json_error(path, e))?;
        de.end()
            .map_err(|e| Error::input(path, "-", format!("not valid JSON: {e}")))?;
        s.check(path)?;
        Ok(s)
    }

    /// Check what the types alone do not: at least one agent, a positive
    /// voxel edge, shape and `C*`, and one non-negative `agents_params` entry
    /// per agent. The error names `path` and the key.
    pub fn check(&self, path: &Path) -> Result<(), Error> {
        let err = |key: &str, msg: String| Err(Error::input(path, key, msg));
        if self.agents.is_empty() {
            return err("agents", "empty list".into());
        }
        if self.grid.voxel <= 0.0 {
            return err(
                "grid.voxel",
                format!("must be positive, found {}", self.grid.voxel),
            );
        }
        if let Some(k) = self.grid.shape.iter().position(|&n| n == 0) {
            return err(&format!("grid.shape[{k}]"), "must be positive".into());
        }
        if self.target <= 0.0 {
            return err("target", format!("must be positive, found {}", self.target));
        }
        if self.agents_params.len() != self.agents.len() {
            return err(
                "agents_params",
                format!(
                    "expected {} entries (one per agent), found {}",
                    self.agents.len(),
                    self.agents_params.len()
                ),
            );
        }
        for (i, p) in self.agents_params.iter().enumerate() {
            for (name, x) in [
                ("range", p.range),
                ("body_radius", p.body_radius),
                ("half_angle_deg", p.half_angle_deg),
            ] {
                if x < 0.0 {
                    return err(
                        &format!("agents_params[{i}].{name}"),
                        format!("must not be negative, found {x}"),
                    );
                }
            }
        }
        Ok(())
    }

    /// The milestone times `[t_90, t_99, t_999, t_full]`, in the order of
    /// [`crate::sim::state::MILESTONE_LEVELS`].
    pub fn milestones(&self) -> [Option<f64>; 4] {
        [self.t_90, self.t_99, self.t_999, self.t_full]
    }

    /// Each agent's effort as a fraction of the largest (all 0 when the
    /// largest is not positive).
    pub fn effort_fractions(&self) -> Vec<f64> {
        let peak = self.agents.iter().map(|a| a.effort).fold(0.0_f64, f64::max);
        self.agents
            .iter()
            .map(|a| if peak > 0.0 { a.effort / peak } else { 0.0 })
            .collect()
    }
}

/// A key that must be there but may be `null` (serde takes a missing
/// `Option` for `None` unless told otherwise).
fn present<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    Option::<T>::deserialize(d)
}

/// The input error for a `summary.json` serde could not read: bad JSON, or
/// a key missing or of the wrong type, named by its path.
fn json_error(path: &Path, e: serde_path_to_error::Error<serde_json::Error>) -> Error {
    let inner = e.inner();
    if inner.is_syntax() || inner.is_eof() || inner.is_io() {
        return Error::input(path, "-", format!("not valid JSON: {inner}"));
    }
    let at = e.path().to_string();
    let at = if at == "." { String::new() } else { at };
    let msg = inner.to_string();
    // serde reports a missing key at its parent's path, naming it in the text.
    if let Some(name) = msg
        .strip_prefix("missing field `")
        .and_then(|m| m.split('`').next())
    {
        let key = if at.is_empty() {
            name.to_string()
        } else {
            format!("{}.{name}", crate::error::agents_from_one(&at))
        };
        return Error::input(path, key, "missing");
    }
    let key = if at.is_empty() {
        "-".to_string()
    } else {
        crate::error::agents_from_one(&at)
    };
    Error::input(path, key, msg)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A summary as `covsim run` writes it, with every optional value set.
    pub(crate) const WRITTEN: &str = r#"{
  "backend": "cpu",
  "adapter": "Intel(R) Xeon(R) Processor (2 threads)",
  "scene": "scenes/quick.toml",
  "version": "0.2.0",
  "steps": 6319,
  "sim_time": 631.9000000000001,
  "wall_seconds": 0.21392009,
  "error_norm_final": 2.1018319721606586e-11,
  "t_90": 164.5,
  "t_99": 286.90000000000003,
  "t_999": 490.3,
  "t_full": 631.9000000000001,
  "min_separation_margin": -0.25,
  "collisions": 2,
  "first_collision": {
    "pair": [
      1,
      2
    ],
    "t": 12.300000000000002
  },
  "contact_filter_steps": 3,
  "waypoint_reselections": 1,
  "min_obstacle_clearance": 0.75,
  "obstacle_collisions": 0,
  "solid_voxels": 120,
  "outside_region_voxels": 0,
  "coverable_voxels": 15800,
  "uncoverable_voxels": 80,
  "error_rises": 1,
  "first_error_rise": {
    "amount": 1.5e-9,
    "t": 0.1
  },
  "stop_reason": "full_coverage",
  "target": 0.5,
  "quadrature": "byparts",
  "controller": "paper",
  "grid": {
    "min": [
      0.0,
      -2.5,
      0.0
    ],
    "voxel": 1.0,
    "shape": [
      20,
      40,
      40
    ]
  },
  "agents_params": [
    {
      "range": 6.0,
      "body_radius": 1.0,
      "half_angle_deg": 90.0
    },
    {
      "range": 6.0,
      "body_radius": 1.0,
      "half_angle_deg": 45.00000000000001
    }
  ],
  "agents": [
    {
      "effort": 1282.7215107695865,
      "weighted_effort": 0.0,
      "time_in_mode": {
        "local": 151.69999999999567,
        "global": 305.00000000000085,
        "scan": 174.1999999999944,
        "hold": 0.9999999999999999
      },
      "mode_switches": 91
    },
    {
      "effort": 641.0,
      "weighted_effort": 0.125,
      "time_in_mode": {
        "local": 150.9999999999957,
        "global": 303.60000000000053,
        "scan": 176.29999999999427,
        "hold": 0.9999999999999999
      },
      "mode_switches": 85
    }
  ]
}
"#;

    fn parse(text: &str) -> Result<Summary, Error> {
        Summary::parse(Path::new("run/summary.json"), text)
    }

    fn err(text: &str) -> String {
        let e = parse(text).unwrap_err();
        assert!(e.is_input(), "{e}");
        let m = e.to_string();
        assert!(m.starts_with("run/summary.json: "), "{m}");
        assert!(!m.contains('\n'), "{m}");
        m
    }

    #[test]
    fn read_back_and_written_again_byte_for_byte() {
        let s = parse(WRITTEN).unwrap();
        assert_eq!(s.backend, crate::field::Backend::Cpu);
        assert_eq!(s.stop_reason, StopStatus::FullCoverage);
        assert_eq!(s.milestones()[1], Some(286.90000000000003));
        assert_eq!(s.effort_fractions()[1], 641.0 / 1282.7215107695865);
        assert_eq!(s.grid.max(), [40.0, 37.5, 20.0]);
        assert_eq!(s.agents[0].time_in_mode.seconds()[3], 0.9999999999999999);
        let again = serde_json::to_string_pretty(&s).unwrap() + "\n";
        assert_eq!(again, WRITTEN);
    }

    #[test]
    fn summaries_of_early_versions_load() {
        // Before the contact filter, waypoint reselection and the quadrature key.
        let mut v: serde_json::Value = serde_json::from_str(WRITTEN).unwrap();
        let o = v.as_object_mut().unwrap();
        for k in [
            "contact_filter_steps",
            "waypoint_reselections",
            "quadrature",
            "min_obstacle_clearance",
            "obstacle_collisions",
            "solid_voxels",
            "outside_region_voxels",
            "coverable_voxels",
            "uncoverable_voxels",
            "controller",
        ] {
            o.remove(k).unwrap();
        }
        o.insert("version".into(), "0.1.0".into());
        o.insert("stop_reason".into(), "t_max".into());
        let s = parse(&v.to_string()).unwrap();
        assert_eq!(
            (
                s.contact_filter_steps,
                s.waypoint_reselections,
                s.quadrature.as_str()
            ),
            (0, 0, "")
        );
        assert_eq!(s.controller, "paper");
        assert_eq!(s.stop_reason, StopStatus::TMax);
        // Unknown keys (a later version's) are ignored.
        let later = WRITTEN.replacen("{\n", "{\n  \"new_key\": [1, 2],\n", 1);
        assert_eq!(parse(&later).unwrap(), parse(WRITTEN).unwrap());
    }

    #[test]
    fn errors_name_the_file_and_the_key() {
        let m = err(&WRITTEN.replace("\"t_99\"", "\"t_99x\""));
        assert!(m.ends_with(": t_99: missing"), "{m}");
        let m = err(&WRITTEN.replace("\"t_full\": 631.9000000000001", "\"t_full\": \"soon\""));
        assert!(m.contains(": t_full: invalid type"), "{m}");
        let m = err(&WRITTEN.replacen("\"scan\": 176.29999999999427", "\"scan\": -", 1));
        assert!(m.contains(": -: not valid JSON"), "{m}");
        let m = err(&WRITTEN.replacen("\"scan\": 176.29999999999427", "\"scan\": null", 1));
        assert!(
            m.contains(": agents.2.time_in_mode.scan: invalid type: null"),
            "{m}"
        );
        let m = err(&WRITTEN.replacen("\"mode_switches\": 85", "\"mode_switches\": -1", 1));
        assert!(m.contains(": agents.2.mode_switches: invalid value"), "{m}");
        let m = err(&WRITTEN.replacen("      \"range\": 6.0,\n", "", 1));
        assert!(m.contains(": agents_params[0].range: missing"), "{m}");
        let m = err(&WRITTEN.replace("\"full_coverage\"", "\"bored\""));
        assert!(m.contains(": stop_reason: unknown variant `bored`"), "{m}");
        let m = err(&WRITTEN[..WRITTEN.len() / 2]);
        assert!(m.contains(": -: not valid JSON: EOF while parsing"), "{m}");
        let m = err(&format!("{WRITTEN} {{}}"));
        assert!(
            m.contains(": -: not valid JSON: trailing characters"),
            "{m}"
        );
        for top in ["[1, 2]", "7", "null", "\"summary\""] {
            let m = err(top);
            assert!(
                m.contains(": -: expected a JSON object at the top level"),
                "{m}"
            );
        }
        let m = err("");
        assert!(m.contains(": -: not valid JSON"), "{m}");
        let m = err("{}");
        assert!(m.ends_with(": backend: missing"), "{m}");
        let m = err(&WRITTEN.replacen("\"t_90\": 164.5,", "\"t_90\": 1e999,", 1));
        assert!(
            m.contains(": -: not valid JSON: number out of range"),
            "{m}"
        );
    }

    #[test]
    fn values_are_checked() {
        let m = err(&WRITTEN.replace("\"voxel\": 1.0", "\"voxel\": 0.0"));
        assert!(m.contains(": grid.voxel: must be positive"), "{m}");
        let m = err(&WRITTEN.replacen("      20,\n", "      0,\n", 1));
        assert!(m.contains(": grid.shape[0]: must be positive"), "{m}");
        let m = err(&WRITTEN.replace("\"target\": 0.5", "\"target\": -0.5"));
        assert!(m.contains(": target: must be positive"), "{m}");
        let m = err(&WRITTEN.replacen("\"body_radius\": 1.0", "\"body_radius\": -1.0", 1));
        assert!(
            m.contains(": agents_params[0].body_radius: must not be negative"),
            "{m}"
        );
        let mut v: serde_json::Value = serde_json::from_str(WRITTEN).unwrap();
        v["agents_params"].as_array_mut().unwrap().pop();
        let m = err(&v.to_string());
        assert!(m.contains(": agents_params: expected 2 entries"), "{m}");
        v["agents"] = serde_json::json!([]);
        let m = err(&v.to_string());
        assert!(m.contains(": agents: empty list"), "{m}");
    }
}
