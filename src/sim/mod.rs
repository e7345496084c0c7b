//! The simulation: plain state ([`state`]), one step in two phases
//! ([`step`]) on what the step and the controllers share ([`context`]), the
//! controllers ([`controller`]), the agents among obstacles
//! ([`obstacles`]), the [`simulation::Simulation`] object that steps a scene
//! on a field without any I/O, and checkpoints to resume a run
//! ([`checkpoint`]). The run loop that adds outputs through observers is
//! `output::run`.

pub mod checkpoint;
pub mod context;
pub mod controller;
pub mod obstacles;
pub mod simulation;
pub mod state;
pub mod step;
