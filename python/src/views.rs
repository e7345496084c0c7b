//! What `Simulation.patches` and `Simulation.render_slice` compute from a
//! simulation's state, apart from the Python wrapping.

use covsim::model::kinematics::r1;
use covsim::output::summary::GridSummary;
use covsim::sim::simulation::Simulation;
use covsim::viz::slice::{RenderOptions, SliceAgent};
use glam::DVec3;

/// The flat voxel index of every patch sample, agent by agent, body axes
/// x, y, z nested in that order (`None` outside the domain): `k³` cell
/// centres `(2a + 1 − k)/k · half` of a cube of half-side `half` (default
/// each agent's range), rotated by `R1(Ω)` and centred on the agent.
pub fn patch_indices(sim: &Simulation, k: usize, extent: Option<f64>) -> Vec<Option<usize>> {
    let sc = sim.scene();
    let g = sc.domain.grid();
    let mut idx = Vec::with_capacity(sim.agents().len() * k * k * k);
    for (a, params) in sim.agents().iter().zip(&sc.agents) {
        let half = extent.unwrap_or(params.range);
        let rot = r1(a.att);
        let c = |i: usize| ((2 * i + 1) as f64 / k as f64 - 1.0) * half;
        for ix in 0..k {
            for iy in 0..k {
                for iz in 0..k {
                    let o = rot * DVec3::new(c(ix), c(iy), c(iz));
                    let w = [a.p[0] + o[0], a.p[1] + o[1], a.p[2] + o[2]];
                    let mut v = [0usize; 3];
                    let mut inside = true;
                    for d in 0..3 {
                        let f = ((w[d] - g.min[d]) / g.h).floor();
                        if f >= 0.0 && f < g.n[d] as f64 {
                            v[d] = f as usize;
                        } else {
                            inside = false;
                        }
                    }
                    idx.push(inside.then(|| g.index(v[0], v[1], v[2])));
                }
            }
        }
    }
    idx
}

/// `min(Q, C*)/C*` at every sample: `vals` holds `Q` at the samples inside
/// the domain, in order; samples outside read 1.
pub fn patch_values(idx: &[Option<usize>], vals: Vec<f32>, target: f64) -> Vec<f32> {
    let mut it = vals.into_iter();
    idx.iter()
        .map(|i| match i {
            Some(_) => {
                let q = it.next().unwrap_or(0.0) as f64;
                (q.min(target) / target) as f32
            }
            None => 1.0,
        })
        .collect()
}

/// The grid, agents and options of a slice render of `sim` now.
pub fn slice_inputs(
    sim: &Simulation,
    width: u32,
    height: u32,
    vmax: Option<f64>,
) -> (GridSummary, Vec<SliceAgent>, RenderOptions) {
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
    let opts = RenderOptions {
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
