//! [`FieldStore`]: the buffers that hold `Q` for one field or for the members
//! of a [`group`](super::group), one field after another (member `m`'s voxel
//! `i` at index `m n + i`, `member_base` in shaders/common.wgsl), split into
//! chunk bindings of whole z-slabs ([`ChunkPlan`]), with the grid uniform and
//! the bind group every kernel takes as group 1. Among obstacles the store
//! also holds the solid and active masks (`VoxelMask::words_u32`), one copy
//! shared by its members, who therefore all have the same clutter (the
//! batch's groups are keyed by it).

use std::sync::Arc;

use super::chunks::ChunkPlan;
use super::context::{GpuContext, KernelSet, Recording};
use super::layout::GridUniform;
use super::passes::Pass;
use super::source::Variant;
use super::GpuOptions;
use crate::error::Error;
use crate::model::clutter::Clutter;
use crate::model::grid::Grid;

/// The field buffers of one or more fields of one grid.
pub(super) struct FieldStore {
    pub kernels: Arc<KernelSet>,
    pub plan: ChunkPlan,
    pub chunks: Vec<wgpu::Buffer>,
    pub field_bg: wgpu::BindGroup,
    /// Fields held.
    pub members: usize,
    /// Voxels of one field.
    pub voxels: u64,
    /// The kernels' variant: [`Variant::Occluded`] with a clutter.
    pub variant: Variant,
    /// The clutter whose masks it holds (its members').
    pub clutter: Option<Arc<Clutter>>,
    /// The solid and active masks' buffers.
    _masks: Option<[wgpu::Buffer; 2]>,
}

/// Chunk bindings a kernel of `variant` may have on `ctx`.
fn max_chunks(ctx: &GpuContext, variant: Variant) -> usize {
    let limits = &ctx.limits;
    limits
        .max_storage_buffers_per_shader_stage
        .saturating_sub(variant.storage_buffers())
        .min(
            limits
                .max_bindings_per_bind_group
                .saturating_sub(1 + variant.mask_bindings()),
        ) as usize
}

impl FieldStore {
    /// Buffers for `members` fields on `grid` with target `target` and
    /// subdomains of `side` voxels (must divide every count), all zero, and
    /// the masks of `clutter` (of `grid`), the members' obstacles.
    pub fn new(
        ctx: &GpuContext,
        grid: &Grid,
        target: f64,
        side: usize,
        members: usize,
        options: &GpuOptions,
        clutter: Option<Arc<Clutter>>,
    ) -> Result<FieldStore, Error> {
        if grid.is_empty() || side == 0 || grid.n.iter().any(|&n| n % side != 0) {
            return Err(Error::Gpu(format!(
                "grid {}×{}×{} is not a whole number of subdomains of {side} voxels",
                grid.n[0], grid.n[1], grid.n[2]
            )));
        }
        let voxels = grid.len() as u64;
        let total = voxels * members.max(1) as u64;
        if total > u32::MAX as u64 {
            return Err(Error::Gpu(format!(
                "{members} field(s) of {voxels} voxels: the GPU backend indexes at most {}",
                u32::MAX
            )));
        }
        let label = ctx.adapter().label();
        let mut max_binding = ctx.binding_limit();
        if let Some(cap) = options.max_binding_bytes {
            max_binding = max_binding.min(cap);
        }
        let variant = Variant::of(clutter.is_some());
        if let Some(c) = &clutter {
            if c.solid().n() != grid.n {
                return Err(Error::Gpu(format!(
                    "obstacle masks of {:?} voxels for a grid of {:?}",
                    c.solid().n(),
                    grid.n
                )));
            }
            // One bit per voxel: a binding of its own each.
            let bytes = (voxels.div_ceil(32) * 4).max(4);
            if bytes > ctx.binding_limit() {
                return Err(Error::Gpu(format!(
                    "the obstacle masks of the {}×{}×{} grid need {bytes} bytes each, the adapter \
                     binds at most {} bytes",
                    grid.n[0],
                    grid.n[1],
                    grid.n[2],
                    ctx.binding_limit()
                )));
            }
        }
        let max_chunks = max_chunks(ctx, variant);
        // The members stacked along z: chunks of whole z-slabs of one field.
        let stacked = Grid {
            n: [grid.n[0], grid.n[1], grid.n[2] * members.max(1)],
            ..*grid
        };
        let plan = ChunkPlan::new(&stacked, max_binding, max_chunks)?;
        let device = &ctx.device;

        // Allocated under error scopes, so that fields the device cannot hold
        // are refused with the numbers.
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
        let masks = clutter.as_ref().map(|c| {
            [c.solid(), c.active()].map(|m| {
                let mut words = m.words_u32();
                if words.is_empty() {
                    words.push(0);
                }
                let buf = device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("covsim obstacle mask"),
                    size: words.len() as u64 * 4,
                    usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                ctx.queue
                    .write_buffer(&buf, 0, bytemuck::cast_slice(&words));
                buf
            })
        });
        let e_val = pollster::block_on(val.pop());
        let e_oom = pollster::block_on(oom.pop());
        if let Some(e) = e_oom.or(e_val) {
            let what = if members > 1 {
                format!("{members} fields")
            } else {
                "the field".into()
            };
            return Err(Error::Gpu(format!(
                "{what} ({}×{}×{} f32 = {:.2} GiB in {} buffers of at most {} MiB) does not fit \
                 on {label}: {e}",
                grid.n[0],
                grid.n[1],
                grid.n[2] * members.max(1),
                (total * 4) as f64 / (1u64 << 30) as f64,
                plan.chunks,
                (plan.chunk_len * 4) >> 20,
            )));
        }
        let grid_u = GridUniform::new(grid, target, side);
        let grid_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("covsim grid"),
            size: std::mem::size_of::<GridUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ctx.queue
            .write_buffer(&grid_buf, 0, bytemuck::bytes_of(&grid_u));

        let kernels = ctx.kernel_set(plan, variant)?;
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: grid_buf.as_entire_binding(),
        }];
        for (c, b) in chunks.iter().chain(masks.iter().flatten()).enumerate() {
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
        Ok(FieldStore {
            kernels,
            plan,
            chunks,
            field_bg,
            members: members.max(1),
            voxels,
            variant,
            clutter,
            _masks: masks,
        })
    }

    /// How many fields of `grid` one store of `variant` may hold on `ctx`:
    /// below 2³² voxels in all, and within the adapter's chunk bindings.
    pub fn capacity(
        ctx: &GpuContext,
        grid: &Grid,
        options: &GpuOptions,
        variant: Variant,
    ) -> usize {
        let voxels = (grid.len() as u64).max(1);
        let by_index = u32::MAX as u64 / voxels;
        let mut max_binding = ctx.binding_limit();
        if let Some(cap) = options.max_binding_bytes {
            max_binding = max_binding.min(cap);
        }
        let max_chunks = max_chunks(ctx, variant) as u64;
        let slab = (grid.n[0] * grid.n[1]) as u64 * 4;
        let slabs = (max_binding / slab.max(1)) * max_chunks;
        let by_chunks = slabs / (grid.n[2] as u64).max(1);
        by_index.min(by_chunks) as usize
    }

    /// Encode `pass` with dispatch `dims` over these fields, in `rec`'s
    /// compute pass.
    pub fn dispatch(
        &self,
        pass: &mut Pass,
        device: &wgpu::Device,
        rec: &mut Recording,
        dims: (u32, u32, u32),
    ) {
        pass.dispatch(
            device,
            &self.kernels,
            &self.field_bg,
            rec.compute_pass(),
            dims,
        );
    }

    /// Encode `pass`'s table fill ([`Pass::dispatch_sight`]) with dispatch
    /// `dims` over these fields, in `rec`'s compute pass.
    pub fn dispatch_sight(
        &self,
        pass: &mut Pass,
        device: &wgpu::Device,
        rec: &mut Recording,
        dims: (u32, u32, u32),
    ) {
        pass.dispatch_sight(
            device,
            &self.kernels,
            &self.field_bg,
            rec.compute_pass(),
            dims,
        );
    }

    /// Encode the copy of `src`'s first field into member `m`'s field.
    pub fn copy_in(&self, enc: &mut wgpu::CommandEncoder, src: &FieldStore, m: usize) {
        for (fc, foff, tc, toff, n) in copies(&src.pieces(0), &self.pieces(m)) {
            enc.copy_buffer_to_buffer(&src.chunks[fc], foff, &self.chunks[tc], toff, n);
        }
    }

    /// The pieces `(chunk, offset in bytes, bytes)` of member `m`'s field, in
    /// voxel order.
    pub fn pieces(&self, m: usize) -> Vec<(usize, u64, u64)> {
        pieces_of(&self.plan, self.voxels, self.members, m)
    }

    /// Write `q` (one field's voxels, in order) as member `m`'s field.
    pub fn write(&self, ctx: &GpuContext, m: usize, q: &[f32]) {
        let mut at = 0usize;
        for (c, off, bytes) in self.pieces(m) {
            let n = (bytes / 4) as usize;
            ctx.queue
                .write_buffer(&self.chunks[c], off, bytemuck::cast_slice(&q[at..at + n]));
            at += n;
        }
    }
}

/// The pieces `(chunk, offset in bytes, bytes)` of member `m`'s field (of
/// `voxels` voxels, `members` of them one after another) under `plan`, in
/// voxel order: a field may straddle chunks, the plan cutting whole z-slabs
/// of the stacked fields.
fn pieces_of(plan: &ChunkPlan, voxels: u64, members: usize, m: usize) -> Vec<(usize, u64, u64)> {
    let total = voxels * members as u64;
    let (mut a, b) = (m as u64 * voxels, (m as u64 + 1) * voxels);
    let mut out = Vec::new();
    while a < b {
        let c = (a / plan.chunk_len) as usize;
        let c_end = (c as u64 * plan.chunk_len + plan.len_of(c, total)).min(b);
        out.push((c, (a - c as u64 * plan.chunk_len) * 4, (c_end - a) * 4));
        a = c_end;
    }
    out
}

/// The copies `(from chunk, from offset, to chunk, to offset, bytes)` that
/// move a field laid out as the pieces `from` into the pieces `to` (the
/// same number of bytes, in voxel order).
fn copies(
    from: &[(usize, u64, u64)],
    to: &[(usize, u64, u64)],
) -> Vec<(usize, u64, usize, u64, u64)> {
    let mut out = Vec::new();
    let (mut i, mut j) = (0, 0);
    let (mut fo, mut to_o) = (0u64, 0u64);
    while i < from.len() && j < to.len() {
        let (fc, foff, fb) = from[i];
        let (tc, toff, tb) = to[j];
        let n = (fb - fo).min(tb - to_o);
        out.push((fc, foff + fo, tc, toff + to_o, n));
        fo += n;
        to_o += n;
        if fo == fb {
            i += 1;
            fo = 0;
        }
        if to_o == tb {
            j += 1;
            to_o = 0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Members that straddle chunks: their pieces cover exactly their
    /// voxels, and the copies from a field alone (chunked otherwise) put
    /// every voxel where the kernels look for it (member_base + index).
    #[test]
    fn members_straddling_chunks_are_laid_out_and_copied_voxel_for_voxel() {
        // 2 x 2 x 5 voxels per field, 3 members: 15 slabs of 4 voxels,
        // chunks of 3 slabs (12 voxels), so fields of 20 voxels straddle.
        let plan = ChunkPlan {
            chunks: 5,
            chunk_len: 12,
        };
        let (voxels, members) = (20u64, 3usize);
        // The source: one field in chunks of 2 slabs (8 voxels).
        let src_plan = ChunkPlan {
            chunks: 3,
            chunk_len: 8,
        };
        let src_pieces = pieces_of(&src_plan, voxels, 1, 0);
        assert_eq!(src_pieces, vec![(0, 0, 32), (1, 0, 32), (2, 0, 16)]);
        let mut dst: Vec<Vec<i64>> = (0..plan.chunks)
            .map(|c| vec![-1; plan.len_of(c, voxels * members as u64) as usize])
            .collect();
        for m in 0..members {
            let pieces = pieces_of(&plan, voxels, members, m);
            // Contiguous, in order, exactly [m n, (m + 1) n).
            let mut next = m as u64 * voxels;
            for &(c, off, bytes) in &pieces {
                assert_eq!(c as u64 * plan.chunk_len + off / 4, next, "{pieces:?}");
                next += bytes / 4;
            }
            assert_eq!(next, (m as u64 + 1) * voxels);
            // Source voxel v of member m holds 100 m + v.
            let src: Vec<Vec<i64>> = src_pieces
                .iter()
                .map(|&(c, _, bytes)| {
                    (0..bytes / 4)
                        .map(|k| 100 * m as i64 + (c as u64 * src_plan.chunk_len + k) as i64)
                        .collect()
                })
                .collect();
            for (fc, foff, tc, toff, n) in copies(&src_pieces, &pieces) {
                let (f, t, n) = ((foff / 4) as usize, (toff / 4) as usize, (n / 4) as usize);
                dst[tc][t..t + n].copy_from_slice(&src[fc][f..f + n]);
            }
        }
        // Arena index i = member_base(m) + v holds 100 m + v.
        for i in 0..voxels * members as u64 {
            let (c, k) = ((i / plan.chunk_len) as usize, (i % plan.chunk_len) as usize);
            let (m, v) = (i / voxels, i % voxels);
            assert_eq!(dst[c][k], (100 * m + v) as i64, "arena voxel {i}");
        }
    }
}
