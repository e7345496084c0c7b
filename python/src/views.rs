//! What `Simulation.patches` and `Simulation.render_slice` compute from a
//! simulation's state, apart from the Python wrapping.

use covsim::output::summary::GridSummary;
use covsim::sim::simulation::Simulation;
use covsim::viz::slice::{SliceAgent, SliceStyle};

pub use covsim::env::spec::{patch_indices, patch_values_in};

/// The grid, agents and options of a slice render of `sim` now.
pub fn slice_inputs(
    sim: &Simulation,
    width: u32,
    height: u32,
    vmax: Option<f64>,
) -> (GridSummary, Vec<SliceAgent>, SliceStyle) {
    let sc = sim.scene();
    let g = sc.domain.grid();
    let grid = GridSummary {
        min: g.min,
        voxel: g.h,
        shape: [g.n[2], g.n[1], g.n[0]],
    };
    let agents = sim
        .agents()
        .iter()
        .zip(&sc.agents)
        .enumerate()
        .map(|(i, (a, p))| SliceAgent {
            number: i + 1,
            p: a.p,
            theta: a.att[1],
            psi: a.att[2],
            range: p.range,
            half_angle: p.half_angle,
            body_radius: p.body_radius,
            mode: Some(a.mode),
        })
        .collect();
    let opts = SliceStyle {
        width,
        height,
        vmax: vmax.unwrap_or(2.0 * sc.target),
        target: sc.target,
        time: Some(sim.time()),
    };
    (grid, agents, opts)
}

/// The RGB bytes of RGBA bytes (the alpha dropped).
pub fn rgb(rgba: &[u8]) -> Vec<u8> {
    rgba.chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect()
}
