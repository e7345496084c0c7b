//! [`EnvSpec`]: an environment's options checked against its scene, and the
//! per-simulation work of a step, the same for one environment and for a
//! batch of them: episode scenes, actions to commands, observations, the
//! global state and rewards.
//!
//! Observations and the state are written into flat `f32` buffers laid out
//! as [`ObsLayout`] says; every number is computed here once, in `f64`, and
//! rounded to `f32` last, so that any two environments that step the same
//! simulation observe the same bits.

use glam::{DMat3, DVec3};

use super::layout::ObsLayout;
use super::{Controller, EnvConfig};
use crate::error::Error;
use crate::field::{open_backend, AgentView, BackendKind, Grid};
use crate::model::automaton::Mode;
use crate::model::kinematics::{r1, Command};
use crate::scene::{AgentParams, Scene};
use crate::sim::simulation::{steps_for, Simulation};
use crate::sim::state::AgentState;
use crate::sweep::file::Perturb;
use crate::sweep::perturb;

/// Numbers of an action: `u, v, w, r, s`.
pub const ACTION_LEN: usize = 5;

/// The reference magnitudes that scale an agent's terms before the `tanh`
/// of the observation: `ê` and `a0` as they are for the agent alone, its
/// sensor wholly inside an uncovered field (`Q = 0`) and facing `+x`,
/// computed once on the CPU backend with the scene's voxel and quadrature
/// (then `|ê| ≤ |ê_ref|` whenever `Q ≥ 0`, up to the voxels' sampling of
/// the sector); `a1..a3` (per metre) over `ê_ref / R`, `a4, a5` (per
/// radian) over `ê_ref`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TermScales {
    /// `|ê_ref|`.
    pub e_hat: f64,
    /// `|a0_ref|`.
    pub a0: f64,
    /// `|ê_ref| / R`, for `a1..a3`.
    pub grad: f64,
    /// `|ê_ref|`, for `a4, a5`.
    pub rate: f64,
}

impl TermScales {
    /// The scales of agent `a` of `scene`.
    pub fn of(scene: &Scene, a: &AgentParams) -> Result<TermScales, Error> {
        let h = scene.domain.voxel;
        let m = (2.0 * (a.range + 2.0 * h) / h).ceil() as usize;
        let grid = Grid {
            min: [0.0; 3],
            h,
            n: [m; 3],
        };
        let mut field = open_backend(BackendKind::Cpu, grid, scene.target, m, None)?;
        field.set_quadrature(scene.quadrature);
        let mut st = AgentState::new(a);
        st.p = [0.5 * m as f64 * h; 3];
        st.att = [0.0; 3];
        let view = AgentView {
            sensor: st.sensor(a),
            balls: Vec::new(),
        };
        let li = field.local_terms(&[view])?.agents[0];
        let pos = |x: f64| {
            if x.abs() > 0.0 && x.is_finite() {
                x.abs()
            } else {
                1.0
            }
        };
        let e = pos(li.e_hat());
        Ok(TermScales {
            e_hat: e,
            a0: pos(li.a0),
            grad: e / a.range,
            rate: e,
        })
    }

    /// The divisor of each of `ê, a0 … a5`.
    pub fn divisors(&self) -> [f64; 7] {
        [
            self.e_hat, self.a0, self.grad, self.grad, self.grad, self.rate, self.rate,
        ]
    }
}

/// What a reward needs from before a step.
#[derive(Clone, Debug, PartialEq)]
pub struct Tally {
    /// `E` at the decision before the step.
    pub error: f64,
    /// Every agent's effort then.
    pub effort: Vec<f64>,
}

impl Tally {
    /// The tally of `sim` now.
    pub fn of(sim: &Simulation) -> Tally {
        Tally {
            error: sim.state().error,
            effort: sim.agents().iter().map(|a| a.effort).collect(),
        }
    }
}

/// An environment's options, checked against its scene, with what they
/// imply: the episode's length, the layouts and the term scales.
#[derive(Clone, Debug)]
pub struct EnvSpec {
    /// The options.
    pub config: EnvConfig,
    /// The scene every episode starts from (then perturbed).
    pub scene: Scene,
    /// Steps per episode.
    pub max_steps: u64,
    /// The horizon of an episode's simulation, s.
    pub t_max: f64,
    /// Neighbour slots.
    pub neighbours: usize,
    /// One agent's observation.
    pub obs: ObsLayout,
    /// The global state.
    pub state: ObsLayout,
    /// Per agent.
    pub scales: Vec<TermScales>,
}

fn arg(name: &str, msg: String) -> Error {
    Error::Argument {
        arg: name.into(),
        msg,
    }
}

fn non_negative(name: &str, v: f64) -> Result<(), Error> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(arg(
            name,
            format!("expected a non-negative number, got {v}"),
        ))
    }
}

impl EnvSpec {
    /// `config` checked against `scene`: every refusal is an
    /// [`Error::Argument`] naming the option.
    pub fn new(scene: &Scene, config: EnvConfig) -> Result<EnvSpec, Error> {
        let c = &config;
        if !(1..=16).contains(&c.patch) {
            return Err(arg(
                "patch",
                format!("expected an integer in 1..16, got {}", c.patch),
            ));
        }
        non_negative("effort_weight", c.effort_weight)?;
        non_negative("position_sigma", c.position_sigma)?;
        non_negative("yaw_sigma_deg", c.yaw_sigma_deg)?;
        if !(c.reward_scale.is_finite() && c.reward_scale > 0.0) {
            return Err(arg(
                "reward_scale",
                format!("expected a positive number, got {}", c.reward_scale),
            ));
        }
        let dt = scene.time.dt;
        let (max_steps, t_max) = match (c.max_steps, c.t_max) {
            (Some(0), _) => return Err(arg("max_steps", "expected at least 1 step, got 0".into())),
            (Some(k), _) => (k, k as f64 * dt),
            (None, Some(t)) if !(t.is_finite() && t > 0.0) => {
                return Err(arg(
                    "t_max",
                    format!("expected a positive number of seconds, got {t}"),
                ))
            }
            (None, t) => {
                let t = t.unwrap_or(scene.time.t_max);
                (steps_for(t, dt).max(1), t)
            }
        };
        if steps_for(t_max, dt) != max_steps {
            return Err(arg(
                "max_steps",
                format!("{max_steps} steps of {dt} s do not round-trip through seconds"),
            ));
        }
        let n = scene.agents.len();
        let k = c
            .max_neighbours
            .unwrap_or(n.saturating_sub(1))
            .min(n.saturating_sub(1));
        let d = &scene.domain;
        let diag = (0..3)
            .map(|i| (d.max[i] - d.min[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let r_min = scene
            .agents
            .iter()
            .map(|a| a.range)
            .fold(f64::INFINITY, f64::min);
        let reach = (diag / r_min) as f32;
        let scales = scene
            .agents
            .iter()
            .map(|a| TermScales::of(scene, a))
            .collect::<Result<Vec<_>, _>>()?;
        let subs = crate::field::Subdomains::new(&d.grid(), scene.subdomain_side()).len();
        // A named kind flies every episode, its settings from the scene's
        // `[controller.*]` tables; a scene already of that kind is kept as is.
        let scene = match c.controller.scene_kind() {
            Some(kind) if kind != scene.controller.kind() => scene
                .with_overrides(&[("controller.kind", toml::Value::String(kind.name().into()))])?,
            _ => scene.clone(),
        };
        Ok(EnvSpec {
            obs: ObsLayout::observation(
                k,
                c.patch,
                super::layout::patch_channels(scene.has_clutter()).len(),
                reach,
            ),
            state: ObsLayout::state(n, subs),
            scene,
            max_steps,
            t_max,
            neighbours: k,
            scales,
            config,
        })
    }

    /// Agents.
    pub fn agents(&self) -> usize {
        self.scene.agents.len()
    }

    /// The scene of episode `episode` (from 0) of an environment seeded
    /// with `seed`: the sweeps' perturbation of replicate `episode + 1`
    /// under that seed (`sweep::perturb`: normal offsets of
    /// `position_sigma` per axis, of `yaw_sigma_deg` on the yaw, redrawn
    /// until inside `D` and clear of the agents placed before), or the
    /// scene as written when `perturb` is false.
    pub fn episode_scene(&self, seed: u64, episode: u64, perturb: bool) -> Result<Scene, Error> {
        let c = &self.config;
        if !perturb || (c.position_sigma == 0.0 && c.yaw_sigma_deg == 0.0) {
            return Ok(self.scene.clone());
        }
        let p = Perturb {
            position_sigma: c.position_sigma,
            yaw_sigma_deg: c.yaw_sigma_deg,
            seed,
            common: false,
        };
        let list = perturb::overrides(&self.scene, &p, 0, episode as usize + 1).map_err(|e| {
            arg(
                "position_sigma",
                format!(
                    "no start inside the domain and clear of the others was found for agent {} in {} draws",
                    e.agent,
                    perturb::MAX_TRIES
                ),
            )
        })?;
        self.scene.with_overrides(&list)
    }

    /// Between `sim`'s decision and its advance: the commands of `actions`
    /// (`N × 5`, row-major: `u, v, w` times `max_speed`, `r, s` times
    /// `max_rate`, each first clipped to `[−1, 1]`; `q` is 0, or the
    /// automaton's with `"residual"`, which adds the automaton's command).
    /// A non-finite action or one of the wrong length is an
    /// [`Error::Argument`] naming `actions` and the agent, before any
    /// command is changed. With `"paper"` actions are ignored.
    pub fn apply(&self, sim: &mut Simulation, actions: &[f64]) -> Result<(), Error> {
        let n = self.agents();
        if actions.len() != n * ACTION_LEN {
            return Err(arg(
                "actions",
                format!("expected {n} × {ACTION_LEN} numbers, got {}", actions.len()),
            ));
        }
        if let Some(k) = actions.iter().position(|x| !x.is_finite()) {
            return Err(arg(
                "actions",
                format!(
                    "the action of uav_{} holds {} (actions must be finite)",
                    k / ACTION_LEN,
                    actions[k]
                ),
            ));
        }
        let ctl = self.config.controller;
        if !ctl.takes_actions() {
            return Ok(());
        }
        for i in 0..n {
            let a = &actions[i * ACTION_LEN..(i + 1) * ACTION_LEN];
            let x = |k: usize| a[k].clamp(-1.0, 1.0);
            let p = &self.scene.agents[i];
            let mut cmd = Command {
                lin: [x(0) * p.max_speed, x(1) * p.max_speed, x(2) * p.max_speed],
                rates: [0.0, x(3) * p.max_rate, x(4) * p.max_rate],
            };
            if ctl.adds_to_automaton() {
                let base = sim.agents()[i].cmd;
                for k in 0..3 {
                    cmd.lin[k] += base.lin[k];
                    cmd.rates[k] += base.rates[k];
                }
            }
            sim.override_command(i, cmd)?;
        }
        Ok(())
    }

    /// Steps of the episode left, as a share of its length.
    fn time_left(&self, sim: &Simulation) -> f64 {
        let m = self.max_steps as f64;
        1.0 - (sim.steps() as f64).min(m) / m
    }

    /// Agent `i`'s own part (position, attitude, mode, terms) into `o`.
    fn own(&self, sim: &Simulation, i: usize, o: &mut [f32]) {
        let d = &self.scene.domain;
        let a = &sim.agents()[i];
        for (k, x) in o[..3].iter_mut().enumerate() {
            *x = ((a.p[k] - d.min[k]) / (d.max[k] - d.min[k])).clamp(0.0, 1.0) as f32;
        }
        for k in 0..3 {
            let (s, c) = a.att[k].sin_cos();
            o[3 + 2 * k] = s as f32;
            o[4 + 2 * k] = c as f32;
        }
        for (m, mode) in Mode::ALL.iter().enumerate() {
            o[9 + m] = if a.mode == *mode { 1.0 } else { 0.0 };
        }
        let raw = [
            a.e_hat, a.terms[0], a.terms[1], a.terms[2], a.terms[3], a.terms[4], a.terms[5],
        ];
        for (k, (x, s)) in raw.iter().zip(self.scales[i].divisors()).enumerate() {
            o[13 + k] = (x / s).tanh() as f32;
        }
    }

    /// Every agent's observation of `sim` into `out` (`N` rows of
    /// `self.obs.len()`), as [`ObsLayout::observation`] lays them out.
    pub fn observe(&self, sim: &mut Simulation, out: &mut [f32]) -> Result<(), Error> {
        let n = self.agents();
        let len = self.obs.len();
        let k = self.neighbours;
        let p = self.config.patch;
        debug_assert_eq!(out.len(), n * len);
        let idx = patch_indices(sim, p, None);
        let flat: Vec<usize> = idx.iter().flatten().copied().collect();
        let world = sim.scene().world()?;
        let vals = patch_values_in(
            &idx,
            sim.sample_field(&flat)?,
            self.scene.target,
            world.as_deref(),
        );
        let solid = world.as_deref().map(|w| patch_solid(&idx, w));
        let (t_at, nb_at, patch_at) = (
            self.obs.start("time"),
            self.obs.start("neighbours"),
            self.obs.start("patch"),
        );
        let left = self.time_left(sim) as f32;
        let ag = sim.agents();
        let mut order: Vec<(f64, usize)> = Vec::with_capacity(n);
        for i in 0..n {
            let o = &mut out[i * len..(i + 1) * len];
            self.own(sim, i, o);
            o[t_at] = left;
            if k > 0 {
                let range = self.scene.agents[i].range;
                let pi = DVec3::from(ag[i].p);
                order.clear();
                order.extend(
                    (0..n)
                        .filter(|&j| j != i)
                        .map(|j| ((DVec3::from(ag[j].p) - pi).length(), j)),
                );
                // By distance, ties by agent order.
                order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let rt: DMat3 = r1(ag[i].att).transpose();
                for (s, &(dist, j)) in order.iter().take(k).enumerate() {
                    let body = rt * (DVec3::from(ag[j].p) - pi) / range;
                    let at = nb_at + 4 * s;
                    o[at] = body.x as f32;
                    o[at + 1] = body.y as f32;
                    o[at + 2] = body.z as f32;
                    o[at + 3] = if dist <= range { 1.0 } else { 0.0 };
                }
            }
            let cube = p * p * p;
            o[patch_at..patch_at + cube].copy_from_slice(&vals[i * cube..(i + 1) * cube]);
            if let Some(sd) = &solid {
                let at = patch_at + cube;
                o[at..at + cube].copy_from_slice(&sd[i * cube..(i + 1) * cube]);
            }
        }
        Ok(())
    }

    /// The global state of `sim` into `out` (`self.state.len()`), as
    /// [`ObsLayout::state`] lays it out.
    pub fn global_state(&self, sim: &mut Simulation, out: &mut [f32]) -> Result<(), Error> {
        let n = self.agents();
        let w = ObsLayout::AGENT_PART;
        for i in 0..n {
            let mut own = [0f32; 20];
            self.own(sim, i, &mut own);
            out[i * w..(i + 1) * w].copy_from_slice(&own);
        }
        out[n * w] = self.time_left(sim) as f32;
        let side = self.scene.subdomain_side() as f64;
        let full = self.scene.target * (side * self.scene.domain.voxel).powi(3);
        for (o, s) in out[n * w + 1..].iter_mut().zip(sim.subdomain_sums()?) {
            *o = (s.covered / full).clamp(0.0, 1.0) as f32;
        }
        Ok(())
    }

    /// Every agent's reward over the step since `before` into `out`: the
    /// team's `−ΔE/E0` less `effort_weight` times the agent's effort over
    /// the step, times `reward_scale`.
    pub fn rewards(&self, before: &Tally, sim: &Simulation, out: &mut [f64]) {
        let st = sim.state();
        let e0 = if st.e0 > 0.0 { st.e0 } else { 1.0 };
        let team = (before.error - st.error) / e0;
        let c = &self.config;
        for (i, (o, a)) in out.iter_mut().zip(sim.agents()).enumerate() {
            *o = c.reward_scale * (team - c.effort_weight * (a.effort - before.effort[i]));
        }
    }

    /// Whether `c` is this environment's controller.
    pub fn controller(&self) -> Controller {
        self.config.controller
    }
}

/// The flat voxel index of every patch sample, agent by agent, body axes
/// x, y, z nested in that order (`None` outside the domain): `k³` cell
/// centres `(2a + 1 − k)/k · half` of a cube of half-side `half` (default
/// each agent's range), rotated by `R1(Ω)` and centred on the agent.
pub fn patch_indices(sim: &Simulation, k: usize, extent: Option<f64>) -> Vec<Option<usize>> {
    let sc = sim.scene();
    let g = sc.domain.grid();
    let mut idx = Vec::with_capacity(sim.agents().len() * k * k * k);
    for (a, params) in sim.agents().iter().zip(&sc.agents) {
        let half = extent.unwrap_or(params.range);
        let rot = r1(a.att);
        let c = |i: usize| ((2 * i + 1) as f64 / k as f64 - 1.0) * half;
        for ix in 0..k {
            for iy in 0..k {
                for iz in 0..k {
                    let o = rot * DVec3::new(c(ix), c(iy), c(iz));
                    let w = [a.p[0] + o[0], a.p[1] + o[1], a.p[2] + o[2]];
                    let mut v = [0usize; 3];
                    let mut inside = true;
                    for d in 0..3 {
                        let f = ((w[d] - g.min[d]) / g.h).floor();
                        if f >= 0.0 && f < g.n[d] as f64 {
                            v[d] = f as usize;
                        } else {
                            inside = false;
                        }
                    }
                    idx.push(inside.then(|| g.index(v[0], v[1], v[2])));
                }
            }
        }
    }
    idx
}

/// `min(Q, C*)/C*` at every sample: `vals` holds `Q` at the samples inside
/// the domain, in order; samples outside read 1.
pub fn patch_values(idx: &[Option<usize>], vals: Vec<f32>, target: f64) -> Vec<f32> {
    patch_values_in(idx, vals, target, None)
}

/// [`patch_values`] among obstacles (`world` of a scene with obstacles or a
/// region): a sample on a voxel that carries no error (solid, outside the
/// region, uncoverable) reads 1, as `E` counts it (`layout::PATCH_CHANNELS_CLUTTER`).
pub fn patch_values_in(
    idx: &[Option<usize>],
    vals: Vec<f32>,
    target: f64,
    world: Option<&crate::scene::world::World>,
) -> Vec<f32> {
    let active = world.map(|w| w.clutter().active());
    let mut it = vals.into_iter();
    idx.iter()
        .map(|i| match i {
            Some(v) => {
                let q = it.next().unwrap_or(0.0) as f64;
                if active.is_some_and(|a| !a.get(*v)) {
                    1.0
                } else {
                    (q.min(target) / target) as f32
                }
            }
            None => 1.0,
        })
        .collect()
}

/// The `solid` patch channel: 1 on a solid voxel or outside the domain, else 0.
pub fn patch_solid(idx: &[Option<usize>], world: &crate::scene::world::World) -> Vec<f32> {
    let solid = world.solid();
    idx.iter()
        .map(|i| match i {
            Some(v) if !solid.get(*v) => 0.0,
            _ => 1.0,
        })
        .collect()
}
