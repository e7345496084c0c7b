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

mod resume;

use super::footprint::{
    ball_slabs, for_each_ball_row, for_each_in_ball, for_each_in_ball_rows, front_of,
};
use super::row_kernel::{best_points_kernel, best_row_kernel, RowFn, RowScratch, RowSpec};
use super::{
    AgentView, BackendInfo, Ball, CoverageField, Grid, StepTerms, SubdomainSum, Subdomains,
};
use crate::error::Error;
use crate::model::coverage::{h, h_prime, h_second, LocalIntegrals};
use crate::model::sensing::{sensing_in, Sensor, SensorFrame};

/// One sensed voxel of a footprint: its index, its subdomain and `S` there.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sensed {
    /// Linear voxel index.
    pub idx: u32,
    /// Subdomain of the voxel.
    pub sub: u32,
    /// `S(q, p̃)`.
    pub s: f32,
}

/// Sensed values of one slab of one agent's footprint, for the deposit.
#[derive(Clone, Debug, Default)]
struct Footprint {
    sensor: Option<Sensor>,
    voxels: Vec<Sensed>,
    scratch: RowScratch,
}

/// Subdomain lookup by voxel coordinate: `sub = (z[k]·my + y[j])·mx + x[i]`.
#[derive(Clone, Debug)]
pub struct SubLookup {
    x: Vec<u32>,
    y: Vec<u32>,
    z: Vec<u32>,
    mx: u32,
    my: u32,
}

impl SubLookup {
    /// Tables for `subs` on `grid`.
    pub fn new(grid: &Grid, subs: &Subdomains) -> SubLookup {
        let t = |n: usize| (0..n).map(|i| (i / subs.side) as u32).collect();
        SubLookup {
            x: t(grid.n[0]),
            y: t(grid.n[1]),
            z: t(grid.n[2]),
            mx: subs.m[0] as u32,
            my: subs.m[1] as u32,
        }
    }

    /// Subdomain of voxel `(i, j, k)`.
    #[inline]
    pub fn of(&self, i: usize, j: usize, k: usize) -> u32 {
        (self.z[k] * self.my + self.y[j]) * self.mx + self.x[i]
    }
}

/// Tasks to cut a small team's footprints into (see `local_terms`).
const SLAB_TASKS: usize = 8;

/// Footprint voxels per step (balls, summed over agents) above which
/// `local_terms` runs on several threads.
const PARALLEL_VOXELS: f64 = 60_000.0;

/// The CPU field backend.
pub struct CpuField {
    /// The row kernel for this CPU (vectorized where possible).
    row_fn: RowFn,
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
    lookup: SubLookup,
    /// Per (agent, slab) task of the last `local_terms`.
    cache: Vec<Footprint>,
    /// Slabs per agent in the last `local_terms`.
    slabs: usize,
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
        let lookup = SubLookup::new(&grid, &subs);
        let mut f = CpuField {
            row_fn: best_row_kernel().0,
            grid,
            target,
            q,
            subs,
            sub_error: vec![0.0; m],
            sub_covered: vec![0.0; m],
            sub_under: vec![0; m],
            lookup,
            cache: Vec::new(),
            slabs: 1,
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

/// Kernel `local_terms` for one slab `ks` of one agent's footprint: the
/// reductions of eq. 12, 15–21 with `w = C* − Q́_i`, and the sensed values
/// for the deposit. The agent's terms are the sum over its slabs, each
/// summed voxel by voxel in row order (deterministic).
#[allow(clippy::too_many_arguments)]
pub fn local_terms_one(
    grid: &Grid,
    q: &[f32],
    target: f64,
    view: &AgentView,
    lookup: &SubLookup,
    ks: (usize, usize),
    row_fn: RowFn,
    scratch: &mut RowScratch,
    out: &mut Vec<Sensed>,
) -> LocalIntegrals {
    out.clear();
    let s = &view.sensor;
    let fr = SensorFrame::new(s);
    let mut acc = LocalIntegrals::default();
    for_each_ball_row(
        grid,
        s.p,
        s.range,
        front_of(fr.axis, s.half_angle),
        ks,
        |row| {
            let n = row.i1 + 1 - row.i0;
            // S and its derivatives for the whole row at once (vectorized).
            let spec = RowSpec {
                x_min: grid.min[0],
                h: grid.h,
                i0: row.i0,
                n,
                dy: row.y - s.p[1],
                dz: row.z - s.p[2],
            };
            row_fn(&fr, &spec, scratch);
            let qrow = &q[row.base + row.i0..row.base + row.i1 + 1];
            for (i, &qv) in qrow.iter().enumerate() {
                let sv = scratch.s[i];
                if sv <= 0.0 {
                    continue;
                }
                let ii = row.i0 + i;
                let in_ball = !view.balls.is_empty() && {
                    let x = [grid.min[0] + (ii as f64 + 0.5) * grid.h, row.y, row.z];
                    in_any(&view.balls, x)
                };
                let w = if in_ball { -1.0 } else { target - qv as f64 };
                if w > 0.0 {
                    let h1 = h_prime(w);
                    acc.grad_p[0] += h1 * scratch.dp[0][i];
                    acc.grad_p[1] += h1 * scratch.dp[1][i];
                    acc.grad_p[2] += h1 * scratch.dp[2][i];
                    acc.d_theta += h1 * scratch.dtheta[i];
                    acc.d_psi += h1 * scratch.dpsi[i];
                    acc.a0 += h_second(w) * sv * sv;
                    acc.h1_s += h1 * sv;
                }
                out.push(Sensed {
                    idx: (row.base + ii) as u32,
                    sub: lookup.of(ii, row.j, row.k),
                    s: sv as f32,
                });
            }
        },
    );
    acc.scaled(grid.cell_volume())
}

/// Kernel `orientation_scores`: eq. 32's objective for each candidate `(Θ, Ψ)`
/// of a sensor at `sensor.p`, over the voxels of its ball with `h' > 0`
/// (late in a run, the few still uncovered), vectorized over those voxels.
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
    let (mut rx, mut ry, mut rz, mut w1) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for_each_in_ball(grid, sensor.p, sensor.range, |idx, x| {
        if in_any(balls, x) {
            return;
        }
        let w = target - q[idx] as f64;
        if w > 0.0 {
            rx.push(x[0] - sensor.p[0]);
            ry.push(x[1] - sensor.p[1]);
            rz.push(x[2] - sensor.p[2]);
            w1.push(h_prime(w));
        }
    });
    let kernel = best_points_kernel();
    let score = |buf: &mut Vec<f64>, &(theta, psi): &(f64, f64)| -> f64 {
        let cand = SensorFrame::new(&Sensor {
            theta,
            psi,
            ..*sensor
        });
        buf.resize(w1.len(), 0.0);
        kernel(&cand, &rx, &ry, &rz, buf);
        // Summed in voxel order: deterministic.
        let sum: f64 = w1.iter().zip(buf.iter()).map(|(a, b)| a * b).sum();
        sum * grid.cell_volume()
    };
    if parallel && w1.len() * candidates.len() > 20_000 {
        candidates.par_iter().map_init(Vec::new, score).collect()
    } else {
        let mut buf = Vec::new();
        candidates.iter().map(|c| score(&mut buf, c)).collect()
    }
}

/// Kernel `error_full`: `E = ∫ h(C* − Q) dp̃` over the whole field (eq. 8).
pub fn error_full(grid: &Grid, q: &[f32], target: f64) -> f64 {
    let s: f64 = q
        .par_chunks(1 << 16)
        .map(|c| c.iter().map(|&v| h(target - v as f64)).sum::<f64>())
        .collect::<Vec<f64>>()
        .iter()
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
        // Few agents: cut each footprint into z-slabs so several cores stay
        // busy. The cut depends on the team size only, never on the thread
        // count, so the sums (and the run) are the same on any machine.
        let slabs = if views.is_empty() {
            1
        } else {
            SLAB_TASKS.div_ceil(views.len()).clamp(1, SLAB_TASKS)
        };
        self.slabs = slabs;
        self.cache
            .resize_with(views.len() * slabs, Footprint::default);
        let tasks: Vec<(usize, (usize, usize))> = views
            .iter()
            .enumerate()
            .flat_map(|(a, v)| {
                let mut s = ball_slabs(&self.grid, v.sensor.p, v.sensor.range, slabs);
                s.resize(slabs, (0, 0));
                s.into_iter().map(move |ks| (a, ks))
            })
            .collect();
        let (grid, q, target, lookup, row_fn) = (
            &self.grid,
            &self.q[..],
            self.target,
            &self.lookup,
            self.row_fn,
        );
        let run = |(fp, &(a, ks)): (&mut Footprint, &(usize, (usize, usize)))| {
            fp.sensor = Some(views[a].sensor);
            local_terms_one(
                grid,
                q,
                target,
                &views[a],
                lookup,
                ks,
                row_fn,
                &mut fp.scratch,
                &mut fp.voxels,
            )
        };
        // Threads only pay when there is enough work: waking rayon's workers
        // costs more than a small team's footprints (measured: 3 paper agents
        // run faster on one thread). The tasks and their summation order are
        // the same either way, so this choice never changes a result.
        let voxels: f64 = views
            .iter()
            .map(|v| (v.sensor.range / grid.h).powi(3) * std::f64::consts::PI * 4.0 / 3.0)
            .sum();
        let parts: Vec<LocalIntegrals> =
            if self.parallel && tasks.len() > 1 && voxels > PARALLEL_VOXELS {
                self.cache
                    .par_iter_mut()
                    .zip(tasks.par_iter())
                    .map(run)
                    .collect()
            } else {
                self.cache.iter_mut().zip(tasks.iter()).map(run).collect()
            };
        // Sum the slabs of each agent in order: deterministic.
        let agents = parts
            .chunks(slabs)
            .map(|c| {
                let mut acc = LocalIntegrals::default();
                for p in c {
                    acc.add(p);
                }
                acc
            })
            .collect();
        let error = self.sub_error.iter().sum::<f64>() * self.grid.cell_volume();
        Ok(StepTerms { agents, error })
    }

    fn deposit(&mut self, sensors: &[Sensor], dt: f64) -> Result<(), Error> {
        let slabs = self.slabs;
        let fresh = self.cache.len() == sensors.len() * slabs
            && sensors.iter().enumerate().all(|(a, s)| {
                self.cache[a * slabs..(a + 1) * slabs]
                    .iter()
                    .all(|fp| fp.sensor == Some(*s))
            });
        if !fresh {
            // Not the poses of the last local_terms: sense again, one slab each.
            self.slabs = 1;
            self.cache.resize_with(sensors.len(), Footprint::default);
            for (a, s) in sensors.iter().enumerate() {
                let fp = &mut self.cache[a];
                fp.voxels.clear();
                fp.sensor = Some(*s);
                let fr = SensorFrame::new(s);
                let lookup = &self.lookup;
                for_each_in_ball_rows(
                    &self.grid,
                    s.p,
                    s.range,
                    front_of(fr.axis, s.half_angle),
                    (0, usize::MAX),
                    |idx, i, j, k, x| {
                        let v = sensing_in(&fr, x);
                        if v > 0.0 {
                            fp.voxels.push(Sensed {
                                idx: idx as u32,
                                sub: lookup.of(i, j, k),
                                s: v as f32,
                            });
                        }
                    },
                );
            }
        }
        let c = self.target;
        let dtf = dt as f32;
        for fp in &self.cache {
            for e in &fp.voxels {
                let idx = e.idx as usize;
                let old = self.q[idx];
                let new = old + dtf * e.s;
                self.q[idx] = new;
                let (o, n) = (old as f64, new as f64);
                if o < c {
                    let sub = e.sub as usize;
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
        }
        // The cached values stay valid only for unchanged poses: forget them.
        for fp in &mut self.cache {
            fp.sensor = None;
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

    fn export_sums(&self) -> Option<super::IncrementalSums> {
        Some(self.export_incremental())
    }

    fn import_sums(&mut self, sums: &super::IncrementalSums) -> Result<bool, Error> {
        self.import_incremental(sums)
            .map_err(resume::import_error)?;
        Ok(true)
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
