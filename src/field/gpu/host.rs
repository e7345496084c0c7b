//! The host's half of a GPU field, shared by a [`GpuField`](super::GpuField)
//! and a member of a [`group`](super::group): the per-subdomain sums of `E`
//! and `Ĉ_j` (eq. 8, 29) kept on the host, the records each query uploads
//! (built here, whoever dispatches them), and the answers made from what the
//! kernels read back. A field alone and a group's member build the same
//! records and read the same partials, so they answer the same bits.
//!
//! Among obstacles the host also holds the field's [`Occluder`]: each pose
//! whose reach is free and active (`Occluder::open_around`, the CPU's own
//! test) gets [`SIGHT_OPEN`] and runs the open box's lines of the kernels;
//! the others get a table of `V` in `local_terms` and `orientation_scores`
//! (its words laid out here) or the DDA inline in `deposit`.

mod lookup;

use std::sync::Arc;

use super::dispatch::{dims_for, serial_fits, vis_wg_for, wg_for, WorkgroupSpread};
use super::layout::{
    AgentRec, BallRec, CandRec, ListParams, MomentRec, OrientParams, PoseRec, SiteRec, SubStat,
    VoronoiItem, VoronoiParams, SIGHT_OPEN,
};
use super::sum_tree::SumTree;
use crate::error::Error;
use crate::field::occlusion::Occluder;
use crate::field::voronoi::{plan, reduce, Plan};
use crate::field::{AgentView, Ball, StepTerms, SubdomainSum, Subdomains};
use crate::model::coverage::LocalIntegrals;
use crate::model::grid::Grid;
use crate::model::lloyd::{CellMoments, Site};
use crate::model::quadrature::Quadrature;
use crate::model::sensing::Sensor;

/// The records of a deposit `Q ← Q + dt Σ S` (eq. 6).
#[derive(Clone, Debug)]
pub(super) struct DepositAsk {
    /// One per agent, in agent order (each with its spread [`AgentRec::wg`]).
    pub recs: Vec<AgentRec>,
    /// Workgroups per agent.
    pub wg: u32,
    /// Time step, s.
    pub dt: f32,
    /// Subdomains the boxes touch, to be re-summed after it.
    pub touched: Vec<u32>,
}

/// The records of a local-terms query (eq. 12, 15–21).
#[derive(Clone, Debug)]
pub(super) struct LocalTermsAsk {
    /// One per agent, balls numbered from 0.
    pub recs: Vec<AgentRec>,
    /// Every agent's augmentation balls (one dummy when there are none).
    pub balls: Vec<BallRec>,
    /// Workgroups per agent.
    pub wg: u32,
    /// [`Quadrature::code`].
    pub quadrature: u32,
    /// Among obstacles: the words of the agents' tables of `V` (0 without a
    /// table), and the workgroups per agent of their fill.
    pub vis_words: u64,
    pub vis_wg: u32,
}

/// The records of an orientation search (eq. 32).
#[derive(Clone, Debug)]
pub(super) struct OrientAsk {
    pub params: OrientParams,
    pub cands: Vec<CandRec>,
    /// The balls (one dummy when there are none).
    pub balls: Vec<BallRec>,
    /// Dispatch `(wg, y, z)`.
    pub dims: (u32, u32, u32),
    /// Among obstacles: the words of the table of `V` (0 without one).
    pub vis_words: u64,
}

/// The records of a Lloyd query (docs/model.md §14.4).
#[derive(Clone, Debug)]
pub(super) struct VoronoiAsk {
    /// The plan the items come from (kept for the reduction).
    pub plan: Plan,
    pub params: VoronoiParams,
    /// One per item, subdomains numbered within the field.
    pub items: Vec<VoronoiItem>,
    /// The candidate lists (one dummy when there are none), which the
    /// kernel reads after the items ([`voronoi_list`]).
    pub cands: Vec<u32>,
    pub sites: Vec<SiteRec>,
    /// Dispatch `(x, y)`.
    pub dims: (u32, u32),
}

/// The host's half of a GPU field.
pub(super) struct FieldHost {
    pub grid: Grid,
    pub target: f64,
    pub subs: Subdomains,
    /// Per subdomain: `Σ_{Q<C*} Q` and `#{Q < C*}` (no `h³`), side by side
    /// (a re-sum writes both).
    sub_under: Vec<(f64, u32)>,
    /// Per subdomain `Σ penalty(C* − Q)` (no `h³`): the leaves of a
    /// pairwise tree.
    e_sum: SumTree,
    /// Working space of `e_sum`'s updates.
    scratch: Vec<usize>,
    mark: Vec<u32>,
    epoch: u32,
    /// Per agent, the shared part of the records of its last pose: a step's
    /// local terms and deposit see the same poses.
    poses: Vec<PoseRec>,
    pub quadrature: Quadrature,
    /// Workgroups per item (by adapter kind unless the options set it).
    pub spread: WorkgroupSpread,
    /// The adapter's largest dispatch along one dimension.
    pub max_dim: u32,
    /// The field's obstacles and region, with their clearance fields.
    pub occ: Option<Arc<Occluder>>,
}

/// The most `|d_a|` (fixed-point units) for which the kernels' `u32` DDA is
/// exact ([`AgentRec::ray_span`]).
const MAX_RAY_SPAN: u64 = u16::MAX as u64;

impl FieldHost {
    /// The host's half of a field on `grid` (a whole number of subdomains of
    /// `side` voxels), its sums zero until the first full re-sum.
    pub fn new(
        grid: Grid,
        target: f64,
        side: usize,
        spread: WorkgroupSpread,
        max_dim: u32,
    ) -> FieldHost {
        let subs = Subdomains::new(&grid, side);
        let m = subs.len();
        FieldHost {
            grid,
            target,
            subs,
            sub_under: vec![(0.0, 0); m],
            e_sum: SumTree::new(m),
            scratch: Vec::new(),
            mark: vec![0; m],
            epoch: 0,
            poses: Vec::new(),
            quadrature: Quadrature::default(),
            spread,
            max_dim,
            occ: None,
        }
    }

    /// Give the host the field's obstacles and region (or none): poses are
    /// rebuilt, and records get their sight.
    pub fn set_occluder(&mut self, occ: Option<Arc<Occluder>>) {
        self.occ = occ;
        self.poses.clear();
    }

    /// Among obstacles, whether the kernels' DDA is exact for `recs` (their
    /// rays short enough for `u32` products): an error naming the agent.
    fn check_rays(&self, recs: &[AgentRec]) -> Result<(), Error> {
        if self.occ.is_none() {
            return Ok(());
        }
        for (k, r) in recs.iter().enumerate() {
            if r.vis_at != SIGHT_OPEN && r.ray_span() > MAX_RAY_SPAN {
                return Err(Error::Argument {
                    arg: "--backend".into(),
                    msg: format!(
                        "agent {}: among obstacles the GPU's line of sight reaches at most 255 \
                         voxels along an axis, and a range of {} m on {} m voxels needs {:.0} \
                         (use --backend cpu)",
                        k + 1,
                        r.sensor.range,
                        self.grid.h,
                        r.ray_span() as f64 / 256.0
                    ),
                });
            }
        }
        Ok(())
    }

    /// Among obstacles, the most DDA steps a kernel may make for one voxel
    /// of any of `recs` (0 without obstacles).
    fn dda_steps(&self, recs: &[AgentRec]) -> u64 {
        if self.occ.is_none() {
            return 0;
        }
        recs.iter()
            .filter(|r| r.vis_at != SIGHT_OPEN)
            .map(AgentRec::dda_steps)
            .max()
            .unwrap_or(0)
    }

    /// Whether subdomain `j` has a voxel with `Q < C*` (by the host's sums).
    pub fn has_need(&self, j: usize) -> bool {
        self.sub_under[j].1 > 0
    }

    /// `E`, from the per-subdomain sums.
    pub fn error(&self) -> f64 {
        self.e_sum.total() * self.grid.cell_volume()
    }

    /// Whether `error_full` / `subdomain_sums` (with `n_balls` balls) sum
    /// each subdomain in one invocation.
    pub fn serial_sums(&self, n_balls: usize) -> bool {
        let voxels = (self.subs.side as u64).pow(3);
        self.spread.serial_subdomains && serial_fits(voxels, n_balls as u64)
    }

    /// Replace the sums of subdomains `list` by `stats`.
    pub fn apply_stats(&mut self, list: &[u32], stats: &[SubStat]) {
        for (&j, s) in list.iter().zip(stats) {
            self.sub_under[j as usize] = (s.under_q as f64, s.under);
        }
        let leaves = list
            .iter()
            .zip(stats)
            .map(|(&j, s)| (j as usize, s.e as f64));
        self.e_sum.set_many(leaves, &mut self.scratch);
    }

    /// Replace every subdomain's sums by `stats` (a full re-sum, in order).
    pub fn set_all(&mut self, stats: &[SubStat]) {
        for (j, s) in stats.iter().enumerate() {
            self.sub_under[j] = (s.under_q as f64, s.under);
        }
        let e: Vec<f64> = stats.iter().map(|s| s.e as f64).collect();
        self.e_sum.rebuild(&e);
    }

    /// The shared part of agent `k`'s records at pose `s`: the last one
    /// built for agent `k` if it was built from `s`, else a new one.
    fn pose(&mut self, k: usize, s: &Sensor) -> PoseRec {
        if let Some(p) = self.poses.get(k).filter(|p| p.is_of(s)) {
            return *p;
        }
        let mut p = PoseRec::new(&self.grid, s);
        if let Some(occ) = &self.occ {
            // The CPU's own test (cpu/occluded.rs): the footprint and the
            // by-parts stencil lie within R/h + 2 voxels of the camera.
            p.open = occ.open_around(&self.grid, s.p, s.range / self.grid.h + 2.0);
        }
        if k < self.poses.len() {
            self.poses[k] = p;
        } else {
            self.poses.push(p);
        }
        p
    }

    fn check_items(&self, n: usize, what: &str) -> Result<(), Error> {
        if n > self.max_dim as usize {
            return Err(Error::Gpu(format!(
                "{n} {what} exceed the dispatch limit {}",
                self.max_dim
            )));
        }
        Ok(())
    }

    /// The records of the deposit of `sensors` (`None` without sensors).
    pub fn deposit_ask(
        &mut self,
        sensors: &[Sensor],
        dt: f64,
    ) -> Result<Option<DepositAsk>, Error> {
        let n = sensors.len();
        if n == 0 {
            return Ok(None);
        }
        self.check_items(n, "agents")?;
        self.poses.truncate(n);
        let mut recs: Vec<AgentRec> = Vec::with_capacity(n);
        for (k, s) in sensors.iter().enumerate() {
            let pose = self.pose(k, s);
            recs.push(AgentRec::for_deposit(&self.grid, &pose));
        }
        self.check_rays(&recs)?;
        let nb = recs.iter().map(AgentRec::box_len).max().unwrap_or(0);
        // Each voxel tests every agent's box (ownership, then the deposit),
        // among obstacles with a DDA for each agent that senses it.
        let dda = self.dda_steps(&recs);
        let wg = wg_for(nb, self.spread.per_agent, n as u64 * (1 + dda));
        for r in &mut recs {
            r.wg = wg;
        }
        let boxes: Vec<_> = recs.iter().map(|r| (r.b0, r.bn)).collect();
        let touched = self.subdomains_of_boxes(&boxes);
        Ok(Some(DepositAsk {
            recs,
            wg,
            dt: dt as f32,
            touched,
        }))
    }

    /// The records of the local terms of `views` (`None` without agents).
    pub fn local_terms_ask(&mut self, views: &[AgentView]) -> Result<Option<LocalTermsAsk>, Error> {
        let n = views.len();
        self.check_items(n, "agents")?;
        if n == 0 {
            return Ok(None);
        }
        self.poses.truncate(n);
        let mut recs = Vec::with_capacity(n);
        let mut balls = Vec::new();
        for (k, v) in views.iter().enumerate() {
            let pose = self.pose(k, &v.sensor);
            // The footprint's box; under ByParts with the ghost layer
            // (layout::ghost_footprint_box).
            recs.push(AgentRec::for_local_terms(
                &self.grid,
                &pose,
                balls.len() as u32,
                v.balls.len() as u32,
                self.quadrature,
            ));
            balls.extend(v.balls.iter().map(|b| BallRec::new(&self.grid, b)));
        }
        if balls.is_empty() {
            balls.push(BallRec::default());
        }
        // Among obstacles, each agent's table of V after the last one's.
        let mut vis_words = 0u64;
        let mut vis_wg = 1;
        if self.occ.is_some() {
            self.check_rays(&recs)?;
            let dda = self.dda_steps(&recs);
            let mut most = 0;
            for r in recs.iter_mut().filter(|r| r.vis_at != SIGHT_OPEN) {
                r.vis_at = vis_words as u32;
                vis_words += r.table_words();
                most = most.max(r.table_words());
            }
            if vis_words >= super::layout::SIGHT_NO_TABLE as u64 {
                return Err(Error::Gpu(format!(
                    "the agents' tables of V need {vis_words} words, the kernels index fewer"
                )));
            }
            vis_wg = vis_wg_for(most, self.spread.per_agent, dda);
        }
        let nb = recs.iter().map(AgentRec::box_len).max().unwrap_or(0);
        // By parts reads h' at 7 voxels, each testing the agent's balls
        // (among obstacles, and at worst a DDA each).
        let most_balls = views.iter().map(|v| v.balls.len()).max().unwrap_or(0) as u64;
        let dda = self.dda_steps(&recs);
        let wg = wg_for(nb, self.spread.per_agent, 7 * (most_balls + dda));
        for r in &mut recs {
            r.wg = wg;
        }
        Ok(Some(LocalTermsAsk {
            recs,
            balls,
            wg,
            quadrature: self.quadrature.code(),
            vis_words,
            vis_wg,
        }))
    }

    /// The local terms from `part`, each of the `n` agents' first `wg`
    /// workgroup partials (8 f32 each), with `E` from the host's sums.
    pub fn local_terms_of(&self, part: &[f32], n: usize, wg: u32) -> StepTerms {
        let v = self.grid.cell_volume();
        let w = wg as usize * 8;
        let agents = (0..n)
            .map(|a| {
                let mut s = [0f64; 8];
                for p in part[a * w..(a + 1) * w].chunks_exact(8) {
                    for (acc, &x) in s.iter_mut().zip(p) {
                        *acc += x as f64;
                    }
                }
                LocalIntegrals::from_array(std::array::from_fn(|k| s[k])).scaled(v)
            })
            .collect();
        StepTerms {
            agents,
            error: self.error(),
        }
    }

    /// The subdomain sums of every subdomain, those of `list` from `stats`
    /// (eq. 29 with the balls that made them), the others from the host.
    pub fn subdomain_sums_of(&self, list: &[u32], stats: &[SubStat]) -> Vec<SubdomainSum> {
        let mut under = self.sub_under.clone();
        for (&j, s) in list.iter().zip(stats) {
            under[j as usize] = (s.under_q as f64, s.under);
        }
        let s = self.subs.side as f64;
        let (c, v, nv) = (self.target, self.grid.cell_volume(), s * s * s);
        under
            .iter()
            .map(|&(q, u)| SubdomainSum {
                covered: (q + (nv - u as f64) * c) * v,
                full: u == 0,
            })
            .collect()
    }

    /// The records of eq. 32's objective for `candidates` `(θ, ψ)` of
    /// `sensor` (`None` without candidates).
    pub fn orient_ask(
        &self,
        sensor: &Sensor,
        balls: &[Ball],
        candidates: &[(f64, f64)],
    ) -> Result<Option<OrientAsk>, Error> {
        let n = candidates.len();
        let (y, z) = dims_for(n, self.max_dim);
        if z > self.max_dim {
            return Err(Error::Gpu(format!(
                "{n} candidate orientations are too many"
            )));
        }
        if n == 0 {
            return Ok(None);
        }
        let agent = self.orient_rec(sensor);
        self.check_rays(std::slice::from_ref(&agent))?;
        let wg = self.orient_wg(sensor, balls.len());
        let (vis_words, vis_wg) = if self.occ.is_some() && agent.vis_at != SIGHT_OPEN {
            let words = agent.table_words();
            let wg = vis_wg_for(words, self.spread.per_agent, agent.dda_steps());
            (words, wg)
        } else {
            (0, 1)
        };
        let cands: Vec<CandRec> = candidates
            .iter()
            .map(|&(t, p)| CandRec::new(t, p))
            .collect();
        let mut brecs: Vec<BallRec> = balls.iter().map(|b| BallRec::new(&self.grid, b)).collect();
        let n_balls = brecs.len() as u32;
        if brecs.is_empty() {
            brecs.push(BallRec::default());
        }
        Ok(Some(OrientAsk {
            params: OrientParams {
                agent,
                n_cand: n as u32,
                wg_per_cand: wg,
                y_groups: y,
                n_balls,
                vis_wg,
                _pad: [0; 3],
            },
            cands,
            balls: brecs,
            dims: (wg, y, z),
            vis_words,
        }))
    }

    /// The record of an orientation search at `sensor.p`: its ball's box
    /// and, among obstacles, its sight (the table of `V` at word 0, or
    /// [`SIGHT_OPEN`]).
    pub fn orient_rec(&self, sensor: &Sensor) -> AgentRec {
        let mut agent = AgentRec::new(&self.grid, sensor, 0, 0);
        if let Some(occ) = &self.occ {
            let open = occ.open_around(&self.grid, sensor.p, sensor.range / self.grid.h + 2.0);
            agent.vis_at = if open { SIGHT_OPEN } else { 0 };
        }
        agent
    }

    /// Workgroups per candidate of an orientation search of `sensor`.
    pub fn orient_wg(&self, sensor: &Sensor, n_balls: usize) -> u32 {
        let agent = self.orient_rec(sensor);
        let dda = self.dda_steps(std::slice::from_ref(&agent));
        wg_for(
            agent.box_len(),
            self.spread.per_candidate,
            n_balls as u64 + dda,
        )
    }

    /// The scores of `n` candidates from their `wg` partials each.
    pub fn orientation_scores_of(&self, part: &[f32], n: usize, wg: u32) -> Vec<f64> {
        let v = self.grid.cell_volume();
        let w = wg as usize;
        (0..n)
            .map(|c| {
                part[c * w..(c + 1) * w]
                    .iter()
                    .map(|&x| x as f64)
                    .sum::<f64>()
                    * v
            })
            .collect()
    }

    /// The records of Lloyd's assignment for `sites` (`whole`: every
    /// subdomain with need, else those within reach of a site); the plan
    /// uses the host's sums, which may lag a recorded deposit by one step and
    /// so list a subdomain that has just been covered, never miss one.
    pub fn voronoi_ask(&self, sites: &[Site], whole: bool) -> Result<VoronoiAsk, Error> {
        let plan = plan(&self.grid, &self.subs, |j| self.has_need(j), sites, whole);
        // The candidates follow the items in the kernel's one list buffer.
        let past = 4 * plan.items.len() as u32;
        let items: Vec<VoronoiItem> = plan
            .items
            .iter()
            .map(|it| VoronoiItem {
                sub: it.sub,
                site: it.site,
                cand_start: past + it.cand_start,
                cand_count: it.cand_count,
            })
            .collect();
        let most = items.iter().map(|i| i.cand_count).max().unwrap_or(1) as u64;
        let voxels = (self.subs.side as u64).pow(3);
        // Each voxel runs the candidates' loop: within LOOP_BUDGET per invocation.
        let serial = self.spread.serial_subdomains && serial_fits(voxels, most);
        if !serial && voxels.div_ceil(super::WG) * (1 + most) > super::dispatch::LOOP_BUDGET {
            return Err(Error::Gpu(format!(
                "Lloyd's assignment: subdomains of {voxels} voxels with {most} candidates exceed a workgroup's loop budget"
            )));
        }
        let groups = if serial {
            items.len().div_ceil(super::WG as usize)
        } else {
            items.len()
        };
        let dims = dims_for(groups, self.max_dim);
        if dims.1 > self.max_dim {
            return Err(Error::Gpu(format!(
                "{} Lloyd items exceed the dispatch limit",
                items.len()
            )));
        }
        let mut cands = plan.cands.clone();
        if cands.is_empty() {
            cands.push(0);
        }
        let mut srecs: Vec<SiteRec> = sites.iter().map(|s| SiteRec::new(&self.grid, s)).collect();
        if srecs.is_empty() {
            srecs.push(SiteRec::default());
        }
        Ok(VoronoiAsk {
            params: VoronoiParams {
                n_items: items.len() as u32,
                x_groups: dims.0,
                serial: serial as u32,
                _pad0: 0,
            },
            plan,
            items,
            cands,
            sites: srecs,
            dims,
        })
    }

    /// Each site's moments from the items' records.
    pub fn voronoi_of(&self, plan: &Plan, recs: &[MomentRec], sites: &[Site]) -> Vec<CellMoments> {
        let sums: Vec<_> = recs.iter().map(MomentRec::sums).collect();
        reduce(&self.grid, &self.subs, plan, &sums, sites)
    }

    /// The list parameters and dispatch of a re-sum of `n` listed
    /// subdomains (`use_list`) with `n_balls` balls.
    pub fn list_params(
        &self,
        n: usize,
        use_list: bool,
        n_balls: usize,
    ) -> (ListParams, (u32, u32)) {
        ListParams::new(
            n,
            use_list,
            n_balls as u32,
            self.serial_sums(n_balls),
            self.max_dim,
        )
    }
}

/// The kernel's list buffer: `items`' four words each, then `cands` (the
/// items' `cand_start` already count past the items).
pub(super) fn voronoi_list(items: &[VoronoiItem], cands: &[u32]) -> Vec<u32> {
    let mut list: Vec<u32> = bytemuck::cast_slice(items).to_vec();
    list.extend_from_slice(cands);
    list
}
