//! A field's resources for each kernel: its uniform parameters, its storage
//! buffers (which only grow) and its bind group 0, as [`KernelSpec`] lists
//! them (`bindings.rs`; the workgroup counts are `dispatch.rs`').

use super::bindings::KernelSpec;
use super::context::{GpuContext, KernelSet};
use super::source::{Kernel, Variant};
use crate::error::Error;

/// Binding of the table of `V` in `local_terms` and `orientation_scores`
/// (the occluded variant), as an output index of their [`Pass`].
pub(super) const VIS_TABLE: usize = 3;

/// A buffer that only grows.
pub(super) struct GrowBuf {
    pub buf: wgpu::Buffer,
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

/// The inputs of one kernel in one buffer: its uniform parameters (binding
/// 0) and its read-only storage arrays, each in a section of its own at an
/// aligned offset, so that a use of the kernel costs one `write_buffer`
/// (wgpu stages every write in a buffer of its own, created and destroyed).
struct Inputs {
    buf: wgpu::Buffer,
    label: &'static str,
    align: u64,
    /// Per section, the parameters first: offset and capacity, bytes.
    sections: Vec<(u64, u64)>,
    /// The bytes of the next write, assembled.
    scratch: Vec<u8>,
}

impl Inputs {
    fn new(device: &wgpu::Device, label: &'static str, params: u64, inputs: usize) -> Inputs {
        let l = device.limits();
        let align = (l.min_uniform_buffer_offset_alignment as u64)
            .max(l.min_storage_buffer_offset_alignment as u64)
            .max(4);
        let caps: Vec<u64> = std::iter::once(params)
            .chain(std::iter::repeat_n(256, inputs))
            .collect();
        let sections = Inputs::layout(&caps, align);
        Inputs {
            buf: Inputs::create(device, label, &sections),
            label,
            align,
            sections,
            scratch: Vec::new(),
        }
    }

    /// Sections of capacities `caps`, one after another at `align`ed offsets.
    fn layout(caps: &[u64], align: u64) -> Vec<(u64, u64)> {
        let mut end = 0u64;
        caps.iter()
            .map(|&c| {
                let off = end.div_ceil(align) * align;
                end = off + c;
                (off, c)
            })
            .collect()
    }

    fn create(device: &wgpu::Device, label: &'static str, sections: &[(u64, u64)]) -> wgpu::Buffer {
        let (off, cap) = sections.last().copied().unwrap_or((0, 256));
        device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: (off + cap).div_ceil(4) * 4,
            usage: wgpu::BufferUsages::UNIFORM
                | wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Write `params` and `data` (one slice per storage input) in one
    /// `write_buffer`, growing the sections that are too small; `true` when
    /// the buffer was replaced (its bind group must be made again).
    fn stage(&mut self, ctx: &GpuContext, params: &[u8], data: &[&[u8]]) -> Result<bool, Error> {
        debug_assert_eq!(data.len() + 1, self.sections.len());
        let limit = ctx.binding_limit();
        let mut grown = false;
        let mut caps: Vec<u64> = self.sections.iter().map(|s| s.1).collect();
        for (cap, d) in caps[1..].iter_mut().zip(data) {
            let need = d.len() as u64;
            if need > *cap {
                if need > limit {
                    return Err(Error::Gpu(format!(
                        "buffer {} needs {need} bytes, the adapter allows {limit}",
                        self.label
                    )));
                }
                *cap = need.next_power_of_two().clamp(256, limit.max(need));
                grown = true;
            }
        }
        if grown {
            self.sections = Inputs::layout(&caps, self.align);
            let (off, cap) = self.sections[self.sections.len() - 1];
            let max = ctx.limits.max_buffer_size;
            if off + cap > max {
                return Err(Error::Gpu(format!(
                    "the inputs of {} need {} bytes, the adapter allows {max}",
                    self.label,
                    off + cap
                )));
            }
            self.buf = Inputs::create(&ctx.device, self.label, &self.sections);
        }
        self.scratch.clear();
        for (&(off, _), d) in self
            .sections
            .iter()
            .zip(std::iter::once(&params).chain(data))
        {
            if !d.is_empty() {
                self.scratch.resize(off as usize, 0);
                self.scratch.extend_from_slice(d);
            }
        }
        ctx.queue.write_buffer(&self.buf, 0, &self.scratch);
        Ok(grown)
    }

    /// Section `k` (0: the parameters) as a binding.
    fn binding(&self, k: usize) -> wgpu::BindingResource<'_> {
        let (offset, cap) = self.sections[k];
        wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: &self.buf,
            offset,
            size: wgpu::BufferSize::new(cap),
        })
    }
}

/// What a storage binding of a kernel is bound to.
enum Slot {
    /// Section `k` of the kernel's [`Inputs`].
    Input(usize),
    /// A buffer of its own, which the kernel writes.
    Output(GrowBuf),
}

/// One field's resources for one kernel: binding 0 the uniform parameters,
/// bindings 1.. its storage buffers (the read-only ones in one buffer with
/// the parameters), and the bind group over them.
pub(super) struct Pass {
    kernel: Kernel,
    inputs: Inputs,
    /// Binding `i + 1`, in [`KernelSpec::bufs`] order.
    slots: Vec<Slot>,
    bind_group: Option<wgpu::BindGroup>,
}

impl Pass {
    /// The resources of `kernel` in `variant` as [`KernelSpec::of`] lists them.
    pub fn new(device: &wgpu::Device, kernel: Kernel, variant: Variant) -> Pass {
        let spec = KernelSpec::of(kernel, variant);
        let mut n_inputs = 0;
        let slots = spec
            .bufs
            .iter()
            .map(|&(label, read_only)| {
                if read_only {
                    n_inputs += 1;
                    Slot::Input(n_inputs)
                } else {
                    let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC;
                    Slot::Output(GrowBuf::new(device, label, usage))
                }
            })
            .collect();
        Pass {
            kernel,
            inputs: Inputs::new(device, kernel.entry(), spec.params_size as u64, n_inputs),
            slots,
            bind_group: None,
        }
    }

    /// The buffer the kernel writes as storage binding `i + 1`.
    pub fn output(&self, i: usize) -> &wgpu::Buffer {
        match &self.slots[i] {
            Slot::Output(b) => &b.buf,
            Slot::Input(_) => panic!("binding {} of {} is an input", i + 1, self.kernel.entry()),
        }
    }

    /// Make room for `size` bytes in the output buffer `i` (binding `i + 1`).
    pub fn ensure(&mut self, ctx: &GpuContext, i: usize, size: u64) -> Result<(), Error> {
        let Slot::Output(b) = &mut self.slots[i] else {
            panic!("binding {} of {} is an input", i + 1, self.kernel.entry());
        };
        if b.ensure(&ctx.device, size, ctx.binding_limit())? {
            self.bind_group = None;
        }
        Ok(())
    }

    /// Write the uniform parameters and every read-only storage input (in
    /// binding order), growing them, in one `write_buffer`.
    pub fn stage<T: bytemuck::Pod>(
        &mut self,
        ctx: &GpuContext,
        params: &T,
        inputs: &[&[u8]],
    ) -> Result<(), Error> {
        if self.inputs.stage(ctx, bytemuck::bytes_of(params), inputs)? {
            self.bind_group = None;
        }
        Ok(())
    }

    fn bind_group(&mut self, device: &wgpu::Device, set: &KernelSet) -> wgpu::BindGroup {
        if let Some(bg) = &self.bind_group {
            return bg.clone();
        }
        let mut entries = vec![wgpu::BindGroupEntry {
            binding: 0,
            resource: self.inputs.binding(0),
        }];
        for (i, slot) in self.slots.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry {
                binding: i as u32 + 1,
                resource: match slot {
                    Slot::Input(k) => self.inputs.binding(*k),
                    Slot::Output(b) => b.buf.as_entire_binding(),
                },
            });
        }
        let bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(self.kernel.entry()),
            layout: &set.get(self.kernel).bgl,
            entries: &entries,
        });
        self.bind_group = Some(bg.clone());
        bg
    }

    /// Encode this kernel with dispatch `(x, y, z)` over the field bound as
    /// `field_bg`, in the recording's compute pass.
    pub fn dispatch(
        &mut self,
        device: &wgpu::Device,
        set: &KernelSet,
        field_bg: &wgpu::BindGroup,
        cp: &mut wgpu::ComputePass<'static>,
        (x, y, z): (u32, u32, u32),
    ) {
        let bg = self.bind_group(device, set);
        cp.set_pipeline(&set.get(self.kernel).pipeline);
        cp.set_bind_group(0, &bg, &[]);
        cp.set_bind_group(1, field_bg, &[]);
        cp.dispatch_workgroups(x, y, z);
    }

    /// Encode the kernel's table fill ([`Kernel::sight_entry`], the
    /// occluded variant) with dispatch `(x, y, z)`, over the same bindings.
    pub fn dispatch_sight(
        &mut self,
        device: &wgpu::Device,
        set: &KernelSet,
        field_bg: &wgpu::BindGroup,
        cp: &mut wgpu::ComputePass<'static>,
        (x, y, z): (u32, u32, u32),
    ) {
        let bg = self.bind_group(device, set);
        let Some(pipeline) = &set.get(self.kernel).sight else {
            panic!(
                "{} has no table of V in this kernel set",
                self.kernel.entry()
            );
        };
        cp.set_pipeline(pipeline);
        cp.set_bind_group(0, &bg, &[]);
        cp.set_bind_group(1, field_bg, &[]);
        cp.dispatch_workgroups(x, y, z);
    }
}
