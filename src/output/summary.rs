//! `summary.json`: the run's result in one file.

use std::path::Path;

use serde::Serialize;

use crate::atomic::write_atomic;
use crate::error::Error;
use crate::scene::Scene;
use crate::sim::state::SimState;

/// Seconds in each mode.
#[derive(Clone, Debug, Serialize)]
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

/// One agent's totals.
#[derive(Clone, Debug, Serialize)]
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
#[derive(Clone, Debug, Serialize)]
pub struct GridSummary {
    /// Lower corner, m.
    pub min: [f64; 3],
    /// Voxel edge, m.
    pub voxel: f64,
    /// `(nz, ny, nx)`.
    pub shape: [usize; 3],
}

/// Per-agent sensor and body parameters, for renderers.
#[derive(Clone, Debug, Serialize)]
pub struct AgentParamsSummary {
    /// `R`, m.
    pub range: f64,
    /// `r`, m.
    pub body_radius: f64,
    /// `α`, degrees.
    pub half_angle_deg: f64,
}

/// How a run ended (`summary.json`'s `stop_reason`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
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

/// The whole `summary.json`.
#[derive(Clone, Debug, Serialize)]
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
    pub t_90: Option<f64>,
    /// First time `E/E0 ≤ 0.01`.
    pub t_99: Option<f64>,
    /// First time `E/E0 ≤ 0.001`.
    pub t_999: Option<f64>,
    /// First time `E/E0 ≤ 1e-10`.
    pub t_full: Option<f64>,
    /// `min d_ij − r_i − r_j` over time and pairs (`null` with one agent).
    pub min_separation_margin: Option<f64>,
    /// Collision events.
    pub collisions: u64,
    /// First collision: `{t, pair}`.
    pub first_collision: Option<serde_json::Value>,
    /// Agent-steps in which the contact filter changed a displacement.
    pub contact_filter_steps: u64,
    /// Waypoints given up because a neighbour sat on them.
    pub waypoint_reselections: u64,
    /// Rises of `E` beyond float tolerance.
    pub error_rises: u64,
    /// First rise: `{t, amount}`.
    pub first_error_rise: Option<serde_json::Value>,
    /// Why the run stopped: `"full_coverage"`, `"t_max"`, `"interrupted"`, `"error"`.
    pub stop_reason: StopStatus,
    /// `C*`.
    pub target: f64,
    /// Quadrature of the gradient terms (`"byparts"`, `"midpoint"`).
    pub quadrature: String,
    /// The grid of `field.npy`.
    pub grid: GridSummary,
    /// Agent parameters.
    pub agents_params: Vec<AgentParamsSummary>,
    /// Per-agent totals.
    pub agents: Vec<AgentSummary>,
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
            error_rises: m.error_rises,
            first_error_rise: m
                .first_error_rise
                .map(|(t, a)| serde_json::json!({"t": t, "amount": a})),
            stop_reason,
            target: scene.target,
            quadrature: scene.quadrature.name().into(),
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

    /// Write `summary.json` atomically.
    pub fn write(&self, path: &Path) -> Result<(), Error> {
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Other(e.to_string()))?;
        write_atomic(path, |w| {
            use std::io::Write;
            w.write_all(text.as_bytes())?;
            w.write_all(b"\n")
        })
    }
}
