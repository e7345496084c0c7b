//! Slice renders of the coverage field `Q` (`covsim render`).
//!
//! [`extract_slice`] cuts the voxel layer nearest a coordinate out of the
//! `(nz, ny, nx)` field; [`render_slice`] turns that slice and the agents'
//! poses into an RGBA picture. The latter is a pure function of plain inputs
//! (values, geometry, poses, options → pixels), so that a GPU twin can be
//! compared with it pixel for pixel:
//!
//! - every plot pixel shows the voxel under the pixel's centre, coloured
//!   `viridis(Q / vmax)` (clamped), with equal metres per pixel on both axes;
//!   a solid voxel (a run among obstacles, [`Slice::with_solids`]) is
//!   [`SOLID_GREY`] instead, and the legend shows a grey swatch "solid";
//! - a colour bar from 0 to `vmax` with the `C*` level marked;
//! - each agent within `R` of the plane: a marker at its projected position
//!   (radius = body radius, at least 6 px), its camera axis projected, its
//!   number; and the outline of its footprint where the plane cuts it: the
//!   boundary of the set of pixels whose plane point has `S > 0`
//!   ([`crate::model::sensing::sensing`]).
//!
//! Text is drawn with the embedded font ([`crate::viz::font`]).
//!
//! This file is the geometry and sampling: the axes, the slice and its
//! extraction, the agents and the options. `layout.rs` places the parts of
//! the picture and maps pixels to plane points; `render.rs` draws.

mod layout;
mod render;

use crate::error::Error;
use crate::model::sensing::Sensor;
use crate::output::reader::{GridSummary, Mode};
use crate::output::voxels::VoxelClasses;

pub use layout::{layout, voxel_of_pixel, SliceLayout};
pub use render::{render_slice, render_slice_with, SliceImage};

/// The colour of solid voxels in a slice.
pub const SOLID_GREY: [u8; 3] = [150, 150, 150];

/// The axis normal to the slice plane.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// Plane `x = const` (shows y–z).
    X,
    /// Plane `y = const` (shows x–z).
    Y,
    /// Plane `z = const` (shows x–y).
    Z,
}

impl Axis {
    /// World axis index (0 = x, 1 = y, 2 = z).
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// `x`, `y` or `z`.
    pub fn name(self) -> &'static str {
        ["x", "y", "z"][self.index()]
    }

    /// The world axes shown horizontally and vertically.
    pub fn plane_axes(self) -> (usize, usize) {
        match self {
            Axis::X => (1, 2),
            Axis::Y => (0, 2),
            Axis::Z => (0, 1),
        }
    }

    /// Parse `x`, `y` or `z`.
    pub fn parse(s: &str) -> Option<Axis> {
        match s.trim().to_ascii_lowercase().as_str() {
            "x" => Some(Axis::X),
            "y" => Some(Axis::Y),
            "z" => Some(Axis::Z),
            _ => None,
        }
    }
}

/// One voxel layer of the field.
#[derive(Clone, Debug, PartialEq)]
pub struct Slice {
    /// The plane's normal.
    pub axis: Axis,
    /// Voxel index of the layer along `axis`.
    pub index: usize,
    /// Number of voxel layers along `axis`.
    pub layers: usize,
    /// The plane's coordinate along `axis` (the layer's voxel centres), m.
    pub coord: f64,
    /// Voxels along the horizontal (u) and vertical (v) axes.
    pub nu: usize,
    /// See `nu`.
    pub nv: usize,
    /// Lower corner of the slice in (u, v), m.
    pub min_uv: [f64; 2],
    /// Voxel edge, m.
    pub h: f64,
    /// Values, u fastest, rows from low v to high v.
    pub values: Vec<f32>,
    /// Which voxels of the layer are solid (same order as `values`), when the
    /// run has obstacles ([`Slice::with_solids`]): drawn grey.
    pub solid: Option<Vec<bool>>,
}

impl Slice {
    /// Value of voxel `(iu, iv)`.
    #[inline]
    pub fn at(&self, iu: usize, iv: usize) -> f32 {
        self.values[iv * self.nu + iu]
    }

    /// Upper corner in (u, v), m.
    pub fn max_uv(&self) -> [f64; 2] {
        [
            self.min_uv[0] + self.nu as f64 * self.h,
            self.min_uv[1] + self.nv as f64 * self.h,
        ]
    }

    /// Largest value.
    pub fn max(&self) -> f32 {
        self.values.iter().cloned().fold(0.0, f32::max)
    }

    /// Whether voxel `(iu, iv)` is solid.
    #[inline]
    pub fn is_solid(&self, iu: usize, iv: usize) -> bool {
        self.solid.as_ref().is_some_and(|s| s[iv * self.nu + iu])
    }

    /// The slice with the solid voxels of the run's `voxels.npy`
    /// (`output::voxels`, same grid `(nz, ny, nx)`) marked; unchanged when
    /// the run has none.
    pub fn with_solids(mut self, classes: Option<&VoxelClasses>) -> Slice {
        self.solid = classes.map(|c| {
            let [nz, ny, nx] = c.shape;
            layer_indices(self.axis, self.index, [nx, ny, nz])
                .map(|i| c.solid(i))
                .collect()
        });
        self
    }
}

/// The flat indices (C order of `(nz, ny, nx)`, `n = [nx, ny, nz]`) of layer
/// `index` along `axis`, u fastest, rows from low v to high v.
fn layer_indices(axis: Axis, index: usize, n: [usize; 3]) -> impl Iterator<Item = usize> {
    let a = axis.index();
    let (ua, va) = axis.plane_axes();
    (0..n[va]).flat_map(move |iv| {
        (0..n[ua]).map(move |iu| {
            let mut ijk = [0usize; 3];
            ijk[a] = index;
            ijk[ua] = iu;
            ijk[va] = iv;
            (ijk[2] * n[1] + ijk[1]) * n[0] + ijk[0]
        })
    })
}

/// Cut the voxel layer whose centres are nearest `at` (m) along `axis` out of
/// `field` (`grid.shape = (nz, ny, nx)`, C order). `at` must lie within the
/// domain (else an [`Error::Argument`] for `--at`).
pub fn extract_slice(
    field: &[f32],
    grid: &GridSummary,
    axis: Axis,
    at: f64,
) -> Result<Slice, Error> {
    let [nz, ny, nx] = grid.shape;
    if field.len() != nx * ny * nz {
        return Err(Error::Other(format!(
            "field has {} values but the grid {:?} needs {}",
            field.len(),
            grid.shape,
            nx * ny * nz
        )));
    }
    let a = axis.index();
    let lo = grid.min[a];
    let hi = grid.max()[a];
    if !(at >= lo && at <= hi) {
        return Err(Error::Argument {
            arg: "--at".into(),
            msg: format!(
                "{at} m is outside the domain along {} ([{lo}, {hi}] m)",
                axis.name()
            ),
        });
    }
    let n = grid.n(a);
    let index = (((at - lo) / grid.voxel).floor().max(0.0) as usize).min(n - 1);
    let coord = lo + (index as f64 + 0.5) * grid.voxel;
    let (ua, va) = axis.plane_axes();
    let (nu, nv) = (grid.n(ua), grid.n(va));
    let values = layer_indices(axis, index, [nx, ny, nz])
        .map(|i| field[i])
        .collect();
    Ok(Slice {
        axis,
        index,
        layers: n,
        coord,
        nu,
        nv,
        min_uv: [grid.min[ua], grid.min[va]],
        h: grid.voxel,
        values,
        solid: None,
    })
}

/// An agent's pose and sensor, for drawing over a slice.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceAgent {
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
    /// Body radius `r`, m.
    pub body_radius: f64,
    /// Mode at that time, if known.
    pub mode: Option<Mode>,
}

impl SliceAgent {
    fn sensor(&self) -> Sensor {
        Sensor {
            p: self.p,
            theta: self.theta,
            psi: self.psi,
            range: self.range,
            half_angle: self.half_angle,
        }
    }
}

/// How a slice picture looks: size, colour scale, title time.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceStyle {
    /// Image width, px (at least 400).
    pub width: u32,
    /// Image height, px (at least 300).
    pub height: u32,
    /// Value at the top of the colour scale (> 0); larger values saturate.
    pub vmax: f64,
    /// `C*`, marked on the colour bar.
    pub target: f64,
    /// Simulated time shown in the title, s.
    pub time: Option<f64>,
}

impl Default for SliceStyle {
    fn default() -> Self {
        SliceStyle {
            width: 1200,
            height: 800,
            vmax: 1.0,
            target: 0.5,
            time: None,
        }
    }
}
