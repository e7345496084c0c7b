//! The `lawnmower` controller (docs/model.md §14.1): each agent flies the
//! lanes of its slab (`model::lawnmower`) one segment after another at the
//! designed speed, through the paper's navigation law, with the camera
//! along the lane; at a lane's start it turns on the spot (scan mode) until
//! the camera is along the lane, then flies it. Passes repeat, each the
//! last one backwards, until the run stops. Among solids the lanes are cut
//! to their pieces in reachable free space and the connectors between them
//! follow the roadmap's geodesic paths (docs/model.md §14.1).

use crate::error::Error;
use crate::model::automaton::Mode;
use crate::model::control::{attitude_error, attitude_rates};
use crate::model::kinematics::{distance, Command};
use crate::model::lawnmower::{design, split_lanes, Route, SwathSensor, LANE_ALIGN};
use crate::scene::controller::LawnmowerParams;
use crate::scene::Scene;
use crate::sim::controller::{subdomain_of, ControlState, Tables};
use crate::sim::obstacles;
use crate::sim::state::SimState;
use crate::sim::step::{navigate, StepContext};

/// Each agent's route through its slab, from the scene's keys and the
/// swath design of its own sensor.
pub fn routes(scene: &Scene, p: &LawnmowerParams) -> Vec<Route> {
    let sensors: Vec<SwathSensor> = scene
        .agents
        .iter()
        .map(|a| SwathSensor {
            range: a.range,
            half_angle: a.half_angle,
            target: scene.target,
            max_speed: a.max_speed,
            dt: scene.time.dt,
        })
        .collect();
    let swaths: Vec<_> = sensors
        .iter()
        .map(|s| design(s, p.lane_spacing, p.layer_spacing, p.speed))
        .collect();
    let starts: Vec<[f64; 3]> = scene.agents.iter().map(|a| a.position).collect();
    // A speed the scene sets is kept; a designed one is redesigned for the
    // spacings fitted to the slab.
    let refit = vec![p.speed.is_none(); starts.len()];
    let mut routes = crate::model::lawnmower::routes(
        scene.domain.min,
        scene.domain.max,
        &starts,
        &swaths,
        &sensors,
        &refit,
        scene.planner.theta_max,
    );
    // Among solids: each lane cut to its pieces in the free space the agent
    // reaches (every point of them keeps r + CONTACT_CLEARANCE); the
    // connectors between pieces are routed round the solids in flight.
    if let Some(w) = scene
        .world()
        .ok()
        .flatten()
        .filter(|w| w.clearance().is_some())
    {
        let h = scene.domain.voxel;
        for (i, r) in routes.iter_mut().enumerate() {
            r.lanes = split_lanes(&r.lanes, h / 2.0, h, r.start, |q| w.reaches_point(i, q));
        }
    }
    routes
}

/// Advance every agent along its route: past a lane once at its end, past
/// a connector once at its end with the camera along the next lane.
pub fn plan(ctx: &StepContext, st: &mut SimState) -> Result<(), Error> {
    let (Tables::Lawnmower(routes), ControlState::Lawnmower(seg)) = (&ctx.control, &mut st.control)
    else {
        return Err(Error::Other(
            "lawnmower: tables and state of another controller".into(),
        ));
    };
    let side = ctx.scene.subdomain_side();
    for (i, ag) in st.agents.iter_mut().enumerate() {
        let a = &ctx.scene.agents[i];
        let route = &routes[i];
        let mut turning = false;
        // A lane's end and the next connector's end can coincide (a pass's
        // turn): a few segments at most per step.
        for _ in 0..4 {
            let s = route.segment(seg[i]);
            let arrived = distance(ag.p, s.to) < a.eps[1];
            let aligned = s.lane
                || attitude_error(s.att, ag.att)
                    .iter()
                    .all(|e| e.abs() < LANE_ALIGN);
            if arrived && aligned {
                seg[i] += 1;
                continue;
            }
            turning = arrived;
            break;
        }
        let s = route.segment(seg[i]);
        let mode = if turning { Mode::Scan } else { Mode::Global };
        if ag.mode != mode {
            ag.mode = mode;
            ag.mode_switches += 1;
        }
        if ag.p_star != s.to {
            ag.stall_ref = (ag.p, st.t);
            ag.leader = false;
            // Among solids a lane piece is flown straight (it lies in free
            // space); a connector or the transit is routed round the solids.
            if let Some(w) = ctx.world.as_deref() {
                ag.path = if s.lane {
                    Vec::new()
                } else {
                    obstacles::route_to(w, ag.p, a.body_radius, s.to)
                };
            }
        }
        ag.p_star = s.to;
        ag.att_star = s.att;
        ag.waypoint = Some(subdomain_of(&ctx.grid, side, s.to));
    }
    Ok(())
}

/// Global mode: the navigation law to the segment's end at the lane speed,
/// the camera turning to the segment's attitude; scan: the turn alone.
pub fn command(ctx: &StepContext, st: &mut SimState, i: usize) -> Command {
    let ag = &st.agents[i];
    match (&ctx.control, ag.mode) {
        (Tables::Lawnmower(r), Mode::Global) => navigate(ctx, st, i, r[i].swath.speed),
        (_, Mode::Scan) => Command {
            lin: [0.0; 3],
            rates: attitude_rates(ag.att_star, ag.att),
        },
        _ => Command::default(),
    }
}
