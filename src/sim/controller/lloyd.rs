//! The `lloyd` controller (docs/model.md §14.4, `model::lloyd`): every
//! `period` seconds the field assigns each voxel of need to its nearest
//! agent (`CoverageField::voronoi_moments`), and each agent takes the
//! centroid of the need in its limited-range cell (when that holds none,
//! its cell's voxel with need nearest to it) as its target and the
//! need-weighted direction in view as its camera's; between assignments it flies `ṗ = k_p (c_i − p_i)`
//! through the paper's navigation law (its direction, with the barrier
//! terms near neighbours) and turns its camera by eq. 37 times its gain.

use crate::error::Error;
use crate::field::CoverageField;
use crate::model::automaton::Mode;
use crate::model::kinematics::{distance, Command};
use crate::model::lloyd::{look, speed, Site};
use crate::scene::controller::LloydParams;
use crate::sim::controller::subdomain_of;
use crate::sim::state::SimState;
use crate::sim::step::{navigate, StepContext};

/// Steps between two assignments (at least 1).
pub fn period_steps(p: &LloydParams, dt: f64) -> u64 {
    ((p.period / dt).round() as u64).max(1)
}

/// At every `period`: the assignment, and each agent's target and attitude.
pub fn plan(
    ctx: &StepContext,
    st: &mut SimState,
    field: &mut dyn CoverageField,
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
    for (i, ag) in st.agents.iter_mut().enumerate() {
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
        let c = match (mi.near_centroid(), lost[i]) {
            (Some(c), _) => c,
            (None, Some(found)) => found.unwrap_or(ag.p),
            (None, None) => ag.p_star,
        };
        ag.att_star = look(ag.p, c, mi, ag.att, theta_max);
        if ag.p_star != c {
            ag.stall_ref = (ag.p, st.t);
            ag.leader = false;
        }
        ag.p_star = c;
        ag.waypoint = Some(subdomain_of(&ctx.grid, side, c));
        if ag.mode != Mode::Global {
            ag.mode = Mode::Global;
            ag.mode_switches += 1;
        }
    }
    Ok(())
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
