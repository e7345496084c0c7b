//! The CPU reference backend: every kernel of the GPU backend has a twin here
//! with the same name and inputs (`local_terms`, `deposit`, `error_full`,
//! `subdomain_sums`, `orientation_scores`). Sums accumulate in `f64`.
//!
//! Fast paths: footprints are traversed row by row inside the sensing ball,
//! a dot product rejects voxels outside the cone before any `acos`, the
//! gradient is evaluated only where `h' > 0`, the sensed values of the last
//! `local_terms` call are reused by `deposit`, and the error and the
//! subdomain sums are kept incrementally per subdomain.

use rayon::prelude::*;

use super::footprint::for_each_in_ball;
use super::{
    AgentView, BackendInfo, Ball, CoverageField, Grid, StepTerms, SubdomainSum, Subdomains,
};
use crate::error::Error;
use crate::model::coverage::{h, h_prime, h_second, LocalIntegrals};
use crate::model::sensing::{camera_axis, sensing, sensing_grad, Sensor};

/// Sensed values of one footprint: `(voxel index, S)` pairs.
#[derive(Clone, Debug, Default)]
struct Footprint {
    sensor: Option<Sensor>,
    voxels: Vec<(u32, f32)>,
}

/// The CPU field backend.
pub struct CpuField {
    grid: Grid,
    target: f64,
    q: Vec<f32>,
    subs: Subdomains,
    /// Per subdomain: `Σ h(C* − Q)` over its voxels (without `h³`).
    sub_error: Vec<f64>,
    /// Per subdomain: `Σ min(C*, Q)` (without `h³`).
    sub_covered: Vec<f64>,
    /// Per subdomain: how many voxels have `Q < C*`.
    sub_under: Vec<u32>,
    cache: Vec<Footprint>,
    parallel: bool,
}

/// Whether `x` lies in any of `balls`.
#[inline]
fn in_any(balls: &[Ball], x: [f64; 3]) -> bool {
    balls.iter().any(|b| b.contains(x))
}

impl CpuField {
    /// A field on `grid` with target `C*`, subdomains of `side` voxels, and an
    /// optional initial `Q` (`(nz, ny, nx)`, C order; zero when `None`).
    pub fn new(grid: Grid, target: f64, side: usize, initial: Option<Vec<f32>>) -> CpuField {
        let n = grid.len();
        let q = initial.unwrap_or_else(|| vec![0.0; n]);
        assert_eq!(q.len(), n, "initial field has the wrong length");
        let subs = Subdomains::new(&grid, side);
        let m = subs.len();
        let mut f = CpuField {
            grid,
            target,
            q,
            subs,
            sub_error: vec![0.0; m],
            sub_covered: vec![0.0; m],
            sub_under: vec![0; m],
            cache: Vec::new(),
            parallel: true,
        };
        f.resync();
        f
    }

    /// Run single-threaded (for benchmarks and determinism checks).
    pub fn set_parallel(&mut self, on: bool) {
        self.parallel = on;
    }

    /// The field values (no copy).
    pub fn values(&self) -> &[f32] {
        &self.q
    }

    /// Recompute the per-subdomain sums from the whole field.
    fn resync(&mut self) {
        let g = &self.grid;
        let subs = &self.subs;
        let c = self.target;
        let m = subs.len();
        let (mut e, mut cov, mut und) = (vec![0.0; m], vec![0.0; m], vec![0u32; m]);
        for k in 0..g.n[2] {
            for j in 0..g.n[1] {
                for i in 0..g.n[0] {
                    let q = self.q[g.index(i, j, k)] as f64;
                    let s = subs.of_voxel(i, j, k);
                    e[s] += h(c - q);
                    cov[s] += c.min(q);
                    if q < c {
                        und[s] += 1;
                    }
                }
            }
        }
        self.sub_error = e;
        self.sub_covered = cov;
        self.sub_under = und;
    }

    /// Subdomain of a linear voxel index.
    #[inline]
    fn sub_of_index(&self, idx: usize) -> usize {
        let g = &self.grid;
        let i = idx % g.n[0];
        let j = (idx / g.n[0]) % g.n[1];
        let k = idx / (g.n[0] * g.n[1]);
        self.subs.of_voxel(i, j, k)
    }
}

/// Kernel `local_terms` for one agent: the reductions of eq. 12, 15–21 over
/// its footprint with `w = C* − Q́_i`, and the sensed values for the deposit.
pub fn local_terms_one(
    grid: &Grid,
    q: &[f32],
    target: f64,
    view: &AgentView,
    out: &mut Vec<(u32, f32)>,
) -> LocalIntegrals {
    out.clear();
    let s = &view.sensor;
    let axis = camera_axis(s.theta, s.psi);
    let cos_a = s.half_angle.cos();
    let mut acc = LocalIntegrals::default();
    for_each_in_ball(grid, s.p, s.range, |idx, x| {
        let r = [x[0] - s.p[0], x[1] - s.p[1], x[2] - s.p[2]];
        let d2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
        let dot = r[0] * axis[0] + r[1] * axis[1] + r[2] * axis[2];
        // Cone rejection without acos: φ < α ⇔ r·x̂ > cos α · d.
        if dot <= cos_a * d2.sqrt() {
            return;
        }
        let w = if in_any(&view.balls, x) {
            -1.0
        } else {
            target - q[idx] as f64
        };
        if w > 0.0 {
            let g = sensing_grad(s, x);
            if g.s > 0.0 {
                let h1 = h_prime(w);
                acc.grad_p[0] += h1 * g.dp[0];
                acc.grad_p[1] += h1 * g.dp[1];
                acc.grad_p[2] += h1 * g.dp[2];
                acc.d_theta += h1 * g.dtheta;
                acc.d_psi += h1 * g.dpsi;
                acc.a0 += h_second(w) * g.s * g.s;
                acc.h1_s += h1 * g.s;
                out.push((idx as u32, g.s as f32));
            }
        } else {
            let v = sensing(s, x);
            if v > 0.0 {
                out.push((idx as u32, v as f32));
            }
        }
    });
    acc.scaled(grid.cell_volume())
}

/// Kernel `orientation_scores`: eq. 32's objective for each candidate `(Θ, Ψ)`
/// of a sensor at `sensor.p`, over the voxels of its ball with `h' > 0`.
pub fn orientation_scores(
    grid: &Grid,
    q: &[f32],
    target: f64,
    sensor: &Sensor,
    balls: &[Ball],
    candidates: &[(f64, f64)],
    parallel: bool,
) -> Vec<f64> {
    // Gather the voxels that can score at all: inside the ball, h' > 0.
    let mut pts: Vec<([f64; 3], f64)> = Vec::new();
    for_each_in_ball(grid, sensor.p, sensor.range, |idx, x| {
        if in_any(balls, x) {
            return;
        }
        let w = target - q[idx] as f64;
        if w > 0.0 {
            pts.push((x, h_prime(w)));
        }
    });
    let score = |&(theta, psi): &(f64, f64)| -> f64 {
        let cand = Sensor {
            theta,
            psi,
            ..*sensor
        };
        let sum: f64 = pts.iter().map(|(x, h1)| h1 * sensing(&cand, *x)).sum();
        sum * grid.cell_volume()
    };
    if parallel && pts.len() * candidates.len() > 20_000 {
        candidates.par_iter().map(score).collect()
    } else {
        candidates.iter().map(score).collect()
    }
}

/// Kernel `error_full`: `E = ∫ h(C* − Q) dp̃` over the whole field (eq. 8).
pub fn error_full(grid: &Grid, q: &[f32], target: f64) -> f64 {
    let s: f64 = q
        .par_chunks(1 << 16)
        .map(|c| c.iter().map(|&v| h(target - v as f64)).sum::<f64>())
        .sum();
    s * grid.cell_volume()
}

impl CoverageField for CpuField {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            backend: "cpu".into(),
            adapter: cpu_name(),
        }
    }

    fn grid(&self) -> &Grid {
        &self.grid
    }

    fn local_terms(&mut self, views: &[AgentView]) -> Result<StepTerms, Error> {
        self.cache.resize_with(views.len(), Footprint::default);
        let (grid, q, target) = (&self.grid, &self.q[..], self.target);
        let run = |(fp, v): (&mut Footprint, &AgentView)| {
            fp.sensor = Some(v.sensor);
            local_terms_one(grid, q, target, v, &mut fp.voxels)
        };
        let agents: Vec<LocalIntegrals> = if self.parallel && views.len() > 1 {
            self.cache
                .par_iter_mut()
                .zip(views.par_iter())
                .map(run)
                .collect()
        } else {
            self.cache.iter_mut().zip(views.iter()).map(run).collect()
        };
        let error = self.sub_error.iter().sum::<f64>() * self.grid.cell_volume();
        Ok(StepTerms { agents, error })
    }

    fn deposit(&mut self, sensors: &[Sensor], dt: f64) -> Result<(), Error> {
        self.cache.resize_with(sensors.len(), Footprint::default);
        let c = self.target;
        for (a, s) in sensors.iter().enumerate() {
            let mut fp = std::mem::take(&mut self.cache[a]);
            if fp.sensor != Some(*s) {
                // Not the pose of the last local_terms: sense again.
                fp.voxels.clear();
                for_each_in_ball(&self.grid, s.p, s.range, |idx, x| {
                    let v = sensing(s, x);
                    if v > 0.0 {
                        fp.voxels.push((idx as u32, v as f32));
                    }
                });
                fp.sensor = Some(*s);
            }
            for &(idx, sv) in &fp.voxels {
                let idx = idx as usize;
                let old = self.q[idx];
                let new = old + (dt as f32) * sv;
                self.q[idx] = new;
                let (o, n) = (old as f64, new as f64);
                if o < c {
                    let sub = self.sub_of_index(idx);
                    self.sub_error[sub] += h(c - n) - h(c - o);
                    self.sub_covered[sub] += c.min(n) - o;
                    if n >= c {
                        self.sub_under[sub] -= 1;
                        if self.sub_under[sub] == 0 {
                            // Every voxel covered: the sums are exact.
                            self.sub_error[sub] = 0.0;
                        }
                    }
                }
            }
            // Deposited: the cached values stay valid only for an unchanged pose.
            self.cache[a] = fp;
        }
        Ok(())
    }

    fn recompute_error(&mut self) -> Result<f64, Error> {
        self.resync();
        Ok(error_full(&self.grid, &self.q, self.target))
    }

    fn subdomain_sums(&mut self, balls: &[Ball]) -> Result<Vec<SubdomainSum>, Error> {
        let c = self.target;
        let mut covered = self.sub_covered.clone();
        let mut under = self.sub_under.clone();
        for (b, ball) in balls.iter().enumerate() {
            for_each_in_ball(&self.grid, ball.centre, ball.radius, |idx, x| {
                if in_any(&balls[..b], x) {
                    return; // counted with an earlier ball
                }
                let q = self.q[idx] as f64;
                if q < c {
                    let s = self.sub_of_index(idx);
                    covered[s] += c - q;
                    under[s] -= 1;
                }
            });
        }
        let v = self.grid.cell_volume();
        Ok(covered
            .iter()
            .zip(&under)
            .map(|(&cv, &u)| SubdomainSum {
                covered: cv * v,
                full: u == 0,
            })
            .collect())
    }

    fn orientation_scores(
        &mut self,
        sensor: &Sensor,
        balls: &[Ball],
        candidates: &[(f64, f64)],
    ) -> Result<Vec<f64>, Error> {
        Ok(orientation_scores(
            &self.grid,
            &self.q,
            self.target,
            sensor,
            balls,
            candidates,
            self.parallel,
        ))
    }

    fn read_field(&mut self) -> Result<Vec<f32>, Error> {
        Ok(self.q.clone())
    }
}

/// The CPU's model name (from `/proc/cpuinfo` where there is one).
pub fn cpu_name() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    format!("{model} ({} threads)", rayon::current_num_threads())
}
