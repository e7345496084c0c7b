//! The scene file as written (docs/model.md §10): TOML with every key optional except
//! `domain.min`, `domain.max` and each agent's `position`. Unknown keys are
//! errors. Vectors are read as lists so that a wrong length gets its own message.

use serde::Deserialize;

/// The whole file.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// RNG seed (deadlock leader draw). Default 1.
    pub seed: Option<i64>,
    /// `[domain]`.
    pub domain: Option<DomainKeys>,
    /// `[coverage]`.
    pub coverage: Option<CoverageKeys>,
    /// `[time]`.
    pub time: Option<TimeKeys>,
    /// `[planner]`.
    pub planner: Option<PlannerKeys>,
    /// `[agent_defaults]`.
    pub agent_defaults: Option<AgentKeys>,
    /// `[[agents]]`.
    pub agents: Option<Vec<AgentKeys>>,
    /// `[[obstacles]]`: one solid shape each (docs/model.md §11).
    pub obstacles: Option<Vec<ObstacleKeys>>,
    /// `[controller]` (`super::controller`).
    pub controller: Option<super::controller::ControllerKeys>,
}

/// One `[[obstacles]]` entry: exactly one of `box`, `sphere`, `cylinder`,
/// `occupancy`, `mesh`; `offset` and `scale` go with `mesh` only.
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleKeys {
    /// `box = { min = [x, y, z], max = [x, y, z] }`, m.
    #[serde(rename = "box")]
    pub box_: Option<BoxKeys>,
    /// `sphere = { centre = [x, y, z], radius = r }`, m.
    pub sphere: Option<SphereKeys>,
    /// `cylinder = { base = [x, y, z], radius = r, height = h }`, vertical, m.
    pub cylinder: Option<CylinderKeys>,
    /// An occupancy `.npy` (bool or uint8, shape `(nz, ny, nx)`; nonzero = solid),
    /// relative to the scene file.
    pub occupancy: Option<String>,
    /// A mesh `.obj` or `.stl`, relative to the scene file.
    pub mesh: Option<String>,
    /// Added to the mesh's vertices after `scale`, m. Default [0, 0, 0].
    pub offset: Option<Vec<f64>>,
    /// Multiplies the mesh's vertices. Default 1.
    pub scale: Option<f64>,
}

/// `box = { … }`.
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxKeys {
    /// Lower corner, m.
    pub min: Option<Vec<f64>>,
    /// Upper corner, m.
    pub max: Option<Vec<f64>>,
}

/// `sphere = { … }`.
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereKeys {
    /// Centre, m.
    pub centre: Option<Vec<f64>>,
    /// Radius, m.
    pub radius: Option<f64>,
}

/// `cylinder = { … }`.
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderKeys {
    /// Centre of the bottom disc, m.
    pub base: Option<Vec<f64>>,
    /// Radius, m.
    pub radius: Option<f64>,
    /// Height along +z, m.
    pub height: Option<f64>,
}

/// `[domain]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainKeys {
    /// Lower corner, m (required).
    pub min: Option<Vec<f64>>,
    /// Upper corner, m (required).
    pub max: Option<Vec<f64>>,
    /// Voxel edge `h`, m. Default 1.
    pub voxel: Option<f64>,
}

/// `[coverage]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoverageKeys {
    /// `C*`. Default 0.5.
    pub target: Option<f64>,
    /// Starting field (`.npy`, relative to the scene file).
    pub initial: Option<String>,
    /// Quadrature of the gradient terms: `"byparts"` (default) or `"midpoint"`.
    pub quadrature: Option<String>,
    /// Region of interest: `"free"` (default), `"surface"`, or a mask `.npy`
    /// (bool or uint8, shape `(nz, ny, nx)`), relative to the scene file.
    pub region: Option<String>,
    /// With `region = "surface"`: the depth of the surface layer, m.
    /// Default two voxels.
    pub surface_depth: Option<f64>,
}

/// `[time]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeKeys {
    /// Step, s. Default 0.1.
    pub dt: Option<f64>,
    /// Horizon, s. Default 30000.
    pub t_max: Option<f64>,
    /// Stop when `E/E0 ≤` this. Default 1e-10.
    pub stop_error: Option<f64>,
}

/// `[planner]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerKeys {
    /// Subdomain edge `ℓ`, m. Default 10.
    pub subdomain: Option<f64>,
    /// Θ samples × Ψ samples for eq. 32. Default [19, 36].
    pub orientation_grid: Option<Vec<i64>>,
    /// Pitch limit, degrees. Default 89.
    pub theta_max_deg: Option<f64>,
    /// Navigation speed `U_max`, m/s. Default 2.
    pub u_max: Option<f64>,
    /// Hold time `t_h*`, s. Default 1.
    pub hold_time: Option<f64>,
    /// Stall window, s. Default 10.
    pub stall_time: Option<f64>,
    /// Stall distance, m. Default 0.5.
    pub stall_distance: Option<f64>,
    /// The deadlock rule of Sec. IV-C: `"on"` (default), `"off"` or
    /// `"strict"` (only stalled agents within range of another stalled one).
    pub stall_rule: Option<String>,
    /// Waypoint on entry to global mode: `"recompute"` (default: eq. 31 on
    /// every entry) or `"keep"` (the last waypoint while its subdomain is
    /// not full for the agent).
    pub waypoint: Option<String>,
}

/// `[agent_defaults]` and each `[[agents]]` entry (which adds `position` and
/// `attitude_deg`).
#[derive(Debug, Default, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentKeys {
    /// Start position, m (agents only, required).
    pub position: Option<Vec<f64>>,
    /// Start attitude Φ Θ Ψ, degrees (agents only). Default [0, 0, 0].
    pub attitude_deg: Option<Vec<f64>>,
    /// Range `R`, m. Default 10.
    pub range: Option<f64>,
    /// Body radius `r`, m. Default 3.5.
    pub body_radius: Option<f64>,
    /// Sector half-angle `α`, degrees. Default 90.
    pub half_angle_deg: Option<f64>,
    /// `k_u k_v k_w k_r k_s`. Default [0.07, 0.07, 0.07, 0.015, 0.015].
    pub gains: Option<Vec<f64>>,
    /// `ε1 ε2 ε3`. Default [0.05, 0.1, 0.01].
    pub eps: Option<Vec<f64>>,
    /// `Λ0`. Default 0.5.
    pub lambda0: Option<f64>,
    /// `Λ1`. Default 1.
    pub lambda1: Option<f64>,
    /// `γ1..γ5`. Default zeros.
    pub gamma: Option<Vec<f64>>,
    /// Cap on `‖(u, v, w)‖`, m/s. Default 10.
    pub max_speed: Option<f64>,
    /// Cap on each of `q, r, s`, rad/s. Default 1.
    pub max_rate: Option<f64>,
    /// `R_z`, m. Default `(r_i + r_j + R_i)/2`.
    pub rz: Option<f64>,
}
