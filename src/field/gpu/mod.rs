//! The GPU backend: WGSL compute kernels (`shaders/`) own the voxel field and
//! every reduction, through wgpu on Vulkan, Metal, DX12 or GL, hardware or
//! software (llvmpipe).
//!
//! Each kernel is the twin of the CPU function of the same name in
//! [`crate::field::cpu`]: `local_terms`, `deposit`, `error_full`,
//! `subdomain_sums`, `orientation_scores`. The field is f32; every sum is
//! reduced per workgroup in f32 and the partials are summed on the host in f64.
//!
//! Per step the simulation calls [`CoverageField::local_terms`] then
//! [`CoverageField::deposit`]: the deposit is recorded and encoded at the front
//! of the next command buffer, so a step costs one submission and one small
//! read-back (the per-agent partials and the sums of the subdomains the deposit
//! touched). `E` is kept per subdomain on the host: each step re-sums every
//! subdomain the deposit touched from the field (no incremental drift), and
//! the subdomains are added in a fixed pairwise tree, so `E/E0` stays
//! meaningful to 1e-10 and below and is a function of `Q` alone (a run resumed
//! from a saved field continues with the same `E`, bit for bit, on the same
//! device). Buffers are persistent and only grow; pipelines are built once.
//!
//! Grids larger than the adapter's `max_storage_buffer_binding_size` are split
//! into chunk buffers of whole z-slabs bound side by side (see [`source`]); a
//! grid that needs more bindings than the adapter has, or more memory than it
//! can allocate, is refused up front with the numbers.

mod adapter;
pub mod layout;
pub mod source;

use std::borrow::Cow;
use std::sync::{Arc, Mutex};

pub use adapter::{list_adapters, probe, AdapterDesc, AdapterSelector};

use self::layout::{
    AgentRec, BallRec, CandRec, GridUniform, ItemParams, ListParams, OrientParams, SubStat,
};
use self::source::{kernel_source, Kernel};
use super::{
    AgentView, BackendInfo, Ball, CoverageField, Grid, StepTerms, SubdomainSum, Subdomains,
};
use crate::error::Error;
use crate::model::coverage::LocalIntegrals;
use crate::model::quadrature::Quadrature;
use crate::model::sensing::Sensor;

/// Invocations per workgroup (`WG` in shaders/common.wgsl).
const WG: u64 = 256;
/// Storage buffers a kernel binds besides the field chunks (at most).
const KERNEL_STORAGE_BUFFERS: u32 = 3;
/// Largest piece of the field copied back at once by `read_field`.
const READ_PIECE: u64 = 32 << 20;

/// Tuning knobs of [`GpuField::with_options`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct GpuOptions {
    /// Cap on the bytes of one field binding, below the adapter's
    /// `max_storage_buffer_binding_size` (tests force the chunked path with it).
    pub max_binding_bytes: Option<u64>,
}

/// How the field is split into chunk buffers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ChunkPlan {
    /// Number of chunk buffers (bindings).
    pub chunks: usize,
    /// Voxels per chunk (a whole number of z-slabs; the last chunk may be shorter).
    pub chunk_len: u64,
}

impl ChunkPlan {
    /// The split of `grid` into bindings of at most `max_binding` bytes, refused
    /// when it needs more than `max_chunks` bindings or a z-slab is too large.
    pub fn new(grid: &Grid, max_binding: u64, max_chunks: usize) -> Result<ChunkPlan, Error> {
        let slab = (grid.n[0] * grid.n[1]) as u64;
        let total = grid.len() as u64;
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        if slab * 4 > max_binding {
            return Err(Error::Gpu(format!(
                "one z-slab of the field ({}×{} f32 = {} bytes) exceeds the adapter's largest \
                 storage binding ({max_binding} bytes)",
                grid.n[0],
                grid.n[1],
                slab * 4
            )));
        }
        let slabs = (max_binding / (slab * 4)).min(grid.n[2] as u64).max(1);
        let chunk_len = slabs * slab;
        let chunks = total.div_ceil(chunk_len) as usize;
        if chunks > max_chunks {
            return Err(Error::Gpu(format!(
                "the field ({}×{}×{} f32 = {:.2} GiB) needs {chunks} storage bindings of at most \
                 {max_binding} bytes, the adapter allows {max_chunks}",
                grid.n[0],
                grid.n[1],
                grid.n[2],
                gib(total * 4)
            )));
        }
        Ok(ChunkPlan { chunks, chunk_len })
    }

    /// Voxels in chunk `c` of a field of `total` voxels.
    fn len_of(&self, c: usize, total: u64) -> u64 {
        (total - c as u64 * self.chunk_len).min(self.chunk_len)
    }
}

/// Errors the device reported outside any error scope, and device loss.
#[derive(Default)]
struct Sink {
    errors: Mutex<Vec<String>>,
    lost: Mutex<Option<String>>,
}

/// A buffer that only grows.
struct GrowBuf {
    buf: wgpu::Buffer,
    usage: wgpu::BufferUsages,
    label: &'static str,
}

impl GrowBuf {
    fn new(device: &wgpu::Device, label: &'static str, usage: wgpu::BufferUsages) -> GrowBuf {
        GrowBuf {
            buf: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: 256,
                usage,
                mapped_at_creation: false,
            }),
            usage,
            label,
        }
    }

    /// Make room for `size` bytes; `true` when the buffer was replaced.
    fn ensure(&mut self, device: &wgpu::Device, size: u64, limit: u64) -> Result<bool, Error> {
        if size <= self.buf.size() {
            return Ok(false);
        }
        if size > limit {
            return Err(Error::Gpu(format!(
                "buffer {} needs {size} bytes, the adapter allows {limit}",
                self.label
            )));
        }
        let new = size.next_power_of_two().clamp(256, limit.max(size));
        self.buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(self.label),
            size: new,
            usage: self.usage,
            mapped_at_creation: false,
        });
        Ok(true)
    }
}

/// One kernel: its pipeline and the resources of its bind group 0
/// (binding 0 the uniform parameters, bindings 1.. storage buffers).
struct Pass {
    kernel: Kernel,
    pipeline: wgpu::ComputePipeline,
    bgl: wgpu::BindGroupLayout,
    params: wgpu::Buffer,
    bufs: Vec<GrowBuf>,
    bind_group: Option<wgpu::BindGroup>,
}

impl Pass {
    /// Make room for `size` bytes in storage buffer `i` (binding `i + 1`).
    fn ensure(
        &mut self,
        device: &wgpu::Device,
        i: usize,
        size: u64,
        limit: u64,
    ) -> Result<(), Error> {
        if self.bufs[i].ensure(device, size, limit)? {
            self.bind_group = None;
        }
        Ok(())
    }

    fn bind_group(&mut self, device: &wgpu::Device) -> wgpu::BindGroup {
        if let Some(bg) = &self.bind_group {
            return bg.clone();
        }
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: self.params.as_entire_binding(),
        }];
        for (i, b) in self.bufs.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: i as u32 + 1,
                resource: b.buf.as_entire_binding(),
            });
        }
        let bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(self.kernel.entry()),
            layout: &self.bgl,
            entries: &entries,
        });
        self.bind_group = Some(bg.clone());
        bg
    }
}

/// A deposit recorded but not yet encoded.
struct Pending {
    n_agents: u32,
    wg: u32,
    /// Subdomains the deposit boxes touch, re-summed after it.
    touched: Vec<u32>,
    /// Dispatch of the re-sum.
    dims: (u32, u32),
}

/// Pairwise sums of the per-subdomain errors, as a complete binary tree: an
/// update costs O(log M) and the total depends only on the current leaves (not
/// on the history of updates), so a run resumed from `Q` gives the same `E`
/// bit for bit, and the sum of non-negative terms keeps its relative precision.
#[derive(Clone, Debug, Default)]
struct SumTree {
    leaves: usize,
    t: Vec<f64>,
}

impl SumTree {
    fn new(n: usize) -> SumTree {
        let leaves = n.next_power_of_two().max(1);
        SumTree {
            leaves,
            t: vec![0.0; 2 * leaves],
        }
    }

    fn set(&mut self, i: usize, v: f64) {
        let mut k = self.leaves + i;
        self.t[k] = v;
        while k > 1 {
            k /= 2;
            self.t[k] = self.t[2 * k] + self.t[2 * k + 1];
        }
    }

    /// Set every leaf at once (O(M)).
    fn rebuild(&mut self, v: &[f64]) {
        self.t[self.leaves..self.leaves + v.len()].copy_from_slice(v);
        for k in (1..self.leaves).rev() {
            self.t[k] = self.t[2 * k] + self.t[2 * k + 1];
        }
    }

    fn total(&self) -> f64 {
        self.t[1]
    }
}

/// The GPU field backend.
pub struct GpuField {
    grid: Grid,
    target: f64,
    subs: Subdomains,
    adapter: AdapterDesc,
    device: wgpu::Device,
    queue: wgpu::Queue,
    sink: Arc<Sink>,
    limits: wgpu::Limits,
    plan: ChunkPlan,
    chunks: Vec<wgpu::Buffer>,
    field_bg: wgpu::BindGroup,
    lt: Pass,
    dep: Pass,
    err: Pass,
    sums: Pass,
    orient: Pass,
    staging: GrowBuf,
    /// Per subdomain: `Σ h(C* − Q)`, `Σ_{Q<C*} Q`, `#{Q < C*}` (no `h³`).
    sub_e: Vec<f64>,
    sub_uq: Vec<f64>,
    sub_un: Vec<u32>,
    e_sum: SumTree,
    pending: Option<Pending>,
    mark: Vec<u32>,
    epoch: u32,
    /// The quadrature of the gradient terms.
    quadrature: Quadrature,
}

fn gpu_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::Gpu(format!("{what}: {e}"))
}

fn storage_entry(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// Workgroups per item for a box of `nb` voxels, at most `cap`.
fn wg_for(nb: u64, cap: u64) -> u32 {
    nb.div_ceil(WG).clamp(1, cap) as u32
}

/// A 2-D dispatch of `n` workgroups with at most `max_dim` along x.
fn dims_for(n: usize, max_dim: u32) -> (u32, u32) {
    let x = (n as u64).clamp(1, max_dim as u64);
    (x as u32, (n as u64).div_ceil(x).max(1) as u32)
}

impl GpuField {
    /// A GPU field on `grid` with target `C*`, subdomains of `subdomain_side`
    /// voxels (must divide every count), and an optional initial `Q`
    /// (`(nz, ny, nx)`, C order; zero when `None`), on the adapter `selector`
    /// picks (see [`AdapterSelector`]).
    pub fn new(
        grid: Grid,
        target: f64,
        subdomain_side: usize,
        initial: Option<Vec<f32>>,
        selector: &AdapterSelector,
    ) -> Result<GpuField, Error> {
        GpuField::with_options(
            grid,
            target,
            subdomain_side,
            initial,
            selector,
            &GpuOptions::default(),
        )
    }

    /// [`GpuField::new`] with tuning knobs.
    pub fn with_options(
        grid: Grid,
        target: f64,
        subdomain_side: usize,
        initial: Option<Vec<f32>>,
        selector: &AdapterSelector,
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
        let (_instance, adapter) = adapter::select(selector)?;
        let desc = adapter::describe(&adapter);
        let limits = adapter.limits();
        if limits.max_compute_invocations_per_workgroup < WG as u32
            || limits.max_compute_workgroup_size_x < WG as u32
            || limits.max_compute_workgroup_storage_size < 8192
        {
            return Err(Error::Gpu(format!(
                "adapter {} cannot run workgroups of {WG} invocations with 8 KiB of shared memory",
                desc.label()
            )));
        }
        let mut max_binding = limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size);
        if let Some(cap) = options.max_binding_bytes {
            max_binding = max_binding.min(cap);
        }
        let max_chunks = limits
            .max_storage_buffers_per_shader_stage
            .saturating_sub(KERNEL_STORAGE_BUFFERS)
            .min(limits.max_bindings_per_bind_group.saturating_sub(1))
            as usize;
        let plan = ChunkPlan::new(&grid, max_binding, max_chunks)?;

        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("covsim"),
            required_limits: limits.clone(),
            memory_hints: wgpu::MemoryHints::Performance,
            ..Default::default()
        }))
        .map_err(|e| gpu_err(&format!("opening {}", desc.label()), e))?;
        let sink = Arc::new(Sink::default());
        {
            let s = sink.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                if let Ok(mut v) = s.errors.lock() {
                    v.push(e.to_string());
                }
            }));
            let s = sink.clone();
            device.set_device_lost_callback(move |reason, msg| {
                if reason != wgpu::DeviceLostReason::Destroyed {
                    if let Ok(mut l) = s.lost.lock() {
                        *l = Some(format!("{reason:?}: {msg}"));
                    }
                }
            });
        }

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
                 on {}: {e}",
                grid.n[0],
                grid.n[1],
                grid.n[2],
                (total * 4) as f64 / (1u64 << 30) as f64,
                plan.chunks,
                (plan.chunk_len * 4) >> 20,
                desc.label()
            )));
        }
        if let Some(q) = &initial {
            for (c, buf) in chunks.iter().enumerate() {
                let a = c as u64 * plan.chunk_len;
                let b = a + plan.len_of(c, total);
                queue.write_buffer(buf, 0, bytemuck::cast_slice(&q[a as usize..b as usize]));
            }
        }
        let grid_u = GridUniform::new(&grid, target, side);
        let grid_buf = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("covsim grid"),
            size: std::mem::size_of::<GridUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        queue.write_buffer(&grid_buf, 0, bytemuck::bytes_of(&grid_u));

        let mut field_entries = vec![uniform_entry(0)];
        for c in 0..plan.chunks {
            field_entries.push(storage_entry(c as u32 + 1, false));
        }
        let field_bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("covsim field"),
            entries: &field_entries,
        });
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
            layout: &field_bgl,
            entries: &entries,
        });

        let val = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let chunk_len = plan.chunk_len as u32;
        let make = |kernel: Kernel, params_size: usize, bufs: &[(&'static str, bool)]| -> Pass {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(kernel.entry()),
                source: wgpu::ShaderSource::Wgsl(Cow::Owned(kernel_source(
                    kernel,
                    plan.chunks,
                    chunk_len,
                ))),
            });
            let mut layout_entries = vec![uniform_entry(0)];
            for (i, &(_, read_only)) in bufs.iter().enumerate() {
                layout_entries.push(storage_entry(i as u32 + 1, read_only));
            }
            let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(kernel.entry()),
                entries: &layout_entries,
            });
            let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(kernel.entry()),
                bind_group_layouts: &[Some(&bgl), Some(&field_bgl)],
                immediate_size: 0,
            });
            let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(kernel.entry()),
                layout: Some(&layout),
                module: &module,
                entry_point: Some(kernel.entry()),
                compilation_options: Default::default(),
                cache: None,
            });
            let params = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(kernel.entry()),
                size: params_size as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let bufs = bufs
                .iter()
                .map(|&(label, read_only)| {
                    let usage = wgpu::BufferUsages::STORAGE
                        | if read_only {
                            wgpu::BufferUsages::COPY_DST
                        } else {
                            wgpu::BufferUsages::COPY_SRC
                        };
                    GrowBuf::new(&device, label, usage)
                })
                .collect();
            Pass {
                kernel,
                pipeline,
                bgl,
                params,
                bufs,
                bind_group: None,
            }
        };
        let item = std::mem::size_of::<ItemParams>();
        let list = std::mem::size_of::<ListParams>();
        let lt = make(
            Kernel::LocalTerms,
            item,
            &[
                ("local_terms agents", true),
                ("local_terms balls", true),
                ("local_terms partials", false),
            ],
        );
        let dep = make(Kernel::Deposit, item, &[("deposit agents", true)]);
        let err = make(
            Kernel::ErrorFull,
            list,
            &[("error_full list", true), ("error_full stats", false)],
        );
        let sums = make(
            Kernel::SubdomainSums,
            list,
            &[
                ("subdomain_sums list", true),
                ("subdomain_sums balls", true),
                ("subdomain_sums stats", false),
            ],
        );
        let orient = make(
            Kernel::OrientationScores,
            std::mem::size_of::<OrientParams>(),
            &[
                ("orientation_scores candidates", true),
                ("orientation_scores balls", true),
                ("orientation_scores partials", false),
            ],
        );
        if let Some(e) = pollster::block_on(val.pop()) {
            return Err(gpu_err(
                &format!("building the kernels on {}", desc.label()),
                e,
            ));
        }
        let staging = GrowBuf::new(
            &device,
            "covsim readback",
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        );
        let subs = Subdomains::new(&grid, side);
        let m = subs.len();
        let mut f = GpuField {
            grid,
            target,
            subs,
            adapter: desc,
            device,
            queue,
            sink,
            limits,
            plan,
            chunks,
            field_bg,
            lt,
            dep,
            err,
            sums,
            orient,
            staging,
            sub_e: vec![0.0; m],
            sub_uq: vec![0.0; m],
            sub_un: vec![0; m],
            e_sum: SumTree::new(m),
            pending: None,
            mark: vec![0; m],
            epoch: 0,
            quadrature: Quadrature::default(),
        };
        f.recompute_error()?;
        Ok(f)
    }

    /// The adapter this field runs on.
    pub fn adapter(&self) -> &AdapterDesc {
        &self.adapter
    }

    /// How the field is split into bindings.
    pub fn chunk_plan(&self) -> ChunkPlan {
        self.plan
    }

    /// Largest storage binding this device accepts.
    fn binding_limit(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// Device loss or an error the device reported, as an [`Error::Gpu`].
    fn check(&self) -> Result<(), Error> {
        if let Some(l) = self.sink.lost.lock().ok().and_then(|l| l.clone()) {
            return Err(Error::Gpu(format!(
                "device {} lost: {l}",
                self.adapter.label()
            )));
        }
        if let Ok(mut v) = self.sink.errors.lock() {
            if !v.is_empty() {
                let msg = v.join("; ");
                v.clear();
                return Err(Error::Gpu(format!("{}: {msg}", self.adapter.label())));
            }
        }
        Ok(())
    }

    fn encoder(&self) -> wgpu::CommandEncoder {
        self.device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("covsim step"),
            })
    }

    /// Encode `pass` with dispatch `(x, y, z)`.
    fn dispatch(
        device: &wgpu::Device,
        field_bg: &wgpu::BindGroup,
        enc: &mut wgpu::CommandEncoder,
        pass: &mut Pass,
        (x, y, z): (u32, u32, u32),
    ) {
        let bg = pass.bind_group(device);
        let mut cp = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some(pass.kernel.entry()),
            timestamp_writes: None,
        });
        cp.set_pipeline(&pass.pipeline);
        cp.set_bind_group(0, &bg, &[]);
        cp.set_bind_group(1, field_bg, &[]);
        cp.dispatch_workgroups(x, y, z);
    }

    /// Encode the recorded deposit, and with `refresh` the re-sum of the
    /// subdomains it touched; returns those subdomains when re-summed.
    fn encode_pending(
        &mut self,
        enc: &mut wgpu::CommandEncoder,
        refresh: bool,
    ) -> Option<Vec<u32>> {
        let p = self.pending.take()?;
        Self::dispatch(
            &self.device,
            &self.field_bg,
            enc,
            &mut self.dep,
            (p.wg, p.n_agents, 1),
        );
        if !refresh || p.touched.is_empty() {
            return None;
        }
        Self::dispatch(
            &self.device,
            &self.field_bg,
            enc,
            &mut self.err,
            (p.dims.0, p.dims.1, 1),
        );
        Some(p.touched)
    }

    /// Submit `enc` after copying the re-summed subdomains and `query`
    /// (`bytes` of a buffer) to the read-back buffer; wait; apply the re-sums
    /// and return the query's bytes.
    fn finish(
        &mut self,
        mut enc: wgpu::CommandEncoder,
        touched: Option<Vec<u32>>,
        query: Option<(wgpu::Buffer, u64)>,
    ) -> Result<Vec<u8>, Error> {
        let rb = touched.as_ref().map_or(0, |t| t.len() as u64 * 16);
        let off = rb.div_ceil(256) * 256;
        let qb = query.as_ref().map_or(0, |q| q.1);
        let total = off + qb;
        if total > 0 {
            let limit = self.limits.max_buffer_size;
            self.staging.ensure(&self.device, total, limit)?;
            if rb > 0 {
                enc.copy_buffer_to_buffer(&self.err.bufs[1].buf, 0, &self.staging.buf, 0, rb);
            }
            if let Some((buf, bytes)) = &query {
                if *bytes > 0 {
                    enc.copy_buffer_to_buffer(buf, 0, &self.staging.buf, off, *bytes);
                }
            }
        }
        self.queue.submit([enc.finish()]);
        let bytes = if total > 0 {
            self.read_staging(total)?
        } else {
            self.device
                .poll(wgpu::PollType::wait_indefinitely())
                .map_err(|e| gpu_err("waiting for the device", e))?;
            Vec::new()
        };
        self.check()?;
        if let Some(t) = touched {
            let stats: Vec<SubStat> = bytemuck::pod_collect_to_vec(&bytes[..rb as usize]);
            self.apply_stats(&t, &stats);
        }
        Ok(if qb > 0 {
            bytes[off as usize..total as usize].to_vec()
        } else {
            Vec::new()
        })
    }

    /// Map the first `size` bytes of the read-back buffer and copy them out.
    fn read_staging(&self, size: u64) -> Result<Vec<u8>, Error> {
        Self::read_buffer(&self.device, &self.staging.buf, size)
    }

    fn read_buffer(device: &wgpu::Device, buf: &wgpu::Buffer, size: u64) -> Result<Vec<u8>, Error> {
        let slice = buf.slice(0..size);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| gpu_err("waiting for the device", e))?;
        rx.recv()
            .map_err(|e| gpu_err("reading back", e))?
            .map_err(|e| gpu_err("mapping the read-back buffer", e))?;
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| gpu_err("mapping the read-back buffer", e))?;
            view.to_vec()
        };
        buf.unmap();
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

    /// Submit the recorded deposit, if any, with its re-sum.
    fn flush(&mut self) -> Result<(), Error> {
        if self.pending.is_none() {
            return Ok(());
        }
        let mut enc = self.encoder();
        let touched = self.encode_pending(&mut enc, true);
        self.finish(enc, touched, None).map(|_| ())
    }

    fn next_epoch(&mut self) -> u32 {
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.mark.iter_mut().for_each(|m| *m = 0);
            self.epoch = 1;
        }
        self.epoch
    }

    /// Subdomains meeting any of the voxel boxes `[b0, b0 + bn)`.
    fn subdomains_of_boxes(&mut self, boxes: &[([u32; 3], [u32; 3])]) -> Vec<u32> {
        let ep = self.next_epoch();
        let side = self.subs.side as u32;
        let m = self.subs.m;
        let mut out = Vec::new();
        for &(b0, bn) in boxes {
            if bn.contains(&0) {
                continue;
            }
            let lo: [u32; 3] = std::array::from_fn(|a| b0[a] / side);
            let hi: [u32; 3] = std::array::from_fn(|a| (b0[a] + bn[a] - 1) / side);
            for sz in lo[2]..=hi[2] {
                for sy in lo[1]..=hi[1] {
                    for sx in lo[0]..=hi[0] {
                        let j = ((sz as usize * m[1] + sy as usize) * m[0]) + sx as usize;
                        if self.mark[j] != ep {
                            self.mark[j] = ep;
                            out.push(j as u32);
                        }
                    }
                }
            }
        }
        out
    }

    /// Subdomains with a voxel centre possibly inside one of `balls`.
    fn subdomains_of_balls(&mut self, balls: &[Ball]) -> Vec<u32> {
        let ep = self.next_epoch();
        let g = &self.grid;
        let side = self.subs.side;
        let m = self.subs.m;
        let l = side as f64 * g.h;
        let mut out = Vec::new();
        for b in balls {
            let mut lo = [0usize; 3];
            let mut hi = [0usize; 3];
            let mut empty = false;
            for a in 0..3 {
                match g.span(a, b.centre[a] - b.radius, b.centre[a] + b.radius) {
                    Some((i0, i1)) => {
                        lo[a] = i0 / side;
                        hi[a] = i1 / side;
                    }
                    None => empty = true,
                }
            }
            if empty {
                continue;
            }
            for sz in lo[2]..=hi[2] {
                for sy in lo[1]..=hi[1] {
                    for sx in lo[0]..=hi[0] {
                        // Distance from the centre to the box of the subdomain's voxel centres.
                        let d2: f64 = [sx, sy, sz]
                            .iter()
                            .zip(g.min.iter().zip(&b.centre))
                            .map(|(&s, (&lo, &c))| {
                                let c0 = lo + s as f64 * l + 0.5 * g.h;
                                let c1 = c0 + l - g.h;
                                let d = (c0 - c).max(c - c1).max(0.0);
                                d * d
                            })
                            .sum();
                        if d2 > b.radius * b.radius * (1.0 + 1e-9) + 1e-9 {
                            continue;
                        }
                        let j = (sz * m[1] + sy) * m[0] + sx;
                        if self.mark[j] != ep {
                            self.mark[j] = ep;
                            out.push(j as u32);
                        }
                    }
                }
            }
        }
        out
    }

    /// Upload `data` to storage buffer `i` of `pass`, growing it.
    fn upload<T: bytemuck::Pod>(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        limit: u64,
        pass: &mut Pass,
        i: usize,
        data: &[T],
    ) -> Result<(), Error> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        pass.ensure(device, i, bytes.len() as u64, limit)?;
        if !bytes.is_empty() {
            queue.write_buffer(&pass.bufs[i].buf, 0, bytes);
        }
        Ok(())
    }

    fn voxels_per_sub(&self) -> f64 {
        let s = self.subs.side as f64;
        s * s * s
    }
}

impl CoverageField for GpuField {
    fn info(&self) -> BackendInfo {
        BackendInfo {
            backend: super::Backend::Gpu,
            adapter: self.adapter.label(),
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
        self.check()?;
        let n = views.len();
        let max_dim = self.limits.max_compute_workgroups_per_dimension;
        if n > max_dim as usize {
            return Err(Error::Gpu(format!(
                "{n} agents exceed the dispatch limit {max_dim}"
            )));
        }
        let mut enc = self.encoder();
        let touched = self.encode_pending(&mut enc, true);
        let mut query = None;
        let mut wg = 1u32;
        if n > 0 {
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
            wg = wg_for(nb, 256);
            let limit = self.binding_limit();
            let (d, q) = (&self.device, &self.queue);
            Self::upload(d, q, limit, &mut self.lt, 0, &recs)?;
            Self::upload(d, q, limit, &mut self.lt, 1, &balls)?;
            let pbytes = n as u64 * wg as u64 * 32;
            self.lt.ensure(d, 2, pbytes, limit)?;
            let params = ItemParams {
                n_items: n as u32,
                wg_per_item: wg,
                dt: 0.0,
                quadrature: self.quadrature.code(),
            };
            q.write_buffer(&self.lt.params, 0, bytemuck::bytes_of(&params));
            Self::dispatch(d, &self.field_bg, &mut enc, &mut self.lt, (wg, n as u32, 1));
            query = Some((self.lt.bufs[2].buf.clone(), pbytes));
        }
        let bytes = self.finish(enc, touched, query)?;
        let part: Vec<f32> = bytemuck::pod_collect_to_vec(&bytes);
        let v = self.grid.cell_volume();
        let agents = (0..n)
            .map(|a| {
                let mut s = [0f64; 8];
                for p in part[a * wg as usize * 8..(a + 1) * wg as usize * 8].chunks_exact(8) {
                    for (acc, &x) in s.iter_mut().zip(p) {
                        *acc += x as f64;
                    }
                }
                LocalIntegrals {
                    grad_p: [s[0], s[1], s[2]],
                    d_theta: s[3],
                    d_psi: s[4],
                    a0: s[5],
                    h1_s: s[6],
                }
                .scaled(v)
            })
            .collect();
        Ok(StepTerms {
            agents,
            error: self.e_sum.total() * v,
        })
    }

    fn deposit(&mut self, sensors: &[Sensor], dt: f64) -> Result<(), Error> {
        self.check()?;
        if self.pending.is_some() {
            self.flush()?;
        }
        let n = sensors.len();
        if n == 0 {
            return Ok(());
        }
        let max_dim = self.limits.max_compute_workgroups_per_dimension;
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
        let wg = wg_for(nb, 256);
        let boxes: Vec<_> = recs.iter().map(|r| (r.b0, r.bn)).collect();
        let touched = self.subdomains_of_boxes(&boxes);
        let dims = dims_for(touched.len(), max_dim);
        let limit = self.binding_limit();
        let (d, q) = (&self.device, &self.queue);
        Self::upload(d, q, limit, &mut self.dep, 0, &recs)?;
        q.write_buffer(
            &self.dep.params,
            0,
            bytemuck::bytes_of(&ItemParams {
                n_items: n as u32,
                wg_per_item: wg,
                dt: dt as f32,
                // Unused by deposit.
                quadrature: 0,
            }),
        );
        if !touched.is_empty() {
            Self::upload(d, q, limit, &mut self.err, 0, &touched)?;
            self.err.ensure(d, 1, touched.len() as u64 * 16, limit)?;
            q.write_buffer(
                &self.err.params,
                0,
                bytemuck::bytes_of(&ListParams {
                    n_list: touched.len() as u32,
                    use_list: 1,
                    x_groups: dims.0,
                    n_balls: 0,
                }),
            );
        }
        self.pending = Some(Pending {
            n_agents: n as u32,
            wg,
            touched,
            dims,
        });
        Ok(())
    }

    fn recompute_error(&mut self) -> Result<f64, Error> {
        self.check()?;
        let mut enc = self.encoder();
        // The full pass below re-sums every subdomain: no separate re-sum.
        let _ = self.encode_pending(&mut enc, false);
        let m = self.subs.len();
        let dims = dims_for(m, self.limits.max_compute_workgroups_per_dimension);
        let limit = self.binding_limit();
        let sbytes = m as u64 * 16;
        self.err.ensure(&self.device, 1, sbytes, limit)?;
        self.queue.write_buffer(
            &self.err.params,
            0,
            bytemuck::bytes_of(&ListParams {
                n_list: m as u32,
                use_list: 0,
                x_groups: dims.0,
                n_balls: 0,
            }),
        );
        Self::dispatch(
            &self.device,
            &self.field_bg,
            &mut enc,
            &mut self.err,
            (dims.0, dims.1, 1),
        );
        let buf = self.err.bufs[1].buf.clone();
        let bytes = self.finish(enc, None, Some((buf, sbytes)))?;
        let stats: Vec<SubStat> = bytemuck::pod_collect_to_vec(&bytes);
        for (j, s) in stats.iter().enumerate() {
            self.sub_e[j] = s.e as f64;
            self.sub_uq[j] = s.under_q as f64;
            self.sub_un[j] = s.under;
        }
        self.e_sum.rebuild(&self.sub_e);
        Ok(self.e_sum.total() * self.grid.cell_volume())
    }

    fn subdomain_sums(&mut self, balls: &[Ball]) -> Result<Vec<SubdomainSum>, Error> {
        self.check()?;
        let mut enc = self.encoder();
        let touched = self.encode_pending(&mut enc, true);
        let list = self.subdomains_of_balls(balls);
        let mut query = None;
        if !list.is_empty() {
            let dims = dims_for(list.len(), self.limits.max_compute_workgroups_per_dimension);
            let recs: Vec<BallRec> = balls.iter().map(|b| BallRec::new(&self.grid, b)).collect();
            let limit = self.binding_limit();
            let (d, q) = (&self.device, &self.queue);
            Self::upload(d, q, limit, &mut self.sums, 0, &list)?;
            Self::upload(d, q, limit, &mut self.sums, 1, &recs)?;
            let sbytes = list.len() as u64 * 16;
            self.sums.ensure(d, 2, sbytes, limit)?;
            q.write_buffer(
                &self.sums.params,
                0,
                bytemuck::bytes_of(&ListParams {
                    n_list: list.len() as u32,
                    use_list: 1,
                    x_groups: dims.0,
                    n_balls: recs.len() as u32,
                }),
            );
            Self::dispatch(
                d,
                &self.field_bg,
                &mut enc,
                &mut self.sums,
                (dims.0, dims.1, 1),
            );
            query = Some((self.sums.bufs[2].buf.clone(), sbytes));
        }
        let bytes = self.finish(enc, touched, query)?;
        let stats: Vec<SubStat> = bytemuck::pod_collect_to_vec(&bytes);
        let mut uq = self.sub_uq.clone();
        let mut un = self.sub_un.clone();
        for (&j, s) in list.iter().zip(&stats) {
            uq[j as usize] = s.under_q as f64;
            un[j as usize] = s.under;
        }
        let (c, v, nv) = (self.target, self.grid.cell_volume(), self.voxels_per_sub());
        Ok(uq
            .iter()
            .zip(&un)
            .map(|(&q, &u)| SubdomainSum {
                covered: (q + (nv - u as f64) * c) * v,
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
        self.check()?;
        let mut enc = self.encoder();
        let touched = self.encode_pending(&mut enc, true);
        let n = candidates.len();
        let mut query = None;
        let rec = AgentRec::new(&self.grid, sensor, 0, 0);
        let wg = wg_for(rec.box_len(), 64);
        if n > 0 {
            let max_dim = self.limits.max_compute_workgroups_per_dimension;
            let (y, z) = dims_for(n, max_dim);
            if z > max_dim {
                return Err(Error::Gpu(format!(
                    "{n} candidate orientations are too many"
                )));
            }
            let cands: Vec<CandRec> = candidates
                .iter()
                .map(|&(t, p)| CandRec::new(t, p))
                .collect();
            let mut brecs: Vec<BallRec> =
                balls.iter().map(|b| BallRec::new(&self.grid, b)).collect();
            let n_balls = brecs.len() as u32;
            if brecs.is_empty() {
                brecs.push(BallRec::default());
            }
            let limit = self.binding_limit();
            let (d, q) = (&self.device, &self.queue);
            Self::upload(d, q, limit, &mut self.orient, 0, &cands)?;
            Self::upload(d, q, limit, &mut self.orient, 1, &brecs)?;
            let pbytes = n as u64 * wg as u64 * 4;
            self.orient.ensure(d, 2, pbytes, limit)?;
            q.write_buffer(
                &self.orient.params,
                0,
                bytemuck::bytes_of(&OrientParams {
                    agent: rec,
                    n_cand: n as u32,
                    wg_per_cand: wg,
                    y_groups: y,
                    n_balls,
                }),
            );
            Self::dispatch(d, &self.field_bg, &mut enc, &mut self.orient, (wg, y, z));
            query = Some((self.orient.bufs[2].buf.clone(), pbytes));
        }
        let bytes = self.finish(enc, touched, query)?;
        let part: Vec<f32> = bytemuck::pod_collect_to_vec(&bytes);
        let v = self.grid.cell_volume();
        Ok((0..n)
            .map(|c| {
                part[c * wg as usize..(c + 1) * wg as usize]
                    .iter()
                    .map(|&x| x as f64)
                    .sum::<f64>()
                    * v
            })
            .collect())
    }

    fn read_field(&mut self) -> Result<Vec<f32>, Error> {
        self.check()?;
        self.flush()?;
        let total = self.grid.len() as u64;
        let piece = READ_PIECE.min(self.plan.chunk_len * 4);
        let tmp = self.device.create_buffer(&wgpu::BufferDescriptor {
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
                let mut enc = self.encoder();
                enc.copy_buffer_to_buffer(chunk, off, &tmp, 0, len);
                self.queue.submit([enc.finish()]);
                let data = Self::read_buffer(&self.device, &tmp, len)?;
                out.extend(bytemuck::pod_collect_to_vec::<u8, f32>(&data));
                off += len;
            }
        }
        self.check()?;
        Ok(out)
    }
}

/// For tests: the selector of any adapter (software included) when wgpu sees
/// one. Without one it prints why the test skips and returns `None`, unless
/// `COVSIM_REQUIRE_GPU=1`, when it panics (CI runs the GPU tests on lavapipe
/// and must not skip them silently).
pub fn test_adapter_or_skip() -> Option<AdapterSelector> {
    let sel = AdapterSelector::any();
    match probe(&sel) {
        Ok(d) => {
            eprintln!("GPU tests run on {d}");
            Some(sel)
        }
        Err(e) => {
            if std::env::var("COVSIM_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                panic!("COVSIM_REQUIRE_GPU=1 but no GPU adapter: {e}");
            }
            eprintln!("skipping GPU test (set COVSIM_REQUIRE_GPU=1 to fail instead): {e}");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunk_plan_splits_by_slabs_and_refuses() {
        let g = Grid {
            min: [0.0; 3],
            h: 1.0,
            n: [10, 10, 10],
        };
        let p = ChunkPlan::new(&g, 4 * 100 * 3, 8).unwrap();
        assert_eq!(
            p,
            ChunkPlan {
                chunks: 4,
                chunk_len: 300
            }
        );
        assert_eq!(p.len_of(3, 1000), 100);
        let one = ChunkPlan::new(&g, 1 << 20, 8).unwrap();
        assert_eq!(
            one,
            ChunkPlan {
                chunks: 1,
                chunk_len: 1000
            }
        );
        let e = ChunkPlan::new(&g, 4 * 100 * 3, 3).unwrap_err().to_string();
        assert!(
            e.contains("needs 4 storage bindings") && e.contains("allows 3"),
            "{e}"
        );
        let e = ChunkPlan::new(&g, 399, 8).unwrap_err().to_string();
        assert!(e.contains("400 bytes"), "{e}");
    }

    #[test]
    fn field_is_send() {
        fn send<T: Send>() {}
        send::<GpuField>();
    }

    #[test]
    fn sum_tree_total_is_history_free() {
        let v: Vec<f64> = (0..37).map(|i| 1e6 / (1.0 + i as f64).powi(7)).collect();
        let mut a = SumTree::new(v.len());
        a.rebuild(&v);
        let mut b = SumTree::new(v.len());
        for (i, &x) in v.iter().enumerate().rev() {
            b.set(i, x + 1.0);
            b.set(i, x);
        }
        assert_eq!(a.total().to_bits(), b.total().to_bits());
        let exact: f64 = v.iter().sum();
        assert!((a.total() - exact).abs() <= 1e-15 * exact);
        a.set(3, 0.0);
        assert!((a.total() - (exact - v[3])).abs() <= 1e-15 * exact);
    }
}
