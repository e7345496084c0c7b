//! The GPU context: one device and queue, the adapter's limits, the error
//! sink and the compiled kernels, created once and shared (`Arc`) by any
//! number of [`GpuField`](super::GpuField)s; and the [`Recording`] that
//! gathers the work of several fields into one submission with one read-back.
//!
//! A query on a field is split in two (as vello records its GPU work before it
//! runs it): `encode_*` uploads the field's records, appends its dispatches to
//! a [`Recording`] and asks for the bytes it will need back; after
//! [`Recording::submit`] (one `queue.submit`, one mapped read-back buffer for
//! every request) `collect_*` turns those bytes into results. The trait
//! methods of [`CoverageField`](crate::field::CoverageField) are a recording
//! with one field in it, so a field gives the same bits alone and batched.
//! A recording can also be [`Recording::finish`]ed on one thread and
//! submitted with others, from other threads, in one
//! [`GpuContext::submit_all`] (the GPU batch: `super::batch`).
//!
//! Pipelines depend on how the field is split into chunk buffers (the kernel
//! source is generated for the chunk count and length) and on whether it has
//! obstacles ([`Variant`]), so the context keeps one [`KernelSet`] per
//! [`ChunkPlan`] and variant, and fields with the same plan and variant
//! share it.

use std::borrow::Cow;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use super::adapter::{self, AdapterDesc, AdapterSelector};
use super::bindings::{storage_entry, uniform_entry, KernelSpec};
use super::chunks::ChunkPlan;
use super::source::{variant_source, Kernel, Variant};
use super::WG;
use crate::error::Error;

/// Errors the device reported outside any error scope, and device loss.
#[derive(Default)]
struct Sink {
    errors: Mutex<Vec<String>>,
    lost: Mutex<Option<String>>,
}

/// One compiled kernel: its pipeline and the layout of its bind group 0.
pub(super) struct CompiledKernel {
    pub pipeline: wgpu::ComputePipeline,
    pub bgl: wgpu::BindGroupLayout,
    /// The occluded variant's table fill ([`Kernel::sight_entry`]), with
    /// the same layout.
    pub sight: Option<wgpu::ComputePipeline>,
}

/// Every kernel compiled for one chunk plan and variant, with the layout of
/// the field's bind group 1 (the grid uniform, the chunk buffers and, in the
/// occluded variant, the solid and active masks).
pub(super) struct KernelSet {
    plan: ChunkPlan,
    variant: Variant,
    pub field_bgl: wgpu::BindGroupLayout,
    /// Indexed by [`Kernel::index`].
    kernels: Vec<CompiledKernel>,
}

impl KernelSet {
    /// The compiled `kernel`.
    pub fn get(&self, kernel: Kernel) -> &CompiledKernel {
        &self.kernels[kernel.index()]
    }
}

/// A device shared by many fields.
pub struct GpuContext {
    /// Kept alive for the adapter's lifetime.
    _instance: wgpu::Instance,
    adapter: AdapterDesc,
    pub(super) device: wgpu::Device,
    pub(super) queue: wgpu::Queue,
    pub(super) limits: wgpu::Limits,
    sink: Arc<Sink>,
    kernels: Mutex<Vec<Arc<KernelSet>>>,
    /// Read-back buffers not in use (they only grow).
    staging: Mutex<Vec<wgpu::Buffer>>,
    next_recording: AtomicU64,
    /// `queue.submit` calls made on this context so far ([`GpuContext::submissions`]).
    submitted: AtomicU64,
}

/// wgpu's error `e` in asking `what` (its text kept as the source: some
/// wgpu errors are not `Sync`).
fn gpu_err(what: &str, e: impl std::error::Error) -> Error {
    Error::GpuApi {
        what: what.into(),
        source: e.to_string().into(),
    }
}

impl GpuContext {
    /// Open a device on the adapter `selector` picks (see [`AdapterSelector`]),
    /// with the adapter's full limits.
    pub fn new(selector: &AdapterSelector) -> Result<Arc<GpuContext>, Error> {
        let (instance, adapter) = adapter::select(selector)?;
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
        Ok(Arc::new(GpuContext {
            _instance: instance,
            adapter: desc,
            device,
            queue,
            limits,
            sink,
            kernels: Mutex::new(Vec::new()),
            staging: Mutex::new(Vec::new()),
            next_recording: AtomicU64::new(1),
            submitted: AtomicU64::new(0),
        }))
    }

    /// The adapter this context runs on.
    pub fn adapter(&self) -> &AdapterDesc {
        &self.adapter
    }

    /// The device's limits (the adapter's, requested in full).
    pub fn limits(&self) -> &wgpu::Limits {
        &self.limits
    }

    /// The device, for GPU work outside the fields (the renders of `viz`).
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue, for GPU work outside the fields (the renders of `viz`).
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    /// How many kernel sets (one per chunk plan) this context has compiled.
    pub fn kernel_sets(&self) -> usize {
        self.kernels.lock().map_or(0, |k| k.len())
    }

    /// Largest storage binding this device accepts.
    pub(super) fn binding_limit(&self) -> u64 {
        self.limits
            .max_storage_buffer_binding_size
            .min(self.limits.max_buffer_size)
    }

    /// Device loss or an error the device reported, as an [`Error::Gpu`]. The
    /// sink is the device's: with several fields on one context, an error is
    /// reported by the first field that checks after it happened.
    pub(super) fn check(&self) -> Result<(), Error> {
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

    /// The kernels for `plan` in `variant`, compiled on first use.
    pub(super) fn kernel_set(
        &self,
        plan: ChunkPlan,
        variant: Variant,
    ) -> Result<Arc<KernelSet>, Error> {
        let mut sets = self
            .kernels
            .lock()
            .map_err(|_| Error::Gpu("the kernel cache was poisoned by a panic".into()))?;
        if let Some(k) = sets.iter().find(|k| k.plan == plan && k.variant == variant) {
            return Ok(k.clone());
        }
        let device = &self.device;
        let val = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut field_entries = vec![uniform_entry(0)];
        for c in 0..plan.chunks {
            field_entries.push(storage_entry(c as u32 + 1, false));
        }
        if variant == Variant::Occluded {
            // The solid and active masks (source::mask_bindings).
            field_entries.push(storage_entry(plan.chunks as u32 + 1, true));
            field_entries.push(storage_entry(plan.chunks as u32 + 2, true));
        }
        let field_bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("covsim field"),
            entries: &field_entries,
        });
        let kernels = Kernel::ALL
            .iter()
            .map(|&kernel| {
                let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(kernel.entry()),
                    source: wgpu::ShaderSource::Wgsl(Cow::Owned(variant_source(
                        kernel,
                        plan.chunks,
                        plan.chunk_len as u32,
                        variant,
                    ))),
                });
                let mut layout_entries = vec![uniform_entry(0)];
                let spec = KernelSpec::of(kernel, variant);
                for (i, &(_, read_only)) in spec.bufs.iter().enumerate() {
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
                let build = |entry: &str| {
                    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                        label: Some(entry),
                        layout: Some(&layout),
                        module: &module,
                        entry_point: Some(entry),
                        compilation_options: Default::default(),
                        cache: None,
                    })
                };
                let pipeline = build(kernel.entry());
                let sight = kernel
                    .sight_entry()
                    .filter(|_| variant == Variant::Occluded)
                    .map(build);
                CompiledKernel {
                    pipeline,
                    bgl,
                    sight,
                }
            })
            .collect();
        if let Some(e) = pollster::block_on(val.pop()) {
            return Err(gpu_err(
                &format!("building the kernels on {}", self.adapter.label()),
                e,
            ));
        }
        let set = Arc::new(KernelSet {
            plan,
            variant,
            field_bgl,
            kernels,
        });
        sets.push(set.clone());
        Ok(set)
    }

    /// `queue.submit` calls made on this context so far, by every field,
    /// batch and read-back on it (for tests and benchmarks: how many
    /// submissions a step costs).
    pub fn submissions(&self) -> u64 {
        self.submitted.load(Ordering::Relaxed)
    }

    /// `queue.submit(cbs)`, counted in [`GpuContext::submissions`].
    pub(super) fn submit_counted(
        &self,
        cbs: impl IntoIterator<Item = wgpu::CommandBuffer>,
    ) -> wgpu::SubmissionIndex {
        self.submitted.fetch_add(1, Ordering::Relaxed);
        self.queue.submit(cbs)
    }

    /// An empty recording on this context.
    pub fn recording(self: &Arc<Self>) -> Recording {
        let enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("covsim step"),
            });
        Recording {
            ctx: self.clone(),
            id: self.next_recording.fetch_add(1, Ordering::Relaxed),
            enc,
            pass: None,
            reads: Vec::new(),
        }
    }

    /// A read-back buffer of at least `size` bytes.
    fn take_staging(&self, size: u64) -> Result<wgpu::Buffer, Error> {
        let limit = self.limits.max_buffer_size;
        if size > limit {
            return Err(Error::Gpu(format!(
                "the read-back needs {size} bytes, the adapter allows {limit}"
            )));
        }
        let mut pool = self
            .staging
            .lock()
            .map_err(|_| Error::Gpu("the read-back pool was poisoned by a panic".into()))?;
        if let Some(i) = pool.iter().position(|b| b.size() >= size) {
            return Ok(pool.swap_remove(i));
        }
        // Replace the largest free buffer, if any, by one that fits.
        if let Some(i) = (0..pool.len()).max_by_key(|&i| pool[i].size()) {
            pool.swap_remove(i);
        }
        Ok(self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("covsim readback"),
            size: size.next_power_of_two().clamp(256, limit.max(size)),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        }))
    }

    fn give_staging(&self, buf: wgpu::Buffer) {
        if let Ok(mut pool) = self.staging.lock() {
            pool.push(buf);
        }
    }

    /// Wait for the device to finish what was submitted.
    pub(super) fn wait(&self) -> Result<(), Error> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| gpu_err("waiting for the device", e))
    }

    /// Map the first `size` bytes of `buf` (after the submissions so far) and
    /// copy them out.
    pub(super) fn read_buffer(&self, buf: &wgpu::Buffer, size: u64) -> Result<Vec<u8>, Error> {
        let slice = buf.slice(0..size);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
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
}

impl GpuContext {
    /// The adapter's round trip, `n` times: an empty submission that copies
    /// 4 bytes back, from `submit` to the bytes on the host, in seconds.
    pub fn round_trips(self: &Arc<Self>, n: usize) -> Result<Vec<f64>, Error> {
        let buf = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("covsim round trip"),
            size: 4,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        (0..n)
            .map(|_| {
                let mut rec = self.recording();
                rec.read(&buf, 4);
                let t0 = std::time::Instant::now();
                rec.submit()?;
                Ok(t0.elapsed().as_secs_f64())
            })
            .collect()
    }
}

/// A request for bytes back from a [`Recording`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct ReadId(usize);

/// GPU work of any number of fields of one context, submitted at once.
///
/// Fields append to it with their `encode_*` methods; [`Recording::submit`]
/// runs it and returns the [`Readback`] their `collect_*` methods read. A field
/// may take part in one recording at a time, with at most one query of each
/// kind; a recording dropped without being submitted loses the deposits its
/// fields had recorded.
pub struct Recording {
    ctx: Arc<GpuContext>,
    id: u64,
    enc: wgpu::CommandEncoder,
    /// The one compute pass every kernel of the recording is dispatched in
    /// (each dispatch is its own synchronization scope, so a kernel sees the
    /// writes of the ones before it). A pass per dispatch cost ~6–7 µs of
    /// host time to encode and finish on lavapipe against ~0.7 µs in one
    /// pass, and a batch makes three dispatches per member per round.
    pass: Option<wgpu::ComputePass<'static>>,
    /// Buffers, offsets and byte counts to copy back, in request order.
    reads: Vec<(wgpu::Buffer, u64, u64)>,
}

impl Recording {
    /// The context it records on.
    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    /// Its number, unique in its context.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// The recording's compute pass, begun on first use.
    pub(super) fn compute_pass(&mut self) -> &mut wgpu::ComputePass<'static> {
        let enc = &mut self.enc;
        self.pass.get_or_insert_with(|| {
            enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("covsim kernels"),
                timestamp_writes: None,
            })
            .forget_lifetime()
        })
    }

    /// Ask for the first `bytes` of `buf`, as they are after the recording ran.
    pub(super) fn read(&mut self, buf: &wgpu::Buffer, bytes: u64) -> ReadId {
        self.read_range(buf, 0, bytes)
    }

    /// Ask for `bytes` of `buf` from `offset` (a multiple of 4), as they are
    /// after the recording ran.
    pub(super) fn read_range(&mut self, buf: &wgpu::Buffer, offset: u64, bytes: u64) -> ReadId {
        self.reads.push((buf.clone(), offset, bytes));
        ReadId(self.reads.len() - 1)
    }

    /// Finish the recording without submitting it: end its pass, copy every
    /// requested range into one read-back buffer at 256-byte aligned
    /// offsets, and close the command buffer. Many finished recordings,
    /// encoded on different threads, go to the queue in one
    /// [`GpuContext::submit_all`].
    pub fn finish(self) -> Result<Finished, Error> {
        let Recording {
            ctx,
            id,
            mut enc,
            pass,
            reads,
        } = self;
        // End the pass before the copies (the encoder is locked while it lives).
        drop(pass);
        let mut ranges = Vec::with_capacity(reads.len());
        let mut total = 0u64;
        for (_, _, bytes) in &reads {
            let off = total.div_ceil(256) * 256;
            ranges.push((off as usize, (off + bytes) as usize));
            total = off + bytes;
        }
        let staging = if total > 0 {
            let st = ctx.take_staging(total)?;
            for ((buf, from, bytes), &(off, _)) in reads.iter().zip(&ranges) {
                if *bytes > 0 {
                    enc.copy_buffer_to_buffer(buf, *from, &st, off as u64, *bytes);
                }
            }
            Some(st)
        } else {
            None
        };
        Ok(Finished {
            ctx,
            id,
            commands: enc.finish(),
            staging,
            total,
            ranges,
        })
    }

    /// Submit everything recorded (one `queue.submit`), wait, and return the
    /// bytes asked for.
    pub fn submit(self) -> Result<Readback, Error> {
        let f = self.finish()?;
        let ctx = f.ctx.clone();
        let mapped = ctx.submit_all(vec![f]).pop();
        mapped.map_or_else(
            || Err(Error::Gpu("nothing was submitted".into())),
            Mapped::read,
        )
    }
}

/// A [`Recording`] finished but not submitted: its command buffer and the
/// read-back buffer it fills.
#[must_use = "submit it with GpuContext::submit_all"]
pub struct Finished {
    ctx: Arc<GpuContext>,
    id: u64,
    commands: wgpu::CommandBuffer,
    staging: Option<wgpu::Buffer>,
    total: u64,
    ranges: Vec<(usize, usize)>,
}

/// A submitted [`Finished`] recording whose read-back buffer is mapped:
/// [`Mapped::read`] copies its bytes out, on any thread.
#[must_use = "read it: dropped, its read-back buffer is freed, not reused"]
pub struct Mapped {
    ctx: Arc<GpuContext>,
    id: u64,
    staging: Option<wgpu::Buffer>,
    total: u64,
    ranges: Vec<(usize, usize)>,
    /// Why the submission or the mapping failed, if it did.
    failed: Option<String>,
}

/// How long [`GpuContext::submit_all`] waits, once its submission is done,
/// for a mapping callback that another thread's poll runs.
const CALLBACK_GRACE: std::time::Duration = std::time::Duration::from_secs(10);

impl GpuContext {
    /// Submit `list` (finished on this context, from any threads) in one
    /// `queue.submit`, in order, map every read-back buffer and wait for the
    /// device once. What a field's recording computes does not depend on
    /// what else is in the submission.
    pub fn submit_all(&self, list: Vec<Finished>) -> Vec<Mapped> {
        let mut cbs = Vec::with_capacity(list.len());
        let mut mapped: Vec<Mapped> = list
            .into_iter()
            .map(|f| {
                let foreign = !std::ptr::eq(Arc::as_ptr(&f.ctx), self);
                if !foreign {
                    cbs.push(f.commands);
                }
                Mapped {
                    ctx: f.ctx,
                    id: f.id,
                    staging: f.staging,
                    total: f.total,
                    ranges: f.ranges,
                    failed: foreign.then(|| "a recording submitted on another context".into()),
                }
            })
            .collect();
        let index = self.submit_counted(cbs);
        let (tx, rx) = std::sync::mpsc::channel();
        let mut expected = 0;
        for (i, m) in mapped.iter().enumerate() {
            if let (Some(st), None) = (&m.staging, &m.failed) {
                let tx = tx.clone();
                expected += 1;
                st.slice(0..m.total)
                    .map_async(wgpu::MapMode::Read, move |r| {
                        let _ = tx.send((i, r));
                    });
            }
        }
        drop(tx);
        // This submission only: another thread's later one (a batch's other
        // cohort, a field alone) is not waited for.
        let waited = self
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(index),
                timeout: None,
            })
            .map(|_| ())
            .map_err(|e| gpu_err("waiting for the device", e));
        // Once the submission is done its callbacks are due, but another
        // thread's poll may be the one that runs them, a moment later.
        let mut done = vec![false; mapped.len()];
        let mut seen = 0;
        while seen < expected {
            let next = if waited.is_ok() {
                rx.recv_timeout(CALLBACK_GRACE).ok()
            } else {
                rx.try_recv().ok()
            };
            let Some((i, r)) = next else {
                break;
            };
            seen += 1;
            done[i] = true;
            if let Err(e) = r {
                mapped[i].failed = Some(format!("mapping the read-back buffer: {e}"));
            }
        }
        for (m, d) in mapped.iter_mut().zip(done) {
            if m.failed.is_none() && m.staging.is_some() && !d {
                m.failed = Some(match &waited {
                    Err(e) => e.to_string(),
                    Ok(()) => "reading back: the buffer was never mapped".into(),
                });
            }
        }
        mapped
    }
}

impl Mapped {
    /// The bytes the recording asked for.
    pub fn read(self) -> Result<Readback, Error> {
        let Mapped {
            ctx,
            id,
            staging,
            total,
            ranges,
            failed,
        } = self;
        if let Some(e) = failed {
            return Err(Error::Gpu(e));
        }
        let bytes = match staging {
            Some(st) => {
                let bytes = {
                    let slice = st.slice(0..total);
                    let view = slice
                        .get_mapped_range()
                        .map_err(|e| gpu_err("mapping the read-back buffer", e))?;
                    view.to_vec()
                };
                st.unmap();
                ctx.give_staging(st);
                bytes
            }
            None => Vec::new(),
        };
        ctx.check()?;
        Ok(Readback { id, bytes, ranges })
    }
}

/// The bytes a submitted [`Recording`] brought back.
pub struct Readback {
    id: u64,
    bytes: Vec<u8>,
    ranges: Vec<(usize, usize)>,
}

impl Readback {
    /// The number of the recording it came from.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// The bytes of request `r`.
    pub(super) fn get(&self, r: ReadId) -> &[u8] {
        let (a, b) = self.ranges[r.0];
        &self.bytes[a..b]
    }
}
