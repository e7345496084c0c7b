//! Pure functions of the model: one home per paper equation.

pub mod automaton;
pub mod control;
pub mod coverage;
pub mod kinematics;
pub mod navigation;
pub mod planner;
pub mod quadrature;
pub mod sensing;
