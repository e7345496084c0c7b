//! The simulation: plain state ([`state`]), one step in two phases
//! ([`step`]), the [`simulation::Simulation`] object that steps a scene on a
//! field without any I/O, the run loop that adds outputs through observers
//! ([`run`]), and checkpoints to resume a run ([`checkpoint`]).

pub mod checkpoint;
pub mod controller;
pub mod obstacles;
pub mod simulation;
pub mod state;
pub mod step;
