//! The GPU as the renders use it (`render --view 3d`, `render --gpu`,
//! `animate`): a [`GpuContext`] on any adapter (lavapipe included), compute
//! pipelines built from a WGSL source with one bind group of buffers, storage
//! buffers that only grow, and the read-back of an output buffer.
//!
//! Without any adapter the error says so with the hint to install lavapipe
//! ([`LAVAPIPE_HINT`]); `main` maps it to exit status 1.

use std::borrow::Cow;
use std::sync::Arc;

use crate::error::Error;
use crate::field::gpu::{AdapterSelector, GpuContext};

/// What to install when wgpu finds no adapter.
pub const LAVAPIPE_HINT: &str = "GPU renders need a wgpu adapter; without a GPU install the software one, lavapipe (apt-get install mesa-vulkan-drivers)";

/// Open a device for rendering on the adapter `selector` picks.
pub fn open(selector: &AdapterSelector) -> Result<Arc<GpuContext>, Error> {
    GpuContext::new(selector).map_err(|e| match e {
        e @ (Error::Gpu(_) | Error::GpuApi { .. }) => {
            Error::Gpu(format!("{}; {LAVAPIPE_HINT}", e.gpu_message()))
        }
        other => other,
    })
}

/// The kind of a binding of a render pipeline's bind group 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Slot {
    /// A uniform buffer.
    Uniform,
    /// A read-only storage buffer.
    Read,
    /// A read-write storage buffer.
    Write,
}

/// A compute pipeline with its bind group layout (bindings `0..slots.len()`).
pub struct Pipeline {
    /// The pipeline.
    pub pipeline: wgpu::ComputePipeline,
    /// Layout of bind group 0.
    pub bgl: wgpu::BindGroupLayout,
}

/// wgpu's error `e` in asking `what` (its text kept as the source: some
/// wgpu errors are not `Sync`).
fn gpu_err(what: &str, e: impl std::error::Error) -> Error {
    Error::GpuApi {
        what: what.into(),
        source: e.to_string().into(),
    }
}

/// Compile `source` and build the pipeline of its entry point `entry` whose
/// bind group 0 holds `slots` in binding order.
pub fn pipeline(
    ctx: &GpuContext,
    source: &str,
    entry: &str,
    slots: &[Slot],
) -> Result<Pipeline, Error> {
    let device = ctx.device();
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(entry),
        source: wgpu::ShaderSource::Wgsl(Cow::Owned(source.to_string())),
    });
    let entries: Vec<wgpu::BindGroupLayoutEntry> = slots
        .iter()
        .enumerate()
        .map(|(i, s)| wgpu::BindGroupLayoutEntry {
            binding: i as u32,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: match s {
                    Slot::Uniform => wgpu::BufferBindingType::Uniform,
                    Slot::Read => wgpu::BufferBindingType::Storage { read_only: true },
                    Slot::Write => wgpu::BufferBindingType::Storage { read_only: false },
                },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        })
        .collect();
    let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(entry),
        entries: &entries,
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(entry),
        bind_group_layouts: &[Some(&bgl)],
        immediate_size: 0,
    });
    let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: Some(&layout),
        module: &module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    });
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(gpu_err(
            &format!("building {entry} on {}", ctx.adapter().label()),
            e,
        ));
    }
    Ok(Pipeline { pipeline, bgl })
}

/// A buffer that only grows (its contents are rewritten before each use).
pub struct GrowBuffer {
    buf: Option<wgpu::Buffer>,
    usage: wgpu::BufferUsages,
    label: &'static str,
}

impl GrowBuffer {
    /// A storage buffer the host writes (`COPY_DST`) or reads back (`COPY_SRC`).
    pub fn storage(label: &'static str) -> GrowBuffer {
        GrowBuffer::with_usage(
            label,
            wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::COPY_DST
                | wgpu::BufferUsages::COPY_SRC,
        )
    }

    /// A uniform buffer.
    pub fn uniform(label: &'static str) -> GrowBuffer {
        GrowBuffer::with_usage(
            label,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        )
    }

    /// A read-back buffer.
    pub fn staging(label: &'static str) -> GrowBuffer {
        GrowBuffer::with_usage(
            label,
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        )
    }

    fn with_usage(label: &'static str, usage: wgpu::BufferUsages) -> GrowBuffer {
        GrowBuffer {
            buf: None,
            usage,
            label,
        }
    }

    /// The buffer, at least `size` bytes (rounded up to 256); refused beyond
    /// the device's storage binding limit.
    pub fn ensure(&mut self, ctx: &GpuContext, size: u64) -> Result<&wgpu::Buffer, Error> {
        let size = size.max(16).div_ceil(256) * 256;
        let lim = ctx.limits();
        let limit = if self.usage.contains(wgpu::BufferUsages::STORAGE) {
            lim.max_storage_buffer_binding_size.min(lim.max_buffer_size)
        } else {
            lim.max_buffer_size
        };
        if size > limit {
            return Err(Error::Gpu(format!(
                "{} needs {size} bytes, the adapter {} allows {limit}",
                self.label,
                ctx.adapter().label()
            )));
        }
        if self.buf.as_ref().is_none_or(|b| b.size() < size) {
            self.buf = Some(ctx.device().create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size,
                usage: self.usage,
                mapped_at_creation: false,
            }));
        }
        Ok(self.buf.as_ref().expect("just made"))
    }

    /// Write `data` at the start of the buffer, growing it.
    pub fn write<T: bytemuck::Pod>(
        &mut self,
        ctx: &GpuContext,
        data: &[T],
    ) -> Result<&wgpu::Buffer, Error> {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        self.ensure(ctx, bytes.len() as u64)?;
        let buf = self.buf.as_ref().expect("ensured");
        if !bytes.is_empty() {
            ctx.queue().write_buffer(buf, 0, bytes);
        }
        Ok(buf)
    }

    /// The buffer (after [`GrowBuffer::ensure`] or [`GrowBuffer::write`]).
    pub fn get(&self) -> Option<&wgpu::Buffer> {
        self.buf.as_ref()
    }
}

/// Dispatch `pipe` over `buffers` (bindings 0, 1, …) with `groups`
/// workgroups, copy the first `out_bytes` of `out` into `staging`, submit,
/// wait and return those bytes; any validation error of the device becomes an
/// [`Error::Gpu`].
pub fn run_and_read(
    ctx: &GpuContext,
    pipe: &Pipeline,
    buffers: &[&wgpu::Buffer],
    groups: (u32, u32, u32),
    out: &wgpu::Buffer,
    out_bytes: u64,
    staging: &mut GrowBuffer,
) -> Result<Vec<u8>, Error> {
    let device = ctx.device();
    let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
    let entries: Vec<wgpu::BindGroupEntry> = buffers
        .iter()
        .enumerate()
        .map(|(i, b)| wgpu::BindGroupEntry {
            binding: i as u32,
            resource: b.as_entire_binding(),
        })
        .collect();
    let bg = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("covsim render"),
        layout: &pipe.bgl,
        entries: &entries,
    });
    let st = staging.ensure(ctx, out_bytes)?.clone();
    let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("covsim render"),
    });
    {
        let mut cp = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("covsim render"),
            timestamp_writes: None,
        });
        cp.set_pipeline(&pipe.pipeline);
        cp.set_bind_group(0, &bg, &[]);
        cp.dispatch_workgroups(groups.0, groups.1, groups.2);
    }
    enc.copy_buffer_to_buffer(out, 0, &st, 0, out_bytes);
    ctx.queue().submit([enc.finish()]);
    let slice = st.slice(0..out_bytes);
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
    let bytes = {
        let view = slice
            .get_mapped_range()
            .map_err(|e| gpu_err("mapping the read-back buffer", e))?;
        view.to_vec()
    };
    st.unmap();
    if let Some(e) = pollster::block_on(scope.pop()) {
        return Err(gpu_err(
            &format!("rendering on {}", ctx.adapter().label()),
            e,
        ));
    }
    Ok(bytes)
}

/// The viridis table as the shaders read it: one `u32` per entry, the 8-bit
/// sRGB colour of [`crate::viz::colormap::viridis`] packed r, g, b, 255 from
/// the low byte (what `unpack4x8unorm` reads).
pub fn viridis_lut() -> Vec<u32> {
    use crate::viz::colormap::{viridis, VIRIDIS_LEN};
    (0..VIRIDIS_LEN)
        .map(|k| {
            let c = viridis((k as f64 + 0.5) / VIRIDIS_LEN as f64);
            u32::from_le_bytes([c[0], c[1], c[2], 255])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn lut_is_the_cpu_table() {
        let lut = super::viridis_lut();
        assert_eq!(lut.len(), 256);
        for (k, w) in lut.iter().enumerate() {
            let b = w.to_le_bytes();
            let t = (k as f64 + 0.5) / 256.0;
            assert_eq!(crate::viz::colormap::viridis_index(t), k);
            assert_eq!([b[0], b[1], b[2]], crate::viz::colormap::viridis(t));
            assert_eq!(b[3], 255);
        }
    }
}
