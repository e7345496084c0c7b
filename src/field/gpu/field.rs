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

mod lookup;
mod queries;

pub use queries::{LocalTermsTicket, OrientationScoresTicket, SubdomainSumsTicket};

use super::chunks::ChunkPlan;
use super::context::{GpuContext, KernelSet, ReadId, Readback, Recording};
use super::layout::{AgentRec, GridUniform, ItemParams, ListParams, SubStat};
use super::passes::{serial_fits, wg_for, Pass, WorkgroupSpread};
use super::source::Kernel;
use super::sum_tree::SumTree;
use super::{GpuOptions, KERNEL_STORAGE_BUFFERS};
use crate::error::Error;
use crate::field::Subdomains;
use crate::model::grid::Grid;
use crate::model::quadrature::Quadrature;
use crate::model::sensing::Sensor;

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

/// The GPU field backend.
pub struct GpuField {
    ctx: Arc<GpuContext>,
    kernels: Arc<KernelSet>,
    pub(super) grid: Grid,
    target: f64,
    subs: Subdomains,
    plan: ChunkPlan,
    chunks: Vec<wgpu::Buffer>,
    field_bg: wgpu::BindGroup,
    lt: Pass,
    dep: Pass,
    error_full: Pass,
    sums: Pass,
    orient: Pass,
    /// Per subdomain: `Σ penalty(C* − Q)`, `Σ_{Q<C*} Q`, `#{Q < C*}` (no `h³`).
    sub_e: Vec<f64>,
    sub_uq: Vec<f64>,
    sub_un: Vec<u32>,
    e_sum: SumTree,
    pending: Option<Pending>,
    resum: Option<Resum>,
    /// The recording this field has work in, not yet collected, and the
    /// kinds of that work.
    open: Option<(u64, u8)>,
    mark: Vec<u32>,
    epoch: u32,
    pub(super) quadrature: Quadrature,
    /// Workgroups per item (by adapter kind unless the options set it).
    pub(super) spread: WorkgroupSpread,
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
        let side = subdomain_side;
        if grid.is_empty() || side == 0 || grid.n.iter().any(|&n| n % side != 0) {
            return Err(Error::Gpu(format!(
                "grid {}×{}×{} is not a whole number of subdomains of {side} voxels",
                grid.n[0], grid.n[1], grid.n[2]
            )));
        }
        let total = grid.len() as u64;
        if total > u32::MAX as u64 {
            return Err(Error::Gpu(format!(
                "the field has {total} voxels, the GPU backend indexes at most {}",
                u32::MAX
            )));
        }
        if let Some(q) = &initial {
            if q.len() as u64 != total {
                return Err(Error::Gpu(format!(
                    "initial field has {} values, the grid has {total}",
                    q.len()
                )));
            }
        }
        let limits = &ctx.limits;
        let label = ctx.adapter().label();
        let mut max_binding = ctx.binding_limit();
        if let Some(cap) = options.max_binding_bytes {
            max_binding = max_binding.min(cap);
        }
        let max_chunks = limits
            .max_storage_buffers_per_shader_stage
            .saturating_sub(KERNEL_STORAGE_BUFFERS)
            .min(limits.max_bindings_per_bind_group.saturating_sub(1))
            as usize;
        let plan = ChunkPlan::new(&grid, max_binding, max_chunks)?;
        let device = &ctx.device;

        // The field: chunk buffers, allocated under error scopes so that a grid
        // the device cannot hold is refused with the numbers.
        let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let chunks: Vec<wgpu::Buffer> = (0..plan.chunks)
            .map(|c| {
                device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("covsim field chunk"),
                    size: plan.len_of(c, total) * 4,
                    usage: wgpu::BufferUsages::STORAGE
                        | wgpu::BufferUsages::COPY_SRC
                        | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            })
            .collect();
        let e_val = pollster::block_on(val.pop());
        let e_oom = pollster::block_on(oom.pop());
        if let Some(e) = e_oom.or(e_val) {
            return Err(Error::Gpu(format!(
                "the field ({}×{}×{} f32 = {:.2} GiB in {} buffers of at most {} MiB) does not fit \
                 on {label}: {e}",
                grid.n[0],
                grid.n[1],
                grid.n[2],
                (total * 4) as f64 / (1u64 << 30) as f64,
                plan.chunks,
                (plan.chunk_len * 4) >> 20,
            )));
        }
        if let Some(q) = &initial {
            for (c, buf) in chunks.iter().enumerate() {
                let a = c as u64 * plan.chunk_len;
                let b = a + plan.len_of(c, total);
                ctx.queue
                    .write_buffer(buf, 0, bytemuck::cast_slice(&q[a as usize..b as usize]));
            }
        }
        let grid_u = GridUniform::new(&grid, target, side);
        let grid_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("covsim grid"),
            size: std::mem::size_of::<GridUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ctx.queue
            .write_buffer(&grid_buf, 0, bytemuck::bytes_of(&grid_u));

        let kernels = ctx.kernel_set(plan)?;
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: grid_buf.as_entire_binding(),
        }];
        for (c, b) in chunks.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: c as u32 + 1,
                resource: b.as_entire_binding(),
            });
        }
        let field_bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("covsim field"),
            layout: &kernels.field_bgl,
            entries: &entries,
        });
        let subs = Subdomains::new(&grid, side);
        let m = subs.len();
        let spread = options
            .spread
            .unwrap_or_else(|| WorkgroupSpread::for_adapter(ctx.adapter().hardware));
        let mut f = GpuField {
            lt: Pass::new(device, Kernel::LocalTerms),
            dep: Pass::new(device, Kernel::Deposit),
            error_full: Pass::new(device, Kernel::ErrorFull),
            sums: Pass::new(device, Kernel::SubdomainSums),
            orient: Pass::new(device, Kernel::OrientationScores),
            ctx,
            kernels,
            grid,
            target,
            subs,
            plan,
            chunks,
            field_bg,
            sub_e: vec![0.0; m],
            sub_uq: vec![0.0; m],
            sub_un: vec![0; m],
            e_sum: SumTree::new(m),
            pending: None,
            resum: None,
            open: None,
            mark: vec![0; m],
            epoch: 0,
            quadrature: Quadrature::default(),
            spread,
        };
        f.recompute_error_now()?;
        Ok(f)
    }

    /// The context this field runs on.
    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    /// How the field is split into bindings.
    pub fn chunk_plan(&self) -> ChunkPlan {
        self.plan
    }

    /// `E`, from the host's per-subdomain sums.
    pub(super) fn error(&self) -> f64 {
        self.e_sum.total() * self.grid.cell_volume()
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
            self.apply_stats(&r.touched, &stats);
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
        self.dep.dispatch(
            d,
            &self.kernels,
            &self.field_bg,
            rec.compute_pass(),
            (p.wg, p.n_agents, 1),
        );
        if !refresh || p.touched.is_empty() {
            return;
        }
        self.error_full.dispatch(
            d,
            &self.kernels,
            &self.field_bg,
            rec.compute_pass(),
            (p.dims.0, p.dims.1, 1),
        );
        let read = rec.read(self.error_full.output(1), p.touched.len() as u64 * 16);
        self.resum = Some(Resum {
            recording: rec.id(),
            read,
            touched: p.touched,
        });
    }

    /// Whether `error_full` / `subdomain_sums` (with `n_balls` balls) sum
    /// each subdomain in one invocation.
    pub(super) fn serial_sums(&self, n_balls: usize) -> bool {
        let voxels = (self.subs.side as u64).pow(3);
        self.spread.serial_subdomains && serial_fits(voxels, n_balls as u64)
    }

    fn max_dim(&self) -> u32 {
        self.ctx.limits.max_compute_workgroups_per_dimension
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
        let n = sensors.len();
        if n == 0 {
            return Ok(());
        }
        let max_dim = self.max_dim();
        if n > max_dim as usize {
            return Err(Error::Gpu(format!(
                "{n} agents exceed the dispatch limit {max_dim}"
            )));
        }
        let recs: Vec<AgentRec> = sensors
            .iter()
            .map(|s| AgentRec::new(&self.grid, s, 0, 0))
            .collect();
        let nb = recs.iter().map(AgentRec::box_len).max().unwrap_or(0);
        // Each voxel tests every agent's box (ownership, then the deposit).
        let wg = wg_for(nb, self.spread.per_agent, n as u64);
        let boxes: Vec<_> = recs.iter().map(|r| (r.b0, r.bn)).collect();
        let touched = self.subdomains_of_boxes(&boxes);
        let (list_params, dims) =
            ListParams::new(touched.len(), true, 0, self.serial_sums(0), max_dim);
        let ctx = &*self.ctx;
        self.dep.stage(
            ctx,
            &ItemParams {
                n_items: n as u32,
                wg_per_item: wg,
                dt: dt as f32,
                // Unused by deposit.
                quadrature: 0,
            },
            &[bytemuck::cast_slice(&recs)],
        )?;
        if !touched.is_empty() {
            self.error_full.ensure(ctx, 1, touched.len() as u64 * 16)?;
            self.error_full
                .stage(ctx, &list_params, &[bytemuck::cast_slice(&touched)])?;
        }
        self.pending = Some(Pending {
            n_agents: n as u32,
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
        let m = self.subs.len();
        let (list_params, dims) = ListParams::new(m, false, 0, self.serial_sums(0), self.max_dim());
        self.alone(
            |f, rec| {
                f.begin(rec, MAINTENANCE)?;
                // The full pass below re-sums every subdomain: no separate re-sum.
                f.encode_pending(rec, false);
                let ctx = &*f.ctx;
                let sbytes = m as u64 * 16;
                f.error_full.ensure(ctx, 1, sbytes)?;
                f.error_full.stage(ctx, &list_params, &[&[]])?;
                f.error_full.dispatch(
                    &ctx.device,
                    &f.kernels,
                    &f.field_bg,
                    rec.compute_pass(),
                    (dims.0, dims.1, 1),
                );
                Ok((rec.id(), rec.read(f.error_full.output(1), sbytes)))
            },
            |f, out, (id, read)| {
                f.begin_collect(out, id)?;
                let stats: Vec<SubStat> = bytemuck::pod_collect_to_vec(out.get(read));
                for (j, s) in stats.iter().enumerate() {
                    f.sub_e[j] = s.e as f64;
                    f.sub_uq[j] = s.under_q as f64;
                    f.sub_un[j] = s.under;
                }
                f.e_sum.rebuild(&f.sub_e);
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
        let total = self.grid.len() as u64;
        let piece = piece.min(self.plan.chunk_len * 4);
        let ctx = &*self.ctx;
        let tmp = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("covsim field read-back"),
            size: piece,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut out: Vec<f32> = Vec::with_capacity(total as usize);
        for (c, chunk) in self.chunks.iter().enumerate() {
            let bytes = self.plan.len_of(c, total) * 4;
            let mut off = 0;
            while off < bytes {
                let len = piece.min(bytes - off);
                let mut enc = ctx
                    .device
                    .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("covsim field read-back"),
                    });
                enc.copy_buffer_to_buffer(chunk, off, &tmp, 0, len);
                ctx.queue.submit([enc.finish()]);
                let data = ctx.read_buffer(&tmp, len)?;
                out.extend(bytemuck::pod_collect_to_vec::<u8, f32>(&data));
                off += len;
            }
        }
        ctx.check()?;
        Ok(out)
    }

    /// Replace the host's sums of subdomains `list` by `stats`.
    fn apply_stats(&mut self, list: &[u32], stats: &[SubStat]) {
        for (&j, s) in list.iter().zip(stats) {
            let j = j as usize;
            let e = s.e as f64;
            self.e_sum.set(j, e);
            self.sub_e[j] = e;
            self.sub_uq[j] = s.under_q as f64;
            self.sub_un[j] = s.under;
        }
    }
}
