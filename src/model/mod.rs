//! Pure functions of the model: one home per paper equation.
//!
//! Each equation has one reference Rust function here; where the field
//! backends evaluate it per voxel, its CPU fast path and its WGSL twin are
//! tested against that reference (`tests/sensing_derivatives.rs`,
//! `tests/quadrature.rs`, `tests/gpu_parity.rs`, and the unit tests of
//! `field::batch_kernel`). docs/model.md derives each one.
//!
//! | eq. | what | reference | CPU fast path | WGSL |
//! |---|---|---|---|---|
//! | 1–2 | kinematics `ṗ = R1 (u,v,w)`, `Ω̇ = R2 (q,r,s)` | [`kinematics::r1`], [`kinematics::r2`], [`kinematics::integrate`] | — | — |
//! | 3–5 | sensing `S` | [`sensing::sensing_in`] | `field::batch_kernel` (`sense_grad`, `s_impl`, `scores_impl`), `field::byparts_kernel` (`sense`) | `sensing` (sensing.wgsl) |
//! | 3–5 | `∇_p S`, `∂S/∂Θ`, `∂S/∂Ψ` | [`sensing::sensing_grad_in`] | `field::batch_kernel` (`sense_grad`) | `sensing_grad` (sensing.wgsl) |
//! | 6 | deposit `Q += dt Σ S` | `field::cpu::CpuField::deposit` | `field::cpu` (`deposit_entries`) | `deposit` (deposit.wgsl) |
//! | 7–8 | penalty `h`, `E` | [`coverage::penalty`] | `field::cpu` (incremental per subdomain), `field::cpu::error_full` | `penalty`, `error_full` (common.wgsl, error_full.wgsl) |
//! | 12 | `ê` (with `h'`) | [`coverage::penalty_prime`], [`coverage::LocalIntegrals::e_hat`] | the local-terms kernels | `penalty_prime` (common.wgsl) |
//! | 15–21 | `a0..a5`: the sums | `field::reference::local_terms_reference` | `field::cpu::local_terms_one` (midpoint), `field::cpu::byparts` (by parts) | `local_terms` (local_terms.wgsl) |
//! | 15–21 | by parts: `∇h'`, per-voxel terms | [`quadrature::central_gradient`], [`quadrature::by_parts_terms`] | `field::byparts_kernel` | `central_gradient`, `by_parts_terms` (local_terms.wgsl) |
//! | 15–21 | `a0..a5` from the sums and the attitude | [`coverage::command_coefficients`] | — | — |
//! | 23, 27 | local law | [`control::local_command`] | — | — |
//! | 24–26 | map augmentation (balls) | `sim::step::augmentation_balls`, `field::Ball::contains` | the gathers' ball tests | `in_ball` (common.wgsl) |
//! | 29 | `Ĉ_j` | `field::CoverageField::subdomain_sums` (CPU: incremental) | `field::cpu` | `subdomain_sums` (subdomain_sums.wgsl) |
//! | 30–31 | `Γ_i`, waypoint choice | [`control::weighted_effort_rate`], [`planner::choose_waypoint`] | — | — |
//! | 32 | orientation search | [`planner::orientation_candidates`], [`planner::best_orientation`] | `field::batch_kernel` (`direction_scores`) | `orientation_scores` (orientation_scores.wgsl) |
//! | 33–36 | navigation: barrier, bump, `V` | [`navigation::bump`], [`navigation::nu_and_grad`], [`navigation::lyapunov`], [`navigation::navigation_velocity`] | — | — |
//! | 37 | attitude law | [`control::attitude_rates`] | — | — |
//! | §11 | visibility `V` (3-D DDA over the solid voxels) | [`visibility::visible`] | — | — |
//! | Fig. 2 | automaton | [`automaton::guard`], [`automaton::small`], [`automaton::at_target`] | — | — |

pub mod automaton;
pub mod clearance;
pub mod clutter;
pub mod control;
pub mod coverable;
pub mod coverage;
pub mod grid;
pub mod kinematics;
pub mod lawnmower;
pub mod lloyd;
pub mod mesh;
pub mod navigation;
pub mod pathplan;
pub mod planner;
pub mod quadrature;
pub mod sensing;
pub mod shapes;
pub mod visibility;
pub mod voxel_mask;
