//! The step among obstacles (docs/model.md §13): what `sim::step` does
//! differently when the scene has a world (`scene::World`). Without one,
//! none of this runs and a step is the open box's, bit for bit.
//!
//! - **Clearance** of every agent at each decision: `min_obstacle_clearance`
//!   and `obstacle_collisions` (`monitor_clearance`).
//! - **Waypoints**: eq. 31 over the subdomains whose viewpoint the agent
//!   can reach, `‖p_i − v_j‖` for `‖p_i − W_j‖`; the path to it is planned
//!   on entry (`choose`), followed corner by corner (`carrot`), and planned
//!   again when the agent stalls (`replan_stalled`).
//! - **Barrier and contact filter**: the solids' term of `ν`, their barrier
//!   in local mode (`local_safety`) and the solid contact filter
//!   (`model::navigation`), fed by the exact distance.

use glam::DVec3;

use super::state::{AgentState, SimState};
use crate::model::automaton::Mode;
use crate::model::clearance::Near;
use crate::model::control::world_to_body;
use crate::model::coverage::SubdomainSum;
use crate::model::kinematics::distance as dist;
use crate::model::kinematics::{world_velocity, Command};
use crate::model::navigation::{solid_safety, SolidTerm};
use crate::model::planner::choose_waypoint;
use crate::scene::world::plan_radius;
use crate::scene::{AgentParams, Scene, World};

/// The cap of exact clearance queries for an agent: farther solids matter
/// neither to its barrier (zero beyond the roadmap's inflation) nor to its
/// filter; its range bounds what the monitors report exactly.
fn cap(a: &AgentParams, h: f64) -> f64 {
    a.range + a.body_radius + 2.0 * h
}

/// The distance from `p` to the solids and the nearest point (the point
/// itself where the distance is not exact, which only happens beyond `cap`).
pub fn near(world: &World, p: [f64; 3], cap: f64) -> (f64, DVec3) {
    match world.clearance() {
        None => (f64::INFINITY, DVec3::from(p)),
        Some(c) => {
            let Near { dist, nearest } = c.at(p, cap);
            (dist, DVec3::from(nearest.unwrap_or(p)))
        }
    }
}

/// Update the clearance monitors with the state at `st.t`.
pub fn monitor_clearance(scene: &Scene, world: &World, st: &mut SimState) {
    if world.clearance().is_none() {
        return;
    }
    let h = scene.domain.voxel;
    for (i, ag) in st.agents.iter().enumerate() {
        let a = &scene.agents[i];
        let c = near(world, ag.p, cap(a, h)).0 - a.body_radius;
        st.monitors.min_obstacle_clearance = st.monitors.min_obstacle_clearance.min(c);
        if c < 0.0 {
            st.monitors.obstacle_collisions += 1;
        }
    }
}

/// Waypoint selection among obstacles (eq. 31 over the viewpoints agent `i`
/// can reach, `exclude` left out) and the path to it. Returns the chosen
/// subdomain; sets `p_star` and `path`.
pub fn choose(
    scene: &Scene,
    world: &World,
    ag: &mut AgentState,
    i: usize,
    sums: &[SubdomainSum],
    exclude: Option<usize>,
) -> Option<usize> {
    let a = &scene.agents[i];
    let points: Vec<[f64; 3]> = (0..sums.len())
        .map(|j| world.viewpoint(j).unwrap_or([f64::NAN; 3]))
        .collect();
    let j = choose_waypoint(
        ag.p,
        &points,
        sums,
        a.lambda0,
        a.lambda1,
        ag.gamma_acc,
        |j| Some(j) != exclude && world.reachable(i, j),
    )?;
    ag.p_star = points[j];
    ag.path = plan_path(world, ag.p, a.body_radius, j, ag.p_star);
    Some(j)
}

/// The corners from `p` to subdomain `j`'s viewpoint `p_star`: the
/// roadmap's, else straight.
fn plan_path(world: &World, p: [f64; 3], r: f64, j: usize, p_star: [f64; 3]) -> Vec<[f64; 3]> {
    if world.clearance().is_none() {
        return Vec::new();
    }
    world.plan(p, r, j).unwrap_or_else(|| vec![p_star])
}

/// The corners from `p` (body radius `r`) to a baseline's target `goal`
/// (a point agent reaches, `World::reaches_point`): straight when that
/// keeps `r + CONTACT_CLEARANCE`, else the roadmap's; straight when no
/// path is found (the barrier and the contact filter still hold).
pub fn route_to(world: &World, p: [f64; 3], r: f64, goal: [f64; 3]) -> Vec<[f64; 3]> {
    if world.clearance().is_none() {
        return Vec::new();
    }
    world.plan_to(p, r, goal).unwrap_or_else(|| vec![goal])
}

/// A baseline's new target `goal` for `ag`: its path from where it is,
/// keeping the corners already planned when only the end moved and the
/// last corner before it still sees the new end clear.
pub fn retarget(world: &World, ag: &mut AgentState, r: f64, goal: [f64; 3]) {
    let Some(c) = world.clearance() else {
        return;
    };
    let from = match ag.path.len() {
        0 | 1 => ag.p,
        n => ag.path[n - 2],
    };
    if !ag.path.is_empty()
        && c.segment_clear(from, goal, r + crate::model::navigation::CONTACT_CLEARANCE)
    {
        if let Some(last) = ag.path.last_mut() {
            *last = goal;
        }
        return;
    }
    ag.path = route_to(world, ag.p, r, goal);
}

/// The point the navigation law heads for: the first corner of the path
/// still ahead, dropping corners already reached (within `ε2`); `p*` at the
/// end or without a path.
pub fn carrot(ag: &mut AgentState, eps2: f64) -> [f64; 3] {
    while ag.path.len() > 1 && dist(ag.p, ag.path[0]) <= eps2 {
        ag.path.remove(0);
    }
    ag.path.first().copied().unwrap_or(ag.p_star)
}

/// The solids' barrier term for agent `a` at `p` heading for `target`.
pub fn solid_term(
    world: &World,
    a: &AgentParams,
    p: [f64; 3],
    target: [f64; 3],
    h: f64,
) -> Option<SolidTerm> {
    world.clearance()?;
    let r_out = plan_radius(a.body_radius, h);
    let (d, q) = near(world, p, r_out + h);
    if d >= r_out {
        return None;
    }
    Some(SolidTerm {
        near: q,
        target_dist: near(world, target, r_out + h).0,
        rz: (a.body_radius + r_out) / 2.0,
        r_out,
    })
}

/// Global agents that have stalled (moved less than `stall_distance` over
/// `stall_time`, away from their waypoint, not leading) plan their path
/// again from where they are, and restart the stall clock.
pub fn replan_stalled(scene: &Scene, world: &World, st: &mut SimState) {
    if world.clearance().is_none() {
        return;
    }
    let pl = &scene.planner;
    let t = st.t;
    for (i, ag) in st.agents.iter_mut().enumerate() {
        let a = &scene.agents[i];
        let (Mode::Global, Some(j)) = (ag.mode, ag.waypoint) else {
            continue;
        };
        if ag.leader || dist(ag.p, ag.p_star) < a.eps[1] {
            continue;
        }
        if t - ag.stall_ref.1 >= pl.stall_time - 1e-9
            && dist(ag.p, ag.stall_ref.0) < pl.stall_distance
        {
            // The automaton's target is subdomain j's viewpoint; a
            // baseline's is a point of its own (§14).
            ag.path = if world.viewpoint(j) == Some(ag.p_star) {
                plan_path(world, ag.p, a.body_radius, j, ag.p_star)
            } else {
                route_to(world, ag.p, a.body_radius, ag.p_star)
            };
            ag.stall_ref = (ag.p, t);
        }
    }
}

/// The local command of agent `a` at `p` (attitude `att`) with the solids'
/// barrier of local mode (`model::navigation::solid_safety`, safe at the
/// roadmap's inflation `plan_radius(r, h)`): the linear part bounded in its
/// approach to the solids, the rates kept. The clearance's gradient is its
/// central difference over `h/2` either side, not the direction to the
/// nearest point: in a passage the nearest point jumps from wall to wall
/// as the agent crosses the middle, and the barrier would then push it
/// back and forth; the difference averages the two walls there, and is the
/// direction to the nearest point along a single face.
pub fn local_safety(
    world: &World,
    a: &AgentParams,
    p: [f64; 3],
    att: [f64; 3],
    cmd: Command,
    h: f64,
) -> Command {
    use crate::model::navigation::SAFETY_RATE;
    let d_safe = plan_radius(a.body_radius, h);
    // Farther than this, no velocity the caps allow can bind (under an
    // unbounded cap, none as fast as this command).
    let v_max = if a.max_speed.is_finite() {
        a.max_speed
    } else {
        cmd.lin.iter().map(|x| x * x).sum::<f64>().sqrt()
    };
    let reach = d_safe + v_max / SAFETY_RATE + h;
    // The barrier binds only where `v·n < −γ (d − d_safe)`, so never at a
    // clearance of `d_safe + |v|/γ` or more (with a margin for the
    // rounding of `v·n`): there the gradient's six queries are skipped and
    // the command is the one they would have left (the same bits).
    let v = world_velocity(att, &cmd);
    let free = d_safe + v.length() * (1.0 + 1e-9) / SAFETY_RATE + 1e-9;
    // Exact up to the cap: a value above it is a lower bound, above `free`
    // or `reach` as well.
    let d = near(world, p, free.min(reach)).0;
    if d >= reach || d >= free {
        return cmd;
    }
    let dl = 0.5 * h;
    let grad = DVec3::from([0, 1, 2].map(|k| {
        let (mut hi, mut lo) = (p, p);
        hi[k] += dl;
        lo[k] -= dl;
        (near(world, hi, reach + dl).0 - near(world, lo, reach + dl).0) / (2.0 * dl)
    }));
    match solid_safety(v, d, grad, d_safe) {
        (w, true) => Command {
            lin: world_to_body(att, w).to_array(),
            ..cmd
        },
        _ => cmd,
    }
}
