//! `covsim.Simulation`: a scene on a field backend, stepped from Python.
//!
//! Stepping releases the GIL (`Python::detach`) and checks for Ctrl-C
//! between slices of about 50 ms. A step is the core's two phases, decide
//! then advance; `decide()`, `override_commands()` and `advance()` expose
//! them for external controllers (the PettingZoo environment), and
//! `step()`/`run()` do both, so that a scene stepped here is bit for bit the
//! run of `covsim run --t-max` on the CPU backend. Rows of `metrics.csv`
//! are kept in memory at the CLI's default rate (every `record_every`
//! simulated seconds and at the last decision).

use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use covsim::field::{open_backend_with, BackendKind};
use covsim::model::kinematics::{r1, Command};
use covsim::output::columns::MetricsColumns;
use covsim::output::summary::{StopStatus, Summary};
use covsim::scene::Scene;
use covsim::sim::checkpoint::image::SimImage;
use covsim::sim::simulation::{steps_for, Simulation, StopReason};
use covsim::viz::slice::{extract_slice, render_slice, Axis};
use covsim::Error;
use numpy::ndarray::{Array1, Array2, Array3, Array4};
use numpy::{IntoPyArray, PyArray2, PyArray3, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{bad_arg, json_to_py, to_py};
use crate::scene::{scene_arg, PyScene};
use crate::views;

/// Where a simulation is between its two phases.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    /// Ready to decide at the current time.
    Ready,
    /// Decided at the current time; `Some` when a stop rule held.
    Decided(Option<StopReason>),
}

/// The simulation and what the Python object adds: the phase, the metrics
/// rows, the wall time.
pub(crate) struct Stepper {
    pub(crate) sim: Simulation<'static>,
    phase: Phase,
    record_stride: u64,
    metrics: MetricsColumns,
    wall: f64,
}

impl Stepper {
    /// A fresh run of `scene` on a new field of `kind`, recording every
    /// `record_every` simulated seconds (checked by the caller).
    pub(crate) fn open(
        scene: Scene,
        kind: BackendKind,
        record_every: f64,
    ) -> Result<Stepper, Error> {
        let field = open_backend_with(
            kind,
            scene.domain.grid(),
            scene.target,
            scene.subdomain_side(),
            scene.load_initial()?,
            scene.clutter()?,
        )?;
        Stepper::on(scene, field, record_every)
    }

    /// A fresh run of `scene` on `field` (which holds the start field).
    pub(crate) fn on(
        scene: Scene,
        field: Box<dyn covsim::field::CoverageField>,
        record_every: f64,
    ) -> Result<Stepper, Error> {
        let sim = Simulation::new(scene, field)?;
        Ok(Stepper::around(
            sim,
            record_every,
            MetricsColumns::new(0),
            0.0,
        ))
    }

    fn around(
        sim: Simulation<'static>,
        record_every: f64,
        metrics: MetricsColumns,
        wall: f64,
    ) -> Stepper {
        let n = sim.agents().len();
        let dt = sim.scene().time.dt;
        let decided = sim
            .state_before_decision()
            .is_some_and(|p| p.steps == sim.steps());
        Stepper {
            phase: if decided {
                Phase::Decided(sim.stop_reason())
            } else {
                Phase::Ready
            },
            record_stride: ((record_every / dt).round() as u64).max(1),
            metrics: if metrics.agents == n {
                metrics
            } else {
                MetricsColumns::new(n)
            },
            wall,
            sim,
        }
    }

    /// The image of the simulation (for pickling).
    fn image(&mut self, source: String, record_every: f64) -> Result<SimImage, Error> {
        let wall = self.wall;
        self.sim.image(source, record_every, wall)
    }

    pub(crate) fn decide(&mut self) -> Result<Option<StopReason>, Error> {
        let r = self.sim.decide()?;
        if self.sim.steps().is_multiple_of(self.record_stride) || r.is_some() {
            self.metrics
                .record(self.sim.state(), self.sim.separation_margin());
        }
        self.phase = Phase::Decided(r);
        Ok(r)
    }

    pub(crate) fn advance(&mut self) -> Result<(), Error> {
        self.sim.advance()?;
        self.phase = Phase::Ready;
        Ok(())
    }

    /// Whether the run may go on from a decision that stopped it: only one
    /// stopped by the horizon, once the horizon has moved.
    fn may_continue(&self, r: StopReason) -> bool {
        r == StopReason::TMax
            && self.sim.steps() < steps_for(self.sim.t_max(), self.sim.scene().time.dt)
    }

    /// One step: decide (unless decided), then advance unless a stop rule
    /// holds. `Some(reason)` once the run has stopped.
    fn step(&mut self) -> Result<Option<StopReason>, Error> {
        match self.phase {
            Phase::Decided(Some(r)) if !self.may_continue(r) => return Ok(Some(r)),
            Phase::Decided(_) => self.advance()?,
            Phase::Ready => {}
        }
        if let Some(r) = self.decide()? {
            return Ok(Some(r));
        }
        self.advance()?;
        Ok(None)
    }

    /// Up to `n` steps, for at most `budget` of wall time.
    fn steps(&mut self, n: u64, budget: Duration) -> (u64, Result<Option<StopReason>, Error>) {
        let t0 = Instant::now();
        let mut done = 0;
        let out = loop {
            if done == n || t0.elapsed() >= budget {
                break Ok(None);
            }
            match self.step() {
                Ok(None) => done += 1,
                other => break other,
            }
        };
        self.wall += t0.elapsed().as_secs_f64();
        (done, out)
    }

    fn read_field(&mut self) -> Result<Vec<f32>, Error> {
        self.sim.read_field()
    }

    fn sample(&mut self, idx: &[usize]) -> Result<Vec<f32>, Error> {
        self.sim.sample_field(idx)
    }

    pub(crate) fn stop_reason(&self) -> Option<StopReason> {
        match self.phase {
            Phase::Decided(Some(r)) if !self.may_continue(r) => Some(r),
            _ => None,
        }
    }
}

/// Wall time per slice of stepping without the GIL, between checks for Ctrl-C.
const SLICE: Duration = Duration::from_millis(50);

fn reason_str(r: Option<StopReason>) -> Option<&'static str> {
    r.map(StopReason::as_str)
}

/// A scene on a field backend, stepped from Python.
///
/// ``Simulation(scene, backend="cpu", record_every=1.0)``: ``scene`` is a
/// ``Scene`` or a path; ``backend`` is ``"cpu"`` (the reference, bit for bit
/// ``covsim run``), ``"gpu"`` (any wgpu adapter) or ``"auto"`` (a hardware
/// GPU, else the CPU). ``metrics()`` keeps a row every ``record_every``
/// simulated seconds and at the last decision, as ``metrics.csv`` does.
#[pyclass(name = "Simulation", module = "covsim")]
pub struct PySimulation {
    // A mutex makes the class `Sync`, as PyO3 asks, without an `unsafe impl`:
    // a `Simulation` is `Send` (its field is a `CoverageField: Send`) but not
    // `Sync`. Methods with `&mut self` (every step) take it without locking.
    inner: Mutex<Stepper>,
    pub(crate) scene: PyScene,
}

pub(crate) fn backend_kind(py: Python<'_>, name: &str) -> PyResult<BackendKind> {
    BackendKind::parse(name).ok_or_else(|| {
        bad_arg(
            py,
            "backend",
            format!("unknown backend {name:?}; expected \"cpu\", \"gpu\" or \"auto\""),
        )
    })
}

impl PySimulation {
    /// `st` as a `covsim.Simulation` of `scene`.
    pub(crate) fn of(st: Stepper, scene: PyScene) -> PySimulation {
        PySimulation {
            inner: Mutex::new(st),
            scene,
        }
    }

    /// The stepper, for a method with `&mut self` (no lock taken).
    pub(crate) fn stepper(&mut self) -> &mut Stepper {
        self.inner.get_mut().unwrap_or_else(|e| e.into_inner())
    }

    /// The stepper, for a method with `&self`.
    fn locked(&self) -> MutexGuard<'_, Stepper> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Run `n` steps (all, when `None`) with the GIL released, checking for
    /// signals between slices.
    fn run_steps(&mut self, py: Python<'_>, n: Option<u64>) -> PyResult<Option<&'static str>> {
        let mut left = n.unwrap_or(u64::MAX);
        loop {
            let st = self.stepper();
            let (done, out) = crate::pool::run(py, || st.steps(left, SLICE));
            left -= done;
            match out {
                Err(e) => return Err(to_py(py, e)),
                Ok(Some(r)) => return Ok(Some(r.as_str())),
                Ok(None) if left == 0 => return Ok(None),
                Ok(None) => py.check_signals()?,
            }
        }
    }

    fn n(&self) -> usize {
        self.locked().sim.agents().len()
    }

    /// A read-only bool mask `(nz, ny, nx)` of the scene's world: `on(world,
    /// voxel)`, or `default` everywhere without obstacles and region.
    fn mask<'py>(
        &self,
        py: Python<'py>,
        on: fn(&covsim::scene::world::World, usize) -> bool,
        default: bool,
    ) -> PyResult<Bound<'py, PyArray3<bool>>> {
        let guard = self.locked();
        let sc = guard.sim.scene();
        let g = sc.domain.grid();
        let world = sc.world().map_err(|e| to_py(py, e))?;
        let v: Vec<bool> = match world.as_deref() {
            Some(w) => (0..g.len()).map(|i| on(w, i)).collect(),
            None => vec![default; g.len()],
        };
        let a = Array3::from_shape_vec((g.n[2], g.n[1], g.n[0]), v)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?
            .into_pyarray(py);
        a.call_method1("setflags", (false,))?;
        Ok(a)
    }
}

#[pymethods]
impl PySimulation {
    #[new]
    #[pyo3(signature = (scene, backend = "cpu", record_every = 1.0))]
    fn new(
        py: Python<'_>,
        scene: &Bound<'_, PyAny>,
        backend: &str,
        record_every: f64,
    ) -> PyResult<PySimulation> {
        let ps = scene_arg(scene)?;
        let kind = backend_kind(py, backend)?;
        if !(record_every > 0.0 && record_every.is_finite()) {
            return Err(bad_arg(
                py,
                "record_every",
                format!("must be a positive number of seconds, got {record_every}"),
            ));
        }
        let sc = ps.scene.clone();
        let inner = crate::pool::run(py, || Stepper::open(sc, kind, record_every))
            .map_err(|e| to_py(py, e))?;
        Ok(PySimulation::of(inner, ps))
    }

    /// Take ``n`` steps (fewer if the run stops), with the GIL released.
    /// Returns the stop reason (``"full_coverage"``, ``"t_max"``) once the
    /// run has stopped, else ``None``. Stepping a stopped run does nothing.
    #[pyo3(signature = (n = 1))]
    fn step(&mut self, py: Python<'_>, n: u64) -> PyResult<Option<&'static str>> {
        if n == 0 {
            return Ok(reason_str(self.stepper().stop_reason()));
        }
        self.run_steps(py, Some(n))
    }

    /// Step until a stop rule holds: full coverage or the horizon, which
    /// ``t_max`` (s) moves (as ``covsim run --t-max``; a run stopped at its
    /// horizon goes on when it is raised). The GIL is released; Ctrl-C
    /// raises ``KeyboardInterrupt`` between steps and leaves the simulation
    /// usable. Returns the stop reason.
    #[pyo3(signature = (t_max = None))]
    fn run(&mut self, py: Python<'_>, t_max: Option<f64>) -> PyResult<&'static str> {
        if let Some(t) = t_max {
            self.set_t_max(py, t)?;
        }
        Ok(self.run_steps(py, None)?.unwrap_or("t_max"))
    }

    /// The decision phase alone at the current time (terms on ``Q(t)``,
    /// guards, the paper's commands, stop rules); returns the stop reason or
    /// ``None``. Then ``override_commands`` may replace commands, and
    /// ``advance()`` integrates to ``t + dt``. Raises ``SimulationError`` if
    /// this instant is already decided.
    fn decide(&mut self, py: Python<'_>) -> PyResult<Option<&'static str>> {
        if self.stepper().phase != Phase::Ready {
            return Err(to_py(
                py,
                Error::Other("decide(): this instant is already decided; advance() first".into()),
            ));
        }
        let st = self.stepper();
        let r = crate::pool::run(py, || st.decide()).map_err(|e| to_py(py, e))?;
        Ok(reason_str(r))
    }

    /// The integration phase alone (deposit and kinematics to ``t + dt``)
    /// after ``decide()``. Raises ``SimulationError`` without a decision, or
    /// after one that stopped the run (unless ``t_max`` was raised since).
    fn advance(&mut self, py: Python<'_>) -> PyResult<()> {
        let phase = self.stepper().phase;
        match phase {
            Phase::Decided(Some(r)) if !self.stepper().may_continue(r) => Err(to_py(
                py,
                Error::Other(format!("advance(): the run stopped ({})", r.as_str())),
            )),
            Phase::Decided(_) => {
                let st = self.stepper();
                crate::pool::run(py, || st.advance()).map_err(|e| to_py(py, e))
            }
            Phase::Ready => Err(to_py(py, Error::Other("advance(): decide() first".into()))),
        }
    }

    /// Between ``decide()`` and ``advance()``: replace agents' commands by
    /// the rows of ``commands`` (``(N, 6)``: ``u v w`` in m/s and ``q r s``
    /// in rad/s, body frame), each capped to the agent's ``max_speed`` and
    /// ``max_rate``. Rows with a NaN in the first column are left alone.
    /// Any array-like of numbers is taken (integer arrays are converted to
    /// float64); anything else raises ``InputError``.
    fn override_commands(&mut self, py: Python<'_>, commands: &Bound<'_, PyAny>) -> PyResult<()> {
        let n = self.n();
        let converted = py
            .import("numpy")?
            .call_method1("asarray", (commands, "float64"))
            .map_err(|e| bad_arg(py, "commands", format!("not an array of numbers ({e})")))?;
        let commands: PyReadonlyArray2<'_, f64> = converted.extract().map_err(|_| {
            bad_arg(
                py,
                "commands",
                format!("expected a 2-D array of shape ({n}, 6)"),
            )
        })?;
        let a = commands.as_array();
        if a.shape() != [n, 6] {
            return Err(bad_arg(
                py,
                "commands",
                format!("expected shape ({n}, 6), got {:?}", a.shape()),
            ));
        }
        for i in 0..n {
            if a[[i, 0]].is_nan() {
                continue;
            }
            let cmd = Command {
                lin: [a[[i, 0]], a[[i, 1]], a[[i, 2]]],
                rates: [a[[i, 3]], a[[i, 4]], a[[i, 5]]],
            };
            self.stepper()
                .sim
                .override_command(i, cmd)
                .map_err(|e| to_py(py, e))?;
        }
        Ok(())
    }

    /// The scene.
    #[getter]
    fn scene(&self) -> PyScene {
        self.scene.clone()
    }

    /// Simulated time, s.
    #[getter]
    fn t(&self) -> f64 {
        self.locked().sim.time()
    }

    /// Steps taken.
    #[getter]
    fn steps(&self) -> u64 {
        self.locked().sim.steps()
    }

    /// The horizon, s: the scene's ``time.t_max`` until set here or by
    /// ``run(t_max=…)`` (``covsim run --t-max``).
    #[getter]
    fn t_max(&self) -> f64 {
        self.locked().sim.t_max()
    }

    #[setter(t_max)]
    fn set_t_max(&mut self, py: Python<'_>, t: f64) -> PyResult<()> {
        if !(t.is_finite() && t >= self.stepper().sim.time()) {
            return Err(bad_arg(
                py,
                "t_max",
                format!(
                    "must be a finite time not before the current {} s, got {t}",
                    self.stepper().sim.time()
                ),
            ));
        }
        self.stepper().sim.set_t_max(t);
        Ok(())
    }

    /// ``E/E0`` at the last decision (1.0 before the first).
    #[getter]
    fn error_norm(&self) -> f64 {
        self.locked().sim.error_norm()
    }

    /// ``E(0)``, the error of the start field.
    #[getter]
    fn e0(&self) -> f64 {
        self.locked().sim.state().e0
    }

    /// ``E`` at the last decision.
    #[getter]
    fn error(&self) -> f64 {
        self.locked().sim.state().error
    }

    /// Why the run stopped (``"full_coverage"``, ``"t_max"``), or ``None``.
    #[getter]
    fn stop_reason(&self) -> Option<&'static str> {
        reason_str(self.locked().stop_reason())
    }

    /// Whether the current instant is decided and not yet advanced.
    #[getter]
    fn decided(&self) -> bool {
        matches!(self.locked().phase, Phase::Decided(_))
    }

    /// ``"cpu"`` or ``"gpu"``.
    #[getter]
    fn backend(&self) -> &'static str {
        self.locked().sim.backend().backend.as_str()
    }

    /// The adapter (or CPU) name.
    #[getter]
    fn adapter(&self) -> String {
        self.locked().sim.backend().adapter
    }

    /// Number of agents.
    #[getter]
    fn n_agents(&self) -> usize {
        self.n()
    }

    /// A copy of the coverage field ``Q``: float32, ``(nz, ny, nx)``, C
    /// order, read-only (``field.npy`` of ``covsim run``).
    #[getter]
    fn field<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let g = self.stepper().sim.scene().domain.grid();
        let st = self.stepper();
        let q = crate::pool::run(py, || st.read_field()).map_err(|e| to_py(py, e))?;
        let a = Array3::from_shape_vec((g.n[2], g.n[1], g.n[0]), q)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?
            .into_pyarray(py);
        a.call_method1("setflags", (false,))?;
        Ok(a)
    }

    /// The solid voxels: bool, ``(nz, ny, nx)`` like ``field``, read-only
    /// (``voxels.npy == 1`` of ``covsim run``); all False without obstacles.
    /// Solid voxels block sight and hold ``Q = 0``.
    #[getter]
    fn solid<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<bool>>> {
        self.mask(py, |w, i| w.solid().get(i), false)
    }

    /// The region of interest: bool, ``(nz, ny, nx)``, read-only
    /// (``voxels.npy >= 2``): the free voxels of ``[coverage] region``
    /// (docs/model.md §11), all True without obstacles and region. Its
    /// voxels that no reachable pose sees are ``uncoverable_voxels``; every
    /// other voxel counts as covered in ``E``.
    #[getter]
    fn region<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<bool>>> {
        self.mask(py, |w, i| w.region().get(i), true)
    }

    /// The agents as numpy arrays: ``position`` ``(N, 3)`` m, ``attitude``
    /// ``(N, 3)`` (Φ, Θ, Ψ) rad, ``mode`` ``(N,)`` uint8 codes into
    /// ``covsim.MODES`` (0 local, 1 global, 2 scan, 3 hold), ``effort``
    /// ``(N,)`` (∫ |u|+|v|+|w|+|r|+|s| dt), ``weighted_effort`` ``(N,)``
    /// (Γ_i), ``command`` ``(N, 6)`` (u v w q r s over ``[t, t + dt)``),
    /// ``e_hat`` ``(N,)``, ``waypoint`` ``(N, 3)`` (``p*``, m).
    #[getter]
    fn agents<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let guard = self.locked();
        let ag = guard.sim.agents();
        let n = ag.len();
        let rows3 = |f: &dyn Fn(usize) -> [f64; 3]| {
            Array2::from_shape_fn((n, 3), |(i, k)| f(i)[k]).into_pyarray(py)
        };
        let d = PyDict::new(py);
        d.set_item("position", rows3(&|i| ag[i].p))?;
        d.set_item("attitude", rows3(&|i| ag[i].att))?;
        d.set_item(
            "mode",
            Array1::from_iter(ag.iter().map(|a| a.mode.index() as u8)).into_pyarray(py),
        )?;
        d.set_item(
            "effort",
            Array1::from_iter(ag.iter().map(|a| a.effort)).into_pyarray(py),
        )?;
        d.set_item(
            "weighted_effort",
            Array1::from_iter(ag.iter().map(|a| a.gamma_acc)).into_pyarray(py),
        )?;
        d.set_item(
            "command",
            Array2::from_shape_fn((n, 6), |(i, k)| {
                let c = &ag[i].cmd;
                if k < 3 {
                    c.lin[k]
                } else {
                    c.rates[k - 3]
                }
            })
            .into_pyarray(py),
        )?;
        d.set_item(
            "e_hat",
            Array1::from_iter(ag.iter().map(|a| a.e_hat)).into_pyarray(py),
        )?;
        d.set_item("waypoint", rows3(&|i| ag[i].p_star))?;
        Ok(d)
    }

    /// ``(N, 3, 3)``: each agent's rotation ``R1(Ω)`` from body to world
    /// frame (eq. 1); a body vector ``b`` is ``R @ b`` in the world.
    fn rotations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let guard = self.locked();
        let ag = guard.sim.agents();
        let r: Vec<glam::DMat3> = ag.iter().map(|a| r1(a.att)).collect();
        // Row j, column k of agent i's matrix.
        Array3::from_shape_fn((ag.len(), 3, 3), |(i, j, k)| r[i].col(k)[j]).into_pyarray(py)
    }

    /// ``(N, 7)``: ``ê, a0, a1 … a5`` of every agent at the last decision
    /// (eq. 12, 15–21). ``a1..a5`` are zero for agents that did not need
    /// them (outside local mode and away from their target).
    fn local_terms<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let guard = self.locked();
        let ag = guard.sim.agents();
        Array2::from_shape_fn((ag.len(), 7), |(i, k)| {
            if k == 0 {
                ag[i].e_hat
            } else {
                ag[i].terms[k - 1]
            }
        })
        .into_pyarray(py)
    }

    /// The dict of ``summary.json`` for the run so far (``wall_seconds``:
    /// time spent stepping). ``stop_reason`` is ``None`` while the run goes on.
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let g = self.locked();
        let stopped = g.stop_reason();
        let status = stopped.map_or(StopStatus::Interrupted, StopStatus::from);
        let s = Summary::of(&g.sim, g.wall, status);
        let mut v = serde_json::to_value(&s)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        if stopped.is_none() {
            v["stop_reason"] = serde_json::Value::Null;
        }
        Ok(json_to_py(py, &v)?.cast_into::<PyDict>()?)
    }

    /// The rows of ``metrics.csv`` so far as columns: ``t``,
    /// ``error_norm``, ``min_separation_margin`` ``(rows,)`` (``inf`` with
    /// one agent), and ``mode`` (uint8 codes), ``effort`` ``(rows, N)``.
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = &self.locked().metrics;
        let (rows, n) = (m.len(), m.agents);
        let d = PyDict::new(py);
        d.set_item("t", m.t.clone().into_pyarray(py))?;
        d.set_item("error_norm", m.error_norm.clone().into_pyarray(py))?;
        d.set_item(
            "min_separation_margin",
            m.min_separation_margin.clone().into_pyarray(py),
        )?;
        let table = |e: numpy::ndarray::ShapeError| {
            pyo3::exceptions::PyRuntimeError::new_err(e.to_string())
        };
        d.set_item(
            "mode",
            Array2::from_shape_vec((rows, n), m.mode.clone())
                .map_err(table)?
                .into_pyarray(py),
        )?;
        d.set_item(
            "effort",
            Array2::from_shape_vec((rows, n), m.effort.clone())
                .map_err(table)?
                .into_pyarray(py),
        )?;
        Ok(d)
    }

    /// ``(N, k, k, k)`` float32: ``min(Q, C*)/C*`` sampled at ``k³`` points
    /// of a cube of half-side ``extent`` (m; default each agent's range
    /// ``R``) centred on each agent and aligned with its body frame
    /// (index order: body x forward, y, z; cell centres at ``(2a + 1 − k)/k
    /// · extent``). A point outside the domain reads 1 (nothing to cover),
    /// and so does, among obstacles, a voxel that carries no error (solid,
    /// outside the region, uncoverable): ``solid`` and ``region`` say which.
    #[pyo3(signature = (k = 5, extent = None))]
    fn patches<'py>(
        &mut self,
        py: Python<'py>,
        k: i64,
        extent: Option<f64>,
    ) -> PyResult<Bound<'py, numpy::PyArray4<f32>>> {
        if !(1..=64).contains(&k) {
            return Err(bad_arg(py, "k", format!("must be in 1..=64, got {k}")));
        }
        let k = k as usize;
        if let Some(e) = extent {
            if !(e > 0.0 && e.is_finite()) {
                return Err(bad_arg(py, "extent", format!("must be positive, got {e}")));
            }
        }
        let n = self.n();
        let idx = views::patch_indices(&self.stepper().sim, k, extent);
        let flat: Vec<usize> = idx.iter().flatten().copied().collect();
        let st = self.stepper();
        let vals = crate::pool::run(py, || st.sample(&flat)).map_err(|e| to_py(py, e))?;
        let sc = self.stepper().sim.scene();
        let world = sc.world().map_err(|e| to_py(py, e))?;
        let out = views::patch_values_in(&idx, vals, sc.target, world.as_deref());
        let arr = Array4::from_shape_vec((n, k, k, k), out)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        Ok(arr.into_pyarray(py))
    }

    /// A slice render of ``Q`` (as ``covsim render``): the voxel layer
    /// nearest ``at`` (m; default the agents' mean coordinate) along ``axis``
    /// (``"x"``, ``"y"``, ``"z"``), viridis up to ``vmax`` (default ``2 C*``),
    /// with the agents within range of the plane and their footprints.
    /// Returns an RGB uint8 array ``(height, width, 3)``.
    #[pyo3(signature = (axis = "z", at = None, width = 800, height = 600, vmax = None))]
    fn render_slice<'py>(
        &mut self,
        py: Python<'py>,
        axis: &str,
        at: Option<f64>,
        width: u32,
        height: u32,
        vmax: Option<f64>,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let ax = Axis::parse(axis).ok_or_else(|| {
            bad_arg(
                py,
                "axis",
                format!("expected \"x\", \"y\" or \"z\", got {axis:?}"),
            )
        })?;
        let (grid, agents, opts) = views::slice_inputs(&self.stepper().sim, width, height, vmax);
        let n = self.n();
        let at = at.unwrap_or_else(|| {
            self.stepper()
                .sim
                .agents()
                .iter()
                .map(|a| a.p[ax.index()])
                .sum::<f64>()
                / n as f64
        });
        let st = self.stepper();
        let img = crate::pool::run(py, || {
            let q = st.read_field()?;
            let slice = extract_slice(&q, &grid, ax, at)?;
            render_slice(&slice, &agents, &opts)
        })
        .map_err(|e| to_py(py, e))?;
        let (w, h) = (img.image.width() as usize, img.image.height() as usize);
        let rgb = views::rgb(img.image.as_raw());
        let arr = Array3::from_shape_vec((h, w, 3), rgb)
            .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))?;
        Ok(arr.into_pyarray(py))
    }

    /// Pickling: the scene, the backend, the record interval, the image of
    /// the simulation (`covsim::sim::checkpoint::image`: the state, a
    /// pending decision, the field and its sums), the metrics rows and the
    /// wall time. The copy goes on bit for bit where this one stands (on
    /// the CPU backend; a GPU copy gets a new field with the same `Q`).
    fn __reduce__<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let restore = py
            .import("covsim._covsim")?
            .getattr("_simulation_from_image")?;
        let backend = self.backend();
        let every = {
            let s = self.stepper();
            s.record_stride as f64 * s.sim.scene().time.dt
        };
        let source = self.scene.scene.source.display().to_string();
        let st = self.stepper();
        let img = crate::pool::run(py, || st.image(source, every)).map_err(|e| to_py(py, e))?;
        let bytes = pyo3::types::PyBytes::new(py, &img.to_bytes());
        let m = &self.stepper().metrics;
        let metrics = (
            m.t.clone(),
            m.error_norm.clone(),
            m.min_separation_margin.clone(),
            m.mode.clone(),
            m.effort.clone(),
        );
        let args = (
            self.scene.clone(),
            backend,
            self.stepper().record_stride,
            bytes,
            metrics,
            self.stepper().wall,
        );
        (restore, args).into_pyobject(py).map(|t| t.into_any())
    }

    fn __repr__(&self) -> String {
        format!(
            "Simulation({:?}, backend={:?}, t={}, error_norm={:.4e})",
            self.scene.scene.source.display().to_string(),
            self.backend(),
            self.t(),
            self.error_norm()
        )
    }
}

/// The metrics rows of a pickled simulation: `t`, `error_norm`,
/// `min_separation_margin`, `mode`, `effort`.
type MetricsParts = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<u8>, Vec<f64>);

/// A `Simulation` from its pickled parts (`Simulation.__reduce__`).
#[pyfunction]
pub fn _simulation_from_image(
    py: Python<'_>,
    scene: &Bound<'_, PyAny>,
    backend: &str,
    record_stride: u64,
    image: &[u8],
    metrics: MetricsParts,
    wall: f64,
) -> PyResult<PySimulation> {
    let scene = scene_arg(scene)?;
    let kind = backend_kind(py, backend)?;
    let name = std::path::Path::new("<pickled covsim.Simulation>");
    let img = SimImage::from_bytes(image, name).map_err(|e| to_py(py, e))?;
    let sc = scene.scene.clone();
    let sim = crate::pool::run(py, || {
        let g = sc.domain.grid();
        let field = open_backend_with(
            kind,
            g,
            sc.target,
            sc.subdomain_side(),
            Some(img.checkpoint.field.clone()),
            sc.clutter()?,
        )?;
        Simulation::restore(sc, field, &img, name).map(SendSim)
    })
    .map_err(|e| to_py(py, e))?
    .0;
    let n = sim.agents().len();
    let (t, error_norm, min_separation_margin, mode, effort) = metrics;
    let rows = t.len();
    let ok = error_norm.len() == rows
        && min_separation_margin.len() == rows
        && mode.len() == rows * n
        && effort.len() == rows * n;
    if !ok {
        return Err(bad_arg(py, "metrics", "columns of unequal lengths"));
    }
    let cols = MetricsColumns {
        agents: n,
        t,
        error_norm,
        min_separation_margin,
        mode,
        effort,
    };
    let dt = sim.scene().time.dt;
    let inner = Stepper::around(sim, record_stride.max(1) as f64 * dt, cols, wall);
    Ok(PySimulation::of(inner, scene))
}

/// A simulation on its way out of [`crate::pool::run`].
struct SendSim(Simulation<'static>);
