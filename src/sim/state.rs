//! Plain simulation state: the agents and the run's clocks and monitors.
//! Stepping lives in [`super::step`]; this module holds data only.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::model::automaton::Mode;
use crate::model::kinematics::Command;
use crate::model::sensing::Sensor;
use crate::scene::{AgentParams, Scene};

/// One agent's state.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentState {
    /// Position, m.
    pub p: [f64; 3],
    /// Attitude Φ Θ Ψ, rad.
    pub att: [f64; 3],
    /// Current mode.
    pub mode: Mode,
    /// Chosen subdomain `j̃` (global, scan, hold); `None` before any choice or
    /// when every subdomain is full.
    pub waypoint: Option<usize>,
    /// Waypoint position `p* = W_j̃`, m.
    pub p_star: [f64; 3],
    /// Target attitude: `Ω*` in global mode, `Ω**` in scan.
    pub att_star: [f64; 3],
    /// Time spent in hold since entering it, s.
    pub hold_clock: f64,
    /// Global mode with no waypoint (all full): time waited, s.
    pub wait_clock: f64,
    /// `Γ_i`, the weighted actuation effort (eq. 30).
    pub gamma_acc: f64,
    /// `∫ |u|+|v|+|w|+|r|+|s| dt`.
    pub effort: f64,
    /// Seconds spent in each mode (indexed by [`Mode::index`]).
    pub time_in_mode: [f64; 4],
    /// Number of mode changes.
    pub mode_switches: u64,
    /// Deadlock leader: follows `V0` alone until it arrives.
    pub leader: bool,
    /// Stall detection: reference position and time.
    pub stall_ref: ([f64; 3], f64),
    /// The command applied over `[t, t + dt)`.
    pub cmd: Command,
    /// `ê_i(t)` (eq. 12, with augmentation).
    pub e_hat: f64,
    /// `a0..a5` at `t`.
    pub terms: [f64; 6],
    /// Global mode among obstacles: the corners of the geodesic path still
    /// ahead, the waypoint `p*` last (docs/model.md §13); empty in the open
    /// box, where the agent flies straight to `p*`.
    pub path: Vec<[f64; 3]>,
}

impl AgentState {
    /// The start state of an agent.
    pub fn new(p: &AgentParams) -> AgentState {
        AgentState {
            p: p.position,
            att: p.attitude,
            mode: Mode::Local,
            waypoint: None,
            p_star: p.position,
            att_star: p.attitude,
            hold_clock: 0.0,
            wait_clock: 0.0,
            gamma_acc: 0.0,
            effort: 0.0,
            time_in_mode: [0.0; 4],
            mode_switches: 0,
            leader: false,
            stall_ref: (p.position, 0.0),
            cmd: Command::default(),
            e_hat: 0.0,
            terms: [0.0; 6],
            path: Vec::new(),
        }
    }

    /// The sensor of this agent with parameters `a`.
    pub fn sensor(&self, a: &AgentParams) -> Sensor {
        Sensor {
            p: self.p,
            theta: self.att[1],
            psi: self.att[2],
            range: a.range,
            half_angle: a.half_angle,
        }
    }
}

/// Safety monitors over the run.
#[derive(Clone, Debug, PartialEq)]
pub struct Monitors {
    /// `min d_ij − r_i − r_j` over time and pairs (∞ with one agent).
    pub min_separation_margin: f64,
    /// Collision events: a pair entering `d_ij ≤ r_i + r_j`.
    pub collisions: u64,
    /// First collision: time and 1-based pair.
    pub first_collision: Option<(f64, usize, usize)>,
    /// Pairs in contact at the last check (row-major upper triangle flags).
    pub in_contact: Vec<bool>,
    /// Agent-steps in which the contact filter changed a displacement.
    pub contact_filter_steps: u64,
    /// Waypoints given up because a neighbour sat on them.
    pub waypoint_reselections: u64,
    /// Rises of `E` beyond float tolerance.
    pub error_rises: u64,
    /// First rise: time and size.
    pub first_error_rise: Option<(f64, f64)>,
    /// Min over time and agents of the distance from an agent's centre to
    /// the nearest point of a solid voxel's cube, less its body radius (∞
    /// without solids).
    pub min_obstacle_clearance: f64,
    /// Agent-steps at which that clearance was negative.
    pub obstacle_collisions: u64,
}

/// The levels of `E/E0` behind `t_90`, `t_99`, `t_999` and `t_full`.
pub const MILESTONE_LEVELS: [f64; 4] = [0.1, 0.01, 0.001, 1e-10];

/// First times the normalized error fell to each of [`MILESTONE_LEVELS`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Milestones {
    /// `t_90`.
    pub t_90: Option<f64>,
    /// `t_99`.
    pub t_99: Option<f64>,
    /// `t_999`.
    pub t_999: Option<f64>,
    /// `t_full` (`E/E0 ≤ 1e-10`).
    pub t_full: Option<f64>,
}

impl Milestones {
    /// Note the normalized error at time `t`.
    pub fn observe(&mut self, t: f64, e: f64) {
        let slots = [
            &mut self.t_90,
            &mut self.t_99,
            &mut self.t_999,
            &mut self.t_full,
        ];
        for (slot, level) in slots.into_iter().zip(MILESTONE_LEVELS) {
            if slot.is_none() && e <= level {
                *slot = Some(t);
            }
        }
    }
}

/// The whole simulation state.
#[derive(Clone, Debug)]
pub struct SimState {
    /// Simulated time, s.
    pub t: f64,
    /// Steps taken.
    pub steps: u64,
    /// Agents, in scene order.
    pub agents: Vec<AgentState>,
    /// `E(0)`.
    pub e0: f64,
    /// `E(t)`.
    pub error: f64,
    /// Error milestones.
    pub milestones: Milestones,
    /// Safety monitors.
    pub monitors: Monitors,
    /// Seeded RNG (deadlock leader draw).
    pub rng: ChaCha8Rng,
    /// The controller's own state (`sim::controller`).
    pub control: super::controller::tables::ControlState,
}

impl SimState {
    /// The start state of a scene, with `E(0) = e0`.
    pub fn new(scene: &Scene, e0: f64) -> SimState {
        let n = scene.agents.len();
        SimState {
            t: 0.0,
            steps: 0,
            agents: scene.agents.iter().map(AgentState::new).collect(),
            e0,
            error: e0,
            milestones: Milestones::default(),
            monitors: Monitors {
                min_separation_margin: f64::INFINITY,
                collisions: 0,
                first_collision: None,
                in_contact: vec![false; n * n],
                contact_filter_steps: 0,
                waypoint_reselections: 0,
                error_rises: 0,
                first_error_rise: None,
                min_obstacle_clearance: f64::INFINITY,
                obstacle_collisions: 0,
            },
            rng: ChaCha8Rng::seed_from_u64(scene.seed),
            control: super::controller::tables::ControlState::new(scene),
        }
    }

    /// `E(t)/E(0)` (0 when `E(0) = 0`).
    pub fn error_norm(&self) -> f64 {
        if self.e0 > 0.0 {
            self.error / self.e0
        } else {
            0.0
        }
    }
}

/// Why a run stopped (`summary.json`'s `stop_reason`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// `E/E0 ≤ time.stop_error`.
    FullCoverage,
    /// The horizon was reached.
    TMax,
    /// [`Simulation::interrupt`](super::simulation::Simulation::interrupt)
    /// was called (a signal, in the CLI).
    Interrupted,
}

impl StopReason {
    /// The spelling of `summary.json`.
    pub fn as_str(self) -> &'static str {
        match self {
            StopReason::FullCoverage => "full_coverage",
            StopReason::TMax => "t_max",
            StopReason::Interrupted => "interrupted",
        }
    }
}
