//! [`GpuField`]: one voxel field on a shared [`GpuContext`], with each query
//! split into `encode_*` (into a [`Recording`]) and `collect_*` (from its
//! [`Readback`]).
//!
//! Per step the simulation asks for the local terms, then deposits: the
//! deposit is only recorded, and encoded at the front of the field's next
//! query together with the re-sum of the subdomains it touched, so a step
//! costs one submission and one small read-back. `E` is kept per subdomain on
//! the host and added in a fixed pairwise tree ([`SumTree`]).

use std::sync::Arc;

mod queries;

pub use queries::{
    LocalTermsTicket, OrientationScoresTicket, SubdomainSumsTicket, VisibilityTable,
    VoronoiMomentsTicket,
};

use super::chunks::ChunkPlan;
use super::context::{GpuContext, ReadId, Readback, Recording};
use super::dispatch::WorkgroupSpread;
use super::host::{DepositAsk, FieldHost};
use super::layout::{ItemParams, SubStat};
use super::passes::Pass;
use super::source::{Kernel, Variant};
use super::store::FieldStore;
use super::GpuOptions;
use crate::error::Error;
use crate::field::occlusion::Occluder;
use crate::model::clutter::Clutter;
use crate::model::grid::Grid;
use crate::model::sensing::Sensor;

/// Largest piece of the field copied back at once by `read_field`.
pub(super) const READ_PIECE: u64 = 32 << 20;

/// A deposit recorded but not yet encoded.
struct Pending {
    n_agents: u32,
    wg: u32,
    /// Subdomains the deposit boxes touch, re-summed after it.
    touched: Vec<u32>,
    /// Dispatch of the re-sum.
    dims: (u32, u32),
}

/// The re-sum of a deposit, encoded in a recording, not yet applied.
struct Resum {
    recording: u64,
    read: ReadId,
    touched: Vec<u32>,
}

/// Query kinds, as bits of [`GpuField::open`].
const LOCAL_TERMS: u8 = 1;
const SUBDOMAIN_SUMS: u8 = 2;
const ORIENTATION_SCORES: u8 = 4;
const MAINTENANCE: u8 = 8;
const VORONOI_MOMENTS: u8 = 16;

/// One field's resources for each kernel, of one variant.
struct Passes {
    lt: Pass,
    dep: Pass,
    error_full: Pass,
    sums: Pass,
    orient: Pass,
    voronoi: Pass,
}

impl Passes {
    fn new(device: &wgpu::Device, variant: Variant) -> Passes {
        Passes {
            lt: Pass::new(device, Kernel::LocalTerms, variant),
            dep: Pass::new(device, Kernel::Deposit, variant),
            error_full: Pass::new(device, Kernel::ErrorFull, variant),
            sums: Pass::new(device, Kernel::SubdomainSums, variant),
            orient: Pass::new(device, Kernel::OrientationScores, variant),
            voronoi: Pass::new(device, Kernel::VoronoiMoments, variant),
        }
    }
}

/// The GPU field backend.
pub struct GpuField {
    ctx: Arc<GpuContext>,
    store: FieldStore,
    options: GpuOptions,
    lt: Pass,
    dep: Pass,
    error_full: Pass,
    sums: Pass,
    orient: Pass,
    voronoi: Pass,
    pub(super) host: FieldHost,
    pending: Option<Pending>,
    resum: Option<Resum>,
    /// The recording this field has work in, not yet collected, and the
    /// kinds of that work.
    open: Option<(u64, u8)>,
}

impl GpuField {
    /// A field on `grid` with target `C*`, subdomains of `subdomain_side`
    /// voxels (must divide every count), and an optional initial `Q`
    /// (`(nz, ny, nx)`, C order; zero when `None`), on the shared `ctx`.
    pub fn on(
        ctx: Arc<GpuContext>,
        grid: Grid,
        target: f64,
        subdomain_side: usize,
        initial: Option<Vec<f32>>,
        options: &GpuOptions,
    ) -> Result<GpuField, Error> {
        let total = grid.len() as u64;
        if let Some(q) = &initial {
            if q.len() as u64 != total {
                return Err(Error::Gpu(format!(
                    "initial field has {} values, the grid has {total}",
                    q.len()
                )));
            }
        }
        let store = FieldStore::new(&ctx, &grid, target, subdomain_side, 1, options, None)?;
        if let Some(q) = &initial {
            store.write(&ctx, 0, q);
        }
        let spread = options
            .spread
            .unwrap_or_else(|| WorkgroupSpread::for_adapter(ctx.adapter().hardware));
        let max_dim = ctx.limits.max_compute_workgroups_per_dimension;
        let Passes {
            lt,
            dep,
            error_full,
            sums,
            orient,
            voronoi,
        } = Passes::new(&ctx.device, Variant::Open);
        let mut f = GpuField {
            lt,
            dep,
            error_full,
            sums,
            orient,
            voronoi,
            host: FieldHost::new(grid, target, subdomain_side, spread, max_dim),
            store,
            options: options.clone(),
            ctx,
            pending: None,
            resum: None,
            open: None,
        };
        f.recompute_error_now()?;
        Ok(f)
    }

    /// Give the field obstacles and a region of interest (docs/model.md
    /// §12; `CoverageField::set_clutter`), or take them away: its start
    /// field's solid voxels are set to 0, its buffers and kernels become
    /// those of the occluded variant (the masks bound beside the field),
    /// and `E` is summed again over the active voxels. The clutter it
    /// already has (the same masks) changes nothing.
    pub fn set_clutter_now(&mut self, clutter: Option<Arc<Clutter>>) -> Result<(), Error> {
        if same_clutter(self.store.clutter.as_ref(), clutter.as_ref()) {
            return Ok(());
        }
        if let Some(c) = &clutter {
            if c.solid().n() != self.host.grid.n {
                return Err(Error::Other(format!(
                    "obstacle masks of {:?} voxels for a grid of {:?}",
                    c.solid().n(),
                    self.host.grid.n
                )));
            }
        }
        let mut q = self.read_field_now(READ_PIECE)?;
        if let Some(c) = &clutter {
            for idx in c.solid().ones() {
                q[idx] = 0.0;
            }
        }
        let (grid, target, side) = (&self.host.grid, self.host.target, self.host.subs.side);
        let store = FieldStore::new(
            &self.ctx,
            grid,
            target,
            side,
            1,
            &self.options,
            clutter.clone(),
        )?;
        store.write(&self.ctx, 0, &q);
        let p = Passes::new(&self.ctx.device, store.variant);
        (
            self.lt,
            self.dep,
            self.error_full,
            self.sums,
            self.orient,
            self.voronoi,
        ) = (p.lt, p.dep, p.error_full, p.sums, p.orient, p.voronoi);
        self.store = store;
        let g = self.host.grid.clone();
        self.host
            .set_occluder(clutter.map(|c| Arc::new(Occluder::new(&g, c))));
        self.recompute_error_now()?;
        Ok(())
    }

    /// The clutter the field sees through, if any.
    pub fn clutter(&self) -> Option<&Arc<Clutter>> {
        self.store.clutter.as_ref()
    }

    /// Take this field apart for a group: its context, its buffers and its
    /// host half (after encoding any recorded deposit).
    pub(super) fn into_parts(mut self) -> Result<(Arc<GpuContext>, FieldStore, FieldHost), Error> {
        self.flush()?;
        Ok((self.ctx, self.store, self.host))
    }

    /// The context this field runs on.
    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    /// How the field is split into bindings.
    pub fn chunk_plan(&self) -> ChunkPlan {
        self.store.plan
    }

    /// `E`, from the host's per-subdomain sums.
    pub(super) fn error(&self) -> f64 {
        self.host.error()
    }

    /// Join `rec` for work of `kind`: refused when the field has work in
    /// another recording not yet collected, or already a query of that kind
    /// in this one.
    fn begin(&mut self, rec: &Recording, kind: u8) -> Result<(), Error> {
        self.ctx.check()?;
        if !Arc::ptr_eq(&self.ctx, rec.context()) {
            return Err(Error::Gpu(
                "a field can only be recorded on its own context".into(),
            ));
        }
        let kinds = match self.open {
            Some((id, k)) if id == rec.id() => {
                if k & kind != 0 {
                    return Err(Error::Gpu(
                        "a field takes one query of each kind per recording".into(),
                    ));
                }
                k
            }
            Some(_) => {
                return Err(Error::Gpu(
                    "the field has work in another recording that was not collected".into(),
                ))
            }
            None => 0,
        };
        if self.resum.as_ref().is_some_and(|r| r.recording != rec.id()) {
            return Err(Error::Gpu(
                "the field's previous read-back was not collected".into(),
            ));
        }
        self.open = Some((rec.id(), kinds | kind));
        Ok(())
    }

    /// Check that `ticket_rec` is `out`'s recording, and apply the re-sum that
    /// came back with it (once).
    fn begin_collect(&mut self, out: &Readback, ticket_rec: u64) -> Result<(), Error> {
        if ticket_rec != out.id() {
            return Err(Error::Gpu(
                "a ticket collected from another recording's read-back".into(),
            ));
        }
        if self.open.is_some_and(|(id, _)| id == out.id()) {
            self.open = None;
        }
        if let Some(r) = self.resum.take_if(|r| r.recording == out.id()) {
            let stats: Vec<SubStat> = bytemuck::pod_collect_to_vec(out.get(r.read));
            self.host.apply_stats(&r.touched, &stats);
        }
        Ok(())
    }

    /// Encode the recorded deposit, and with `refresh` the re-sum of the
    /// subdomains it touched (read back with the recording).
    fn encode_pending(&mut self, rec: &mut Recording, refresh: bool) {
        let Some(p) = self.pending.take() else {
            return;
        };
        let d = &self.ctx.device;
        self.store
            .dispatch(&mut self.dep, d, rec, (p.wg, p.n_agents, 1));
        if !refresh || p.touched.is_empty() {
            return;
        }
        self.store
            .dispatch(&mut self.error_full, d, rec, (p.dims.0, p.dims.1, 1));
        let read = rec.read(self.error_full.output(1), p.touched.len() as u64 * 16);
        self.resum = Some(Resum {
            recording: rec.id(),
            read,
            touched: p.touched,
        });
    }

    /// Record the deposit `Q ← Q + dt Σ S` (eq. 6) of `sensors`; it is encoded
    /// with the field's next query. Refused while the field has work in a
    /// recording not yet collected (its uploads would land in that one).
    pub(super) fn record_deposit(&mut self, sensors: &[Sensor], dt: f64) -> Result<(), Error> {
        self.ctx.check()?;
        if self.open.is_some() {
            return Err(Error::Gpu(
                "deposit while the field has work in a recording not yet collected".into(),
            ));
        }
        if self.pending.is_some() {
            self.flush()?;
        }
        let Some(DepositAsk {
            recs,
            wg,
            dt,
            touched,
        }) = self.host.deposit_ask(sensors, dt)?
        else {
            return Ok(());
        };
        let (list_params, dims) = self.host.list_params(touched.len(), true, 0);
        let ctx = &*self.ctx;
        self.dep.stage(
            ctx,
            &ItemParams {
                n_items: recs.len() as u32,
                wg_per_item: wg,
                dt,
                // Unused by deposit.
                quadrature: 0,
                vis_wg: 0,
                _pad: [0; 3],
            },
            &[bytemuck::cast_slice(&recs)],
        )?;
        if !touched.is_empty() {
            self.error_full.ensure(ctx, 1, touched.len() as u64 * 16)?;
            self.error_full
                .stage(ctx, &list_params, &[bytemuck::cast_slice(&touched)])?;
        }
        self.pending = Some(Pending {
            n_agents: recs.len() as u32,
            wg,
            touched,
            dims,
        });
        Ok(())
    }

    /// Run `f` on a recording of this field alone and submit it; the field
    /// leaves the recording whether `f` succeeds or not.
    pub(super) fn alone<T, K>(
        &mut self,
        encode: impl FnOnce(&mut GpuField, &mut Recording) -> Result<K, Error>,
        collect: impl FnOnce(&mut GpuField, &Readback, K) -> Result<T, Error>,
    ) -> Result<T, Error> {
        let mut rec = self.ctx.recording();
        let r = encode(self, &mut rec).and_then(|k| {
            let out = rec.submit()?;
            collect(self, &out, k)
        });
        if r.is_err() {
            self.leave();
        }
        r
    }

    /// Forget any recording this field has work in (after an error: the
    /// deposit it held is lost, and the field should not be used further).
    pub fn leave(&mut self) {
        self.open = None;
        self.resum = None;
    }

    /// Submit the recorded deposit, if any, with its re-sum.
    fn flush(&mut self) -> Result<(), Error> {
        if self.pending.is_none() {
            return Ok(());
        }
        self.alone(
            |f, rec| {
                f.begin(rec, MAINTENANCE)?;
                f.encode_pending(rec, true);
                Ok(rec.id())
            },
            |f, out, id| f.begin_collect(out, id),
        )
    }

    /// Re-sum every subdomain from the field (one full pass).
    pub(super) fn recompute_error_now(&mut self) -> Result<f64, Error> {
        let m = self.host.subs.len();
        let (list_params, dims) = self.host.list_params(m, false, 0);
        self.alone(
            |f, rec| {
                f.begin(rec, MAINTENANCE)?;
                // The full pass below re-sums every subdomain: no separate re-sum.
                f.encode_pending(rec, false);
                let ctx = &*f.ctx;
                let sbytes = m as u64 * 16;
                f.error_full.ensure(ctx, 1, sbytes)?;
                f.error_full.stage(ctx, &list_params, &[&[]])?;
                f.store
                    .dispatch(&mut f.error_full, &ctx.device, rec, (dims.0, dims.1, 1));
                Ok((rec.id(), rec.read(f.error_full.output(1), sbytes)))
            },
            |f, out, (id, read)| {
                f.begin_collect(out, id)?;
                let stats: Vec<SubStat> = bytemuck::pod_collect_to_vec(out.get(read));
                f.host.set_all(&stats);
                Ok(f.error())
            },
        )
    }

    /// The whole field, copied back in pieces of at most `piece` bytes.
    pub(super) fn read_field_now(&mut self, piece: u64) -> Result<Vec<f32>, Error> {
        self.ctx.check()?;
        if self.open.is_some() {
            return Err(Error::Gpu(
                "read_field while the field has work in a recording not yet collected".into(),
            ));
        }
        self.flush()?;
        let total = self.host.grid.len() as u64;
        let piece = piece.min(self.store.plan.chunk_len * 4);
        let ctx = &*self.ctx;
        let tmp = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("covsim field read-back"),
            size: piece,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut out: Vec<f32> = Vec::with_capacity(total as usize);
        for (c, chunk) in self.store.chunks.iter().enumerate() {
            let bytes = self.store.plan.len_of(c, total) * 4;
            let mut off = 0;
            while off < bytes {
                let len = piece.min(bytes - off);
                let mut enc = ctx
                    .device
                    .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("covsim field read-back"),
                    });
                enc.copy_buffer_to_buffer(chunk, off, &tmp, 0, len);
                ctx.submit_counted([enc.finish()]);
                let data = ctx.read_buffer(&tmp, len)?;
                out.extend(bytemuck::pod_collect_to_vec::<u8, f32>(&data));
                off += len;
            }
        }
        ctx.check()?;
        Ok(out)
    }
}

/// Whether `a` and `b` are the same clutter (or both none): the same masks.
pub(super) fn same_clutter(a: Option<&Arc<Clutter>>, b: Option<&Arc<Clutter>>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => Arc::ptr_eq(a, b) || **a == **b,
        _ => false,
    }
}
