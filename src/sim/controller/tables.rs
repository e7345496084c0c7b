//! A controller's tables and state, apart from the laws that use them, so
//! that the simulation's state (`sim::state`, which carries a
//! [`ControlState`] in checkpoints) and the step's context
//! (`sim::context`, which holds the [`Tables`]) need nothing else of
//! `sim::controller`.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::model::lawnmower::{design, split_lanes, Route, SwathSensor};
use crate::scene::controller::LawnmowerParams;
use crate::scene::{Controller, Scene};

/// What a controller derives from the scene once (kept in the step's context).
#[derive(Clone, Debug)]
pub enum Tables {
    /// Nothing (the automaton, random waypoints, Lloyd).
    None,
    /// Each agent's lanes.
    Lawnmower(Vec<crate::model::lawnmower::Route>),
}

impl Tables {
    /// The tables of `scene`'s controller.
    pub fn new(scene: &Scene) -> Tables {
        match &scene.controller {
            Controller::Lawnmower(p) => Tables::Lawnmower(routes(scene, p)),
            _ => Tables::None,
        }
    }
}

/// A controller's own state beyond the agents' (carried by checkpoints).
#[derive(Clone, Debug, PartialEq)]
pub enum ControlState {
    /// None (the automaton, Lloyd).
    None,
    /// Each agent's segment of its route (`model::lawnmower::Route::segment`).
    Lawnmower(Vec<u64>),
    /// The generator of the waypoints.
    Random(Box<ChaCha8Rng>),
}

impl ControlState {
    /// The start state of `scene`'s controller.
    pub fn new(scene: &Scene) -> ControlState {
        match &scene.controller {
            Controller::Lawnmower(_) => ControlState::Lawnmower(vec![0; scene.agents.len()]),
            Controller::Random(p) => {
                ControlState::Random(Box::new(ChaCha8Rng::seed_from_u64(p.seed)))
            }
            _ => ControlState::None,
        }
    }
}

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
