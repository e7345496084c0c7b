//! The `random` controller (docs/model.md §14.2): waypoints drawn uniformly
//! in `D` (seeded, in agent order), flown in global mode with the paper's
//! navigation and avoidance towards `Ω*` of eq. 32; at each, a scan (`Ω**`
//! by eq. 32), then a hold while the view still pays (`|ê| ≥ ε1`), for at
//! most `max_dwell`; then the next waypoint. Among solids the waypoints
//! are uniform in the free space the agent reaches, flown to along the
//! roadmap's paths (docs/model.md §14.2).

use rand::Rng;

use crate::error::Error;
use crate::field::{Ball, CoverageField};
use crate::model::automaton::{at_target, small, Mode};
use crate::scene::controller::RandomParams;
use crate::sim::context::{waypoint_occupied, StepContext};
use crate::sim::controller::automaton::orient_at_waypoint;
use crate::sim::controller::{subdomain_of, ControlState};
use crate::sim::obstacles;
use crate::sim::state::SimState;

/// Draws of a waypoint among solids before the last one is taken as it is.
const MAX_DRAWS: usize = 10_000;

/// Draw agent `i`'s next waypoint and `Ω*` there (global mode).
fn draw(
    ctx: &StepContext,
    st: &mut SimState,
    i: usize,
    balls: &[Ball],
    field: &mut dyn CoverageField,
) -> Result<(), Error> {
    let ControlState::Random(rng) = &mut st.control else {
        return Err(Error::Other(
            "random: the state of another controller".into(),
        ));
    };
    let (lo, hi) = (ctx.grid.min, ctx.grid.max());
    let world = ctx.world.as_deref().filter(|w| w.clearance().is_some());
    // Among solids: uniform in the free space agent i reaches (rejection).
    let mut p: [f64; 3];
    let mut tries = 0;
    loop {
        p = std::array::from_fn(|a| lo[a] + rng.random::<f64>() * (hi[a] - lo[a]));
        tries += 1;
        if world.is_none_or(|w| w.reaches_point(i, p)) || tries >= MAX_DRAWS {
            break;
        }
    }
    let ag = &mut st.agents[i];
    if let Some(w) = world {
        ag.path = obstacles::route_to(w, ag.p, ctx.scene.agents[i].body_radius, p);
    }
    ag.mode = Mode::Global;
    ag.mode_switches += 1;
    ag.leader = false;
    ag.stall_ref = (ag.p, st.t);
    ag.p_star = p;
    ag.waypoint = Some(subdomain_of(&ctx.grid, ctx.scene.subdomain_side(), p));
    orient_at_waypoint(ctx, st, i, balls, field, false)
}

/// The guards: start or end of a stay → a new waypoint; arrival → scan;
/// turned → hold; a neighbour on the waypoint → a new one.
#[allow(clippy::needless_range_loop)] // agent i's state, parameters and balls side by side
pub fn plan(
    ctx: &StepContext,
    st: &mut SimState,
    field: &mut dyn CoverageField,
    balls: &[Vec<Ball>],
    p: &RandomParams,
) -> Result<(), Error> {
    for i in 0..st.agents.len() {
        let a = &ctx.scene.agents[i];
        let ag = &st.agents[i];
        let at = at_target(ag.p, ag.att, ag.p_star, ag.att_star, a.eps[1], a.eps[2]);
        match ag.mode {
            Mode::Local => draw(ctx, st, i, &balls[i], field)?,
            Mode::Global if at => {
                st.agents[i].mode = Mode::Scan;
                st.agents[i].mode_switches += 1;
                orient_at_waypoint(ctx, st, i, &balls[i], field, true)?;
            }
            Mode::Global if waypoint_occupied(&ctx.scene, &st.agents, i) => {
                draw(ctx, st, i, &balls[i], field)?;
                st.agents[i].mode_switches -= 1; // global to global
                st.monitors.waypoint_reselections += 1;
            }
            Mode::Scan if at => {
                st.agents[i].mode = Mode::Hold;
                st.agents[i].mode_switches += 1;
                st.agents[i].hold_clock = 0.0;
            }
            Mode::Hold if small(ag.e_hat, a.eps[0]) || ag.hold_clock >= p.max_dwell - 1e-9 => {
                draw(ctx, st, i, &balls[i], field)?
            }
            _ => {}
        }
    }
    Ok(())
}
