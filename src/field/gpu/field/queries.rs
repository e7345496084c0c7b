//! The three queries of a [`GpuField`], each split into `encode_*` (into a
//! [`Recording`]) and `collect_*` (from its [`Readback`]): the local terms
//! (eq. 12, 15–21), the subdomain sums (eq. 29) and the orientation scores
//! (eq. 32).

use super::super::context::{ReadId, Readback, Recording};
use super::super::layout::{
    AgentRec, BallRec, CandRec, ItemParams, ListParams, OrientParams, SubStat,
};
use super::super::passes::{dims_for, wg_for};
use super::{GpuField, LOCAL_TERMS, ORIENTATION_SCORES, SUBDOMAIN_SUMS};
use crate::error::Error;
use crate::field::{AgentView, Ball, StepTerms, SubdomainSum};
use crate::model::coverage::LocalIntegrals;
use crate::model::sensing::Sensor;

/// The local terms asked of a field in a recording.
#[must_use = "collect it from the recording's read-back"]
pub struct LocalTermsTicket {
    recording: u64,
    read: Option<ReadId>,
    n: usize,
    wg: u32,
}

/// The subdomain sums asked of a field in a recording.
#[must_use = "collect it from the recording's read-back"]
pub struct SubdomainSumsTicket {
    recording: u64,
    read: Option<ReadId>,
    list: Vec<u32>,
}

/// The orientation scores asked of a field in a recording.
#[must_use = "collect it from the recording's read-back"]
pub struct OrientationScoresTicket {
    recording: u64,
    read: Option<ReadId>,
    n: usize,
    wg: u32,
}

impl GpuField {
    /// Record the local terms of `views` (eq. 12, 15–21) into `rec`.
    pub fn encode_local_terms(
        &mut self,
        rec: &mut Recording,
        views: &[AgentView],
    ) -> Result<LocalTermsTicket, Error> {
        let n = views.len();
        let max_dim = self.max_dim();
        if n > max_dim as usize {
            return Err(Error::Gpu(format!(
                "{n} agents exceed the dispatch limit {max_dim}"
            )));
        }
        self.begin(rec, LOCAL_TERMS)?;
        self.encode_pending(rec, true);
        let mut ticket = LocalTermsTicket {
            recording: rec.id(),
            read: None,
            n,
            wg: 1,
        };
        if n == 0 {
            return Ok(ticket);
        }
        let mut recs = Vec::with_capacity(n);
        let mut balls = Vec::new();
        for v in views {
            // Under ByParts the box takes in the ghost layer (layout::ghost_box).
            recs.push(AgentRec::for_local_terms(
                &self.grid,
                &v.sensor,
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
        let ctx = &*self.ctx;
        let pbytes = n as u64 * wg as u64 * 32;
        self.lt.ensure(ctx, 2, pbytes)?;
        self.lt.stage(
            ctx,
            &ItemParams {
                n_items: n as u32,
                wg_per_item: wg,
                dt: 0.0,
                quadrature: self.quadrature.code(),
            },
            &[bytemuck::cast_slice(&recs), bytemuck::cast_slice(&balls)],
        )?;
        self.lt.dispatch(
            &ctx.device,
            &self.kernels,
            &self.field_bg,
            rec.compute_pass(),
            (wg, n as u32, 1),
        );
        ticket.read = Some(rec.read(self.lt.output(2), pbytes));
        ticket.wg = wg;
        Ok(ticket)
    }

    /// The local terms of a submitted recording.
    pub fn collect_local_terms(
        &mut self,
        out: &Readback,
        t: LocalTermsTicket,
    ) -> Result<StepTerms, Error> {
        self.begin_collect(out, t.recording)?;
        let part: Vec<f32> = t
            .read
            .map_or_else(Vec::new, |r| bytemuck::pod_collect_to_vec(out.get(r)));
        let v = self.grid.cell_volume();
        let w = t.wg as usize * 8;
        let agents = (0..t.n)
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
        Ok(StepTerms {
            agents,
            error: self.error(),
        })
    }

    /// Record the subdomain sums with augmentation `balls` (eq. 29) into `rec`.
    pub fn encode_subdomain_sums(
        &mut self,
        rec: &mut Recording,
        balls: &[Ball],
    ) -> Result<SubdomainSumsTicket, Error> {
        self.begin(rec, SUBDOMAIN_SUMS)?;
        self.encode_pending(rec, true);
        let list = self.subdomains_of_balls(balls);
        let mut ticket = SubdomainSumsTicket {
            recording: rec.id(),
            read: None,
            list,
        };
        if ticket.list.is_empty() {
            return Ok(ticket);
        }
        let recs: Vec<BallRec> = balls.iter().map(|b| BallRec::new(&self.grid, b)).collect();
        let (list_params, dims) = ListParams::new(
            ticket.list.len(),
            true,
            recs.len() as u32,
            self.serial_sums(recs.len()),
            self.max_dim(),
        );
        let ctx = &*self.ctx;
        let sbytes = ticket.list.len() as u64 * 16;
        self.sums.ensure(ctx, 2, sbytes)?;
        self.sums.stage(
            ctx,
            &list_params,
            &[
                bytemuck::cast_slice(&ticket.list),
                bytemuck::cast_slice(&recs),
            ],
        )?;
        self.sums.dispatch(
            &ctx.device,
            &self.kernels,
            &self.field_bg,
            rec.compute_pass(),
            (dims.0, dims.1, 1),
        );
        ticket.read = Some(rec.read(self.sums.output(2), sbytes));
        Ok(ticket)
    }

    /// The subdomain sums of a submitted recording.
    pub fn collect_subdomain_sums(
        &mut self,
        out: &Readback,
        t: SubdomainSumsTicket,
    ) -> Result<Vec<SubdomainSum>, Error> {
        self.begin_collect(out, t.recording)?;
        let stats: Vec<SubStat> = t
            .read
            .map_or_else(Vec::new, |r| bytemuck::pod_collect_to_vec(out.get(r)));
        let mut uq = self.sub_uq.clone();
        let mut un = self.sub_un.clone();
        for (&j, s) in t.list.iter().zip(&stats) {
            uq[j as usize] = s.under_q as f64;
            un[j as usize] = s.under;
        }
        let s = self.subs.side as f64;
        let (c, v, nv) = (self.target, self.grid.cell_volume(), s * s * s);
        Ok(uq
            .iter()
            .zip(&un)
            .map(|(&q, &u)| SubdomainSum {
                covered: (q + (nv - u as f64) * c) * v,
                full: u == 0,
            })
            .collect())
    }

    /// Record eq. 32's objective for `candidates` `(θ, ψ)` of `sensor` into `rec`.
    pub fn encode_orientation_scores(
        &mut self,
        rec: &mut Recording,
        sensor: &Sensor,
        balls: &[Ball],
        candidates: &[(f64, f64)],
    ) -> Result<OrientationScoresTicket, Error> {
        let n = candidates.len();
        let max_dim = self.max_dim();
        let (y, z) = dims_for(n, max_dim);
        if z > max_dim {
            return Err(Error::Gpu(format!(
                "{n} candidate orientations are too many"
            )));
        }
        self.begin(rec, ORIENTATION_SCORES)?;
        self.encode_pending(rec, true);
        let agent = AgentRec::new(&self.grid, sensor, 0, 0);
        let wg = wg_for(
            agent.box_len(),
            self.spread.per_candidate,
            balls.len() as u64,
        );
        let mut ticket = OrientationScoresTicket {
            recording: rec.id(),
            read: None,
            n,
            wg,
        };
        if n == 0 {
            return Ok(ticket);
        }
        let cands: Vec<CandRec> = candidates
            .iter()
            .map(|&(t, p)| CandRec::new(t, p))
            .collect();
        let mut brecs: Vec<BallRec> = balls.iter().map(|b| BallRec::new(&self.grid, b)).collect();
        let n_balls = brecs.len() as u32;
        if brecs.is_empty() {
            brecs.push(BallRec::default());
        }
        let ctx = &*self.ctx;
        let pbytes = n as u64 * wg as u64 * 4;
        self.orient.ensure(ctx, 2, pbytes)?;
        self.orient.stage(
            ctx,
            &OrientParams {
                agent,
                n_cand: n as u32,
                wg_per_cand: wg,
                y_groups: y,
                n_balls,
            },
            &[bytemuck::cast_slice(&cands), bytemuck::cast_slice(&brecs)],
        )?;
        self.orient.dispatch(
            &ctx.device,
            &self.kernels,
            &self.field_bg,
            rec.compute_pass(),
            (wg, y, z),
        );
        ticket.read = Some(rec.read(self.orient.output(2), pbytes));
        Ok(ticket)
    }

    /// The orientation scores of a submitted recording.
    pub fn collect_orientation_scores(
        &mut self,
        out: &Readback,
        t: OrientationScoresTicket,
    ) -> Result<Vec<f64>, Error> {
        self.begin_collect(out, t.recording)?;
        let part: Vec<f32> = t
            .read
            .map_or_else(Vec::new, |r| bytemuck::pod_collect_to_vec(out.get(r)));
        let v = self.grid.cell_volume();
        let w = t.wg as usize;
        Ok((0..t.n)
            .map(|c| {
                part[c * w..(c + 1) * w]
                    .iter()
                    .map(|&x| x as f64)
                    .sum::<f64>()
                    * v
            })
            .collect())
    }
}
