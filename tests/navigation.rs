//! Global-mode navigation (eq. 33–36): two agents swapping places reach
//! their waypoints and never come closer than `r_i + r_j`.

use covsim::model::navigation::{navigation_velocity, Obstacle};
use glam::DVec3;

#[test]
fn two_agents_swap_places_without_contact() {
    let (r, range, rz, u_max, dt) = (3.5, 10.0, 8.5, 2.0, 0.02);
    let start = [DVec3::new(0.0, 0.0, 10.0), DVec3::new(30.0, 0.5, 10.0)];
    let goal = [start[1], start[0]];
    let mut p = start;
    let mut min_d = f64::INFINITY;
    let mut arrived = [None, None];
    for step in 0..20_000 {
        let mut v = [DVec3::ZERO; 2];
        for i in 0..2 {
            let j = 1 - i;
            let obs = [Obstacle { p: p[j], r, rz }];
            v[i] = navigation_velocity(p[i], goal[i], r, range, &obs, u_max, dt, false, None);
            let speed = v[i].length();
            assert!(speed <= u_max + 1e-9, "speed {speed} above U_max");
        }
        for i in 0..2 {
            p[i] += dt * v[i];
            if arrived[i].is_none() && p[i].distance(goal[i]) < 0.1 {
                arrived[i] = Some(step);
            }
        }
        min_d = min_d.min(p[0].distance(p[1]));
        if arrived.iter().all(|a| a.is_some()) {
            break;
        }
    }
    assert!(
        min_d > 2.0 * r,
        "agents came within {min_d} m < r_i + r_j = {}",
        2.0 * r
    );
    assert!(
        arrived.iter().all(|a| a.is_some()),
        "did not both arrive: {arrived:?}, at {p:?}"
    );
    // They had to go around each other: the pass is closer than the bump range.
    assert!(min_d < range, "never interacted (min distance {min_d})");
}

#[test]
fn lone_agent_goes_straight_and_stops_on_the_waypoint() {
    let goal = DVec3::new(5.0, -3.0, 2.0);
    let mut p = DVec3::ZERO;
    for _ in 0..100 {
        let v = navigation_velocity(p, goal, 3.5, 10.0, &[], 2.0, 0.1, false, None);
        // Straight at the waypoint.
        let to = goal - p;
        if to.length() > 1e-9 {
            assert!(v.normalize().dot(to.normalize()) > 1.0 - 1e-12);
        }
        p += 0.1 * v;
    }
    assert!(
        p.distance(goal) < 1e-9,
        "ended {} m from the waypoint",
        p.distance(goal)
    );
}
