//! The CPU reference backend: every kernel of the GPU backend has a twin here
//! with the same name and inputs (`local_terms`, `deposit`, `error_full`,
//! `subdomain_sums`, `orientation_scores`). Sums accumulate in `f64`.
//!
//! Fast paths: footprints are gathered row by row inside the sensing ball
//! (cut to the half-space in front of the camera when `α ≤ 90°`) into flat
//! arrays, and `S`, its derivatives and the weighted sums run over them in
//! one vectorized pass (`batch_kernel`); the sensed values of the last
//! `local_terms` call are reused by `deposit`; the error and the subdomain
//! sums are kept incrementally per subdomain; the orientation search runs
//! over the still-uncovered voxels only.
//!
//! Files: the gather of one agent's footprint under each quadrature
//! (`cpu/gather.rs` midpoint, `cpu/byparts.rs` by parts), the deposit
//! (`cpu/deposit.rs`), the by-parts split (`cpu/split.rs`), the bit-for-bit resumption of the incremental sums
//! (`cpu/resume.rs`); this file holds the field, the trait and the other
//! kernels.

use rayon::prelude::*;

mod byparts;
mod deposit;
#[cfg(target_arch = "x86_64")]
mod direct256;
mod direct512;
mod gather;
mod occluded;
mod resume;
mod split;
mod voronoi;

pub use voronoi::voronoi_moments;

pub use gather::local_terms_one;

use super::batch_kernel::{direction_scores, CoveredPoints, Directions, Isa, Points};
use super::byparts_kernel::Grads;
use super::footprint::{ball_slabs, for_each_in_ball, Row};
use super::{
    AgentView, BackendInfo, Ball, CoverageField, Grid, StepTerms, SubdomainSum, Subdomains,
};
use std::sync::Arc;

use crate::error::Error;
use crate::model::clutter::Clutter;
use crate::model::coverage::{penalty, penalty_prime, LocalIntegrals};
use crate::model::quadrature::Quadrature;
use crate::model::sensing::{Sensor, SensorFrame};

/// Working arrays of one `local_terms_one` call, reused from call to call
/// on each thread: they stay in the core's cache however many agents there
/// are (a team's footprints as points would not).
#[derive(Clone, Debug, Default)]
pub struct Scratch {
    /// The rows of the slab.
    rows: Vec<Row>,
    /// Uncovered voxels (`Q < C*`): offsets from the apex and weights.
    pts: Points,
    /// Covered voxels (`Q ≥ C*`): offsets from the apex.
    cov: CoveredPoints,
    /// The augmentation balls that reach the current row.
    near: Vec<Ball>,
    /// By parts: `∇h'` at the points of `pts`.
    grads: Grads,
    /// By parts: `h'` on the x-lines of the slab and around it.
    hp: byparts::HpLines,
    /// By parts: where each point's `h'` neighbours are read from.
    src: Vec<u32>,
    /// By parts: whether each point lies in a ball (augmented).
    aug: Vec<bool>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

/// What the deposit needs of one slab of one agent's footprint: the voxels,
/// split into uncovered and covered ones, and `S` there.
#[derive(Clone, Debug, Default)]
pub struct Footprint {
    /// The pose `s` was computed for; `None` once deposited.
    sensor: Option<Sensor>,
    /// Voxel index and subdomain of each point of `pts` (the first `n_u`).
    idx_u: Vec<u32>,
    sub_u: Vec<u32>,
    n_u: usize,
    /// Voxel index of each point of `cov` (the first `n_c`).
    idx_c: Vec<u32>,
    n_c: usize,
    /// `S` at the uncovered points, and at the covered ones.
    s_u: Vec<f32>,
    s_c: Vec<f32>,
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
        self.row(j, k) + self.x[i]
    }

    /// Subdomain of voxel `(0, j, k)`, less `x[0]`: add `x[i]` for voxel `i`.
    #[inline]
    fn row(&self, j: usize, k: usize) -> u32 {
        (self.z[k] * self.my + self.y[j]) * self.mx
    }
}

/// Tasks to cut a small team's footprints into (see `local_terms`).
const SLAB_TASKS: usize = 8;

/// Footprint voxels per step (balls, summed over agents) above which
/// `local_terms` runs on several threads.
const PARALLEL_VOXELS: f64 = 60_000.0;

/// The CPU field backend.
pub struct CpuField {
    /// The instruction set of the batch kernels.
    isa: Isa,
    grid: Grid,
    target: f64,
    q: Vec<f32>,
    subs: Subdomains,
    /// Per subdomain: `Σ penalty(C* − Q)` over its voxels (without `h³`).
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
    /// Whether the last `local_terms` ran on rayon (a big team); the
    /// deposit then runs by z-layers in parallel too (same bits).
    big_team: bool,
    /// The quadrature of the gradient terms.
    quadrature: Quadrature,
    /// Obstacles and a region of interest (`set_clutter`); `None`: the
    /// open box, on today's paths.
    occ: Option<Box<occluded::OccState>>,
}

/// How many rows ahead the footprint gather prefetches the field.
const PREFETCH_ROWS: usize = 4;

/// Hint that `x`'s cache line will be read soon (no effect on results).
#[inline(always)]
fn prefetch<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: a prefetch never faults and reads nothing; `x` is a valid reference anyway.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(x as *const T as *const i8) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}

/// Augmented voxels of `row` (inside one of `near`, the balls that reach
/// it): `Q́ = Q + C*` there, so their weight `w` becomes −1 and they never
/// weigh. `iu` holds the voxels' indices, `base` that of the row's first.
#[inline]
fn mark_augmented(grid: &Grid, row: &Row, base: u32, near: &[Ball], uw: &mut [f64], iu: &[u32]) {
    if near.is_empty() {
        return;
    }
    for (w, &idx) in uw.iter_mut().zip(iu) {
        let k = (idx - base) as usize;
        let xc = grid.min[0] + ((row.i0 + k) as f64 + 0.5) * grid.h;
        if near.iter().any(|b| b.contains([xc, row.y, row.z])) {
            *w = -1.0;
        }
    }
}

/// Whether `x` lies in any of `balls`.
#[inline]
fn in_any(balls: &[Ball], x: [f64; 3]) -> bool {
    balls.iter().any(|b| b.contains(x))
}

impl CpuField {
    /// A field on `grid` with target `C*`, subdomains of `side` voxels, and an
    /// optional initial `Q` (`(nz, ny, nx)`, C order; zero when `None`).
    /// Errors, as the GPU backend's: an empty grid, subdomains that do not
    /// divide it, an initial field of the wrong length; and a `COVSIM_ISA`
    /// this CPU cannot run ([`Isa::from_env`]).
    pub fn new(
        grid: Grid,
        target: f64,
        side: usize,
        initial: Option<Vec<f32>>,
    ) -> Result<CpuField, Error> {
        let n = grid.len();
        if grid.is_empty() || side == 0 || grid.n.iter().any(|&m| m % side != 0) {
            return Err(Error::Other(format!(
                "grid {}×{}×{} is not a whole number of subdomains of {side} voxels",
                grid.n[0], grid.n[1], grid.n[2]
            )));
        }
        let q = initial.unwrap_or_else(|| vec![0.0; n]);
        if q.len() != n {
            return Err(Error::Other(format!(
                "initial field has {} values, the grid has {n}",
                q.len()
            )));
        }
        let subs = Subdomains::new(&grid, side);
        let m = subs.len();
        let lookup = SubLookup::new(&grid, &subs);
        let isa = Isa::from_env()?;
        let mut f = CpuField {
            isa,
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
            big_team: false,
            quadrature: Quadrature::default(),
            occ: None,
        };
        f.resync();
        Ok(f)
    }

    /// Run single-threaded (for benchmarks and determinism checks).
    pub fn set_parallel(&mut self, on: bool) {
        self.parallel = on;
    }

    /// Run the batch kernels with `isa` (one of [`Isa::available`]; for
    /// tests comparing instruction sets).
    pub fn set_isa(&mut self, isa: Isa) {
        assert!(Isa::available().contains(&isa), "{isa:?} is not available");
        self.isa = isa;
    }

    /// The field values (no copy).
    pub fn values(&self) -> &[f32] {
        &self.q
    }

    /// Recompute the per-subdomain sums from the whole field.
    fn resync(&mut self) {
        if self.occ.is_some() {
            return self.resync_occluded();
        }
        let g = &self.grid;
        let subs = &self.subs;
        let c = self.target;
        let m = subs.len();
        let (mut e, mut cov, mut und) = (vec![0.0; m], vec![0.0; m], vec![0u32; m]);
        let nx = g.n[0];
        // Voxel by voxel in index order (each subdomain's sums in that
        // order), the subdomain from the lookup tables: no division per voxel.
        for (r, row) in self.q.chunks_exact(nx).enumerate() {
            let (j, k) = (r % g.n[1], r / g.n[1]);
            let sub_row = self.lookup.row(j, k) as usize;
            for (&v, &xs) in row.iter().zip(&self.lookup.x) {
                let q = v as f64;
                let s = sub_row + xs as usize;
                e[s] += penalty(c - q);
                cov[s] += c.min(q);
                if q < c {
                    und[s] += 1;
                }
            }
        }
        debug_assert_eq!(m, subs.len());
        self.sub_error = e;
        self.sub_covered = cov;
        self.sub_under = und;
    }

    /// Give the field obstacles and a region of interest (docs/model.md
    /// §12), before its first query: the start field's solid voxels are set
    /// to 0 and the sums recomputed over the active voxels. `None` (or the
    /// clutter it already has) changes nothing.
    pub fn set_clutter_now(&mut self, clutter: Option<Arc<Clutter>>) -> Result<(), Error> {
        let Some(c) = clutter else {
            if self.occ.take().is_some() {
                self.resync();
            }
            return Ok(());
        };
        if c.solid().n() != self.grid.n {
            return Err(Error::Other(format!(
                "obstacle masks of {:?} voxels for a grid of {:?}",
                c.solid().n(),
                self.grid.n
            )));
        }
        if let Some(st) = &self.occ {
            if Arc::ptr_eq(st.occ.clutter(), &c) || **st.occ.clutter() == *c {
                return Ok(());
            }
        }
        for idx in c.solid().ones() {
            self.q[idx] = 0.0;
        }
        self.occ = Some(Box::new(occluded::OccState::new(&self.grid, c)));
        self.cache.clear();
        self.resync();
        Ok(())
    }

    /// The (agent, slab) tasks of a `local_terms` call, with the cache
    /// sized for them. Few agents: each footprint is cut into z-slabs so
    /// that several cores stay busy. The cut depends on the team size only,
    /// never on the thread count, so the sums (and the run) are the same on
    /// any machine.
    fn slab_tasks(&mut self, views: &[AgentView]) -> Vec<(usize, (usize, usize))> {
        let slabs = if views.is_empty() {
            1
        } else {
            SLAB_TASKS.div_ceil(views.len()).clamp(1, SLAB_TASKS)
        };
        self.slabs = slabs;
        self.cache
            .resize_with(views.len() * slabs, Footprint::default);
        views
            .iter()
            .enumerate()
            .flat_map(|(a, v)| {
                let mut s = ball_slabs(&self.grid, v.sensor.p, v.sensor.range, slabs);
                s.resize(slabs, (0, 0));
                s.into_iter().map(move |ks| (a, ks))
            })
            .collect()
    }

    /// Whether the team's footprints are big enough to pay for threads:
    /// waking rayon's workers costs more than a small team's footprints
    /// (measured: 3 paper agents run faster on one thread). The tasks and
    /// their summation order are the same either way, so this choice never
    /// changes a result.
    fn big_team(&self, views: &[AgentView]) -> bool {
        let voxels: f64 = views
            .iter()
            .map(|v| (v.sensor.range / self.grid.h).powi(3) * std::f64::consts::PI * 4.0 / 3.0)
            .sum();
        voxels > PARALLEL_VOXELS
    }

    /// `local_terms_where` in the open box: the slabs' partial terms.
    fn local_terms_open(&mut self, views: &[AgentView], need: &[bool]) -> Vec<LocalIntegrals> {
        let tasks = self.slab_tasks(views);
        let (grid, q, target, isa) = (&self.grid, &self.q[..], self.target, self.isa);
        let (lookup, quadrature) = (&self.lookup, self.quadrature);
        let run = |(fp, &(a, ks)): (&mut Footprint, &(usize, (usize, usize)))| {
            SCRATCH.with(|sc| {
                let sc = &mut sc.borrow_mut();
                open_terms(
                    grid, q, target, &views[a], lookup, ks, isa, sc, fp, quadrature, need[a],
                )
            })
        };
        self.big_team = self.big_team(views);
        if self.parallel && tasks.len() > 1 && self.big_team {
            self.cache
                .par_iter_mut()
                .zip(tasks.par_iter())
                .map(run)
                .collect()
        } else {
            self.cache.iter_mut().zip(tasks.iter()).map(run).collect()
        }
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

/// One slab's terms in the open box, by the agent's quadrature; `ê` and
/// `a0` alone when `need` is false (they are the same voxel sums under both
/// quadratures: the midpoint gather is the cheaper one).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn open_terms(
    grid: &Grid,
    q: &[f32],
    target: f64,
    view: &AgentView,
    lookup: &SubLookup,
    ks: (usize, usize),
    isa: Isa,
    sc: &mut Scratch,
    fp: &mut Footprint,
    quadrature: Quadrature,
    need: bool,
) -> LocalIntegrals {
    match (quadrature, need) {
        (Quadrature::Midpoint, _) => {
            local_terms_one(grid, q, target, view, lookup, ks, isa, sc, fp)
        }
        (Quadrature::ByParts, true) => {
            byparts::local_terms_one_by_parts(grid, q, target, view, lookup, ks, isa, sc, fp)
        }
        (Quadrature::ByParts, false) => LocalIntegrals {
            grad_p: [0.0; 3],
            d_theta: 0.0,
            d_psi: 0.0,
            ..local_terms_one(grid, q, target, view, lookup, ks, isa, sc, fp)
        },
    }
}

/// Kernel `orientation_scores`: eq. 32's objective for each candidate `(Θ, Ψ)`
/// of a sensor at `sensor.p`, over the voxels of its ball with `h' > 0`
/// (late in a run, the few still uncovered), vectorized over those voxels.
#[allow(clippy::too_many_arguments)] // the GPU kernel's inputs, plus the CPU's choices
pub fn orientation_scores(
    grid: &Grid,
    q: &[f32],
    target: f64,
    sensor: &Sensor,
    balls: &[Ball],
    candidates: &[(f64, f64)],
    isa: Isa,
    parallel: bool,
) -> Vec<f64> {
    // Gather the voxels that can score at all: inside the ball, h' > 0.
    let range2 = sensor.range * sensor.range;
    let mut dirs = Directions::default();
    for_each_in_ball(grid, sensor.p, sensor.range, |idx, x| {
        let w = target - q[idx] as f64;
        if w > 0.0 && !in_any(balls, x) {
            let r = [x[0] - sensor.p[0], x[1] - sensor.p[1], x[2] - sensor.p[2]];
            dirs.push(r, range2, penalty_prime(w));
        }
    });
    dirs.pad();
    let score = |&(theta, psi): &(f64, f64)| -> f64 {
        let cand = SensorFrame::new(&Sensor {
            theta,
            psi,
            ..*sensor
        });
        direction_scores(isa, &cand, &dirs) * grid.cell_volume()
    };
    if parallel && dirs.ux.len() * candidates.len() > 20_000 {
        candidates.par_iter().map(score).collect()
    } else {
        candidates.iter().map(score).collect()
    }
}

/// Kernel `error_full`: `E = ∫ penalty(C* − Q) dp̃` over the whole field (eq. 8).
pub fn error_full(grid: &Grid, q: &[f32], target: f64) -> f64 {
    let s: f64 = q
        .par_chunks(1 << 16)
        .map(|c| c.iter().map(|&v| penalty(target - v as f64)).sum::<f64>())
        .collect::<Vec<f64>>()
        .iter()
        .sum();
    s * grid.cell_volume()
}

impl CoverageField for CpuField {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            backend: super::Backend::Cpu,
            adapter: cpu_name(self.isa),
        }
    }

    fn grid(&self) -> &Grid {
        &self.grid
    }

    fn quadrature(&self) -> Quadrature {
        self.quadrature
    }

    fn set_quadrature(&mut self, q: Quadrature) {
        self.quadrature = q;
    }

    fn local_terms(&mut self, views: &[AgentView]) -> Result<StepTerms, Error> {
        self.local_terms_where(views, &vec![true; views.len()])
    }

    fn local_terms_where(
        &mut self,
        views: &[AgentView],
        need: &[bool],
    ) -> Result<StepTerms, Error> {
        assert_eq!(need.len(), views.len(), "one flag per view");
        let parts = if self.occ.is_some() {
            self.local_terms_occluded(views, need)
        } else {
            self.local_terms_open(views, need)
        };
        // Sum the slabs of each agent in order: deterministic.
        let agents = parts
            .chunks(self.slabs)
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
        self.deposit_now(sensors, dt)
    }

    fn recompute_error(&mut self) -> Result<f64, Error> {
        self.resync();
        if self.occ.is_some() {
            return Ok(self.error_full_occluded());
        }
        Ok(error_full(&self.grid, &self.q, self.target))
    }

    fn set_clutter(&mut self, clutter: Option<Arc<Clutter>>) -> Result<(), Error> {
        self.set_clutter_now(clutter)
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
                if q < c && self.occ.as_ref().is_none_or(|o| o.occ.active(idx)) {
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
        if self.occ.is_some() {
            return Ok(self.orientation_scores_occluded(sensor, balls, candidates));
        }
        Ok(orientation_scores(
            &self.grid,
            &self.q,
            self.target,
            sensor,
            balls,
            candidates,
            self.isa,
            self.parallel,
        ))
    }

    fn voronoi_moments(
        &mut self,
        sites: &[crate::model::lloyd::Site],
        whole: bool,
    ) -> Result<Vec<crate::model::lloyd::CellMoments>, Error> {
        let under = &self.sub_under;
        let plan = super::voronoi::plan(&self.grid, &self.subs, |j| under[j] > 0, sites, whole);
        let sums = voronoi_moments(
            &self.grid,
            &self.subs,
            &self.q,
            self.target,
            sites,
            &plan,
            self.occ.as_ref().map(|o| o.occ.clutter().active()),
            self.parallel,
        );
        Ok(super::voronoi::reduce(
            &self.grid, &self.subs, &plan, &sums, sites,
        ))
    }

    fn read_field(&mut self) -> Result<Vec<f32>, Error> {
        Ok(self.q.clone())
    }

    fn sample(&mut self, idx: &[usize]) -> Result<Vec<f32>, Error> {
        super::sample_from(&self.q, idx)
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

/// The CPU's model name (from `/proc/cpuinfo` where there is one), with the
/// threads and the instruction set the kernels run with.
pub fn cpu_name(isa: Isa) -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    format!(
        "{model} ({} threads, {})",
        rayon::current_num_threads(),
        isa.name()
    )
}

#[cfg(test)]
mod tests;
