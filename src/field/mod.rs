//! Field backends: the voxel coverage field `Q` and every reduction over it.
//!
//! The simulation loop talks only to [`CoverageField`]; the CPU reference
//! backend ([`cpu::CpuField`]) and the GPU backend implement it, and the tests
//! are written once against the trait.

pub mod batch_kernel;
pub mod byparts_kernel;
pub mod clearance;
pub mod cpu;
pub mod footprint;
pub mod gpu;
pub mod isa;
pub mod occlusion;
pub mod reference;
pub mod select;
pub mod voronoi;

pub use crate::model::coverage::SubdomainSum;
pub use crate::model::grid::{Grid, Subdomains};
pub use select::{open_backend, open_backend_with, BackendKind};

use std::sync::Arc;

use crate::error::Error;
use crate::model::clutter::Clutter;
use crate::model::coverage::LocalIntegrals;
use crate::model::lloyd::{CellMoments, Site};
use crate::model::quadrature::Quadrature;
use crate::model::sensing::Sensor;

/// A closed ball of map augmentation (eq. 24–26): inside it agent `i` treats
/// the field as `Q + C*`, i.e. fully covered.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ball {
    /// Centre `p_j`, m.
    pub centre: [f64; 3],
    /// Radius `R_b = R_i + r_i + r_j`, m.
    pub radius: f64,
}

impl Ball {
    /// Whether `x` lies in the closed ball.
    #[inline]
    pub fn contains(&self, x: [f64; 3]) -> bool {
        let d = [
            x[0] - self.centre[0],
            x[1] - self.centre[1],
            x[2] - self.centre[2],
        ];
        d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= self.radius * self.radius
    }
}

/// What a backend needs of one agent for its local terms: its sensor and the
/// augmentation balls of the neighbours it knows.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentView {
    /// The agent's sensor pose.
    pub sensor: Sensor,
    /// Augmentation balls (one per neighbour within range).
    pub balls: Vec<Ball>,
}

/// The local terms of every agent on `Q(t)` and the error `E(t)` of that field.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepTerms {
    /// Per agent, in the order of the views.
    pub agents: Vec<LocalIntegrals>,
    /// `E(t) = ∫ penalty(C* − Q) dp̃` (eq. 8) of the field the terms were computed on.
    pub error: f64,
}

/// Which backend a field is (`summary.json`'s `backend`: `"cpu"`, `"gpu"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The CPU backend.
    Cpu,
    /// The GPU backend.
    Gpu,
}

impl Backend {
    /// The spelling of `summary.json`, checkpoints and the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Backend::Cpu => "cpu",
            Backend::Gpu => "gpu",
        }
    }

    /// The backend spelled `name` (`cpu`, `gpu`), the one parser of a
    /// backend's name.
    pub fn parse(name: &str) -> Option<Backend> {
        [Backend::Cpu, Backend::Gpu]
            .into_iter()
            .find(|b| b.as_str() == name)
    }
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Backend and device a field runs on, for `summary.json`.
#[derive(Clone, Debug, PartialEq)]
pub struct BackendInfo {
    /// The backend.
    pub backend: Backend,
    /// Adapter name (the CPU model for the CPU backend).
    pub adapter: String,
}

/// Backend state beyond `Q` that a checkpoint carries so that a resumed run
/// continues bit for bit: the incremental per-subdomain sums of the CPU
/// backend (which differ in the last bits from sums recomputed from `Q`).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct IncrementalSums {
    /// Per subdomain: `Σ penalty(C* − Q)` over its voxels (without `h³`).
    pub error: Vec<f64>,
    /// Per subdomain: `Σ min(C*, Q)` over its voxels (without `h³`).
    pub covered: Vec<f64>,
}

/// The error of a backend that cannot see obstacles (the default of
/// [`CoverageField::set_clutter`]; the CPU and GPU backends both can): bad
/// input, exit 2.
pub fn no_clutter_here() -> Error {
    Error::Argument {
        arg: "--backend".into(),
        msg: "obstacles need --backend cpu for now".into(),
    }
}

/// `q[i]` for every `i` of `idx`, or an error naming the first index outside `q`.
pub fn sample_from(q: &[f32], idx: &[usize]) -> Result<Vec<f32>, Error> {
    match idx.iter().find(|&&i| i >= q.len()) {
        Some(i) => Err(Error::Other(format!(
            "voxel index {i} is outside the field of {} voxels",
            q.len()
        ))),
        None => Ok(idx.iter().map(|&i| q[i]).collect()),
    }
}

/// The voxel coverage field and the reductions the automaton needs.
///
/// Every query reads the field as left by the last [`CoverageField::deposit`];
/// a backend may defer the deposit's work until the next query.
///
/// A field is `Send` (every backend is), so a simulation that owns one may
/// move to another thread, as sweeps' members and Python's `covsim.Simulation`
/// (stepped in a pool with the GIL released) do.
pub trait CoverageField: Send {
    /// The backend and its device.
    fn info(&self) -> BackendInfo;

    /// The grid this field lives on.
    fn grid(&self) -> &Grid;

    /// The quadrature of the gradient terms (`model::quadrature`); a new
    /// field starts with [`Quadrature::default`].
    fn quadrature(&self) -> Quadrature;

    /// Integrate the gradient terms of every later [`CoverageField::local_terms`]
    /// with `q`.
    fn set_quadrature(&mut self, q: Quadrature);

    /// Obstacles and a region of interest (docs/model.md §12,
    /// [`occlusion`]): call it once, before the first query (before `E(0)`),
    /// with the scene's clutter. A backend then sees through `V`, counts
    /// only the active voxels, and sets the start field's solid voxels to
    /// 0. `None`, a scene without obstacles or region, changes nothing (the
    /// open box's paths run, bit for bit). The default (a backend without
    /// occlusion; the CPU and GPU backends have it) refuses a clutter with
    /// [`no_clutter_here`].
    fn set_clutter(&mut self, clutter: Option<Arc<Clutter>>) -> Result<(), Error> {
        match clutter {
            None => Ok(()),
            Some(_) => Err(no_clutter_here()),
        }
    }

    /// Local terms (eq. 12, 15–21, with augmentation eq. 24–26) of every agent
    /// on the current field, and the current error `E`.
    fn local_terms(&mut self, views: &[AgentView]) -> Result<StepTerms, Error>;

    /// [`CoverageField::local_terms`] where agent `i`'s gradient terms
    /// (`grad_p`, `d_theta`, `d_psi`) are needed only if `need[i]`: a backend
    /// may then skip them and leave them zero (an agent outside local mode
    /// needs `ê` for its guards, not `a1..a5`). `ê`, `a0` and `E` are always
    /// computed. The default computes everything.
    fn local_terms_where(
        &mut self,
        views: &[AgentView],
        need: &[bool],
    ) -> Result<StepTerms, Error> {
        let _ = need;
        self.local_terms(views)
    }

    /// `Q ← Q + dt Σ_i S(q_i, ·)` (eq. 6, explicit Euler in time).
    fn deposit(&mut self, sensors: &[Sensor], dt: f64) -> Result<(), Error>;

    /// `E` recomputed from the whole field (eq. 8), not incrementally.
    fn recompute_error(&mut self) -> Result<f64, Error>;

    /// `∫_{D_j} min(C*, Q́_i)` and the full flag of every subdomain (eq. 29),
    /// with the augmentation balls of the agent doing the selection.
    fn subdomain_sums(&mut self, balls: &[Ball]) -> Result<Vec<SubdomainSum>, Error>;

    /// Scores `∫ h'(C* − Q́_i) S((p, Ω), p̃) dp̃` of eq. 32 for candidate
    /// orientations `(Θ, Ψ)` (rad) of a sensor at `sensor.p` (its own Θ, Ψ ignored).
    fn orientation_scores(
        &mut self,
        sensor: &Sensor,
        balls: &[Ball],
        candidates: &[(f64, f64)],
    ) -> Result<Vec<f64>, Error>;

    /// Lloyd's voxel assignment (docs/model.md §14.4, [`voronoi`]): each
    /// voxel with `Q < C*` goes to its nearest site, and each site gets the
    /// moments of the need `(C* − Q)+` over its cell: within its radius `ρ`
    /// and its view range always, over the whole cell when `whole` (else
    /// `mass` and `first` are 0). Only subdomains with need are visited.
    fn voronoi_moments(&mut self, sites: &[Site], whole: bool) -> Result<Vec<CellMoments>, Error>;

    /// A copy of `Q`, `(nz, ny, nx)` C order.
    fn read_field(&mut self) -> Result<Vec<f32>, Error>;

    /// `Q` at the flat voxel indices `idx` (`(k·ny + j)·nx + i`), in order;
    /// an error for an index outside the grid. The default reads the whole
    /// field; a backend holding `Q` in memory reads just those voxels.
    fn sample(&mut self, idx: &[usize]) -> Result<Vec<f32>, Error> {
        let q = self.read_field()?;
        sample_from(&q, idx)
    }

    /// The incremental sums a checkpoint must carry to continue bit for bit;
    /// `None` (the default) when the backend keeps none or does not promise
    /// bit-for-bit resumption.
    fn export_sums(&self) -> Option<IncrementalSums> {
        None
    }

    /// Restore sums from [`CoverageField::export_sums`] on a field created from
    /// the same `Q`. `Ok(false)` (the default): the backend keeps no such sums
    /// and ignores them; an error when they do not fit this field.
    fn import_sums(&mut self, sums: &IncrementalSums) -> Result<bool, Error> {
        let _ = sums;
        Ok(false)
    }
}
