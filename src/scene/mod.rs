//! Scenes: the TOML schema ([`schema`]), its validation, and the resolved
//! [`Scene`] every other part reads. Units: metres, seconds, radians inside
//! (degrees only in the file, in keys ending in `_deg`).

pub mod controller;
mod ctx;
pub mod meshfile;
pub mod npy;
mod obstacles;
pub mod overrides;
pub mod schema;
mod validate;
pub mod world;

use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::model::grid::Grid;
use crate::model::quadrature::Quadrature;
use crate::model::shapes::Shape;
pub use controller::{Controller, ControllerKind};

pub use validate::{
    parse_scene, parse_toml, MAX_AGENTS, MAX_FIELD_BYTES, MAX_STEPS, MAX_STEP_OF_RANGE,
    MAX_TURN_OF_HALF_ANGLE,
};
pub use world::World;

/// One resolved `[[obstacles]]` entry (docs/model.md §11). Files are
/// resolved against the scene file's folder.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ObstacleSpec {
    /// A box, sphere or vertical cylinder.
    Shape(Shape),
    /// An occupancy `.npy`: nonzero voxels are solid.
    Occupancy(PathBuf),
    /// A triangle mesh (`.obj`, `.stl`), scaled then moved.
    Mesh {
        /// The mesh file.
        path: PathBuf,
        /// Added to every vertex after scaling, m.
        offset: [f64; 3],
        /// Multiplies every vertex.
        scale: f64,
    },
}

impl ObstacleSpec {
    /// The file the entry reads, if any.
    pub fn file(&self) -> Option<&Path> {
        match self {
            ObstacleSpec::Shape(_) => None,
            ObstacleSpec::Occupancy(p) | ObstacleSpec::Mesh { path: p, .. } => Some(p),
        }
    }

    /// The entry's shape key (`box`, `sphere`, `cylinder`, `occupancy`, `mesh`).
    pub fn key(&self) -> &'static str {
        match self {
            ObstacleSpec::Shape(Shape::Box { .. }) => "box",
            ObstacleSpec::Shape(Shape::Sphere { .. }) => "sphere",
            ObstacleSpec::Shape(Shape::Cylinder { .. }) => "cylinder",
            ObstacleSpec::Occupancy(_) => "occupancy",
            ObstacleSpec::Mesh { .. } => "mesh",
        }
    }
}

/// The region of interest (`[coverage] region`, docs/model.md §11).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RegionSpec {
    /// Every voxel that is not solid.
    Free,
    /// The free voxels whose centres lie within `depth` (m) of a solid
    /// voxel's centre.
    Surface {
        /// The layer's depth, m.
        depth: f64,
    },
    /// The nonzero voxels of a mask `.npy` that are not solid.
    Mask(PathBuf),
}

/// The domain `D` and its voxel grid.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Domain {
    /// Lower corner, m.
    pub min: [f64; 3],
    /// Upper corner, m.
    pub max: [f64; 3],
    /// Voxel edge `h`, m.
    pub voxel: f64,
}

impl Domain {
    /// The voxel grid (extents are whole voxels for a validated scene).
    pub fn grid(&self) -> Grid {
        let n = |a: usize| ((self.max[a] - self.min[a]) / self.voxel).round() as usize;
        Grid {
            min: self.min,
            h: self.voxel,
            n: [n(0), n(1), n(2)],
        }
    }
}

/// Time stepping.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Time {
    /// Step `dt`, s.
    pub dt: f64,
    /// Horizon, s.
    pub t_max: f64,
    /// Stop when `E/E0 ≤ stop_error`.
    pub stop_error: f64,
}

/// Network-wide planner parameters (docs/model.md §6–7).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Planner {
    /// Subdomain edge `ℓ`, m.
    pub subdomain: f64,
    /// Θ samples × Ψ samples for eq. 32.
    pub orientation_grid: [usize; 2],
    /// Pitch limit, rad.
    pub theta_max: f64,
    /// Navigation speed `U_max`, m/s.
    pub u_max: f64,
    /// Hold time `t_h*`, s.
    pub hold_time: f64,
    /// Stall window, s.
    pub stall_time: f64,
    /// Stall distance, m.
    pub stall_distance: f64,
    /// The deadlock rule of Sec. IV-C (`planner.stall_rule`).
    #[serde(skip_serializing_if = "StallRule::is_default")]
    pub stall_rule: StallRule,
    /// What entry to global mode does with the last waypoint
    /// (`planner.waypoint`).
    #[serde(skip_serializing_if = "WaypointRule::is_default")]
    pub waypoint: WaypointRule,
}

/// `planner.stall_rule` (docs/model.md §6): when the deadlock rule of
/// Sec. IV-C draws a leader. Left out of the scene's serialization at its
/// default, so that checkpoints of scenes without the key keep their
/// fingerprint.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StallRule {
    /// Two or more stalled agents in global mode, anywhere; the default.
    #[default]
    On,
    /// No leader is ever drawn.
    Off,
    /// Only stalled agents with another stalled agent within their range
    /// `R_i` count (the paper's cause: critical points of the neighbours'
    /// recentered barriers, which act only within `R_i`).
    Strict,
}

impl StallRule {
    fn is_default(&self) -> bool {
        *self == StallRule::On
    }

    /// The key's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            StallRule::On => "on",
            StallRule::Off => "off",
            StallRule::Strict => "strict",
        }
    }
}

/// `planner.waypoint` (docs/model.md §7): which waypoint an agent takes on
/// entry to global mode. Left out of the scene's serialization at its
/// default, so that checkpoints of scenes without the key keep their
/// fingerprint.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum WaypointRule {
    /// Eq. 31 on every entry (the paper's `t_gc`); the default.
    #[default]
    Recompute,
    /// Keep the last waypoint while its subdomain is not full for the agent
    /// (Sec. V's "with D_j̃ fixed until all p̃ ∈ D_j̃ are fully covered",
    /// extended to entries from local mode); eq. 31 otherwise.
    Keep,
}

impl WaypointRule {
    fn is_default(&self) -> bool {
        *self == WaypointRule::Recompute
    }

    /// The key's spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            WaypointRule::Recompute => "recompute",
            WaypointRule::Keep => "keep",
        }
    }
}

/// One agent's parameters, `[agent_defaults]` with its overrides applied.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AgentParams {
    /// Start position, m.
    pub position: [f64; 3],
    /// Start attitude Φ Θ Ψ, rad.
    pub attitude: [f64; 3],
    /// Range `R`, m.
    pub range: f64,
    /// Body radius `r`, m.
    pub body_radius: f64,
    /// Half-angle `α`, rad.
    pub half_angle: f64,
    /// `k_u k_v k_w k_r k_s`.
    pub gains: [f64; 5],
    /// `ε1` (on `|ê_i|`), `ε2` (m), `ε3` (rad).
    pub eps: [f64; 3],
    /// `Λ0`.
    pub lambda0: f64,
    /// `Λ1`.
    pub lambda1: f64,
    /// `γ1..γ5`.
    pub gamma: [f64; 5],
    /// Cap on `‖(u, v, w)‖`, m/s.
    pub max_speed: f64,
    /// Cap on each body rate, rad/s.
    pub max_rate: f64,
    /// `R_z`, m; `None` for the pairwise default `(r_i + r_j + R_i)/2`.
    pub rz: Option<f64>,
}

impl AgentParams {
    /// `R_z` for the pair (this agent, a neighbour of body radius `r_j`).
    pub fn rz_with(&self, r_j: f64) -> f64 {
        self.rz
            .unwrap_or((self.body_radius + r_j + self.range) / 2.0)
    }
}

/// A validated scene. Two scenes are equal when their resolved values are;
/// the TOML document they were parsed from (kept for
/// [`Scene::with_overrides`] and [`Scene::to_toml`]) is not compared.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Scene {
    /// The file it came from.
    pub source: PathBuf,
    /// RNG seed.
    pub seed: u64,
    /// Domain and voxels.
    pub domain: Domain,
    /// `C*`.
    pub target: f64,
    /// Initial field path (resolved against the scene's folder).
    pub initial: Option<PathBuf>,
    /// Quadrature of the gradient terms `a1..a5` (`[coverage] quadrature`).
    pub quadrature: Quadrature,
    /// Time stepping.
    pub time: Time,
    /// Planner parameters.
    pub planner: Planner,
    /// Agents, in file order.
    pub agents: Vec<AgentParams>,
    /// `[[obstacles]]`, in file order (none: the open box).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub obstacles: Vec<ObstacleSpec>,
    /// `[coverage] region`; `None` when the key is absent (every voxel).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub region: Option<RegionSpec>,
    /// The obstacles' voxels, distances, planner and coverable set, built
    /// once on first use ([`Scene::world`]) and shared by clones.
    #[serde(skip)]
    world: world::WorldCell,
    /// Which law flies the agents (`[controller]`); left out of the
    /// serialization (and so of the checkpoint's fingerprint) for the paper's.
    #[serde(skip_serializing_if = "Controller::is_paper")]
    pub controller: Controller,
    /// The TOML document as parsed, before defaults: what overrides edit.
    #[serde(skip)]
    document: toml::Table,
}

impl PartialEq for Scene {
    fn eq(&self, o: &Scene) -> bool {
        self.source == o.source
            && self.seed == o.seed
            && self.domain == o.domain
            && self.target == o.target
            && self.initial == o.initial
            && self.quadrature == o.quadrature
            && self.time == o.time
            && self.planner == o.planner
            && self.agents == o.agents
            && self.obstacles == o.obstacles
            && self.region == o.region
            && self.controller == o.controller
    }
}

impl Scene {
    /// Read and validate a scene file.
    pub fn load(path: &Path) -> Result<Scene, Error> {
        let text =
            std::fs::read_to_string(path).map_err(|e| Error::input(path, "-", e.to_string()))?;
        parse_scene(&text, path)
    }

    /// Parse and validate a scene from its TOML text. Errors name `origin`
    /// (a file name or a label such as `<string>`), and an initial field's
    /// path is taken relative to `origin`'s folder.
    pub fn parse(text: &str, origin: &Path) -> Result<Scene, Error> {
        parse_scene(text, origin)
    }

    /// The TOML document the scene was parsed from (comments dropped,
    /// defaults not filled in).
    pub fn document(&self) -> &toml::Table {
        &self.document
    }

    /// The scene as TOML text: its document, which parses back to this
    /// scene when read from the same folder (`coverage.initial` is relative
    /// to it). Floats are written in the shortest form that reads back to
    /// the same bits.
    pub fn to_toml(&self) -> String {
        // A table of TOML values always serializes.
        toml::to_string(&self.document).unwrap_or_default()
    }

    /// This scene with the dotted keys of `overrides` set (`planner.u_max`,
    /// `agent_defaults.gamma`, `agents.1.gamma`: agents and array elements
    /// count from 1), then validated again as a whole. An error names the
    /// scene and the key that does not exist or whose value is invalid; see
    /// [`overrides`].
    pub fn with_overrides<K: AsRef<str>>(
        &self,
        overrides: &[(K, toml::Value)],
    ) -> Result<Scene, Error> {
        overrides::apply(self, overrides)
    }

    /// Whether the scene has obstacles or a region of interest: only then
    /// does it have a [`World`] (and its fields a `Clutter`).
    pub fn has_clutter(&self) -> bool {
        !self.obstacles.is_empty() || self.region.is_some()
    }

    /// The obstacles' and the region's files, in file order (obstacles
    /// first, then a region mask).
    pub fn obstacle_files(&self) -> Vec<&Path> {
        let mut out: Vec<&Path> = self.obstacles.iter().filter_map(|o| o.file()).collect();
        if let Some(RegionSpec::Mask(p)) = &self.region {
            out.push(p);
        }
        out
    }

    /// Dotted-key overrides that name every file the scene reads
    /// ([`Scene::referenced_files`]: the initial field, obstacle and region
    /// files) by its absolute path, so that the scene's text can be written
    /// into another folder (a run or sweep member directory) and still find
    /// them.
    pub fn absolute_file_overrides(&self) -> Result<Vec<(String, toml::Value)>, Error> {
        self.referenced_files()
            .into_iter()
            .map(|(key, p)| {
                let a = std::path::absolute(&p).map_err(|e| Error::io(&p, e))?;
                Ok((key, toml::Value::String(a.display().to_string())))
            })
            .collect()
    }

    /// The scene's [`World`] (solids, distances, planner, coverable set),
    /// built on the first call and shared by this scene's clones; `None`
    /// for a scene without obstacles and region. Errors name the file and
    /// the key (a mesh that cannot be read, an agent inside a solid, an
    /// empty region, …).
    pub fn world(&self) -> Result<Option<std::sync::Arc<World>>, Error> {
        if !self.has_clutter() {
            return Ok(None);
        }
        self.world.get_or_build(|| World::build(self)).map(Some)
    }

    /// The clutter the field backends get (`field::open_backend_with`,
    /// `CoverageField::set_clutter`): the world's, `None` without one.
    pub fn clutter(&self) -> Result<Option<std::sync::Arc<crate::model::clutter::Clutter>>, Error> {
        Ok(self.world()?.map(|w| w.clutter().clone()))
    }

    /// Every file the scene references, with the dotted key that names it,
    /// in file order: `coverage.initial`, each `obstacles.N.occupancy` or
    /// `obstacles.N.mesh` (N from 1), `coverage.region` (a mask). A new
    /// file-valued key is added here and nowhere else: the content hash of
    /// sweep members ([`Scene::content_hash`], `plan.json`) and the
    /// absolute paths of member scenes ([`Scene::absolute_file_overrides`])
    /// then cover it.
    pub fn referenced_files(&self) -> Vec<(String, PathBuf)> {
        let mut v = Vec::new();
        if let Some(p) = &self.initial {
            v.push(("coverage.initial".to_string(), p.clone()));
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            if let Some(p) = o.file() {
                v.push((format!("obstacles.{}.{}", i + 1, o.key()), p.to_path_buf()));
            }
        }
        if let Some(RegionSpec::Mask(p)) = &self.region {
            v.push(("coverage.region".to_string(), p.clone()));
        }
        v
    }

    /// The content hash of this scene (SHA-256, hex): its text as TOML
    /// ([`Scene::to_toml`]: the resolved document, comments and layout
    /// dropped) and the bytes of every file it references
    /// ([`Scene::referenced_files`]), each under its key. Two scenes with
    /// one hash run alike; editing a value or a referenced file changes it.
    /// `files` reads each file once for many scenes (a sweep's members).
    /// An unreadable file is an input error naming its key.
    pub fn content_hash(&self, files: &mut crate::digest::FileDigests) -> Result<String, Error> {
        let mut h = crate::digest::Hasher::new();
        h.part(b"covsim scene 1").part(self.to_toml().as_bytes());
        for (key, path) in self.referenced_files() {
            let d = files.get(&path).map_err(|e| {
                Error::input(&self.source, &key, format!("{}: {e}", path.display()))
            })?;
            h.part(key.as_bytes()).part(d.as_bytes());
        }
        Ok(h.finish())
    }

    /// Subdomain edge in voxels.
    pub fn subdomain_side(&self) -> usize {
        (self.planner.subdomain / self.domain.voxel).round() as usize
    }

    /// Load the initial field, if the scene names one: `float32`, shape
    /// `(nz, ny, nx)`, finite and non-negative.
    pub fn load_initial(&self) -> Result<Option<Vec<f32>>, Error> {
        let Some(p) = &self.initial else {
            return Ok(None);
        };
        let g = self.domain.grid();
        let want = vec![g.n[2], g.n[1], g.n[0]];
        let (shape, data) = npy::read_f32(p).map_err(|m| {
            Error::input(
                &self.source,
                "coverage.initial",
                format!("{}: {m}", p.display()),
            )
        })?;
        if shape != want {
            return Err(Error::input(
                &self.source,
                "coverage.initial",
                format!(
                    "{}: shape {shape:?}, the domain needs {want:?} (nz, ny, nx)",
                    p.display()
                ),
            ));
        }
        if let Some(i) = data.iter().position(|v| !v.is_finite() || *v < 0.0) {
            return Err(Error::input(
                &self.source,
                "coverage.initial",
                format!(
                    "{}: value {} at flat index {i} is not a finite non-negative number",
                    p.display(),
                    data[i]
                ),
            ));
        }
        Ok(Some(data))
    }
}
