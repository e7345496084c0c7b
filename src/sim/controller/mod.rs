//! The controllers (docs/model.md §7 and §14): what decides each agent's
//! mode, target and command from the terms of the step. `paper` is the
//! hybrid automaton of Fig. 2 ([`automaton`]); the baselines sit beside it
//! ([`lawnmower`], [`random`], `global_only` in [`automaton`], [`lloyd`]).
//!
//! Every kind runs inside the same step (`sim::step`): the same local
//! terms and `E` before it, and after it the same caps, kinematics, clip
//! to `D`, contact filter, deadlock rule and stop rules. A kind that flies
//! to a target sets the agent's `p_star`, `att_star` and `waypoint` (the
//! subdomain holding the target), puts it in global mode and takes its
//! command from `sim::context::navigate` (eq. 33–37, the paper's navigation
//! and avoidance), so that avoidance and deadlock handling apply to it as
//! they do to the automaton.

pub mod automaton;
pub mod lawnmower;
pub mod lloyd;
pub mod random;
pub mod tables;

pub use tables::{ControlState, Tables};

use super::context::StepContext;
use super::state::SimState;
use crate::error::Error;
use crate::field::{Ball, CoverageField, Grid, Subdomains};
use crate::model::kinematics::Command;
use crate::scene::Controller;

/// Whether agent `i` needs `a1..a5` this step (only the paper's local mode does).
pub fn needs_gradient(ctx: &StepContext, st: &SimState, i: usize) -> bool {
    match ctx.scene.controller {
        Controller::Paper => automaton::needs_gradient(ctx, st, i, true),
        _ => false,
    }
}

/// Modes, targets and entry actions of every agent at this decision, after
/// the terms (`e_hat`, `terms`, `st.error`) are set; `balls` are each
/// agent's augmentation balls.
pub fn plan(
    ctx: &StepContext,
    st: &mut SimState,
    field: &mut dyn CoverageField,
    balls: &[Vec<Ball>],
) -> Result<(), Error> {
    match &ctx.scene.controller {
        Controller::Paper => automaton::guards(ctx, st, field, balls, true),
        Controller::GlobalOnly => automaton::guards(ctx, st, field, balls, false),
        Controller::Lawnmower(_) => lawnmower::plan(ctx, st),
        Controller::Random(p) => random::plan(ctx, st, field, balls, p),
        Controller::Lloyd(p) => lloyd::plan(ctx, st, field, balls, p),
    }
}

/// Agent `i`'s command over `[t, t + dt)`, before the caps.
pub fn command(ctx: &StepContext, st: &mut SimState, i: usize) -> Command {
    match &ctx.scene.controller {
        Controller::Paper | Controller::GlobalOnly | Controller::Random(_) => {
            automaton::command(ctx, st, i)
        }
        Controller::Lawnmower(_) => lawnmower::command(ctx, st, i),
        Controller::Lloyd(p) => lloyd::command(ctx, st, i, p),
    }
}

/// The subdomain holding `p` (clamped into the grid): a baseline's target
/// as the agent's `waypoint`.
pub fn subdomain_of(grid: &Grid, side: usize, p: [f64; 3]) -> usize {
    let subs = Subdomains::new(grid, side);
    let v = |a: usize| {
        let k = ((p[a] - grid.min[a]) / grid.h).floor();
        (k.max(0.0) as usize).min(grid.n[a] - 1)
    };
    subs.of_voxel(v(0), v(1), v(2))
}
