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
use crate::model::lawnmower::LANE_ALIGN;
use crate::sim::context::{navigate, StepContext};
pub use crate::sim::controller::tables::routes;
use crate::sim::controller::{subdomain_of, ControlState, Tables};
use crate::sim::obstacles;
use crate::sim::state::SimState;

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
