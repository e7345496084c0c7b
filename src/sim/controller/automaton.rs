//! The paper's hybrid automaton (Fig. 2, docs/model.md §6–7) as the
//! `paper` controller, and its ablation `global_only` (§14.3): the same
//! automaton with every `ê` taken as small, so that local mode ζ0 is left
//! at once and never entered again. Guards and entry actions (waypoint
//! selection by eq. 31, orientation search by eq. 32) and the commands of
//! each mode.

use crate::error::Error;
use crate::field::{Ball, CoverageField};
use crate::model::automaton::{at_target, guard, small, Mode, Transition};
use crate::model::control::{attitude_rates, local_command};
use crate::model::kinematics::Command;
use crate::model::planner::{best_orientation, choose_waypoint};
use crate::model::sensing::Sensor;
use crate::scene::WaypointRule;
use crate::sim::context::{navigate, scene_u_max, waypoint_occupied, StepContext};
use crate::sim::obstacles;
use crate::sim::state::SimState;

/// Whether agent `i` needs `a1..a5` this step: in local mode, or where a
/// guard can enter it (global and scan enter local only at their target).
/// Never under `global_only`, which has no local mode.
pub fn needs_gradient(ctx: &StepContext, st: &SimState, i: usize, local: bool) -> bool {
    let (ag, a) = (&st.agents[i], &ctx.scene.agents[i]);
    let at = || at_target(ag.p, ag.att, ag.p_star, ag.att_star, a.eps[1], a.eps[2]);
    local
        && match ag.mode {
            Mode::Local => true,
            Mode::Global => ag.waypoint.is_some() && at(),
            Mode::Scan => at(),
            Mode::Hold => false,
        }
}

/// Waypoint selection on entry to global mode (eq. 31) and the orientation
/// `Ω*` at the chosen waypoint (eq. 32).
/// Among obstacles, the waypoint is a reachable subdomain's viewpoint, with
/// a path to it, and `exclude` is left out of this choice (docs/model.md §13).
/// With `planner.waypoint = "keep"` and `may_keep` (an entry by the guards,
/// not a reselection), an open-box agent keeps its last waypoint while that
/// subdomain is not full for it (docs/model.md §7).
pub fn enter_global(
    ctx: &StepContext,
    st: &mut SimState,
    i: usize,
    balls: &[Ball],
    field: &mut dyn CoverageField,
    exclude: Option<usize>,
    may_keep: bool,
) -> Result<(), Error> {
    let a = &ctx.scene.agents[i];
    let sums = field.subdomain_sums(balls)?;
    let ag = &mut st.agents[i];
    ag.leader = false;
    ag.wait_clock = 0.0;
    ag.stall_ref = (ag.p, st.t);
    let keep = may_keep && ctx.scene.planner.waypoint == WaypointRule::Keep;
    match &ctx.world {
        None if keep && ag.waypoint.is_some_and(|j| !sums[j].full) => {}
        None => {
            ag.waypoint = choose_waypoint(
                ag.p,
                &ctx.centroids,
                &sums,
                a.lambda0,
                a.lambda1,
                ag.gamma_acc,
                |j| Some(j) != exclude,
            );
            if let Some(j) = ag.waypoint {
                ag.p_star = ctx.centroids[j];
            }
        }
        Some(w) => ag.waypoint = obstacles::choose(&ctx.scene, w, ag, i, &sums, exclude),
    }
    if ag.waypoint.is_some() {
        orient_at_waypoint(ctx, st, i, balls, field, false)?;
    }
    Ok(())
}

/// The target attitude at the current waypoint (eq. 32): `Ω*` on entry to
/// global mode, `Ω**` on entry to scan and after each hold. Among obstacles
/// a scan (`at_pose`) searches from where the camera is, within `ε2` of
/// `p*`, since that is where its line of sight starts.
pub fn orient_at_waypoint(
    ctx: &StepContext,
    st: &mut SimState,
    i: usize,
    balls: &[Ball],
    field: &mut dyn CoverageField,
    at_pose: bool,
) -> Result<(), Error> {
    let a = &ctx.scene.agents[i];
    let ag = &mut st.agents[i];
    let from = if at_pose && ctx.world.is_some() {
        ag.p
    } else {
        ag.p_star
    };
    let sensor = Sensor {
        p: from,
        ..ag.sensor(a)
    };
    let scores = field.orientation_scores(&sensor, balls, &ctx.candidates)?;
    ag.att_star = best_orientation(&ctx.candidates, &scores);
    Ok(())
}

/// The guards of Fig. 2 and their entry actions for every agent; with
/// `local = false` every `ê` counts as small (`global_only`).
#[allow(clippy::needless_range_loop)] // agent i's state, parameters and balls side by side
pub fn guards(
    ctx: &StepContext,
    st: &mut SimState,
    field: &mut dyn CoverageField,
    balls: &[Vec<Ball>],
    local: bool,
) -> Result<(), Error> {
    let scene = &*ctx.scene;
    let hold_time = scene.planner.hold_time;
    for i in 0..st.agents.len() {
        let a = &scene.agents[i];
        let ag = &st.agents[i];
        let is_small = !local || small(ag.e_hat, a.eps[0]);
        let at = match ag.mode {
            Mode::Global => {
                ag.waypoint.is_some()
                    && at_target(ag.p, ag.att, ag.p_star, ag.att_star, a.eps[1], a.eps[2])
            }
            Mode::Scan => at_target(ag.p, ag.att, ag.p_star, ag.att_star, a.eps[1], a.eps[2]),
            _ => false,
        };
        let hold_done = ag.mode == Mode::Hold && ag.hold_clock >= hold_time - 1e-9;
        // global_only: a hold whose view no longer pays (the real ê small)
        // while the subdomain is not full would repeat for good (the paper
        // leaves such a place in local mode): give the subdomain up.
        let stuck = !local && small(ag.e_hat, a.eps[0]);
        if hold_done && (stuck || (ctx.world.is_some() && ag.e_hat == 0.0)) {
            // Among obstacles: the camera saw nothing with error left over
            // the whole hold (its line of sight from within ε2 of p*, its
            // attitude within ε3 of Ω**): scanning again cannot help. Give
            // the subdomain up for this selection (docs/model.md §13).
            let j = ag.waypoint;
            st.agents[i].mode = Mode::Global;
            st.agents[i].mode_switches += 1;
            enter_global(ctx, st, i, &balls[i], field, j, false)?;
            st.monitors.waypoint_reselections += 1;
            continue;
        }
        let mut query_err = None;
        let tr = guard(ag.mode, is_small, at, hold_done, || {
            match (ag.waypoint, field.subdomain_sums(&balls[i])) {
                (Some(j), Ok(s)) => s[j].full,
                (None, _) => true,
                (_, Err(e)) => {
                    query_err = Some(e);
                    false
                }
            }
        });
        if let Some(e) = query_err {
            return Err(e);
        }
        if let Transition::To(m) = tr {
            st.agents[i].mode = m;
            st.agents[i].mode_switches += 1;
            match m {
                Mode::Global => enter_global(ctx, st, i, &balls[i], field, None, true)?,
                Mode::Scan => orient_at_waypoint(ctx, st, i, &balls[i], field, true)?,
                Mode::Hold => st.agents[i].hold_clock = 0.0,
                Mode::Local => st.agents[i].leader = false,
            }
        } else if st.agents[i].mode == Mode::Global
            && st.agents[i].waypoint.is_none()
            && st.agents[i].wait_clock >= hold_time - 1e-9
        {
            // Every subdomain was full: select again after waiting hold_time.
            enter_global(ctx, st, i, &balls[i], field, None, false)?;
        } else if st.agents[i].mode == Mode::Global && waypoint_occupied(scene, &st.agents, i) {
            // A neighbour within range sits on the waypoint: give it up. The
            // neighbour's augmentation ball makes that subdomain full for i,
            // so the new choice differs.
            enter_global(ctx, st, i, &balls[i], field, None, false)?;
            st.monitors.waypoint_reselections += 1;
        }
    }
    Ok(())
}

/// The command of agent `i` in its mode: the local law (eq. 23/27), the
/// navigation and attitude laws (eq. 33–37) in global mode, the attitude
/// law alone in scan, nothing in hold (uncapped: the step caps it).
pub fn command(ctx: &StepContext, st: &mut SimState, i: usize) -> Command {
    let a = &ctx.scene.agents[i];
    let ag = &st.agents[i];
    match ag.mode {
        Mode::Local => {
            let c = local_command(&ag.terms, &a.gains);
            // Among obstacles: the solids' barrier of local mode (§13).
            match ctx.world.as_deref() {
                Some(w) if w.clearance().is_some() => {
                    crate::sim::obstacles::local_safety(w, a, ag.p, ag.att, c, ctx.grid.h)
                }
                _ => c,
            }
        }
        Mode::Global if ag.waypoint.is_some() => navigate(ctx, st, i, scene_u_max(&ctx.scene)),
        Mode::Global | Mode::Hold => Command::default(),
        Mode::Scan => Command {
            lin: [0.0; 3],
            rates: attitude_rates(ag.att_star, ag.att),
        },
    }
}
