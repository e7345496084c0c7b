//! The queries of a [`GpuField`], each split into `encode_*` (into a
//! [`Recording`]) and `collect_*` (from its [`Readback`]): the local terms
//! (eq. 12, 15–21), the subdomain sums (eq. 29), the orientation scores
//! (eq. 32) and Lloyd's voxel assignment (docs/model.md §14.4).

use super::super::context::{ReadId, Readback, Recording};
use super::super::host::{voronoi_list, LocalTermsAsk, OrientAsk, VoronoiAsk};
use super::super::layout::SIGHT_OPEN;
use super::super::layout::{BallRec, ItemParams, MomentRec, SubStat};
use super::super::passes::VIS_TABLE;
use super::{GpuField, LOCAL_TERMS, ORIENTATION_SCORES, SUBDOMAIN_SUMS, VORONOI_MOMENTS};
use crate::error::Error;
use crate::field::voronoi::Plan;
use crate::field::{AgentView, Ball, StepTerms, SubdomainSum};
use crate::model::lloyd::{CellMoments, Site};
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

/// Lloyd's assignment asked of a field in a recording.
#[must_use = "collect it from the recording's read-back"]
pub struct VoronoiMomentsTicket {
    recording: u64,
    read: Option<ReadId>,
    plan: Plan,
    sites: Vec<Site>,
}

impl GpuField {
    /// Record the local terms of `views` (eq. 12, 15–21) into `rec`.
    pub fn encode_local_terms(
        &mut self,
        rec: &mut Recording,
        views: &[AgentView],
    ) -> Result<LocalTermsTicket, Error> {
        let ask = self.host.local_terms_ask(views)?;
        self.begin(rec, LOCAL_TERMS)?;
        self.encode_pending(rec, true);
        let mut ticket = LocalTermsTicket {
            recording: rec.id(),
            read: None,
            n: views.len(),
            wg: 1,
        };
        let Some(LocalTermsAsk {
            recs,
            balls,
            wg,
            quadrature,
            vis_words,
            vis_wg,
        }) = ask
        else {
            return Ok(ticket);
        };
        let n = recs.len();
        let ctx = &*self.ctx;
        let pbytes = n as u64 * wg as u64 * 32;
        self.lt.ensure(ctx, 2, pbytes)?;
        if vis_words > 0 {
            self.lt.ensure(ctx, VIS_TABLE, vis_words * 4)?;
        }
        self.lt.stage(
            ctx,
            &ItemParams {
                n_items: n as u32,
                wg_per_item: wg,
                dt: 0.0,
                quadrature,
                vis_wg,
                _pad: [0; 3],
            },
            &[bytemuck::cast_slice(&recs), bytemuck::cast_slice(&balls)],
        )?;
        if vis_words > 0 {
            // Each agent's table of V, then the terms that read it.
            self.store
                .dispatch_sight(&mut self.lt, &ctx.device, rec, (vis_wg, n as u32, 1));
        }
        self.store
            .dispatch(&mut self.lt, &ctx.device, rec, (wg, n as u32, 1));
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
        Ok(self.host.local_terms_of(&part, t.n, t.wg))
    }

    /// Record the subdomain sums with augmentation `balls` (eq. 29) into `rec`.
    pub fn encode_subdomain_sums(
        &mut self,
        rec: &mut Recording,
        balls: &[Ball],
    ) -> Result<SubdomainSumsTicket, Error> {
        self.begin(rec, SUBDOMAIN_SUMS)?;
        self.encode_pending(rec, true);
        let list = self.host.subdomains_of_balls(balls);
        let mut ticket = SubdomainSumsTicket {
            recording: rec.id(),
            read: None,
            list,
        };
        if ticket.list.is_empty() {
            return Ok(ticket);
        }
        let recs: Vec<BallRec> = balls
            .iter()
            .map(|b| BallRec::new(&self.host.grid, b))
            .collect();
        let (list_params, dims) = self.host.list_params(ticket.list.len(), true, recs.len());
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
        self.store
            .dispatch(&mut self.sums, &ctx.device, rec, (dims.0, dims.1, 1));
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
        Ok(self.host.subdomain_sums_of(&t.list, &stats))
    }

    /// Record eq. 32's objective for `candidates` `(θ, ψ)` of `sensor` into `rec`.
    pub fn encode_orientation_scores(
        &mut self,
        rec: &mut Recording,
        sensor: &Sensor,
        balls: &[Ball],
        candidates: &[(f64, f64)],
    ) -> Result<OrientationScoresTicket, Error> {
        let ask = self.host.orient_ask(sensor, balls, candidates)?;
        self.begin(rec, ORIENTATION_SCORES)?;
        self.encode_pending(rec, true);
        let mut ticket = OrientationScoresTicket {
            recording: rec.id(),
            read: None,
            n: candidates.len(),
            wg: self.host.orient_wg(sensor, balls.len()),
        };
        let Some(OrientAsk {
            params,
            cands,
            balls,
            dims,
            vis_words,
        }) = ask
        else {
            return Ok(ticket);
        };
        let ctx = &*self.ctx;
        let pbytes = ticket.n as u64 * ticket.wg as u64 * 4;
        self.orient.ensure(ctx, 2, pbytes)?;
        if vis_words > 0 {
            self.orient.ensure(ctx, VIS_TABLE, vis_words * 4)?;
        }
        self.orient.stage(
            ctx,
            &params,
            &[bytemuck::cast_slice(&cands), bytemuck::cast_slice(&balls)],
        )?;
        if vis_words > 0 {
            // The table of V from p, then every candidate's score.
            let d = &ctx.device;
            self.store
                .dispatch_sight(&mut self.orient, d, rec, (params.vis_wg, 1, 1));
        }
        self.store
            .dispatch(&mut self.orient, &ctx.device, rec, dims);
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
        Ok(self.host.orientation_scores_of(&part, t.n, t.wg))
    }

    /// `V` from `sensor.p` as the kernels see it: the table the
    /// orientation search fills (`orientation_scores_visibility`, the DDA
    /// of shaders/visibility.wgsl) over the box `(b0, bn)` of the sensing
    /// ball, a bit per voxel in `box_coords` order. Filled (and read by
    /// the kernels) only in the sight region and where the voxel is active
    /// and under `C*`; `false` elsewhere. `None` without obstacles, or
    /// where the host finds the reach free (no table: `V = 1`). For tests.
    pub fn visibility_table(&mut self, sensor: &Sensor) -> Result<Option<VisibilityTable>, Error> {
        if self.store.clutter.is_none() {
            return Ok(None);
        }
        let agent = self.host.orient_rec(sensor);
        if agent.vis_at == SIGHT_OPEN || agent.box_len() == 0 {
            return Ok(None);
        }
        let words = agent.table_words();
        let cand = [(sensor.theta, sensor.psi)];
        let bits = self.alone(
            |f, rec| {
                let t = f.encode_orientation_scores(rec, sensor, &[], &cand)?;
                let read = rec.read(f.orient.output(VIS_TABLE), words * 4);
                Ok((t, read))
            },
            |f, out, (t, read)| {
                let w: Vec<u32> = bytemuck::pod_collect_to_vec(out.get(read));
                f.collect_orientation_scores(out, t)?;
                Ok(w)
            },
        )?;
        let seen = (0..agent.box_len() as usize)
            .map(|i| (bits[i / 32] >> (i % 32)) & 1 == 1)
            .collect();
        Ok(Some(VisibilityTable {
            b0: agent.b0,
            bn: agent.bn,
            sight_r2: agent.sight_r2,
            anchor: agent.anchor,
            seen,
        }))
    }

    /// Record Lloyd's assignment of `sites` (docs/model.md §14.4) into `rec`.
    pub fn encode_voronoi_moments(
        &mut self,
        rec: &mut Recording,
        sites: &[Site],
        whole: bool,
    ) -> Result<VoronoiMomentsTicket, Error> {
        let VoronoiAsk {
            plan,
            params,
            items,
            cands,
            sites: srecs,
            dims,
        } = self.host.voronoi_ask(sites, whole)?;
        self.begin(rec, VORONOI_MOMENTS)?;
        self.encode_pending(rec, true);
        let mut ticket = VoronoiMomentsTicket {
            recording: rec.id(),
            read: None,
            plan,
            sites: sites.to_vec(),
        };
        if items.is_empty() {
            return Ok(ticket);
        }
        let ctx = &*self.ctx;
        let bytes = items.len() as u64 * std::mem::size_of::<MomentRec>() as u64;
        self.voronoi.ensure(ctx, 2, bytes)?;
        let list = voronoi_list(&items, &cands);
        self.voronoi.stage(
            ctx,
            &params,
            &[bytemuck::cast_slice(&list), bytemuck::cast_slice(&srecs)],
        )?;
        self.store
            .dispatch(&mut self.voronoi, &ctx.device, rec, (dims.0, dims.1, 1));
        ticket.read = Some(rec.read(self.voronoi.output(2), bytes));
        Ok(ticket)
    }

    /// The cells' moments of a submitted recording.
    pub fn collect_voronoi_moments(
        &mut self,
        out: &Readback,
        t: VoronoiMomentsTicket,
    ) -> Result<Vec<CellMoments>, Error> {
        self.begin_collect(out, t.recording)?;
        let recs: Vec<MomentRec> = t
            .read
            .map_or_else(Vec::new, |r| bytemuck::pod_collect_to_vec(out.get(r)));
        if recs.len() != t.plan.items.len() {
            return Err(Error::Gpu(format!(
                "voronoi_moments read back {} records for {} items",
                recs.len(),
                t.plan.items.len()
            )));
        }
        Ok(self.host.voronoi_of(&t.plan, &recs, &t.sites))
    }
}

/// A table of `V` read back from the GPU ([`GpuField::visibility_table`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VisibilityTable {
    /// The box's first voxel.
    pub b0: [u32; 3],
    /// The box's size, voxels.
    pub bn: [u32; 3],
    /// The squared radius of the sight region about `anchor`, voxels².
    pub sight_r2: u32,
    /// The camera's anchor voxel.
    pub anchor: [i32; 3],
    /// `V` per box voxel, x fastest.
    pub seen: Vec<bool>,
}
