//! Frames of a run directory: which field a picture shows (the final
//! `field.npy`, the snapshot nearest a time, or every snapshot in time
//! order), and how one picture is made of it ([`Picture`]: a 2-D slice on
//! the CPU or with its field area on the GPU, or the 3-D view). `covsim
//! render` (with `--view 3d`, `--gpu` or `--at-time`) and `covsim animate`
//! draw through it.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use image::RgbaImage;

use crate::error::Error;
use crate::field::gpu::{AdapterSelector, GpuContext};
use crate::output::reader::{
    list_snapshots, read_npy_field, read_summary, read_trajectory, GridSummary, Summary, Trajectory,
};
use crate::output::voxels::VoxelClasses;
use crate::viz::gpu_slice::GpuSlicer;
use crate::viz::render3d::gpu::{Rays, Renderer3d};
use crate::viz::render3d::volume::prepare_with;
use crate::viz::render3d::{camera_for, render_frame, Agent3d, CameraSpec, Frame3d, TrailPoint};
use crate::viz::slice::{extract_slice, render_slice, Axis, SliceAgent, SliceStyle};

/// Default cap on the voxels the 3-D view keeps (one byte each on the GPU);
/// larger fields are downsampled on the host.
pub const MAX_RENDER_VOXELS: usize = 16 << 20;

/// The agents' poses at the record nearest `t` (the last record when `None`).
/// `trajectory.csv` must have a track for each agent of `summary` (see
/// [`crate::output::reader::check_agent_count`]); an error otherwise.
pub fn agents_at(
    summary: &Summary,
    traj: &Trajectory,
    t: Option<f64>,
) -> Result<Vec<SliceAgent>, Error> {
    let params = &summary.agents_params;
    if params.len() != traj.tracks.len() {
        return Err(Error::Other(format!(
            "summary.json lists {} agents, trajectory.csv has {}",
            params.len(),
            traj.tracks.len()
        )));
    }
    let mut out = Vec::new();
    for (i, (tr, p)) in traj.tracks.iter().zip(params).enumerate() {
        let k = match t {
            Some(t) => tr.nearest(t),
            None => tr.t.len().checked_sub(1),
        };
        let Some(k) = k else { continue };
        out.push(SliceAgent {
            number: i + 1,
            p: tr.pos[k],
            theta: tr.att[k][1],
            psi: tr.att[k][2],
            range: p.range,
            half_angle: p.half_angle_deg.to_radians(),
            body_radius: p.body_radius,
            mode: Some(tr.mode[k]),
        });
    }
    Ok(out)
}

/// A run directory's summary and trajectory, read once for many frames.
#[derive(Clone, Debug)]
pub struct RunView {
    /// The run directory.
    pub dir: PathBuf,
    /// `summary.json`.
    pub summary: Summary,
    /// `trajectory.csv`.
    pub traj: Trajectory,
    /// The voxel grid.
    pub grid: GridSummary,
    /// `C*`.
    pub target: f64,
    /// The time of `field.npy`, s.
    pub end_time: f64,
    /// What each voxel is (`voxels.npy`), when the run has obstacles or a region.
    pub voxels: Option<VoxelClasses>,
}

impl RunView {
    /// Read `dir`'s summary and trajectory.
    pub fn load(dir: &Path) -> Result<RunView, Error> {
        let summary = read_summary(dir)?;
        let grid = summary.grid.clone();
        let target = summary.target;
        let traj = read_trajectory(dir)?;
        crate::output::reader::check_agent_count(dir, &summary, &traj)?;
        let end_time = summary.sim_time;
        let voxels = crate::output::voxels::read(dir, grid.shape)?;
        Ok(RunView {
            dir: dir.to_path_buf(),
            summary,
            traj,
            grid,
            target,
            end_time,
            voxels,
        })
    }

    /// The agents at the record nearest `t`, with their trails over
    /// `[t − trail, t]` (at most about 400 points each).
    pub fn agents_3d(&self, t: f64, trail: f64) -> Result<Vec<Agent3d>, Error> {
        let now = agents_at(&self.summary, &self.traj, Some(t))?;
        Ok(now
            .into_iter()
            .map(|a| {
                let tr = &self.traj.tracks[a.number - 1];
                let k1 = tr.t.partition_point(|&x| x <= t + 1e-9);
                let k0 = tr.t.partition_point(|&x| x < t - trail);
                let stride = (k1.saturating_sub(k0) / 400).max(1);
                let mut pts: Vec<TrailPoint> = (k0..k1)
                    .step_by(stride)
                    .map(|k| TrailPoint {
                        t: tr.t[k],
                        p: tr.pos[k],
                        mode: tr.mode[k],
                    })
                    .collect();
                if k1 > k0 && (k1 - 1 - k0) % stride != 0 {
                    let k = k1 - 1;
                    pts.push(TrailPoint {
                        t: tr.t[k],
                        p: tr.pos[k],
                        mode: tr.mode[k],
                    });
                }
                Agent3d {
                    number: a.number,
                    p: a.p,
                    theta: a.theta,
                    psi: a.psi,
                    range: a.range,
                    half_angle: a.half_angle,
                    body_radius: a.body_radius,
                    mode: a.mode,
                    trail: pts,
                }
            })
            .collect())
    }
}

/// A field file and the simulated time it holds.
#[derive(Clone, Debug, PartialEq)]
pub struct FieldAt {
    /// Time, s.
    pub t: f64,
    /// The `.npy` file.
    pub path: PathBuf,
}

/// The final field, `field.npy`.
pub fn final_field(run: &RunView) -> FieldAt {
    FieldAt {
        t: run.end_time,
        path: run.dir.join("field.npy"),
    }
}

/// The snapshots in time order; an input error when there are none.
pub fn snapshots(run: &RunView) -> Result<Vec<FieldAt>, Error> {
    let snaps = list_snapshots(&run.dir)?;
    if snaps.is_empty() {
        return Err(Error::input(
            run.dir.join("snapshots"),
            "-",
            "no snapshots (run `covsim run SCENE --snapshot-every S` to keep them)",
        ));
    }
    Ok(snaps
        .into_iter()
        .map(|s| FieldAt {
            t: s.t,
            path: s.path,
        })
        .collect())
}

/// The field nearest in time to `t`: a snapshot, or `field.npy` at the run's
/// end (the earlier one on a tie).
pub fn nearest_field(run: &RunView, t: f64) -> Result<FieldAt, Error> {
    if !t.is_finite() {
        return Err(Error::Argument {
            arg: "--at-time".into(),
            msg: format!("must be a number of seconds, got {t}"),
        });
    }
    let mut cands: Vec<FieldAt> = list_snapshots(&run.dir)?
        .into_iter()
        .map(|s| FieldAt {
            t: s.t,
            path: s.path,
        })
        .collect();
    let end = final_field(run);
    if end.path.is_file() && cands.iter().all(|c| (c.t - end.t).abs() > 1e-9) {
        cands.push(end);
    }
    cands
        .into_iter()
        .min_by(|a, b| {
            (a.t - t)
                .abs()
                .total_cmp(&(b.t - t).abs())
                .then(a.t.total_cmp(&b.t))
        })
        .ok_or_else(|| {
            Error::input(
                &run.dir,
                "-",
                "no field.npy and no snapshots to pick --at-time from",
            )
        })
}

/// Read a field file and check its shape against the run's grid.
pub fn read_field_at(run: &RunView, at: &FieldAt) -> Result<Vec<f32>, Error> {
    let (field, shape) = read_npy_field(&at.path)?;
    if shape != run.grid.shape {
        return Err(Error::input(
            &at.path,
            "shape",
            format!(
                "{shape:?} does not match summary.json grid.shape {:?}",
                run.grid.shape
            ),
        ));
    }
    Ok(field)
}

/// Open the GPU for a render, with the lavapipe hint when there is none.
pub fn open_gpu() -> Result<Arc<GpuContext>, Error> {
    crate::viz::gpu::open(&AdapterSelector::any())
}

/// How one picture of a field is drawn.
pub enum Picture {
    /// A 2-D slice: on the CPU, or with its field area on the GPU.
    Slice {
        /// Normal of the plane.
        axis: Axis,
        /// Coordinate of the plane, m.
        at: f64,
        /// Picture options (the time is set per frame).
        opts: SliceStyle,
        /// The GPU pass, for `--gpu`.
        gpu: Option<Box<GpuSlicer>>,
    },
    /// The 3-D view.
    View3d {
        /// The GPU pass.
        renderer: Box<Renderer3d>,
        /// The camera.
        camera: CameraSpec,
        /// Picture size, px.
        size: (u32, u32),
        /// Trail length, s.
        trail: f64,
        /// `C* / vmax` of the colour scale.
        vmax_frac: f64,
        /// Cap on the render voxels.
        max_voxels: usize,
        /// Rays per pixel.
        rays: Rays,
    },
}

impl Picture {
    /// Draw the field `at` of `run`.
    pub fn draw(&mut self, run: &RunView, at: &FieldAt) -> Result<RgbaImage, Error> {
        let field = read_field_at(run, at)?;
        match self {
            Picture::Slice {
                axis,
                at: coord,
                opts,
                gpu,
            } => {
                let slice = extract_slice(&field, &run.grid, *axis, *coord)?
                    .with_solids(run.voxels.as_ref());
                let agents = agents_at(&run.summary, &run.traj, Some(at.t))?;
                opts.time = Some(at.t);
                let img = match gpu {
                    Some(g) => g.render(&slice, &agents, opts)?,
                    None => render_slice(&slice, &agents, opts)?,
                };
                Ok(img.image)
            }
            Picture::View3d {
                renderer,
                camera,
                size,
                trail,
                vmax_frac,
                max_voxels,
                rays,
            } => {
                let g = &run.grid;
                let budget = renderer.voxel_budget(*max_voxels);
                let vol = prepare_with(
                    &field,
                    g.shape,
                    g.min,
                    g.voxel,
                    run.target,
                    budget,
                    run.voxels.as_ref(),
                )?;
                drop(field);
                let agents = run.agents_3d(at.t, *trail)?;
                let (lo, hi) = (g.min, g.max());
                let cam = camera_for(camera, lo, hi, *size)?;
                let frame = Frame3d {
                    volume: &vol,
                    domain_min: lo,
                    domain_max: hi,
                    field_voxel: g.voxel,
                    target: run.target,
                    vmax_frac: *vmax_frac,
                    agents: &agents,
                    time: Some(at.t),
                    trail_seconds: *trail,
                };
                render_frame(renderer, &frame, &cam, *size, *rays)
            }
        }
    }
}
