//! The host's half of a GPU field, shared by a [`GpuField`](super::GpuField)
//! and a member of a [`group`](super::group): the per-subdomain sums of `E`
//! and `Ĉ_j` (eq. 8, 29) kept on the host, the records each query uploads
//! (built here, whoever dispatches them), and the answers made from what the
//! kernels read back. A field alone and a group's member build the same
//! records and read the same partials, so they answer the same bits.

mod lookup;

use super::layout::{AgentRec, BallRec, CandRec, ListParams, OrientParams, PoseRec, SubStat};
use super::passes::{dims_for, serial_fits, wg_for, WorkgroupSpread};
use super::sum_tree::SumTree;
use crate::error::Error;
use crate::field::{AgentView, Ball, StepTerms, SubdomainSum, Subdomains};
use crate::model::coverage::LocalIntegrals;
use crate::model::grid::Grid;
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
}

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
        }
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
        let p = PoseRec::new(&self.grid, s);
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
        let nb = recs.iter().map(AgentRec::box_len).max().unwrap_or(0);
        // Each voxel tests every agent's box (ownership, then the deposit).
        let wg = wg_for(nb, self.spread.per_agent, n as u64);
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
        let nb = recs.iter().map(AgentRec::box_len).max().unwrap_or(0);
        // By parts reads h' at 7 voxels, each testing the agent's balls.
        let most_balls = views.iter().map(|v| v.balls.len()).max().unwrap_or(0) as u64;
        let wg = wg_for(nb, self.spread.per_agent, 7 * most_balls);
        for r in &mut recs {
            r.wg = wg;
        }
        Ok(Some(LocalTermsAsk {
            recs,
            balls,
            wg,
            quadrature: self.quadrature.code(),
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
        let agent = AgentRec::new(&self.grid, sensor, 0, 0);
        let wg = self.orient_wg(sensor, balls.len());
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
            },
            cands,
            balls: brecs,
            dims: (wg, y, z),
        }))
    }

    /// Workgroups per candidate of an orientation search of `sensor`.
    pub fn orient_wg(&self, sensor: &Sensor, n_balls: usize) -> u32 {
        let agent = AgentRec::new(&self.grid, sensor, 0, 0);
        wg_for(agent.box_len(), self.spread.per_candidate, n_balls as u64)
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
