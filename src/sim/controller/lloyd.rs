//! The `lloyd` controller (docs/model.md §14.4, `model::lloyd`): every
//! `period` seconds the field assigns each voxel of need to its nearest
//! agent (`CoverageField::voronoi_moments`), and each agent takes the
//! centroid of the need in its limited-range cell (when that holds none,
//! its cell's voxel with need nearest to it) as its target and the
//! need-weighted direction in view as its camera's; between assignments it flies `ṗ = k_p (c_i − p_i)`
//! through the paper's navigation law (its direction, with the barrier
//! terms near neighbours) and turns its camera by eq. 37 times its gain.
//! Among solids the target is the reachable point nearest the centroid,
//! flown to along the roadmap's path (docs/model.md §14.4).

use crate::error::Error;
use crate::field::{Ball, CoverageField};
use crate::model::automaton::{small, Mode};
use crate::model::kinematics::{distance, Command};
use crate::model::lloyd::{look, speed, Site};
use crate::model::planner::best_orientation;
use crate::scene::controller::LloydParams;
use crate::scene::World;
use crate::sim::context::{navigate, StepContext};
use crate::sim::controller::subdomain_of;
use crate::sim::obstacles;
use crate::sim::state::SimState;

/// How far (voxels) a centroid among solids is moved to reachable free space.
const SNAP_VOXELS: usize = 16;

/// Steps between two assignments (at least 1).
pub fn period_steps(p: &LloydParams, dt: f64) -> u64 {
    ((p.period / dt).round() as u64).max(1)
}

/// At every `period`: the assignment, and each agent's target and attitude.
pub fn plan(
    ctx: &StepContext,
    st: &mut SimState,
    field: &mut dyn CoverageField,
    balls: &[Vec<Ball>],
    p: &LloydParams,
) -> Result<(), Error> {
    if !st.steps.is_multiple_of(period_steps(p, ctx.scene.time.dt)) {
        return Ok(());
    }
    let sites: Vec<Site> = st
        .agents
        .iter()
        .zip(&ctx.scene.agents)
        .map(|(ag, a)| Site {
            p: ag.p,
            near: p.radius.unwrap_or(a.range),
            view: a.range,
        })
        .collect();
    let m = field.voronoi_moments(&sites, false)?;
    // An agent with no need in its limited-range cell keeps flying to its
    // target while that is out of view; at it (within its range), it looks
    // for its cell's voxel with need nearest to it, within twice, four
    // times, … its reach (cheap queries), then in the whole cell.
    let mut lost: Vec<Option<Option<[f64; 3]>>> = st
        .agents
        .iter()
        .zip(&sites)
        .zip(&m)
        .map(|((ag, s), mi)| {
            (mi.near_mass <= 0.0 && distance(ag.p, ag.p_star) <= s.view).then_some(None)
        })
        .collect();
    let diag = distance(ctx.grid.min, ctx.grid.max());
    let mut factor = 2.0;
    while lost.iter().any(|l| matches!(l, Some(None))) {
        let whole = sites.iter().all(|s| factor * s.reach() > diag);
        let wide: Vec<Site> = sites
            .iter()
            .map(|s| Site {
                near: factor * s.reach(),
                ..*s
            })
            .collect();
        let w = field.voronoi_moments(&wide, whole)?;
        for (l, wi) in lost.iter_mut().zip(&w) {
            if let Some(t @ None) = l {
                *t = wi.nearest;
            }
        }
        if whole {
            break;
        }
        factor *= 2.0;
    }
    let side = ctx.scene.subdomain_side();
    let theta_max = ctx.scene.planner.theta_max;
    let world = ctx.world.as_deref().filter(|w| w.clearance().is_some());
    for i in 0..st.agents.len() {
        let mi = &m[i];
        if !mi.is_finite() {
            return Err(Error::NonFinite {
                quantity: "Lloyd moments".into(),
                agent: i + 1,
                time: st.t,
            });
        }
        // The limited-range centroid; with no need there, the cell's voxel
        // with need nearest to the agent (not the whole cell's centroid,
        // which can sit amid covered space for good), or the target still
        // on its way.
        let ag = &st.agents[i];
        let c = match (mi.near_centroid(), lost[i]) {
            (Some(c), _) => c,
            (None, Some(found)) => found.unwrap_or(ag.p),
            (None, None) => ag.p_star,
        };
        // Among solids the agent flies to the point it reaches nearest to
        // the centroid (which may lie in a solid or behind one), along the
        // roadmap's geodesic path; the camera still looks towards `c`.
        let goal = match world {
            Some(w) => w.snap(i, c, SNAP_VOXELS).unwrap_or(ag.p_star),
            None => c,
        };
        if let Some(w) = world {
            if hidden_need(ctx, st, field, &balls[i], w, i, c, goal)? {
                continue;
            }
        }
        let ag = &mut st.agents[i];
        ag.att_star = look(ag.p, c, mi, ag.att, theta_max);
        if ag.p_star != goal {
            ag.stall_ref = (ag.p, st.t);
            ag.leader = false;
            if let Some(w) = world {
                obstacles::retarget(w, ag, ctx.scene.agents[i].body_radius, goal);
            }
        }
        ag.p_star = goal;
        ag.waypoint = Some(subdomain_of(&ctx.grid, side, goal));
        if ag.mode != Mode::Global {
            ag.mode = Mode::Global;
            ag.mode_switches += 1;
        }
    }
    Ok(())
}

/// Among solids, where the Euclidean law stalls (docs/model.md §14.4): the
/// centroid of need behind a wall, the agent at the reachable point nearest
/// it, its camera on the wall. An agent resting at its target (within `ε2`,
/// the target unmoved) keeps its camera while its view pays; when it pays
/// nothing (`|ê| < ε1`) the agent turns by eq. 32 from where it is, as the
/// automaton's scan does; when no orientation pays (every score of eq. 32
/// under `ε1`)
/// either, it flies to the viewpoint of the subdomain holding `c` (the
/// world's, chosen to see that subdomain) and stays there while its view
/// pays, turning by eq. 32 when it stops, and leaves when nothing pays.
/// Returns whether it set the agent's target and attitude (else the law does).
#[allow(clippy::too_many_arguments)]
fn hidden_need(
    ctx: &StepContext,
    st: &mut SimState,
    field: &mut dyn CoverageField,
    balls: &[Ball],
    w: &World,
    i: usize,
    c: [f64; 3],
    goal: [f64; 3],
) -> Result<bool, Error> {
    let a = &ctx.scene.agents[i];
    let ag = &st.agents[i];
    let at = distance(ag.p, ag.p_star) < a.eps[1];
    let leg = ag.waypoint.filter(|&j| w.viewpoint(j) == Some(ag.p_star));
    if leg.is_some() && !at {
        return Ok(true); // on the way to the viewpoint
    }
    let resting = leg.is_some() || distance(goal, ag.p_star) < a.eps[1];
    if !(at && resting) {
        return Ok(false);
    }
    if !small(ag.e_hat, a.eps[0]) {
        return Ok(true); // at rest, the view pays: the camera stays
    }
    let sensor = ag.sensor(a);
    let scores = field.orientation_scores(&sensor, balls, &ctx.candidates)?;
    if scores.iter().any(|&s| s >= a.eps[0]) {
        st.agents[i].att_star = best_orientation(&ctx.candidates, &scores);
        return Ok(true);
    }
    if leg.is_some() {
        return Ok(false); // nothing pays at the viewpoint either: the law again
    }
    let j = subdomain_of(&ctx.grid, ctx.scene.subdomain_side(), c);
    match w.viewpoint(j) {
        Some(v) if w.reachable(i, j) && distance(v, ag.p) >= a.eps[1] => {
            let ag = &mut st.agents[i];
            ag.stall_ref = (ag.p, st.t);
            ag.leader = false;
            ag.path = obstacles::route_to(w, ag.p, a.body_radius, v);
            ag.p_star = v;
            ag.waypoint = Some(j);
            ag.att_star = heading_to(ag.p, v, ctx.scene.planner.theta_max, ag.att);
            Ok(true)
        }
        _ => Ok(false),
    }
}

/// The camera along the way from `p` to `v` (kept at `v` itself).
fn heading_to(p: [f64; 3], v: [f64; 3], theta_max: f64, att: [f64; 3]) -> [f64; 3] {
    let d = [v[0] - p[0], v[1] - p[1], v[2] - p[2]];
    if d.iter().all(|x| *x == 0.0) {
        return att;
    }
    crate::model::lawnmower::heading(d, theta_max)
}

/// `k_p ‖c − p‖` along the navigation law, the attitude law times its gain.
pub fn command(ctx: &StepContext, st: &mut SimState, i: usize, p: &LloydParams) -> Command {
    let ag = &st.agents[i];
    let u = speed(ag.p, ag.p_star, p.gain);
    let mut c = navigate(ctx, st, i, u);
    for r in &mut c.rates {
        *r *= p.attitude_gain;
    }
    c
}
