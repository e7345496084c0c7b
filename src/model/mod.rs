//! Pure functions of the model: one home per paper equation.

pub mod coverage;
pub mod kinematics;
pub mod sensing;
