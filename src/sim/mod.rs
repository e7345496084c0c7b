//! The simulation: plain state ([`state`]), one step in two phases
//! ([`step`]), and the run loop that records outputs ([`run`]).

pub mod run;
pub mod state;
pub mod step;
