//! 2-D slices with the field area drawn on the GPU (`covsim render --gpu`):
//! `shaders/slice.wgsl` colours every plot pixel from the slice's values and
//! the CPU's viridis table; the CPU draws the colour bar, frames, labels,
//! footprints and markers over it ([`render_slice_with`]).
//!
//! The pixel-to-voxel map is separable, so the host computes it once per
//! column and per row with the CPU's own [`voxel_of_pixel`] and uploads the
//! two index tables: the GPU picks the same voxel as the CPU at every pixel,
//! also where a pixel centre falls exactly on a voxel face. The colours can
//! differ only where `Q / vmax`, in `f32` on the GPU and `f64` on the CPU,
//! lands on the other side of a table boundary: one entry apart.

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};

use crate::error::Error;
use crate::field::gpu::GpuContext;
use crate::viz::gpu::{pipeline, run_and_read, viridis_lut, GrowBuffer, Pipeline, Slot};
use crate::viz::slice::{
    layout, render_slice_with, voxel_of_pixel, Slice, SliceAgent, SliceImage, SliceLayout,
    SliceStyle,
};

/// The shader source.
pub const SLICE_WGSL: &str = include_str!("../../shaders/slice.wgsl");

/// The slice pass's parameters (keep in sync with `SliceParams` in `shaders/slice.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SliceParams {
    /// Plot width, px.
    pub pw: u32,
    /// Plot height, px.
    pub ph: u32,
    /// Voxels along the slice's horizontal axis.
    pub nu: u32,
    /// Top of the colour scale.
    pub vmax: f32,
}

/// The compiled slice pass and its buffers.
pub struct GpuSlicer {
    ctx: Arc<GpuContext>,
    pipe: Pipeline,
    params: GrowBuffer,
    values: GrowBuffer,
    cols: GrowBuffer,
    rows: GrowBuffer,
    lut: GrowBuffer,
    out: GrowBuffer,
    staging: GrowBuffer,
}

impl GpuSlicer {
    /// Compile the pass on `ctx`.
    pub fn new(ctx: Arc<GpuContext>) -> Result<GpuSlicer, Error> {
        use Slot::*;
        let pipe = pipeline(
            &ctx,
            SLICE_WGSL,
            "slice",
            &[Uniform, Read, Read, Read, Read, Write],
        )?;
        let mut lut = GrowBuffer::storage("slice lut");
        lut.write(&ctx, &viridis_lut())?;
        Ok(GpuSlicer {
            ctx,
            pipe,
            params: GrowBuffer::uniform("slice params"),
            values: GrowBuffer::storage("slice values"),
            cols: GrowBuffer::storage("slice columns"),
            rows: GrowBuffer::storage("slice rows"),
            lut,
            out: GrowBuffer::storage("slice image"),
            staging: GrowBuffer::staging("slice read-back"),
        })
    }

    /// The plot area of `slice` in `lay` with the scale `0..vmax`: RGB, row
    /// by row, `plot[2] × plot[3]` pixels.
    pub fn field_area(
        &mut self,
        slice: &Slice,
        lay: &SliceLayout,
        vmax: f64,
    ) -> Result<Vec<u8>, Error> {
        let ctx = self.ctx.clone();
        let [px0, py0, pw, ph] = lay.plot;
        let cols: Vec<u32> = (px0..px0 + pw)
            .map(|x| voxel_of_pixel(slice, lay, x, py0).0 as u32)
            .collect();
        let rows: Vec<u32> = (py0..py0 + ph)
            .map(|y| voxel_of_pixel(slice, lay, px0, y).1 as u32)
            .collect();
        let params = SliceParams {
            pw,
            ph,
            nu: slice.nu as u32,
            vmax: vmax as f32,
        };
        let pixels = pw as u64 * ph as u64;
        self.params.write(&ctx, &[params])?;
        self.values.write(&ctx, &slice.values)?;
        self.cols.write(&ctx, &cols)?;
        self.rows.write(&ctx, &rows)?;
        self.out.ensure(&ctx, pixels * 4)?;
        let bufs = [
            self.params.get().expect("written"),
            self.values.get().expect("written"),
            self.cols.get().expect("written"),
            self.rows.get().expect("written"),
            self.lut.get().expect("written"),
            self.out.get().expect("ensured"),
        ];
        let bytes = run_and_read(
            &ctx,
            &self.pipe,
            &bufs,
            (pw.div_ceil(8), ph.div_ceil(8), 1),
            bufs[5],
            pixels * 4,
            &mut self.staging,
        )?;
        Ok(bytes
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect())
    }

    /// [`crate::viz::slice::render_slice`] with the field area drawn on the GPU.
    pub fn render(
        &mut self,
        slice: &Slice,
        agents: &[SliceAgent],
        opts: &SliceStyle,
    ) -> Result<SliceImage, Error> {
        if opts.width < 400 || opts.height < 300 {
            return Err(Error::Argument {
                arg: "--size".into(),
                msg: format!(
                    "{}x{} is too small (at least 400x300)",
                    opts.width, opts.height
                ),
            });
        }
        if !(opts.vmax > 0.0 && opts.vmax.is_finite()) {
            return Err(Error::Argument {
                arg: "--vmax".into(),
                msg: format!("must be a positive number, got {}", opts.vmax),
            });
        }
        let lay = layout(slice, opts.width, opts.height);
        let field = self.field_area(slice, &lay, opts.vmax)?;
        render_slice_with(slice, agents, opts, Some(&field))
    }
}
