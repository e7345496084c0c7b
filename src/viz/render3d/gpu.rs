//! The GPU pass of the 3-D view: `shaders/render3d.wgsl` ray-marches the
//! prepared field ([`RenderVolume`], its solid voxels included) and the
//! agents' spheres into an RGBA8 storage buffer, read back into an image.

use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use image::RgbaImage;

use super::camera::Camera;
use super::volume::RenderVolume;
use crate::error::Error;
use crate::field::gpu::GpuContext;
use crate::viz::gpu::{pipeline, run_and_read, viridis_lut, GrowBuffer, Pipeline, Slot};

/// The shader source.
pub const RENDER3D_WGSL: &str = include_str!("../../../shaders/render3d.wgsl");

/// Workgroup edge of the shader (`@workgroup_size(8, 8, 1)`).
const WG: u32 = 8;

/// The view uniform (keep in sync with `View` in `shaders/render3d.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct ViewUniform {
    /// Eye position, m.
    pub eye: [f32; 3],
    /// Focal length, px.
    pub f: f32,
    /// Camera right.
    pub right: [f32; 3],
    /// Principal point x, px.
    pub cx: f32,
    /// Camera up.
    pub up: [f32; 3],
    /// Principal point y, px.
    pub cy: f32,
    /// Camera forward.
    pub fwd: [f32; 3],
    /// Fog opacity per metre of an empty voxel (`Q = 0`).
    pub density: f32,
    /// Lower corner of the domain, m.
    pub box_min: [f32; 3],
    /// Opacity of the surface `Q = C*`.
    pub surface_alpha: f32,
    /// Render voxel edges, m.
    pub voxel: [f32; 3],
    /// Number of spheres.
    pub n_spheres: u32,
    /// Render voxels along x, y, z.
    pub n: [u32; 3],
    /// Image width, px.
    pub width: u32,
    /// Bricks along x, y, z.
    pub bricks: [u32; 3],
    /// Image height, px.
    pub height: u32,
    /// Unit vector towards the light.
    pub light: [f32; 3],
    /// `C* / vmax`: the colormap position of `Q = C*`.
    pub vmax_frac: f32,
    /// Background colour (rgb, 1).
    pub background: [f32; 4],
}

/// A sphere (keep in sync with `Sphere` in `shaders/render3d.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct SphereRec {
    /// Centre, m.
    pub centre: [f32; 3],
    /// Radius, m.
    pub radius: f32,
    /// Colour (rgb in 0..1, 1).
    pub colour: [f32; 4],
}

/// How the volume looks.
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeStyle {
    /// Fog opacity per metre of an empty voxel.
    pub density: f64,
    /// Opacity of the surface `Q = C*` where the ray enters the uncovered region.
    pub surface_alpha: f64,
    /// `C* / vmax` (the slices' default `vmax = 2 C*` gives 0.5).
    pub vmax_frac: f64,
    /// Background colour, 8-bit sRGB.
    pub background: [u8; 3],
}

impl VolumeStyle {
    /// The default look for a domain box of extents `ext` (m): an empty fog
    /// `depth` times the mean extent thick lets through `e^-depth`.
    pub fn for_extent(ext: [f64; 3]) -> VolumeStyle {
        let mean = (ext[0] + ext[1] + ext[2]) / 3.0;
        VolumeStyle {
            density: 1.6 / mean.max(1e-9),
            surface_alpha: 0.55,
            vmax_frac: 0.5,
            background: BACKGROUND,
        }
    }
}

/// Background of the 3-D view.
pub const BACKGROUND: [u8; 3] = [255, 255, 255];

/// How many rays the GPU casts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Rays {
    /// One per pixel.
    #[default]
    Full,
    /// One per 2 × 2 pixels, upsampled bilinearly (for many frames).
    Half,
}

/// `img` upsampled ×2 bilinearly to `size` (pixel centres aligned:
/// full-size pixel `x` samples the small image at `(x + ½)/2 − ½`).
pub fn upsample2(img: &RgbaImage, size: (u32, u32)) -> RgbaImage {
    let (sw, sh) = img.dimensions();
    let src = img.as_raw();
    let coords = |n: u32, m: u32| -> Vec<(usize, usize, f32)> {
        (0..n)
            .map(|x| {
                let f = ((x as f32 + 0.5) * 0.5 - 0.5).max(0.0);
                let i0 = (f.floor() as u32).min(m - 1);
                let i1 = (i0 + 1).min(m - 1);
                (i0 as usize, i1 as usize, f - i0 as f32)
            })
            .collect()
    };
    let (xs, ys) = (coords(size.0, sw), coords(size.1, sh));
    let mut out = vec![255u8; size.0 as usize * size.1 as usize * 4];
    let row = sw as usize * 4;
    for (y, &(y0, y1, fy)) in ys.iter().enumerate() {
        let line = &mut out[y * size.0 as usize * 4..(y + 1) * size.0 as usize * 4];
        for (x, &(x0, x1, fx)) in xs.iter().enumerate() {
            for ch in 0..3 {
                let p = |yy: usize, xx: usize| src[yy * row + xx * 4 + ch] as f32;
                let top = p(y0, x0) + (p(y0, x1) - p(y0, x0)) * fx;
                let bot = p(y1, x0) + (p(y1, x1) - p(y1, x0)) * fx;
                line[x * 4 + ch] = (top + (bot - top) * fy + 0.5) as u8;
            }
        }
    }
    RgbaImage::from_raw(size.0, size.1, out).expect("sized")
}

/// A sphere to draw: centre, radius (m) and colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sphere {
    /// Centre, m.
    pub centre: [f64; 3],
    /// Radius, m.
    pub radius: f64,
    /// 8-bit sRGB colour.
    pub colour: [u8; 3],
}

/// The compiled pass and its buffers, reused from frame to frame.
pub struct Renderer3d {
    ctx: Arc<GpuContext>,
    pipe: Pipeline,
    view: GrowBuffer,
    vol: GrowBuffer,
    bricks: GrowBuffer,
    spheres: GrowBuffer,
    lut: GrowBuffer,
    out: GrowBuffer,
    staging: GrowBuffer,
    solid: GrowBuffer,
}

impl Renderer3d {
    /// Compile the pass on `ctx`.
    pub fn new(ctx: Arc<GpuContext>) -> Result<Renderer3d, Error> {
        use Slot::*;
        let pipe = pipeline(
            &ctx,
            RENDER3D_WGSL,
            "render3d",
            &[Uniform, Read, Read, Read, Read, Write, Read],
        )?;
        let mut lut = GrowBuffer::storage("render3d lut");
        lut.write(&ctx, &viridis_lut())?;
        Ok(Renderer3d {
            ctx,
            pipe,
            view: GrowBuffer::uniform("render3d view"),
            vol: GrowBuffer::storage("render3d volume"),
            bricks: GrowBuffer::storage("render3d bricks"),
            spheres: GrowBuffer::storage("render3d spheres"),
            lut,
            out: GrowBuffer::storage("render3d image"),
            staging: GrowBuffer::staging("render3d read-back"),
            solid: GrowBuffer::storage("render3d solid"),
        })
    }

    /// The context it renders on.
    pub fn context(&self) -> &Arc<GpuContext> {
        &self.ctx
    }

    /// The most render voxels a field may keep on this device: a quarter of
    /// the largest storage binding (one byte each), at most `cap`.
    pub fn voxel_budget(&self, cap: usize) -> usize {
        let lim = self.ctx.limits();
        let binding = lim.max_storage_buffer_binding_size.min(lim.max_buffer_size);
        ((binding / 4) as usize).min(cap).max(1)
    }

    /// Render `vol` and `spheres` seen by `cam` into a `size` image, casting
    /// one ray per pixel ([`Rays::Full`]) or one per 2 × 2 pixels
    /// ([`Rays::Half`], upsampled bilinearly: a quarter of the work).
    pub fn render(
        &mut self,
        vol: &RenderVolume,
        cam: &Camera,
        spheres: &[Sphere],
        style: &VolumeStyle,
        size: (u32, u32),
        rays: Rays,
    ) -> Result<RgbaImage, Error> {
        match rays {
            Rays::Full => self.render_at(vol, cam, spheres, style, size),
            Rays::Half => {
                let s = 2.0;
                let small = (size.0.div_ceil(2), size.1.div_ceil(2));
                let mut c = cam.clone();
                c.f /= s;
                c.cx /= s;
                c.cy /= s;
                let img = self.render_at(vol, &c, spheres, style, small)?;
                Ok(upsample2(&img, size))
            }
        }
    }

    fn render_at(
        &mut self,
        vol: &RenderVolume,
        cam: &Camera,
        spheres: &[Sphere],
        style: &VolumeStyle,
        (width, height): (u32, u32),
    ) -> Result<RgbaImage, Error> {
        let ctx = self.ctx.clone();
        let f = |v: glam::DVec3| [v.x as f32, v.y as f32, v.z as f32];
        let light = (glam::DVec3::Z * 1.0 - cam.fwd * 0.55 - cam.right * 0.35).normalize();
        let bg = style.background.map(|c| c as f32 / 255.0);
        let u = ViewUniform {
            eye: f(cam.eye),
            f: cam.f as f32,
            right: f(cam.right),
            cx: cam.cx as f32,
            up: f(cam.up),
            cy: cam.cy as f32,
            fwd: f(cam.fwd),
            density: style.density as f32,
            box_min: vol.min.map(|x| x as f32),
            surface_alpha: style.surface_alpha as f32,
            voxel: vol.voxel.map(|x| x as f32),
            n_spheres: spheres.len() as u32,
            n: vol.n.map(|x| x as u32),
            width,
            bricks: vol.bricks_n.map(|x| x as u32),
            height,
            light: f(light),
            vmax_frac: style.vmax_frac as f32,
            background: [bg[0], bg[1], bg[2], 1.0],
        };
        let mut recs: Vec<SphereRec> = spheres
            .iter()
            .map(|s| SphereRec {
                centre: s.centre.map(|x| x as f32),
                radius: s.radius as f32,
                colour: [
                    s.colour[0] as f32 / 255.0,
                    s.colour[1] as f32 / 255.0,
                    s.colour[2] as f32 / 255.0,
                    1.0,
                ],
            })
            .collect();
        if recs.is_empty() {
            recs.push(SphereRec::default()); // no zero-sized bindings
        }
        let pixels = width as u64 * height as u64;
        self.view.write(&ctx, &[u])?;
        self.vol.write(&ctx, &vol.packed_levels())?;
        self.bricks.write(&ctx, &vol.bricks)?;
        self.spheres.write(&ctx, &recs)?;
        self.out.ensure(&ctx, pixels * 4)?;
        // One bit per render voxel; one empty word when nothing is solid.
        if vol.solid.is_empty() {
            self.solid.write(&ctx, &[0u32])?;
        } else {
            self.solid.write(&ctx, &vol.solid)?;
        }
        let bufs = [
            self.view.get().expect("written"),
            self.vol.get().expect("written"),
            self.bricks.get().expect("written"),
            self.spheres.get().expect("written"),
            self.lut.get().expect("written"),
            self.out.get().expect("ensured"),
            self.solid.get().expect("written"),
        ];
        let bytes = run_and_read(
            &ctx,
            &self.pipe,
            &bufs,
            (width.div_ceil(WG), height.div_ceil(WG), 1),
            bufs[5],
            pixels * 4,
            &mut self.staging,
        )?;
        RgbaImage::from_raw(width, height, bytes)
            .ok_or_else(|| Error::Gpu("the read-back image has the wrong size".into()))
    }
}
