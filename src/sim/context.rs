//! What every step and every controller share (docs/model.md §8): the
//! scene's derived tables ([`StepContext`]), the neighbours as balls and as
//! obstacles, and the navigation law (eq. 33–37) that the global mode and
//! every baseline flying to a target use. The step (`sim::step`) and the
//! controllers (`sim::controller`) both stand on this file, so neither
//! imports the other's helpers.

use super::controller::tables::Tables;
use super::obstacles;
use super::state::{AgentState, SimState};
use crate::field::{Ball, Grid, Subdomains};
use crate::model::control::{attitude_rates, world_to_body};
use crate::model::kinematics::distance as dist;
use crate::model::kinematics::Command;
use crate::model::navigation::{navigation_velocity, Obstacle, CONTACT_CLEARANCE};
use crate::model::planner::orientation_candidates;
use crate::model::sensing::Sensor;
use crate::scene::Scene;

/// What stepping needs besides the state: the scene and derived tables.
#[derive(Clone, Debug)]
pub struct StepContext {
    /// The scene (shared, so that a context owns it without copying).
    pub scene: std::sync::Arc<Scene>,
    /// The grid.
    pub grid: Grid,
    /// Subdomain centroids `W_j`.
    pub centroids: Vec<[f64; 3]>,
    /// Candidate orientations for eq. 32.
    pub candidates: Vec<(f64, f64)>,
    /// The scene's obstacles, region, distances and roadmap (docs/model.md
    /// §11, §13); `None` in the open box.
    pub world: Option<std::sync::Arc<crate::scene::World>>,
    /// What the scene's controller derives once (a lawnmower's lanes).
    pub control: Tables,
}

impl StepContext {
    /// Tables for (a copy of) `scene`.
    pub fn new(scene: &Scene) -> StepContext {
        StepContext::shared(std::sync::Arc::new(scene.clone()))
    }

    /// Tables for the shared `scene`.
    pub fn shared(scene: std::sync::Arc<Scene>) -> StepContext {
        let grid = scene.domain.grid();
        let subs = Subdomains::new(&grid, scene.subdomain_side());
        let centroids = (0..subs.len()).map(|j| subs.centroid(&grid, j)).collect();
        let [nt, np] = scene.planner.orientation_grid;
        let candidates = orientation_candidates(nt, np, scene.planner.theta_max);
        // A world that cannot be built was refused before any run (by
        // `Simulation`, the CLI's field opening); here it is only looked up.
        let world = scene.world().ok().flatten();
        let control = Tables::new(&scene);
        StepContext {
            scene,
            grid,
            centroids,
            candidates,
            world,
            control,
        }
    }
}

/// Map augmentation (eq. 24–26): the balls of radius `R_i + r_i + r_j`
/// around every neighbour `j` within `R_i` of agent `i`.
pub fn augmentation_balls(scene: &Scene, agents: &[AgentState], i: usize) -> Vec<Ball> {
    let a = &scene.agents[i];
    let mut balls = Vec::new();
    for (j, o) in agents.iter().enumerate() {
        if j != i && dist(agents[i].p, o.p) <= a.range {
            balls.push(Ball {
                centre: o.p,
                radius: a.range + a.body_radius + scene.agents[j].body_radius,
            });
        }
    }
    balls
}

/// The sensors of every agent at the current state.
pub fn sensors(scene: &Scene, agents: &[AgentState]) -> Vec<Sensor> {
    agents
        .iter()
        .zip(&scene.agents)
        .map(|(s, a)| s.sensor(a))
        .collect()
}

/// Whether agent `i`'s waypoint lies within `r_i + r_j + CONTACT_CLEARANCE` of
/// a neighbour `j` that is within `R_i` of `i`: the recentered barrier
/// (eq. 34) would then draw `i` to contact with `j` instead of to `p*`.
pub fn waypoint_occupied(scene: &Scene, agents: &[AgentState], i: usize) -> bool {
    let a = &scene.agents[i];
    let me = &agents[i];
    me.waypoint.is_some()
        && agents.iter().enumerate().any(|(j, o)| {
            j != i
                && dist(me.p, o.p) <= a.range
                && dist(me.p_star, o.p)
                    <= a.body_radius + scene.agents[j].body_radius + CONTACT_CLEARANCE
        })
}

/// The other agents as obstacles of agent `i`, with the pair's `R_z`.
pub fn obstacles_of(scene: &Scene, agents: &[AgentState], i: usize) -> Vec<Obstacle> {
    let a = &scene.agents[i];
    (0..agents.len())
        .filter(|&j| j != i)
        .map(|j| Obstacle {
            p: agents[j].p.into(),
            r: scene.agents[j].body_radius,
            rz: a.rz_with(scene.agents[j].body_radius),
        })
        .collect()
}

/// The navigation command of agent `i` to its target `p_star` (eq. 33–36,
/// speed `U = min(u_max, ‖p − p*‖/dt)`, the other agents as obstacles) with
/// the attitude law towards `att_star` (eq. 37): the global mode's command,
/// and every controller's that flies to a target. Among obstacles the law
/// heads for the path's next corner, with the solids' barrier term.
pub fn navigate(ctx: &StepContext, st: &mut SimState, i: usize, u_max: f64) -> Command {
    let scene = &*ctx.scene;
    let a = &scene.agents[i];
    let (target, solid) = match &ctx.world {
        Some(w) => {
            let t = obstacles::carrot(&mut st.agents[i], a.eps[1]);
            (
                t,
                obstacles::solid_term(w, a, st.agents[i].p, t, ctx.grid.h),
            )
        }
        None => (st.agents[i].p_star, None),
    };
    let ag = &st.agents[i];
    let obstacles = obstacles_of(scene, &st.agents, i);
    let v = navigation_velocity(
        ag.p.into(),
        target.into(),
        a.body_radius,
        a.range,
        &obstacles,
        u_max,
        scene.time.dt,
        ag.leader,
        solid.as_ref(),
    );
    Command {
        lin: world_to_body(ag.att, v).to_array(),
        rates: attitude_rates(ag.att_star, ag.att),
    }
}

/// `U_max`: the planner's navigation speed, never above the slowest agent's cap.
pub fn scene_u_max(scene: &Scene) -> f64 {
    scene
        .agents
        .iter()
        .map(|a| a.max_speed)
        .fold(scene.planner.u_max, f64::min)
}
