//! One step of the simulation (docs/model.md §8), in two phases:
//! [`decide`] computes every agent's terms from `Q(t)`, runs the scene's
//! controller (`sim::controller`: the automaton's guards and entry actions,
//! or a baseline's) and sets the capped commands; [`advance`] deposits
//! `dt Σ S(q_i(t), ·)` and integrates the kinematics to `t + dt`, with the
//! contact filters and the deadlock rule, for every controller alike.

use rand::Rng;

use super::context::obstacles_of;
pub use super::context::{
    augmentation_balls, navigate, scene_u_max, sensors, waypoint_occupied, StepContext,
};
use super::controller;
use super::obstacles;
use super::state::SimState;
use crate::error::Error;
use crate::field::{AgentView, Ball, CoverageField};
use crate::model::automaton::Mode;
use crate::model::control::{cap, effort_rate, weighted_effort_rate};
use crate::model::coverage::command_coefficients;
use crate::model::kinematics::distance as dist;
use glam::DVec3;

use crate::model::kinematics::{attitude_step, clip_to_box, world_velocity};
use crate::model::navigation::{contact_filter, solid_contact_filter, CONTACT_CLEARANCE};
use crate::scene::{Scene, StallRule};

fn check_finite(vals: &[f64], quantity: &str, agent: usize, t: f64) -> Result<(), Error> {
    if vals.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(Error::NonFinite {
            quantity: quantity.into(),
            agent: agent + 1,
            time: t,
        })
    }
}

/// Phase 1 at time `t`: terms from `Q(t)`, the controller, commands.
/// Sets `st.error = E(t)` and every agent's `e_hat`, `terms`, `mode`, `cmd`.
pub fn decide(
    ctx: &StepContext,
    st: &mut SimState,
    field: &mut dyn CoverageField,
) -> Result<(), Error> {
    let scene = &*ctx.scene;
    let n = st.agents.len();
    let balls: Vec<Vec<Ball>> = (0..n)
        .map(|i| augmentation_balls(scene, &st.agents, i))
        .collect();
    let views: Vec<AgentView> = (0..n)
        .map(|i| AgentView {
            sensor: st.agents[i].sensor(&scene.agents[i]),
            balls: balls[i].clone(),
        })
        .collect();
    // a1..a5 only matter where the controller uses them (the paper's local mode).
    let need: Vec<bool> = (0..n)
        .map(|i| controller::needs_gradient(ctx, st, i))
        .collect();
    let terms = field.local_terms_where(&views, &need)?;
    if !terms.error.is_finite() {
        return Err(Error::NonFinite {
            quantity: "field error E".into(),
            agent: 0,
            time: st.t,
        });
    }
    st.error = terms.error;
    for (i, li) in terms.agents.iter().enumerate() {
        if !li.is_finite() {
            return Err(Error::NonFinite {
                quantity: "local terms a0..a5".into(),
                agent: i + 1,
                time: st.t,
            });
        }
        let ag = &mut st.agents[i];
        ag.e_hat = li.e_hat();
        ag.terms = command_coefficients(li, ag.att);
    }

    // Modes, targets and entry actions (Fig. 2 for the paper's automaton).
    controller::plan(ctx, st, field, &balls)?;

    // Commands, capped.
    for i in 0..n {
        let a = &scene.agents[i];
        let cmd = cap(controller::command(ctx, st, i), a.max_speed, a.max_rate);
        if !cmd.is_finite() {
            return Err(Error::NonFinite {
                quantity: "command".into(),
                agent: i + 1,
                time: st.t,
            });
        }
        st.agents[i].cmd = cmd;
    }
    Ok(())
}

/// Phase 2: `Q(t + dt) = Q(t) + dt Σ S(q_i(t), ·)`, kinematics to `t + dt`,
/// effort, clocks, and the deadlock rule.
pub fn advance(
    ctx: &StepContext,
    st: &mut SimState,
    field: &mut dyn CoverageField,
) -> Result<(), Error> {
    let scene = &*ctx.scene;
    let dt = scene.time.dt;
    field.deposit(&sensors(scene, &st.agents), dt)?;
    let lo = DVec3::from(ctx.grid.min);
    let hi = DVec3::from(ctx.grid.max());
    let n = st.agents.len();
    // Agents move in order, each against the others' latest positions, so the
    // contact filter bounds every pair's distance below by min(limit, before).
    for i in 0..n {
        let a = &scene.agents[i];
        let obstacles = obstacles_of(scene, &st.agents, i);
        let ag = &mut st.agents[i];
        let v = world_velocity(ag.att, &ag.cmd);
        let p0 = DVec3::from(ag.p);
        let dp = clip_to_box(p0 + dt * v, lo, hi) - p0;
        let (dp, mut filtered) = contact_filter(p0, dp, a.body_radius, &obstacles);
        let mut p = clip_to_box(p0 + dp, lo, hi);
        if p != p0 + dp && contact_filter(p0, p - p0, a.body_radius, &obstacles).1 {
            p = p0; // the box and a neighbour disagree: stay put
        }
        if let Some(w) = ctx.world.as_deref().filter(|w| w.clearance().is_some()) {
            // The solids: filtered the same way; whatever the solids'
            // filter leaves must pass the neighbours' and the box's too.
            let cap = a.body_radius + CONTACT_CLEARANCE + (p - p0).length() + ctx.grid.h;
            let near = |x: DVec3| obstacles::near(w, x.to_array(), cap);
            let (dq, f) = solid_contact_filter(p0, p - p0, a.body_radius, near);
            let q = clip_to_box(p0 + dq, lo, hi);
            let ok = q == p0 + dq
                && !contact_filter(p0, dq, a.body_radius, &obstacles).1
                && !solid_contact_filter(p0, dq, a.body_radius, near).1;
            filtered |= f;
            p = if !f || ok { q } else { p0 };
        }
        let p = p.to_array();
        if filtered {
            st.monitors.contact_filter_steps += 1;
        }
        let att = attitude_step(ag.att, &ag.cmd, dt, scene.planner.theta_max);
        check_finite(&p, "position", i, st.t)?;
        check_finite(&att, "attitude", i, st.t)?;
        ag.p = p;
        ag.att = att;
        ag.effort += effort_rate(&ag.cmd) * dt;
        ag.gamma_acc += weighted_effort_rate(&ag.cmd, &a.gamma) * dt;
        ag.time_in_mode[ag.mode.index()] += dt;
        match ag.mode {
            Mode::Hold => ag.hold_clock += dt,
            Mode::Global if ag.waypoint.is_none() => ag.wait_clock += dt,
            _ => {}
        }
    }
    st.steps += 1;
    st.t = st.steps as f64 * dt;
    deadlock_rule(scene, st);
    if let Some(w) = &ctx.world {
        obstacles::replan_stalled(scene, w, st);
    }
    Ok(())
}

/// Sec. IV-C: when two or more agents in global mode have moved less than
/// `stall_distance` over `stall_time` while away from their waypoints, one of
/// them (seeded draw) becomes leader and follows `V0` alone until it arrives.
/// With `planner.stall_rule = "off"` no leader is drawn (the stall clocks
/// still run: among obstacles they also trigger replanning); with
/// `"strict"` only stalled agents with another stalled agent within their
/// range `R_i` count.
fn deadlock_rule(scene: &Scene, st: &mut SimState) {
    let pl = &scene.planner;
    let t = st.t;
    let mut stalled = Vec::new();
    for (i, ag) in st.agents.iter_mut().enumerate() {
        let eps2 = scene.agents[i].eps[1];
        let away = dist(ag.p, ag.p_star) >= eps2;
        if ag.leader && !away {
            ag.leader = false;
        }
        if ag.mode != Mode::Global || ag.waypoint.is_none() || !away {
            ag.stall_ref = (ag.p, t);
            continue;
        }
        if dist(ag.p, ag.stall_ref.0) >= pl.stall_distance {
            ag.stall_ref = (ag.p, t);
        } else if t - ag.stall_ref.1 >= pl.stall_time - 1e-9 {
            stalled.push(i);
        }
    }
    if pl.stall_rule == StallRule::Strict {
        // Only agents held by a stalled neighbour's barrier: another stalled
        // agent within their range.
        let near = |i: usize| {
            stalled
                .iter()
                .any(|&j| j != i && dist(st.agents[i].p, st.agents[j].p) < scene.agents[i].range)
        };
        stalled = stalled.iter().copied().filter(|&i| near(i)).collect();
    }
    if pl.stall_rule != StallRule::Off
        && stalled.len() >= 2
        && !stalled.iter().any(|&i| st.agents[i].leader)
    {
        let k = st.rng.random_range(0..stalled.len());
        st.agents[stalled[k]].leader = true;
        for &i in &stalled {
            st.agents[i].stall_ref = (st.agents[i].p, t);
        }
    }
}

/// Update the safety monitors with the state at `st.t`: the separation
/// margin and collision events (`d_ij ≤ r_i + r_j`). Returns this instant's
/// minimum margin (∞ with one agent).
pub fn monitor_separation(scene: &Scene, st: &mut SimState) -> f64 {
    let n = st.agents.len();
    let mut min_margin = f64::INFINITY;
    for i in 0..n {
        for j in (i + 1)..n {
            let d = dist(st.agents[i].p, st.agents[j].p);
            let rr = scene.agents[i].body_radius + scene.agents[j].body_radius;
            let m = d - rr;
            min_margin = min_margin.min(m);
            let contact = m <= 0.0;
            let flag = &mut st.monitors.in_contact[i * n + j];
            if contact && !*flag {
                st.monitors.collisions += 1;
                if st.monitors.first_collision.is_none() {
                    st.monitors.first_collision = Some((st.t, i + 1, j + 1));
                }
            }
            *flag = contact;
        }
    }
    st.monitors.min_separation_margin = st.monitors.min_separation_margin.min(min_margin);
    min_margin
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::parse_scene;

    const TWO: &str = r#"
[domain]
min = [0.0, 0.0, 0.0]
max = [40.0, 20.0, 20.0]
[planner]
subdomain = 5.0
[agent_defaults]
range = 6.0
body_radius = 1.0
[[agents]]
position = [10.0, 10.0, 10.0]
[[agents]]
position = [20.0, 10.0, 10.0]
[[agents]]
position = [30.0, 10.0, 10.0]
"#;

    fn stalled_state(scene: &Scene) -> SimState {
        let mut st = SimState::new(scene, 1.0);
        for a in &mut st.agents[..2] {
            a.mode = Mode::Global;
            a.waypoint = Some(0);
            a.p_star = [2.5, 2.5, 2.5];
            a.stall_ref = (a.p, 0.0);
        }
        st
    }

    #[test]
    fn deadlock_rule_draws_one_leader_among_the_stalled() {
        let scene = parse_scene(TWO, std::path::Path::new("two.toml")).unwrap();
        let mut st = stalled_state(&scene);
        // Not yet stalled for stall_time: no leader.
        st.t = 9.0;
        deadlock_rule(&scene, &mut st);
        assert!(st.agents.iter().all(|a| !a.leader));
        // Stalled for 10 s: exactly one of the two global agents leads.
        st.t = 10.0;
        deadlock_rule(&scene, &mut st);
        let leaders: Vec<usize> = (0..3).filter(|&i| st.agents[i].leader).collect();
        assert_eq!(leaders.len(), 1);
        assert!(leaders[0] < 2, "agent 3 is in local mode and cannot lead");
        // Same seed, same draw.
        let mut again = stalled_state(&scene);
        again.t = 10.0;
        deadlock_rule(&scene, &mut again);
        assert!(again.agents[leaders[0]].leader);
        // A lone stalled agent is no deadlock.
        let mut one = stalled_state(&scene);
        one.agents[1].mode = Mode::Local;
        one.t = 20.0;
        deadlock_rule(&scene, &mut one);
        assert!(one.agents.iter().all(|a| !a.leader));
        // The leader steps down on arrival.
        let l = leaders[0];
        st.agents[l].p = st.agents[l].p_star;
        deadlock_rule(&scene, &mut st);
        assert!(!st.agents[l].leader);
    }

    #[test]
    fn the_stall_rule_off_draws_no_leader() {
        let text = TWO.replace("subdomain = 5.0", "subdomain = 5.0\nstall_rule = \"off\"");
        let scene = parse_scene(&text, std::path::Path::new("two.toml")).unwrap();
        assert_eq!(scene.planner.stall_rule, StallRule::Off);
        let mut st = stalled_state(&scene);
        for t in [10.0, 20.0, 100.0] {
            st.t = t;
            deadlock_rule(&scene, &mut st);
            assert!(st.agents.iter().all(|a| !a.leader), "t = {t}");
        }
        let bad = TWO.replace("subdomain = 5.0", "subdomain = 5.0\nstall_rule = \"firm\"");
        let e = parse_scene(&bad, std::path::Path::new("two.toml")).unwrap_err();
        assert!(e.to_string().contains("planner.stall_rule"), "{e}");
    }

    #[test]
    fn the_strict_stall_rule_needs_stalled_neighbours_within_range() {
        let text = TWO.replace(
            "subdomain = 5.0",
            "subdomain = 5.0\nstall_rule = \"strict\"",
        );
        let scene = parse_scene(&text, std::path::Path::new("two.toml")).unwrap();
        assert_eq!(scene.planner.stall_rule, StallRule::Strict);
        // Agents 1 and 2 stalled 10 m apart, beyond R = 6 m: no deadlock.
        let mut st = stalled_state(&scene);
        st.t = 10.0;
        deadlock_rule(&scene, &mut st);
        assert!(st.agents.iter().all(|a| !a.leader));
        // 4 m apart, inside R: one of them leads, as under "on".
        let mut st = stalled_state(&scene);
        st.agents[1].p = [14.0, 10.0, 10.0];
        st.agents[1].stall_ref = (st.agents[1].p, 0.0);
        st.t = 10.0;
        deadlock_rule(&scene, &mut st);
        let leaders = st.agents.iter().filter(|a| a.leader).count();
        assert_eq!(leaders, 1);
        // "on" draws a leader for the pair 10 m apart.
        let scene = parse_scene(TWO, std::path::Path::new("two.toml")).unwrap();
        let mut st = stalled_state(&scene);
        st.t = 10.0;
        deadlock_rule(&scene, &mut st);
        assert_eq!(st.agents.iter().filter(|a| a.leader).count(), 1);
    }

    /// Agent 1 in local mode with an earlier waypoint far away (subdomain
    /// 31, centroid (37.5, 17.5, 17.5)) enters global mode in an empty field:
    /// eq. 31 picks the nearest subdomain, "keep" the old one.
    fn enter_with(rule: &str) -> (Option<usize>, [f64; 3]) {
        let text = TWO.replace(
            "subdomain = 5.0",
            &format!("subdomain = 5.0\nwaypoint = \"{rule}\""),
        );
        let scene = parse_scene(&text, std::path::Path::new("two.toml")).unwrap();
        let ctx = StepContext::new(&scene);
        let mut field = crate::field::open_backend(
            crate::field::BackendKind::Cpu,
            ctx.grid.clone(),
            scene.target,
            scene.subdomain_side(),
            None,
        )
        .unwrap();
        let mut st = SimState::new(&scene, 1.0);
        let far = ctx
            .centroids
            .iter()
            .position(|c| *c == [37.5, 17.5, 17.5])
            .unwrap();
        st.agents[0].waypoint = Some(far);
        st.agents[0].p_star = ctx.centroids[far];
        crate::sim::controller::automaton::enter_global(
            &ctx,
            &mut st,
            0,
            &[],
            field.as_mut(),
            None,
            true,
        )
        .unwrap();
        let kept = (st.agents[0].waypoint, st.agents[0].p_star);
        // A reselection (may_keep = false) always recomputes.
        let mut again = SimState::new(&scene, 1.0);
        again.agents[0].waypoint = Some(far);
        crate::sim::controller::automaton::enter_global(
            &ctx,
            &mut again,
            0,
            &[],
            field.as_mut(),
            None,
            false,
        )
        .unwrap();
        assert_ne!(again.agents[0].waypoint, Some(far));
        kept
    }

    #[test]
    fn the_keep_rule_keeps_a_waypoint_that_is_not_full() {
        let (j, p) = enter_with("recompute");
        // The agent at (10, 10, 10): the subdomain whose centroid is (7.5, 7.5, 7.5).
        assert_eq!(p, [7.5, 7.5, 7.5]);
        assert!(j.is_some());
        let (j, p) = enter_with("keep");
        assert_eq!(p, [37.5, 17.5, 17.5]);
        assert!(j.is_some());
    }

    #[test]
    fn augmentation_balls_only_for_neighbours_in_range() {
        let scene = parse_scene(TWO, std::path::Path::new("two.toml")).unwrap();
        let mut st = SimState::new(&scene, 1.0);
        assert!(augmentation_balls(&scene, &st.agents, 0).is_empty()); // 10 m > R = 6
        st.agents[1].p = [15.0, 10.0, 10.0];
        let b = augmentation_balls(&scene, &st.agents, 0);
        assert_eq!(b.len(), 1);
        assert_eq!(b[0].centre, [15.0, 10.0, 10.0]);
        assert!((b[0].radius - (6.0 + 1.0 + 1.0)).abs() < 1e-12);
    }
}
