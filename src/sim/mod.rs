//! The simulation: plain state ([`state`]), one step in two phases
//! ([`step`]), the run loop that records outputs ([`run`]), and checkpoints
//! to resume a run ([`checkpoint`]).

pub mod checkpoint;
pub mod run;
pub mod state;
pub mod step;
