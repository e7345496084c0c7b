//! [`GpuGroup`]: the fields of many simulations of one grid in one
//! [`FieldStore`] (member `m`'s field after member `m − 1`'s), so that a
//! round's queries of every member take one dispatch per kernel: one
//! `deposit` over every member's agents, one `error_full` over every touched
//! subdomain, one `local_terms` over every member's agents, plus one
//! `subdomain_sums` or `orientation_scores` dispatch per member that asks
//! for one. The kernels find a record's field from its member
//! (`AgentRec::member`, the listed subdomain `J = m M + j`;
//! shaders/common.wgsl), and each agent keeps the workgroup spread its
//! member's [`FieldHost`] chose, so a member reads back exactly the partials
//! its field alone would, and answers the same bits.
//!
//! The records are built by each member's [`FieldHost`] (on the member's
//! thread); the group only concatenates them, numbers the members and
//! slices what comes back ([`super::batch`] drives it).
//!
//! Among obstacles the members of a group share one clutter (its masks are
//! the store's, and the batch keys its groups by it): the group runs the
//! occluded kernels, each `local_terms` and `orientation_scores` dispatch
//! after the fill of its agents' tables of `V`, laid out one member after
//! another.

use std::sync::Arc;

use super::context::{GpuContext, ReadId, Readback, Recording};
use super::host::{voronoi_list, DepositAsk, LocalTermsAsk, OrientAsk, VoronoiAsk};
use super::layout::{
    AgentRec, BallRec, ItemParams, ListParams, MomentRec, SubStat, VoronoiItem, SIGHT_NO_TABLE,
};
use super::passes::{Pass, VIS_TABLE};
use super::source::{Kernel, Variant};
use super::store::FieldStore;
use crate::error::Error;
use crate::model::clutter::Clutter;
use crate::model::grid::Grid;

/// What a member asks of a round: the deposit it recorded since its last
/// round (encoded first, then the subdomains it touched re-summed), and a
/// query.
pub(super) struct Ask {
    pub deposit: Option<DepositAsk>,
    pub query: Query,
}

/// A member's query.
pub(super) enum Query {
    /// The local terms (eq. 12, 15–21); `None` without agents.
    LocalTerms(Option<LocalTermsAsk>),
    /// The sums of the listed subdomains with augmentation balls (eq. 29).
    SubdomainSums {
        list: Vec<u32>,
        balls: Vec<BallRec>,
        params: ListParams,
        dims: (u32, u32),
    },
    /// An orientation search (eq. 32); `None` without candidates.
    OrientationScores(Option<OrientAsk>),
    /// Lloyd's voxel assignment (docs/model.md §14.4).
    VoronoiMoments(Box<VoronoiAsk>),
    /// Only the deposit and its re-sum.
    Flush,
    /// Every subdomain re-summed (after the deposit).
    FullError,
    /// The whole field, after the deposit.
    ReadField,
    /// The member's field becomes `field` among the obstacles and region of
    /// `shape.clutter` (or none), in a group of that clutter; then every
    /// subdomain is re-summed, as [`Query::FullError`].
    SetClutter { shape: Box<Shape>, field: Vec<f32> },
}

/// What a group's members share: the grid, target and subdomains, the
/// workgroup spread, whether sums run serially, and the clutter.
#[derive(Clone, Debug)]
pub(super) struct Shape {
    pub grid: Grid,
    pub target: f64,
    pub side: usize,
    pub n_subs: usize,
    pub serial: bool,
    pub spread: super::dispatch::WorkgroupSpread,
    pub clutter: Option<Arc<Clutter>>,
}

impl Shape {
    /// The shape of a field whose host is `host`.
    pub fn of(host: &super::host::FieldHost) -> Shape {
        Shape {
            grid: host.grid.clone(),
            target: host.target,
            side: host.subs.side,
            n_subs: host.subs.len(),
            serial: host.serial_sums(0),
            spread: host.spread,
            clutter: host.occ.as_ref().map(|o| o.clutter().clone()),
        }
    }

    /// Whether fields of `self` and `other` may share a group.
    pub fn fits(&self, other: &Shape) -> bool {
        use super::layout::GridUniform;
        GridUniform::new(&self.grid, self.target, self.side)
            == GridUniform::new(&other.grid, other.target, other.side)
            && self.spread == other.spread
            && super::field::same_clutter(self.clutter.as_ref(), other.clutter.as_ref())
    }
}

/// What a round gives a member back.
#[derive(Default)]
pub(super) struct Reply {
    /// The re-sum: of the subdomains its deposit touched, or of every
    /// subdomain after [`Query::FullError`].
    pub resum: Vec<SubStat>,
    /// The query's bytes: local-terms partials (each agent's first `wg`
    /// workgroups), subdomain stats, orientation partials, Lloyd's item
    /// records, or the field.
    pub data: Vec<u8>,
}

/// A kernel's resources, one [`Pass`] per dispatch of a round.
struct PassPool {
    kernel: Kernel,
    variant: Variant,
    passes: Vec<Pass>,
    used: usize,
}

impl PassPool {
    fn new(kernel: Kernel, variant: Variant) -> PassPool {
        PassPool {
            kernel,
            variant,
            passes: Vec::new(),
            used: 0,
        }
    }

    fn next(&mut self, device: &wgpu::Device) -> &mut Pass {
        if self.used == self.passes.len() {
            self.passes
                .push(Pass::new(device, self.kernel, self.variant));
        }
        self.used += 1;
        &mut self.passes[self.used - 1]
    }
}

/// Where a member's answer lies in the round's read-back.
enum Take {
    None,
    /// Local terms: its agents `[first, first + n)` of a dispatch with
    /// `stride` workgroups per agent, of which it keeps `wg`.
    Partials {
        read: ReadId,
        first: usize,
        n: usize,
        wg: u32,
        stride: u32,
    },
    Whole(ReadId),
    Pieces(Vec<ReadId>),
}

/// The fields of a group.
pub(super) struct GpuGroup {
    store: FieldStore,
    /// Subdomains of one field.
    n_subs: u32,
    /// `error_full` with one invocation per subdomain.
    serial: bool,
    max_dim: u32,
    dep: PassPool,
    error_full: PassPool,
    lt: PassPool,
    sums: PassPool,
    orient: PassPool,
    voronoi: PassPool,
}

impl GpuGroup {
    /// A group over `store`, whose fields have `n_subs` subdomains each,
    /// re-summed serially with `serial`.
    pub fn new(ctx: &GpuContext, store: FieldStore, n_subs: usize, serial: bool) -> GpuGroup {
        let v = store.variant;
        GpuGroup {
            store,
            n_subs: n_subs as u32,
            serial,
            max_dim: ctx.limits.max_compute_workgroups_per_dimension,
            dep: PassPool::new(Kernel::Deposit, v),
            error_full: PassPool::new(Kernel::ErrorFull, v),
            lt: PassPool::new(Kernel::LocalTerms, v),
            sums: PassPool::new(Kernel::SubdomainSums, v),
            orient: PassPool::new(Kernel::OrientationScores, v),
            voronoi: PassPool::new(Kernel::VoronoiMoments, v),
        }
    }

    /// Fields its store holds.
    pub fn capacity(&self) -> usize {
        self.store.members.max(1)
    }

    /// Write `q` as member `slot`'s field (queued before the next submission).
    pub fn write_field(&self, ctx: &GpuContext, slot: usize, q: &[f32]) {
        self.store.write(ctx, slot, q);
    }

    /// Members `[start, end)` of `sizes` (items per member) in runs of at
    /// most `max` items (a member is never split: a deposit's ownership
    /// test looks only within one dispatch).
    fn runs(sizes: &[usize], max: usize) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        let (mut start, mut items) = (0, 0);
        for (i, &n) in sizes.iter().enumerate() {
            if i > start && items + n > max {
                out.push((start, i));
                start = i;
                items = 0;
            }
            items += n;
        }
        if start < sizes.len() {
            out.push((start, sizes.len()));
        }
        out
    }

    /// Encode `asks` (member slot, ask) into `rec`; collect with
    /// [`GpuGroup::collect`].
    pub fn encode(
        &mut self,
        ctx: &GpuContext,
        rec: &mut Recording,
        asks: &[(usize, &Ask)],
    ) -> Result<Encoded, Error> {
        self.dep.used = 0;
        self.error_full.used = 0;
        self.lt.used = 0;
        self.sums.used = 0;
        self.orient.used = 0;
        self.voronoi.used = 0;
        let n = asks.len();
        self.encode_deposits(ctx, rec, asks)?;
        let resums = self.encode_resums(ctx, rec, asks)?;
        let mut takes: Vec<Take> = (0..n).map(|_| Take::None).collect();
        self.encode_local_terms(ctx, rec, asks, &mut takes)?;
        let d = &ctx.device;
        for (k, (slot, ask)) in asks.iter().enumerate() {
            match &ask.query {
                Query::SubdomainSums {
                    list,
                    balls,
                    params,
                    dims,
                } if !list.is_empty() => {
                    let global: Vec<u32> = list.iter().map(|&j| self.global(*slot, j)).collect();
                    let bytes = list.len() as u64 * 16;
                    let p = self.sums.next(d);
                    p.ensure(ctx, 2, bytes)?;
                    p.stage(
                        ctx,
                        params,
                        &[bytemuck::cast_slice(&global), bytemuck::cast_slice(balls)],
                    )?;
                    self.store.dispatch(p, d, rec, (dims.0, dims.1, 1));
                    takes[k] = Take::Whole(rec.read(p.output(2), bytes));
                }
                Query::OrientationScores(Some(o)) => {
                    let mut params = o.params;
                    params.agent.member = *slot as u32;
                    let bytes = params.n_cand as u64 * params.wg_per_cand as u64 * 4;
                    let p = self.orient.next(d);
                    p.ensure(ctx, 2, bytes)?;
                    if o.vis_words > 0 {
                        p.ensure(ctx, VIS_TABLE, o.vis_words * 4)?;
                    }
                    p.stage(
                        ctx,
                        &params,
                        &[
                            bytemuck::cast_slice(&o.cands),
                            bytemuck::cast_slice(&o.balls),
                        ],
                    )?;
                    if o.vis_words > 0 {
                        self.store.dispatch_sight(p, d, rec, (params.vis_wg, 1, 1));
                    }
                    self.store.dispatch(p, d, rec, o.dims);
                    takes[k] = Take::Whole(rec.read(p.output(2), bytes));
                }
                Query::VoronoiMoments(v) if !v.items.is_empty() => {
                    let items: Vec<VoronoiItem> = v
                        .items
                        .iter()
                        .map(|it| VoronoiItem {
                            sub: self.global(*slot, it.sub),
                            ..*it
                        })
                        .collect();
                    let bytes = items.len() as u64 * std::mem::size_of::<MomentRec>() as u64;
                    let p = self.voronoi.next(d);
                    p.ensure(ctx, 2, bytes)?;
                    let list = voronoi_list(&items, &v.cands);
                    p.stage(
                        ctx,
                        &v.params,
                        &[bytemuck::cast_slice(&list), bytemuck::cast_slice(&v.sites)],
                    )?;
                    self.store.dispatch(p, d, rec, (v.dims.0, v.dims.1, 1));
                    takes[k] = Take::Whole(rec.read(p.output(2), bytes));
                }
                Query::ReadField => {
                    let reads = self
                        .store
                        .pieces(*slot)
                        .into_iter()
                        .map(|(c, off, bytes)| rec.read_range(&self.store.chunks[c], off, bytes))
                        .collect();
                    takes[k] = Take::Pieces(reads);
                }
                _ => {}
            }
        }
        Ok(Encoded { resums, takes })
    }

    /// Listed subdomain `j` of member `slot`, as the kernels number it.
    fn global(&self, slot: usize, j: u32) -> u32 {
        slot as u32 * self.n_subs + j
    }

    /// One `deposit` dispatch per time step (and per run of members within
    /// the dispatch limit).
    fn encode_deposits(
        &mut self,
        ctx: &GpuContext,
        rec: &mut Recording,
        asks: &[(usize, &Ask)],
    ) -> Result<(), Error> {
        let with: Vec<(usize, &DepositAsk)> = asks
            .iter()
            .filter_map(|(slot, a)| a.deposit.as_ref().map(|d| (*slot, d)))
            .collect();
        let mut dts: Vec<u32> = with.iter().map(|(_, d)| d.dt.to_bits()).collect();
        dts.sort_unstable();
        dts.dedup();
        for dt in dts {
            let class: Vec<&(usize, &DepositAsk)> =
                with.iter().filter(|(_, d)| d.dt.to_bits() == dt).collect();
            let sizes: Vec<usize> = class.iter().map(|(_, d)| d.recs.len()).collect();
            for (a, b) in GpuGroup::runs(&sizes, self.max_dim as usize) {
                let mut recs: Vec<AgentRec> = Vec::new();
                let mut wg = 1;
                for (slot, d) in &class[a..b] {
                    wg = wg.max(d.wg);
                    recs.extend(d.recs.iter().map(|r| AgentRec {
                        member: *slot as u32,
                        ..*r
                    }));
                }
                let p = self.dep.next(&ctx.device);
                p.stage(
                    ctx,
                    &ItemParams {
                        n_items: recs.len() as u32,
                        wg_per_item: wg,
                        dt: f32::from_bits(dt),
                        quadrature: 0,
                        vis_wg: 0,
                        _pad: [0; 3],
                    },
                    &[bytemuck::cast_slice(&recs)],
                )?;
                self.store
                    .dispatch(p, &ctx.device, rec, (wg, recs.len() as u32, 1));
            }
        }
        Ok(())
    }

    /// One `error_full` over every subdomain to re-sum: those each deposit
    /// touched, or every subdomain of a member asking for the full `E`.
    /// Returns each ask's range of the stats read back.
    fn encode_resums(
        &mut self,
        ctx: &GpuContext,
        rec: &mut Recording,
        asks: &[(usize, &Ask)],
    ) -> Result<Option<Resums>, Error> {
        let mut list: Vec<u32> = Vec::new();
        let mut ranges = Vec::with_capacity(asks.len());
        for (slot, a) in asks {
            let start = list.len();
            if matches!(a.query, Query::FullError | Query::SetClutter { .. }) {
                list.extend((0..self.n_subs).map(|j| self.global(*slot, j)));
            } else if let Some(d) = &a.deposit {
                list.extend(d.touched.iter().map(|&j| self.global(*slot, j)));
            }
            ranges.push((start, list.len()));
        }
        if list.is_empty() {
            return Ok(None);
        }
        let (params, dims) = ListParams::new(list.len(), true, 0, self.serial, self.max_dim);
        let bytes = list.len() as u64 * 16;
        let p = self.error_full.next(&ctx.device);
        p.ensure(ctx, 1, bytes)?;
        p.stage(ctx, &params, &[bytemuck::cast_slice(&list)])?;
        self.store
            .dispatch(p, &ctx.device, rec, (dims.0, dims.1, 1));
        Ok(Some((rec.read(p.output(1), bytes), ranges)))
    }

    /// One `local_terms` dispatch per quadrature (and per run of members
    /// within the dispatch limit).
    fn encode_local_terms(
        &mut self,
        ctx: &GpuContext,
        rec: &mut Recording,
        asks: &[(usize, &Ask)],
        takes: &mut [Take],
    ) -> Result<(), Error> {
        let with: Vec<(usize, usize, &LocalTermsAsk)> = asks
            .iter()
            .enumerate()
            .filter_map(|(k, (slot, a))| match &a.query {
                Query::LocalTerms(Some(l)) => Some((k, *slot, l)),
                _ => None,
            })
            .collect();
        let mut quads: Vec<u32> = with.iter().map(|(_, _, l)| l.quadrature).collect();
        quads.sort_unstable();
        quads.dedup();
        for q in quads {
            let class: Vec<&(usize, usize, &LocalTermsAsk)> =
                with.iter().filter(|(_, _, l)| l.quadrature == q).collect();
            let sizes: Vec<usize> = class.iter().map(|(_, _, l)| l.recs.len()).collect();
            for (a, b) in GpuGroup::runs(&sizes, self.max_dim as usize) {
                let run = &class[a..b];
                let wg = run.iter().map(|(_, _, l)| l.wg).max().unwrap_or(1);
                let vis_wg = run.iter().map(|(_, _, l)| l.vis_wg).max().unwrap_or(1);
                let mut recs: Vec<AgentRec> = Vec::new();
                let mut balls: Vec<BallRec> = Vec::new();
                let mut firsts = Vec::with_capacity(run.len());
                // Each member's tables of V after the previous member's.
                let mut vis_words = 0u64;
                for (_, slot, l) in run {
                    firsts.push(recs.len());
                    let b0 = balls.len() as u32;
                    let v0 = vis_words as u32;
                    recs.extend(l.recs.iter().map(|r| AgentRec {
                        member: *slot as u32,
                        ball_start: r.ball_start + b0,
                        vis_at: if r.vis_at < SIGHT_NO_TABLE {
                            r.vis_at + v0
                        } else {
                            r.vis_at
                        },
                        ..*r
                    }));
                    balls.extend_from_slice(&l.balls);
                    vis_words += l.vis_words;
                }
                if vis_words >= SIGHT_NO_TABLE as u64 {
                    return Err(Error::Gpu(format!(
                        "a group's tables of V need {vis_words} words, the kernels index fewer"
                    )));
                }
                let bytes = recs.len() as u64 * wg as u64 * 32;
                let p = self.lt.next(&ctx.device);
                p.ensure(ctx, 2, bytes)?;
                if vis_words > 0 {
                    p.ensure(ctx, VIS_TABLE, vis_words * 4)?;
                }
                p.stage(
                    ctx,
                    &ItemParams {
                        n_items: recs.len() as u32,
                        wg_per_item: wg,
                        dt: 0.0,
                        quadrature: q,
                        vis_wg,
                        _pad: [0; 3],
                    },
                    &[bytemuck::cast_slice(&recs), bytemuck::cast_slice(&balls)],
                )?;
                let n = recs.len() as u32;
                if vis_words > 0 {
                    self.store
                        .dispatch_sight(p, &ctx.device, rec, (vis_wg, n, 1));
                }
                self.store.dispatch(p, &ctx.device, rec, (wg, n, 1));
                let read = rec.read(p.output(2), bytes);
                for ((k, _, l), first) in run.iter().zip(firsts) {
                    takes[*k] = Take::Partials {
                        read,
                        first,
                        n: l.recs.len(),
                        wg: l.wg,
                        stride: wg,
                    };
                }
            }
        }
        Ok(())
    }

    /// Each ask's reply from the round's read-back.
    pub fn collect(out: &Readback, e: Encoded) -> Vec<Reply> {
        let Encoded { resums, takes } = e;
        let stats: Vec<SubStat> = resums
            .as_ref()
            .map_or_else(Vec::new, |(r, _)| bytemuck::pod_collect_to_vec(out.get(*r)));
        takes
            .into_iter()
            .enumerate()
            .map(|(k, t)| {
                let resum = resums.as_ref().map_or_else(Vec::new, |(_, ranges)| {
                    let (a, b) = ranges[k];
                    stats[a..b].to_vec()
                });
                let data = match t {
                    Take::None => Vec::new(),
                    Take::Whole(r) => out.get(r).to_vec(),
                    Take::Pieces(rs) => rs.into_iter().flat_map(|r| out.get(r).to_vec()).collect(),
                    Take::Partials {
                        read,
                        first,
                        n,
                        wg,
                        stride,
                    } => {
                        let all = out.get(read);
                        let row = stride as usize * 32;
                        let keep = wg as usize * 32;
                        (first..first + n)
                            .flat_map(|a| all[a * row..a * row + keep].iter().copied())
                            .collect()
                    }
                };
                Reply { resum, data }
            })
            .collect()
    }
}

/// The round's re-sum stats and each ask's range of them.
type Resums = (ReadId, Vec<(usize, usize)>);

/// A group's part of an encoded round.
pub(super) struct Encoded {
    resums: Option<Resums>,
    takes: Vec<Take>,
}

#[cfg(test)]
mod tests {
    use super::GpuGroup;

    #[test]
    fn runs_keep_members_whole_within_the_limit() {
        assert_eq!(GpuGroup::runs(&[3, 3, 3], 6), vec![(0, 2), (2, 3)]);
        assert_eq!(GpuGroup::runs(&[3, 3, 3], 9), vec![(0, 3)]);
        // A member larger than the limit still gets a run of its own (the
        // host refused it before: FieldHost::check_items).
        assert_eq!(GpuGroup::runs(&[2, 7, 1], 4), vec![(0, 1), (1, 2), (2, 3)]);
        assert_eq!(GpuGroup::runs(&[], 4), Vec::<(usize, usize)>::new());
    }
}
