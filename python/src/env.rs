//! `covsim._covsim.EnvCore`: `B` sub-environments of one scene stepped
//! together in Rust, behind `covsim.env.CoverageEnv` (`B = 1`, no automatic
//! reset) and `covsim.env.CoverageVecEnv`.
//!
//! A step takes the actions of every sub-environment as one `(B, N, 5)`
//! array and, with the GIL released, steps all of them on every core: the
//! sub-environments and each simulation's own parallel loops share the
//! pool of [`crate::pool`] (rayon's work stealing spreads them); with
//! `COVSIM_LANES=1` and at least as many sub-environments as cores, each
//! core steps a run of them instead, each simulation on that core alone
//! ([`crate::pool::lanes`]). A sub-environment's step is: actions to commands, advance,
//! decide, rewards and the observation, assembled into one `(B, N, D)`
//! `float32` array ([`covsim::env::EnvSpec`] does the per-simulation work).
//! A sub-environment whose episode ends is reset at once (with
//! `auto_reset`), its last observation kept apart.
//!
//! Each sub-environment is a `covsim.Simulation` (its `sims[b]`). Episode
//! `e` of sub-environment `b` starts from the scene perturbed with the
//! generator of `(seed + b, e)` (`EnvSpec::episode_scene`), so that
//! sub-environment `b` of a batch seeded `s` runs the episodes of a single
//! environment seeded `s + b`, bit for bit on the CPU.
//!
//! With `backend="gpu"` and several sub-environments, every one's field is
//! a member of one batch on one `GpuContext` (`covsim::field::gpu::batch::LiveBatch`, the
//! machinery of GPU sweeps): each sub-environment steps on a thread of its
//! own against its member's field, and the batch's server gathers the
//! queries of every sub-environment into one submission per round (the
//! local terms with the deposit before them, then the observation's
//! read-back), so a step costs the same few submissions whatever `B`
//! (`EnvCore.gpu_submissions` counts them). A member answers the bits its
//! field would alone, so sub-environment `b` is the `CoverageEnv` of its
//! seed on the GPU too (`python/tests/test_rl.py`). Between steps the
//! members are idle, so a read-out of `sims[b]` from Python is served at
//! once. With one sub-environment (`CoverageEnv`) the field is a plain
//! `GpuField` on the environment's context.

use std::sync::Arc;

use covsim::env::{Controller, EnvConfig, EnvSpec, Tally};
use covsim::field::gpu::batch::LiveBatch;
use covsim::field::gpu::{AdapterSelector, GpuContext, GpuField, GpuOptions};
use covsim::field::{BackendKind, CoverageField};
use covsim::scene::Scene;
use covsim::sim::simulation::StopReason;
use covsim::Error;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray3, PyReadonlyArray3};
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use rayon::prelude::*;

use crate::convert::{bad_arg, to_py};

mod gpu;
mod lanes;
use crate::scene::{scene_arg, PyScene};
use crate::simulation::{backend_kind, PySimulation, Stepper};

/// Where the sub-environments' fields are opened.
#[derive(Clone)]
enum Backing {
    /// Each its own, of this kind.
    Own(BackendKind),
    /// On one GPU context, each field its own (one sub-environment: a
    /// plain GPU run).
    Gpu(Arc<GpuContext>),
    /// All members of one batch on one GPU context (several).
    Batch(Arc<LiveBatch>),
}

impl Backing {
    fn field(&self, scene: &Scene) -> Result<Box<dyn CoverageField>, Error> {
        let (g, c, side) = (scene.domain.grid(), scene.target, scene.subdomain_side());
        match self {
            Backing::Own(kind) => covsim::field::open_backend_with(
                *kind,
                g,
                c,
                side,
                scene.load_initial()?,
                scene.clutter()?,
            ),
            Backing::Gpu(ctx) => Ok(Box::new(GpuField::on(
                ctx.clone(),
                g,
                c,
                side,
                scene.load_initial()?,
                &GpuOptions::default(),
            )?)),
            // Only `start` makes batched fields (they must ask together).
            Backing::Batch(_) => Err(Error::Other(
                "a batched field outside a batch's start".into(),
            )),
        }
    }
}

/// One sub-environment.
struct Sub {
    /// Its simulation (none before the first reset).
    sim: Option<Py<PySimulation>>,
    /// Its seed and the episodes started since it was set.
    seed: u64,
    episode: u64,
    /// Whether its episode has ended (and was not reset).
    done: bool,
    /// Its field's number in the GPU batch (none on the CPU, or for a
    /// simulation that came unpickled, whose field is its own).
    member: Option<usize>,
}

/// A seed from the OS's entropy (the hasher's random keys).
fn fresh_seed() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(std::process::id() as u64);
    h.finish()
}

/// What one sub-environment's step gives back besides its buffers.
pub(crate) struct Stepped {
    /// The commands applied over the step (`N × 6`: `u v w q r s`).
    commands: Vec<f64>,
    stop: Option<StopReason>,
    t: f64,
    error_norm: f64,
}

/// `B` sub-environments of one scene, stepped together (see the module).
#[pyclass(name = "EnvCore", module = "covsim._covsim")]
pub struct PyEnvCore {
    spec: Arc<EnvSpec>,
    backend: String,
    backing: Backing,
    auto_reset: bool,
    perturb: bool,
    seeded: bool,
    subs: Vec<Sub>,
    /// The constructor's arguments, for pickling.
    args: Py<PyTuple>,
}

/// A new episode's simulation of sub-environment `seed`/`episode`, decided
/// at its first instant, and its observation into `obs`.
fn start_episode(
    spec: &EnvSpec,
    backing: &Backing,
    seed: u64,
    episode: u64,
    perturb: bool,
    obs: &mut [f32],
) -> Result<Stepper, Error> {
    let scene = spec.episode_scene(seed, episode, perturb)?;
    let field = backing.field(&scene)?;
    let mut st = Stepper::on(scene, field, 1.0)?;
    st.sim.set_t_max(spec.t_max);
    st.decide()?;
    spec.observe(&mut st.sim, obs)?;
    Ok(st)
}

/// One step of a decided sub-environment: actions, advance, decide,
/// rewards and observation.
pub(crate) fn step_one(
    spec: &EnvSpec,
    st: &mut Stepper,
    actions: &[f64],
    obs: &mut [f32],
    rewards: &mut [f64],
) -> Result<Stepped, Error> {
    let before = Tally::of(&st.sim);
    spec.apply(&mut st.sim, actions)?;
    let commands = st
        .sim
        .agents()
        .iter()
        .flat_map(|a| a.cmd.lin.into_iter().chain(a.cmd.rates))
        .collect();
    st.advance()?;
    let stop = st.decide()?;
    spec.rewards(&before, &st.sim, rewards);
    spec.observe(&mut st.sim, obs)?;
    Ok(Stepped {
        commands,
        stop,
        t: st.sim.time(),
        error_norm: st.sim.error_norm(),
    })
}

fn runtime(msg: impl Into<String>) -> PyErr {
    PyRuntimeError::new_err(msg.into())
}

impl PyEnvCore {
    fn dims(&self) -> (usize, usize, usize) {
        (self.subs.len(), self.spec.agents(), self.spec.obs.len())
    }

    /// Start new episodes of the sub-environments `which` (their seeds and
    /// episode counters as they stand), in parallel; their observations go
    /// into rows `which` of `obs` (`(B, N, D)` flat).
    fn start(&mut self, py: Python<'_>, which: &[usize], obs: &mut [f32]) -> PyResult<()> {
        let (_, n, d) = self.dims();
        let nd = n * d;
        let jobs: Vec<(u64, u64)> = which
            .iter()
            .map(|&b| (self.subs[b].seed, self.subs[b].episode))
            .collect();
        let (spec, backing, perturb) = (&*self.spec, &self.backing, self.perturb);
        let mut rows: Vec<Vec<f32>> = which.iter().map(|_| vec![0f32; nd]).collect();
        let made: Vec<Result<(Stepper, Option<usize>), Error>> = match backing {
            Backing::Batch(batch) => {
                // The episodes' old simulations go first: their members
                // leave the batch, and the new ones take their slots.
                for &b in which {
                    self.subs[b].sim = None;
                    self.subs[b].member = None;
                }
                py.detach(|| gpu::start_all(spec, batch, &jobs, perturb, &mut rows))
            }
            Backing::Own(_) | Backing::Gpu(_) => crate::pool::run(py, || {
                jobs.par_iter()
                    .zip(rows.par_iter_mut())
                    .map(|(&(seed, ep), row)| {
                        start_episode(spec, backing, seed, ep, perturb, row).map(|s| (s, None))
                    })
                    .collect()
            }),
        };
        for ((&b, st), row) in which.iter().zip(made).zip(rows) {
            let (st, member) = st.map_err(|e| to_py(py, e))?;
            obs[b * nd..(b + 1) * nd].copy_from_slice(&row);
            let scene = PyScene {
                scene: st.sim.scene().clone(),
            };
            let sub = &mut self.subs[b];
            sub.sim = Some(Py::new(py, PySimulation::of(st, scene))?);
            sub.member = member;
            sub.episode += 1;
            sub.done = false;
        }
        Ok(())
    }

    fn obs_array<'py>(&self, py: Python<'py>, v: Vec<f32>) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let (b, n, d) = self.dims();
        Ok(Array3::from_shape_vec((b, n, d), v)
            .map_err(|e| runtime(e.to_string()))?
            .into_pyarray(py))
    }

    fn sims_of(&self, py: Python<'_>) -> PyResult<Vec<Py<PySimulation>>> {
        self.subs
            .iter()
            .map(|s| {
                s.sim
                    .as_ref()
                    .map(|p| p.clone_ref(py))
                    .ok_or_else(|| runtime("step() or state() before reset()"))
            })
            .collect()
    }
}

#[pymethods]
impl PyEnvCore {
    #[new]
    #[pyo3(signature = (scene, num_envs, controller = "none", backend = "cpu", t_max = None,
        max_steps = None, patch = 5, max_neighbours = None, effort_weight = 0.0,
        reward_scale = 1.0, position_sigma = 1.0, yaw_sigma_deg = 10.0, auto_reset = true))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        scene: &Bound<'_, PyAny>,
        num_envs: i64,
        controller: &str,
        backend: &str,
        t_max: Option<f64>,
        max_steps: Option<i64>,
        patch: i64,
        max_neighbours: Option<i64>,
        effort_weight: f64,
        reward_scale: f64,
        position_sigma: f64,
        yaw_sigma_deg: f64,
        auto_reset: bool,
    ) -> PyResult<PyEnvCore> {
        let args = PyTuple::new(
            py,
            [
                scene.clone().into_any(),
                num_envs.into_pyobject(py)?.into_any(),
                controller.into_pyobject(py)?.into_any(),
                backend.into_pyobject(py)?.into_any(),
                t_max.into_pyobject(py)?.into_any(),
                max_steps.into_pyobject(py)?.into_any(),
                patch.into_pyobject(py)?.into_any(),
                max_neighbours.into_pyobject(py)?.into_any(),
                effort_weight.into_pyobject(py)?.into_any(),
                reward_scale.into_pyobject(py)?.into_any(),
                position_sigma.into_pyobject(py)?.into_any(),
                yaw_sigma_deg.into_pyobject(py)?.into_any(),
                auto_reset.into_pyobject(py)?.to_owned().into_any(),
            ],
        )?
        .unbind();
        if num_envs <= 0 {
            return Err(bad_arg(
                py,
                "num_envs",
                format!("expected a positive number of environments, got {num_envs}"),
            ));
        }
        let controller = Controller::parse(controller).map_err(|e| to_py(py, e))?;
        let kind = backend_kind(py, backend)?;
        let count = |name: &str, v: i64| {
            usize::try_from(v).map_err(|_| {
                bad_arg(
                    py,
                    name,
                    format!("expected a non-negative integer, got {v}"),
                )
            })
        };
        let max_steps = match max_steps {
            Some(k) => Some(count("max_steps", k)? as u64),
            None => None,
        };
        let config = EnvConfig {
            controller,
            t_max,
            max_steps,
            patch: count("patch", patch)?,
            max_neighbours: max_neighbours
                .map(|k| count("max_neighbours", k))
                .transpose()?,
            effort_weight,
            reward_scale,
            position_sigma,
            yaw_sigma_deg,
        };
        let ps = scene_arg(scene)?;
        let sc = ps.scene.clone();
        let spec = crate::pool::run(py, || EnvSpec::new(&sc, config)).map_err(|e| to_py(py, e))?;
        let backing = match kind {
            BackendKind::Gpu => {
                let ctx = crate::pool::run(py, || GpuContext::new(&AdapterSelector::any()))
                    .map_err(|e| to_py(py, e))?;
                if num_envs > 1 {
                    Backing::Batch(Arc::new(LiveBatch::new(ctx).map_err(|e| to_py(py, e))?))
                } else {
                    Backing::Gpu(ctx)
                }
            }
            k => Backing::Own(k),
        };
        let subs = (0..num_envs)
            .map(|_| Sub {
                sim: None,
                seed: 0,
                episode: 0,
                done: false,
                member: None,
            })
            .collect();
        Ok(PyEnvCore {
            spec: Arc::new(spec),
            backend: backend.into(),
            backing,
            auto_reset,
            perturb: true,
            seeded: false,
            subs,
            args,
        })
    }

    /// Start a new episode of every sub-environment and return the
    /// observations, `(B, N, D)` float32. With `seed`, sub-environment `b`
    /// is seeded `seed + b` (its episodes counted from 0 again); without,
    /// each goes on with its own seed (fresh ones the first time).
    /// `perturb=False` starts from the scene's own poses (for every later
    /// automatic reset too).
    #[pyo3(signature = (seed = None, perturb = true))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        perturb: bool,
    ) -> PyResult<Bound<'py, PyArray3<f32>>> {
        if let Some(s) = seed {
            for (b, sub) in self.subs.iter_mut().enumerate() {
                sub.seed = s.wrapping_add(b as u64);
                sub.episode = 0;
            }
            self.seeded = true;
        } else if !self.seeded {
            for sub in &mut self.subs {
                sub.seed = fresh_seed();
                sub.episode = 0;
            }
            self.seeded = true;
        }
        self.perturb = perturb;
        let (b, n, d) = self.dims();
        let mut obs = vec![0f32; b * n * d];
        let all: Vec<usize> = (0..b).collect();
        self.start(py, &all, &mut obs)?;
        self.obs_array(py, obs)
    }

    /// One step of every sub-environment with `actions` (`(B, N, 5)`
    /// float64, each in `[−1, 1]`, clipped). Returns `(obs, rewards,
    /// terminated, truncated, final_obs, infos)`: `obs` `(B, N, D)`
    /// float32 (of the new episode where one ended and was reset),
    /// `rewards` `(B, N)` float64, `terminated` (full coverage) and
    /// `truncated` (the episode's length) `(B,)` bool, `final_obs` the
    /// last observation of every sub-environment that ended (`(B, N, D)`,
    /// zero elsewhere; `None` when none ended), and `infos` a dict of
    /// arrays of the step's last instant: `t`, `error_norm` `(B,)`, `mode`
    /// `(B, N)` uint8 (codes into `covsim.MODES`), `command` `(B, N, 6)`
    /// (the body commands `u v w q r s` applied over the step).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray3<'py, f64>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let (b, n, d) = self.dims();
        let a = actions.as_array();
        if a.shape() != [b, n, 5] {
            return Err(bad_arg(
                py,
                "actions",
                format!("expected shape ({b}, {n}, 5), got {:?}", a.shape()),
            ));
        }
        let flat: Vec<f64> = a.iter().copied().collect();
        if let Some(k) = flat.iter().position(|x| !x.is_finite()) {
            let (e, i) = (k / (n * 5), (k / 5) % n);
            return Err(bad_arg(
                py,
                "actions",
                format!(
                    "environment {e}, uav_{i}: {} is not a finite number (actions must be finite)",
                    flat[k]
                ),
            ));
        }
        if let Some(e) = self.subs.iter().position(|s| s.done) {
            return Err(bad_arg(
                py,
                "step",
                format!(
                    "the episode of environment {e} has ended; call reset() before stepping again"
                ),
            ));
        }
        let sims = self.sims_of(py)?;
        let mut guards = Vec::with_capacity(b);
        for s in &sims {
            guards.push(
                s.bind(py)
                    .try_borrow_mut()
                    .map_err(|_| runtime("a simulation of the environment is in use"))?,
            );
        }
        let mut steppers: Vec<&mut Stepper> = guards.iter_mut().map(|g| g.stepper()).collect();
        let mut obs = vec![0f32; b * n * d];
        let mut rewards = vec![0f64; b * n];
        let spec = &*self.spec;
        let members: Vec<Option<usize>> = self.subs.iter().map(|s| s.member).collect();
        let out: Vec<Result<Stepped, Error>> = match (&self.backing, crate::pool::lanes()) {
            // Every sub-environment on a thread of its own, their fields'
            // queries gathered by the batch's server into one submission
            // per round.
            (Backing::Batch(batch), _) => py
                .detach(|| {
                    gpu::step_all(
                        spec,
                        batch,
                        &members,
                        &mut steppers,
                        &mut obs,
                        &mut rewards,
                        &flat,
                    )
                })
                .map_err(|e| to_py(py, e))?,
            // As many sub-environments as cores: each lane steps a run of
            // them one after the other, each simulation on one core.
            (_, Some(lanes)) if b >= lanes.len() => py.detach(|| {
                lanes::step_on_lanes(&lanes, spec, &mut steppers, &mut obs, &mut rewards, &flat)
            }),
            (_, _) => crate::pool::run(py, || {
                steppers
                    .par_iter_mut()
                    .zip(obs.par_chunks_mut(n * d))
                    .zip(rewards.par_chunks_mut(n))
                    .zip(flat.par_chunks(n * 5))
                    .map(|(((st, o), r), act)| step_one(spec, st, act, o, r))
                    .collect()
            }),
        };
        let modes: Vec<u8> = steppers
            .iter()
            .flat_map(|st| st.sim.agents().iter().map(|a| a.mode.index() as u8))
            .collect();
        drop(steppers);
        drop(guards);
        let mut stepped = Vec::with_capacity(b);
        for r in out {
            stepped.push(r.map_err(|e| to_py(py, e))?);
        }
        let term: Vec<bool> = stepped
            .iter()
            .map(|s| s.stop == Some(StopReason::FullCoverage))
            .collect();
        let trunc: Vec<bool> = stepped
            .iter()
            .map(|s| matches!(s.stop, Some(StopReason::TMax | StopReason::Interrupted)))
            .collect();
        let ended: Vec<usize> = (0..b).filter(|&e| term[e] || trunc[e]).collect();
        let final_obs = if ended.is_empty() {
            None
        } else {
            let mut f = vec![0f32; b * n * d];
            for &e in &ended {
                f[e * n * d..(e + 1) * n * d].copy_from_slice(&obs[e * n * d..(e + 1) * n * d]);
            }
            Some(self.obs_array(py, f)?)
        };
        if self.auto_reset {
            self.start(py, &ended, &mut obs)?;
        } else {
            for &e in &ended {
                self.subs[e].done = true;
            }
        }
        let infos = PyDict::new(py);
        infos.set_item(
            "t",
            Array1::from_iter(stepped.iter().map(|s| s.t)).into_pyarray(py),
        )?;
        infos.set_item(
            "error_norm",
            Array1::from_iter(stepped.iter().map(|s| s.error_norm)).into_pyarray(py),
        )?;
        infos.set_item(
            "mode",
            Array2::from_shape_vec((b, n), modes)
                .map_err(|e| runtime(e.to_string()))?
                .into_pyarray(py),
        )?;
        let commands: Vec<f64> = stepped
            .iter()
            .flat_map(|s| s.commands.iter().copied())
            .collect();
        infos.set_item(
            "command",
            Array3::from_shape_vec((b, n, 6), commands)
                .map_err(|e| runtime(e.to_string()))?
                .into_pyarray(py),
        )?;
        let rewards = Array2::from_shape_vec((b, n), rewards)
            .map_err(|e| runtime(e.to_string()))?
            .into_pyarray(py);
        PyTuple::new(
            py,
            [
                self.obs_array(py, obs)?.into_any(),
                rewards.into_any(),
                Array1::from_vec(term).into_pyarray(py).into_any(),
                Array1::from_vec(trunc).into_pyarray(py).into_any(),
                match final_obs {
                    Some(f) => f.into_any(),
                    None => py.None().into_bound(py),
                },
                infos.into_any(),
            ],
        )
    }

    /// The global state of every sub-environment, `(B, S)` float32 (the
    /// layout of `state_parts`).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray2<f32>>> {
        let sims = self.sims_of(py)?;
        let b = sims.len();
        let s = self.spec.state.len();
        let mut guards = Vec::with_capacity(b);
        for p in &sims {
            guards.push(
                p.bind(py)
                    .try_borrow_mut()
                    .map_err(|_| runtime("a simulation of the environment is in use"))?,
            );
        }
        let mut steppers: Vec<&mut Stepper> = guards.iter_mut().map(|g| g.stepper()).collect();
        let mut out = vec![0f32; b * s];
        let spec = &*self.spec;
        let r: Result<(), Error> = crate::pool::run(py, || {
            steppers
                .par_iter_mut()
                .zip(out.par_chunks_mut(s))
                .try_for_each(|(st, o)| spec.global_state(&mut st.sim, o))
        });
        r.map_err(|e| to_py(py, e))?;
        drop(steppers);
        drop(guards);
        Ok(Array2::from_shape_vec((b, s), out)
            .map_err(|e| runtime(e.to_string()))?
            .into_pyarray(py))
    }

    /// The sub-environments' simulations (``None`` before the first reset).
    #[getter]
    fn sims(&self, py: Python<'_>) -> Vec<Option<Py<PySimulation>>> {
        self.subs
            .iter()
            .map(|s| s.sim.as_ref().map(|p| p.clone_ref(py)))
            .collect()
    }

    /// Each sub-environment's seed and the episodes it has started since.
    #[getter]
    fn seeds(&self) -> Vec<(u64, u64)> {
        self.subs.iter().map(|s| (s.seed, s.episode)).collect()
    }

    /// Whether each sub-environment's episode has ended (without automatic reset).
    #[getter]
    fn done(&self) -> Vec<bool> {
        self.subs.iter().map(|s| s.done).collect()
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.subs.len()
    }

    #[getter]
    fn n_agents(&self) -> usize {
        self.spec.agents()
    }

    #[getter]
    fn max_steps(&self) -> u64 {
        self.spec.max_steps
    }

    #[getter]
    fn t_max(&self) -> f64 {
        self.spec.t_max
    }

    #[getter]
    fn controller(&self) -> &'static str {
        self.spec.controller().name()
    }

    #[getter]
    fn backend(&self) -> String {
        self.backend.clone()
    }

    /// With `backend="gpu"`, the submissions made on the batch's GPU
    /// context so far (by every sub-environment, reset and read-out);
    /// `None` otherwise.
    #[getter]
    fn gpu_submissions(&self) -> Option<u64> {
        match &self.backing {
            Backing::Gpu(ctx) => Some(ctx.submissions()),
            Backing::Batch(batch) => Some(batch.context().submissions()),
            Backing::Own(_) => None,
        }
    }

    #[getter]
    fn neighbours(&self) -> usize {
        self.spec.neighbours
    }

    /// ``(name, start, length)`` of each part of an observation.
    #[getter]
    fn obs_parts(&self) -> Vec<(&'static str, usize, usize)> {
        self.spec.obs.parts.clone()
    }

    /// Bounds of every observation component, float32.
    #[getter]
    fn obs_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        Bound<'py, numpy::PyArray1<f32>>,
        Bound<'py, numpy::PyArray1<f32>>,
    ) {
        (
            self.spec.obs.low.clone().into_pyarray(py),
            self.spec.obs.high.clone().into_pyarray(py),
        )
    }

    /// ``(name, start, length)`` of each part of the global state.
    #[getter]
    fn state_parts(&self) -> Vec<(&'static str, usize, usize)> {
        self.spec.state.parts.clone()
    }

    /// Bounds of every state component, float32.
    #[getter]
    fn state_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (
        Bound<'py, numpy::PyArray1<f32>>,
        Bound<'py, numpy::PyArray1<f32>>,
    ) {
        (
            self.spec.state.low.clone().into_pyarray(py),
            self.spec.state.high.clone().into_pyarray(py),
        )
    }

    /// Per agent, the divisors of ``ê, a0 … a5`` in the observation's
    /// ``terms`` (``tanh(x / divisor)``), ``(N, 7)``.
    #[getter]
    fn term_scales<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        let n = self.spec.agents();
        let v: Vec<f64> = self.spec.scales.iter().flat_map(|s| s.divisors()).collect();
        Ok(Array2::from_shape_vec((n, 7), v)
            .map_err(|e| runtime(e.to_string()))?
            .into_pyarray(py))
    }

    /// Pickling: the constructor's arguments, then the sub-environments
    /// (their simulations pickle themselves), seeds and flags.
    fn __reduce__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let cls = py.get_type::<PyEnvCore>();
        let sims = PyList::new(py, self.sims(py))?;
        let state = (self.seeded, self.perturb, sims, self.seeds(), self.done());
        (cls, self.args.bind(py).clone(), state)
            .into_pyobject(py)
            .map(|t| t.into_any())
    }

    #[allow(clippy::type_complexity)]
    fn __setstate__(
        &mut self,
        state: (
            bool,
            bool,
            Vec<Option<Py<PySimulation>>>,
            Vec<(u64, u64)>,
            Vec<bool>,
        ),
    ) -> PyResult<()> {
        let (seeded, perturb, sims, seeds, done) = state;
        if sims.len() != self.subs.len() || seeds.len() != sims.len() || done.len() != sims.len() {
            return Err(runtime("a pickled EnvCore of another size"));
        }
        self.seeded = seeded;
        self.perturb = perturb;
        for (((sub, sim), (seed, ep)), d) in self.subs.iter_mut().zip(sims).zip(seeds).zip(done) {
            sub.sim = sim;
            // An unpickled simulation has a field of its own.
            sub.member = None;
            sub.seed = seed;
            sub.episode = ep;
            sub.done = d;
        }
        Ok(())
    }
}
