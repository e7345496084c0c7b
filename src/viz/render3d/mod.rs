//! The 3-D view of a run (`covsim render DIR --view 3d`, `covsim animate
//! --view 3d`): the uncovered region `Q < C*` as a translucent volume with
//! the surface `Q = C*`, ray-marched on the GPU through wgpu (any adapter,
//! lavapipe included), and the domain box, axes, agents, sectors, trails,
//! legend and time drawn over it on the CPU with the same camera.
//!
//! - [`camera`]: the orbit camera and pinhole projection (shared by the
//!   shader's rays and the overlay);
//! - [`volume`]: the field as one byte per voxel with bricks for skipping
//!   covered space, downsampled on the host when it is too large;
//! - [`gpu`]: the compute pass (`shaders/render3d.wgsl`) and its records;
//! - [`overlay`]: what the CPU draws over the read-back image.
//!
//! Run directories and snapshots are read by [`crate::viz::frames`].

pub mod camera;
pub mod gpu;
pub mod overlay;
pub mod volume;

use image::RgbaImage;

use crate::error::Error;
use crate::model::automaton::Mode;
use camera::{Camera, Viewport, DEFAULT_AZ_DEG, DEFAULT_EL_DEG, DEFAULT_FOV_DEG};
use gpu::{Rays, Renderer3d, Sphere, VolumeStyle};
use volume::RenderVolume;

/// Width of the legend panel on the right of the picture, px.
pub const LEGEND_W: u32 = 290;
/// Height of the title band, px.
pub const TITLE_H: u32 = 74;
/// Room kept around the box for the axis labels, px.
pub const FIT_MARGIN: f64 = 56.0;

/// One recorded point of an agent's trail.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrailPoint {
    /// Time, s.
    pub t: f64,
    /// Position, m.
    pub p: [f64; 3],
    /// Mode from this record to the next.
    pub mode: Mode,
}

/// An agent as the 3-D view draws it.
#[derive(Clone, Debug, PartialEq)]
pub struct Agent3d {
    /// Agent number (from 1).
    pub number: usize,
    /// Position, m.
    pub p: [f64; 3],
    /// Pitch Θ, rad.
    pub theta: f64,
    /// Yaw Ψ, rad.
    pub psi: f64,
    /// Sensing range `R`, m.
    pub range: f64,
    /// Half-angle `α`, rad.
    pub half_angle: f64,
    /// Body radius `r`, m (the sphere's radius).
    pub body_radius: f64,
    /// Mode at that time, if known (grey when not).
    pub mode: Option<Mode>,
    /// The recent track, oldest first.
    pub trail: Vec<TrailPoint>,
}

/// Everything one 3-D frame shows.
#[derive(Clone, Debug)]
pub struct Frame3d<'a> {
    /// The prepared field.
    pub volume: &'a RenderVolume,
    /// Lower corner of the domain, m.
    pub domain_min: [f64; 3],
    /// Upper corner of the domain, m.
    pub domain_max: [f64; 3],
    /// The field's own voxel edge, m.
    pub field_voxel: f64,
    /// `C*`.
    pub target: f64,
    /// `C* / vmax` of the colour scale (0.5: the slices' default `vmax = 2 C*`).
    pub vmax_frac: f64,
    /// The agents.
    pub agents: &'a [Agent3d],
    /// Simulated time shown in the title, s.
    pub time: Option<f64>,
    /// Length of the trails, s.
    pub trail_seconds: f64,
}

/// Where the camera looks from: the default 3/4 view, or `--camera AZ,EL[,DIST]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CameraSpec {
    /// Azimuth and elevation, degrees, when given.
    pub angles: Option<(f64, f64)>,
    /// Distance from the domain's centre, m, when given (else fitted).
    pub dist: Option<f64>,
}

/// The viewport of the 3-D view in a `w × h` picture (left of the legend,
/// below the title).
pub fn viewport(w: u32, h: u32) -> Viewport {
    [
        0.0,
        TITLE_H as f64,
        (w - LEGEND_W) as f64,
        (h - TITLE_H) as f64,
    ]
}

/// The camera of `spec` for the domain `[lo, hi]` in a `w × h` picture.
pub fn camera_for(
    spec: &CameraSpec,
    lo: [f64; 3],
    hi: [f64; 3],
    (w, h): (u32, u32),
) -> Result<Camera, Error> {
    let (az, el) = spec.angles.unwrap_or((DEFAULT_AZ_DEG, DEFAULT_EL_DEG));
    let vp = viewport(w, h);
    match spec.dist {
        Some(d) => {
            let c = std::array::from_fn(|a| 0.5 * (lo[a] + hi[a]));
            Camera::orbit(c, az, el, d, DEFAULT_FOV_DEG, vp)
        }
        None => Camera::fit_box(lo, hi, az, el, vp, FIT_MARGIN),
    }
}

/// Check a picture size for the 3-D view.
pub fn check_size((w, h): (u32, u32)) -> Result<(), Error> {
    if w < LEGEND_W + 300 || h < TITLE_H + 300 {
        return Err(Error::Argument {
            arg: "--size".into(),
            msg: format!(
                "{w}x{h} is too small for the 3-D view (at least {}x{})",
                LEGEND_W + 300,
                TITLE_H + 300
            ),
        });
    }
    Ok(())
}

/// Render `frame` seen by `cam` into a `size` picture: the GPU pass (with
/// `rays`), then the CPU overlay at full resolution.
pub fn render_frame(
    renderer: &mut Renderer3d,
    frame: &Frame3d,
    cam: &Camera,
    size: (u32, u32),
    rays: Rays,
) -> Result<RgbaImage, Error> {
    check_size(size)?;
    let ext = std::array::from_fn(|a| frame.domain_max[a] - frame.domain_min[a]);
    let mut style = VolumeStyle::for_extent(ext);
    style.vmax_frac = frame.vmax_frac;
    let spheres: Vec<Sphere> = frame
        .agents
        .iter()
        .map(|a| Sphere {
            centre: a.p,
            radius: a.body_radius,
            colour: a.mode.map_or([150, 150, 150], |m| {
                let c = crate::viz::plots::mode_color(m);
                [c.0, c.1, c.2]
            }),
        })
        .collect();
    let mut img = renderer.render(frame.volume, cam, &spheres, &style, size, rays)?;
    overlay::draw_overlay(&mut img, cam, frame)?;
    Ok(img)
}
