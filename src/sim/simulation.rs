//! [`Simulation`]: one scene on one field as a library object, with no file
//! I/O, progress bar or signal handling inside (rapier's `PhysicsPipeline`
//! is the model). It owns the state, steps it, and answers read-only
//! questions; the run loop of `output::run` adds the outputs through
//! `RunObserver`s.
//!
//! A step is the two phases of [`super::step`]: [`Simulation::decide`] (terms
//! on `Q(t)`, guards, commands and the run's monitors, then the stop rules)
//! and [`Simulation::advance`] (deposit and kinematics to `t + dt`). A run
//! ends at a decision: the last instant is decided (and can be recorded) but
//! not advanced.

use std::sync::Arc;

use super::checkpoint::image::{Decided, SimImage};
use super::checkpoint::{covsim_version, scene_fingerprint, Checkpoint};
pub use super::state::StopReason;
use super::state::{AgentState, SimState};
use super::step::{advance, augmentation_balls, decide, monitor_separation, StepContext};
use crate::error::Error;
use crate::field::{AgentView, BackendInfo, CoverageField};
use crate::model::automaton::Mode;
use crate::model::control::cap;
use crate::model::kinematics::Command;
use crate::scene::Scene;

/// The field a simulation steps: its own, or one it borrows.
enum FieldSlot<'f> {
    Owned(Box<dyn CoverageField>),
    Borrowed(&'f mut dyn CoverageField),
}

impl FieldSlot<'_> {
    fn get(&mut self) -> &mut dyn CoverageField {
        match self {
            FieldSlot::Owned(f) => f.as_mut(),
            FieldSlot::Borrowed(f) => &mut **f,
        }
    }

    fn peek(&self) -> &dyn CoverageField {
        match self {
            FieldSlot::Owned(f) => f.as_ref(),
            FieldSlot::Borrowed(f) => &**f,
        }
    }
}

/// Steps to reach `t_max` with step `dt`.
pub fn steps_for(t_max: f64, dt: f64) -> u64 {
    (t_max / dt - 1e-9).ceil().max(0.0) as u64
}

/// One scene on one coverage field.
pub struct Simulation<'f> {
    ctx: StepContext,
    field: FieldSlot<'f>,
    state: SimState,
    /// The state before the last decision phase (what a checkpoint holds).
    pre: Option<SimState>,
    t_max: f64,
    max_steps: u64,
    interrupt: bool,
    /// The separation margin of the last decision.
    margin: f64,
    stopped: Option<StopReason>,
}

impl<'f> Simulation<'f> {
    /// A fresh run of `scene` on its own `field` (which holds the start
    /// field): sets the field's quadrature and computes `E(0)`.
    pub fn new(scene: Scene, field: Box<dyn CoverageField>) -> Result<Simulation<'static>, Error> {
        Simulation::start(Arc::new(scene), FieldSlot::Owned(field))
    }

    /// [`Simulation::new`] on a field the caller keeps.
    pub fn with_field(scene: Scene, field: &'f mut dyn CoverageField) -> Result<Self, Error> {
        Simulation::start(Arc::new(scene), FieldSlot::Borrowed(field))
    }

    /// The run of `ck` continued on `field`, which the caller created from
    /// the checkpoint's field; `ck_path` names the checkpoint in errors.
    pub fn resume(
        scene: Scene,
        field: &'f mut dyn CoverageField,
        ck: &Checkpoint,
        ck_path: &std::path::Path,
    ) -> Result<Self, Error> {
        field.set_quadrature(scene.quadrature);
        // Before the sums: the clutter resyncs them (and zeroes solids,
        // which the checkpoint's field already holds at 0).
        field.set_clutter(scene.clutter()?)?;
        if let Some(s) = &ck.sums {
            field
                .import_sums(s)
                .map_err(|e| Error::input(ck_path, "sums", e.to_string()))?;
        }
        let scene = Arc::new(scene);
        let t_max = scene.time.t_max;
        Ok(Simulation {
            max_steps: steps_for(t_max, scene.time.dt),
            ctx: StepContext::shared(scene),
            field: FieldSlot::Borrowed(field),
            state: ck.state.clone(),
            pre: None,
            t_max,
            interrupt: false,
            margin: f64::INFINITY,
            stopped: None,
        })
    }

    /// This simulation as it stands, decided or not ([`SimImage`]): the
    /// state before the current decision, the field and its sums, and the
    /// decision itself. `scene_source`, `record_every` and `wall_seconds`
    /// go into its checkpoint as a run's would.
    pub fn image(
        &mut self,
        scene_source: String,
        record_every: f64,
        wall_seconds: f64,
    ) -> Result<SimImage, Error> {
        let decided = self
            .pre
            .as_ref()
            .is_some_and(|p| p.steps == self.state.steps);
        let before = if decided {
            self.pre.clone().unwrap_or_else(|| self.state.clone())
        } else {
            self.state.clone()
        };
        let checkpoint = Checkpoint::of(
            self,
            &before,
            scene_source,
            record_every,
            wall_seconds,
            [0, 0],
        )?;
        Ok(SimImage {
            checkpoint,
            interrupt: self.interrupt,
            decided: decided.then(|| Decided {
                state: self.state.clone(),
                margin: self.margin,
                stopped: self.stopped,
            }),
        })
    }

    /// The simulation `img` holds, on `field`, which the caller created from
    /// the image's field (`img.checkpoint.field`); `name` stands for the
    /// image in errors. A decided image is decided again (the same bits, as
    /// a resumed checkpoint is) before its decided state is put back. The image is checked against `scene` as a
    /// checkpoint is ([`Checkpoint::check_scene`]).
    pub fn restore(
        scene: Scene,
        mut field: Box<dyn CoverageField>,
        img: &SimImage,
        name: &std::path::Path,
    ) -> Result<Simulation<'static>, Error> {
        let ck = &img.checkpoint;
        ck.check_scene(name, &scene)?;
        field.set_quadrature(scene.quadrature);
        field.set_clutter(scene.clutter()?)?;
        if let Some(s) = &ck.sums {
            field
                .import_sums(s)
                .map_err(|e| Error::input(name, "sums", e.to_string()))?;
        }
        let scene = Arc::new(scene);
        let mut sim = Simulation {
            max_steps: steps_for(ck.t_max, scene.time.dt),
            ctx: StepContext::shared(scene),
            field: FieldSlot::Owned(field),
            state: ck.state.clone(),
            pre: None,
            t_max: ck.t_max,
            interrupt: img.interrupt,
            margin: f64::INFINITY,
            stopped: None,
        };
        if let Some(d) = &img.decided {
            if d.state.steps != ck.state.steps || d.state.agents.len() != ck.state.agents.len() {
                return Err(Error::input(
                    name,
                    "state",
                    "the decided state is not of the checkpoint's step",
                ));
            }
            // The decision again, on the state before it: a backend may keep
            // what its local terms sensed for the deposit (the CPU backend
            // does, and its deposit then adds the same bits); then the
            // decided state as it stood, its commands as overridden.
            sim.decide()?;
            sim.state = d.state.clone();
            sim.margin = d.margin;
            sim.stopped = d.stopped;
        }
        Ok(sim)
    }

    fn start(scene: Arc<Scene>, mut field: FieldSlot<'f>) -> Result<Self, Error> {
        field.get().set_quadrature(scene.quadrature);
        // Obstacles and region (built once per scene, shared by its clones;
        // a field opened with them already keeps them as they are).
        field.get().set_clutter(scene.clutter()?)?;
        let mut state = SimState::new(&scene, 0.0);
        let e0 = initial_error(&scene, &state, field.get())?;
        state.e0 = e0;
        state.error = e0;
        let t_max = scene.time.t_max;
        Ok(Simulation {
            max_steps: steps_for(t_max, scene.time.dt),
            ctx: StepContext::shared(scene),
            field,
            state,
            pre: None,
            t_max,
            interrupt: false,
            margin: f64::INFINITY,
            stopped: None,
        })
    }

    /// Run to `t_max` instead of the scene's `time.t_max`.
    pub fn set_t_max(&mut self, t_max: f64) {
        self.t_max = t_max;
        self.max_steps = steps_for(t_max, self.ctx.scene.time.dt);
    }

    /// Stop at the next decision (which is then recorded as `interrupted`).
    pub fn interrupt(&mut self) {
        self.interrupt = true;
    }

    /// Whether [`Simulation::interrupt`] was called.
    pub fn interrupt_requested(&self) -> bool {
        self.interrupt
    }

    /// The decision phase at the current time (eq. 12–37 and the automaton),
    /// the run's monitors (milestones, error rises, separation), then the
    /// stop rules: `Some(reason)` ends the run at this instant.
    pub fn decide(&mut self) -> Result<Option<StopReason>, Error> {
        self.pre = Some(self.state.clone());
        let st = &mut self.state;
        let prev_error = st.error;
        decide(&self.ctx, st, self.field.get())?;
        let en = st.error_norm();
        st.milestones.observe(st.t, en);
        if st.error > prev_error + 1e-12 * st.e0.max(1e-30) {
            st.monitors.error_rises += 1;
            if st.monitors.first_error_rise.is_none() {
                st.monitors.first_error_rise = Some((st.t, st.error - prev_error));
            }
        }
        self.margin = monitor_separation(&self.ctx.scene, st);
        if let Some(w) = &self.ctx.world {
            super::obstacles::monitor_clearance(&self.ctx.scene, w, st);
        }
        let reason = if en <= self.ctx.scene.time.stop_error {
            Some(StopReason::FullCoverage)
        } else if st.steps >= self.max_steps {
            Some(StopReason::TMax)
        } else if self.interrupt {
            Some(StopReason::Interrupted)
        } else {
            None
        };
        self.stopped = reason;
        Ok(reason)
    }

    /// Between [`Simulation::decide`] and [`Simulation::advance`]: replace
    /// agent `i`'s command over `[t, t + dt)` by `cmd`, capped to the agent's
    /// `max_speed` and `max_rate` as the automaton's commands are. This is
    /// the hook of external controllers (a learned policy, a residual on the
    /// paper's command, which [`Simulation::agents`] shows after the
    /// decision); a run that never calls it is the paper's, bit for bit.
    /// The automaton's state (mode, waypoint, clocks) is left alone, and the
    /// effort counts the command applied. Errors: no such agent, a
    /// non-finite command, or no decision to override (before the first
    /// [`Simulation::decide`], after an advance, or once the run stopped).
    pub fn override_command(&mut self, i: usize, cmd: Command) -> Result<(), Error> {
        let n = self.state.agents.len();
        let decided = self
            .pre
            .as_ref()
            .is_some_and(|p| p.steps == self.state.steps);
        if i >= n {
            return Err(Error::Other(format!(
                "override_command: no agent {i} (the scene has {n}, indices from 0)"
            )));
        }
        if !decided || self.stopped.is_some() {
            return Err(Error::Other(
                "override_command: only between decide() and advance() of a running simulation"
                    .into(),
            ));
        }
        if !cmd.is_finite() {
            return Err(Error::NonFinite {
                quantity: "overridden command".into(),
                agent: i + 1,
                time: self.state.t,
            });
        }
        let a = &self.ctx.scene.agents[i];
        self.state.agents[i].cmd = cap(cmd, a.max_speed, a.max_rate);
        Ok(())
    }

    /// The integration phase: deposit and kinematics to `t + dt`.
    pub fn advance(&mut self) -> Result<(), Error> {
        advance(&self.ctx, &mut self.state, self.field.get())
    }

    /// One step: decide, then advance unless a stop rule holds.
    pub fn step(&mut self) -> Result<Option<StopReason>, Error> {
        if let Some(r) = self.decide()? {
            return Ok(Some(r));
        }
        self.advance()?;
        Ok(None)
    }

    /// Step until a stop rule holds (or `stop(self)` says so after a step,
    /// which then ends the run as interrupted at the next decision).
    pub fn run_until(
        &mut self,
        mut stop: impl FnMut(&Simulation) -> bool,
    ) -> Result<StopReason, Error> {
        loop {
            if let Some(r) = self.step()? {
                return Ok(r);
            }
            if stop(self) {
                self.interrupt();
            }
        }
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.ctx.scene
    }

    /// The full state (agents, clocks, monitors, milestones).
    pub fn state(&self) -> &SimState {
        &self.state
    }

    /// The state before the last decision phase (`None` before the first).
    pub fn state_before_decision(&self) -> Option<&SimState> {
        self.pre.as_ref()
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.state.t
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.state.steps
    }

    /// The horizon, s.
    pub fn t_max(&self) -> f64 {
        self.t_max
    }

    /// The agents.
    pub fn agents(&self) -> &[AgentState] {
        &self.state.agents
    }

    /// Each agent's mode.
    pub fn modes(&self) -> Vec<Mode> {
        self.state.agents.iter().map(|a| a.mode).collect()
    }

    /// `E/E0` at the last decision.
    pub fn error_norm(&self) -> f64 {
        self.state.error_norm()
    }

    /// Min over pairs of `d_ij − r_i − r_j` at the last decision.
    pub fn separation_margin(&self) -> f64 {
        self.margin
    }

    /// Why the run stopped, once it has.
    pub fn stop_reason(&self) -> Option<StopReason> {
        self.stopped
    }

    /// The backend and device.
    pub fn backend(&self) -> BackendInfo {
        self.field.peek().info()
    }

    /// The field backend (for queries such as the incremental sums).
    pub fn field(&self) -> &dyn CoverageField {
        self.field.peek()
    }

    /// A copy of `Q`, `(nz, ny, nx)` C order.
    pub fn read_field(&mut self) -> Result<Vec<f32>, Error> {
        self.field.get().read_field()
    }

    /// `∫_{D_j} min(C*, Q)` and the full flag of every subdomain, without
    /// augmentation balls (see [`CoverageField::subdomain_sums`]).
    pub fn subdomain_sums(&mut self) -> Result<Vec<crate::field::SubdomainSum>, Error> {
        self.field.get().subdomain_sums(&[])
    }

    /// `Q` at flat voxel indices (see [`CoverageField::sample`]).
    pub fn sample_field(&mut self, idx: &[usize]) -> Result<Vec<f32>, Error> {
        self.field.get().sample(idx)
    }
}

/// `E(0)` as the backend reports it for the start state: the same sum as
/// every later `E(t)`, so that `E/E0` is exactly 1 at `t = 0` and the
/// reduction order is fixed.
fn initial_error(
    scene: &Scene,
    st: &SimState,
    field: &mut dyn CoverageField,
) -> Result<f64, Error> {
    let views: Vec<AgentView> = (0..st.agents.len())
        .map(|i| AgentView {
            sensor: st.agents[i].sensor(&scene.agents[i]),
            balls: augmentation_balls(scene, &st.agents, i),
        })
        .collect();
    let e = field.local_terms(&views)?.error;
    if e.is_finite() {
        Ok(e)
    } else {
        Err(Error::NonFinite {
            quantity: "initial field error E(0)".into(),
            agent: 0,
            time: 0.0,
        })
    }
}

/// A checkpoint is taken of a simulation here, beside it, so that
/// `checkpoint.rs` (the file format) does not name the simulation.
impl Checkpoint {
    /// The checkpoint of `sim` at state `st` (its state, or the one before
    /// its last decision) with the field as it is now: `scene_source` names
    /// the scene as `summary.json` does, and `record_every`, `wall_seconds`
    /// and `csv_bytes` are the run's.
    pub fn of(
        sim: &mut Simulation,
        st: &SimState,
        scene_source: String,
        record_every: f64,
        wall_seconds: f64,
        csv_bytes: [u64; 2],
    ) -> Result<Checkpoint, Error> {
        let g = sim.scene().domain.grid();
        let field = sim.read_field()?;
        let scene = sim.scene();
        Ok(Checkpoint {
            version: covsim_version().into(),
            fingerprint: scene_fingerprint(scene),
            quadrature: scene.quadrature,
            scene_source,
            backend: sim.backend().backend,
            t_max: sim.t_max(),
            record_every,
            wall_seconds,
            csv_bytes,
            state: st.clone(),
            shape: [g.n[2], g.n[1], g.n[0]],
            field,
            sums: sim.field().export_sums(),
        })
    }
}
