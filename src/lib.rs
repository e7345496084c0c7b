//! # covsim
//!
//! Energy-aware 3-D dynamic coverage by teams of power-constrained UAVs with
//! forward-facing cameras, after Bentz & Panagou (ICUAS 2017).
//!
//! Architecture, from input to output:
//! - [`scene`]: the TOML scene schema, its validation, and the resolved [`scene::Scene`].
//! - [`model`]: pure functions of the paper: kinematics, sensing, coverage
//!   penalty, control laws, navigation, waypoint and orientation choice, guards.
//! - [`sim`]: plain agent state and the stepping loop that runs the hybrid automaton.
//! - [`field`]: the [`field::CoverageField`] trait and its CPU and GPU backends.
//! - [`output`]: `summary.json`, `metrics.csv`, `trajectory.csv`, `field.npy`,
//!   the run loop and the run-directory lock.
//! - [`sweep`]: ensembles and parameter sweeps (`covsim sweep`, `covsim
//!   collect`): members, their execution and their statistics.
//! - [`env`]: reinforcement-learning environments over a simulation
//!   (controllers, observations, rewards, episode scenes).
//! - [`bench`]: the benchmark matrix of `covsim bench`.
//! - [`viz`]: plots, slice renders, VTK export and the reproduction report.

pub mod atomic;
pub mod bench;
pub mod digest;
pub mod env;
pub mod error;
pub mod field;
pub mod model;

pub mod output;
pub mod scene;
pub mod sim;
pub mod sweep;
#[cfg(feature = "viz")]
pub mod viz;
pub use error::Error;
