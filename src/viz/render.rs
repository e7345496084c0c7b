//! `covsim render` and `covsim animate` as library calls: their plain
//! options ([`RenderOptions`], [`AnimateOptions`]; the binary's `src/cli/`
//! turns its arguments into them), a slice of the final field or of every
//! snapshot on the CPU, and everything else (`--view 3d`, `--gpu`,
//! `--at-time`, animations) through a [`Picture`] of the fields
//! [`crate::viz::frames`] picks.

use std::path::PathBuf;

use crate::error::Error;
use crate::output::reader::{
    check_agent_count, list_snapshots, read_field, read_npy_field, read_summary, read_trajectory,
};
use crate::viz::animate::{Animation, Container};
use crate::viz::draw::{fmt_num, save_rgba};
use crate::viz::frames::{
    agents_at, final_field, nearest_field, open_gpu, snapshots, FieldAt, Picture, RunView,
    MAX_RENDER_VOXELS,
};
use crate::viz::gpu_slice::GpuSlicer;
use crate::viz::render3d::camera::parse_camera;
use crate::viz::render3d::gpu::{Rays, Renderer3d};
use crate::viz::render3d::{check_size, CameraSpec};
use crate::viz::slice::{extract_slice, render_slice, Axis, SliceStyle};

/// What `render` and `animate` draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum View {
    /// A 2-D slice of Q.
    #[default]
    Slice,
    /// The 3-D view of the uncovered region.
    ThreeD,
}

/// The options of `covsim render RUN_DIR`: a slice of Q (`axis`, `at`) or
/// the 3-D view; [`RenderOptions::new`] has every default of the command line.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Run directory written by `covsim run`.
    pub run_dir: PathBuf,
    /// Normal of the slice plane (slices).
    pub axis: Option<Axis>,
    /// Coordinate of the plane along `axis`, m (the nearest voxel layer is shown).
    pub at: Option<f64>,
    /// Output PNG (default RUN_DIR/slice_AXIS_AT.png or RUN_DIR/view3d.png);
    /// with `frames`, the frames folder (default RUN_DIR/frames or RUN_DIR/frames3d).
    pub out: Option<PathBuf>,
    /// Render every snapshot in RUN_DIR/snapshots/ as frames/frame_0000.png, …
    pub frames: bool,
    /// Top of the colour scale (default 2·C*, so C* sits mid-scale).
    pub vmax: Option<f64>,
    /// Picture size `WIDTHxHEIGHT` in pixels, as `--size` spells it
    /// (checked by [`parse_size`]).
    pub size: String,
    /// What to draw.
    pub view: View,
    /// 3-D camera `AZ,EL[,DIST]` (degrees, degrees, metres), as `--camera`
    /// spells it; `None`: a 3/4 view that shows the whole domain.
    pub camera: Option<String>,
    /// Show the snapshot (or final field) nearest this time, s.
    pub at_time: Option<f64>,
    /// Draw the slice's field area on the GPU (the rest stays on the CPU).
    pub gpu: bool,
    /// Length of the agents' trails in the 3-D view, s.
    pub trail: f64,
    /// Rays of the 3-D view (default: full for one picture, half with `frames`).
    pub rays: Option<Rays>,
}

impl RenderOptions {
    /// The options of `covsim render RUN_DIR` with every default (no plane yet).
    pub fn new(run_dir: impl Into<PathBuf>) -> RenderOptions {
        RenderOptions {
            run_dir: run_dir.into(),
            axis: None,
            at: None,
            out: None,
            frames: false,
            vmax: None,
            size: "1200x800".into(),
            view: View::Slice,
            camera: None,
            at_time: None,
            gpu: false,
            trail: 300.0,
            rays: None,
        }
    }

    /// The plane of a slice: `axis` and `at`, both required.
    pub fn plane(&self) -> Result<(Axis, f64), Error> {
        plane(self.axis, self.at)
    }
}

/// The options of `covsim animate RUN_DIR --out FILE`: every snapshot as a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct AnimateOptions {
    /// Run directory written by `covsim run --snapshot-every S`.
    pub run_dir: PathBuf,
    /// The animation: `.gif`, or `.mp4` (needs ffmpeg).
    pub out: PathBuf,
    /// What to draw.
    pub view: View,
    /// Normal of the slice plane.
    pub axis: Option<Axis>,
    /// Coordinate of the plane along `axis`, m.
    pub at: Option<f64>,
    /// 3-D camera `AZ,EL[,DIST]` (degrees, degrees, metres).
    pub camera: Option<String>,
    /// Top of the colour scale (default 2·C*).
    pub vmax: Option<f64>,
    /// Frame size `WIDTHxHEIGHT` in pixels.
    pub size: String,
    /// Frames per second.
    pub fps: f64,
    /// Draw a slice's field area on the GPU.
    pub gpu: bool,
    /// Length of the agents' trails in the 3-D view, s.
    pub trail: f64,
    /// Rays of the 3-D view.
    pub rays: Rays,
}

impl AnimateOptions {
    /// The options of `covsim animate RUN_DIR --out OUT` with every default.
    pub fn new(run_dir: impl Into<PathBuf>, out: impl Into<PathBuf>) -> AnimateOptions {
        AnimateOptions {
            run_dir: run_dir.into(),
            out: out.into(),
            view: View::Slice,
            axis: None,
            at: None,
            camera: None,
            vmax: None,
            size: "960x640".into(),
            fps: 8.0,
            gpu: false,
            trail: 300.0,
            rays: Rays::Half,
        }
    }
}

fn plane(axis: Option<Axis>, at: Option<f64>) -> Result<(Axis, f64), Error> {
    match (axis, at) {
        (Some(a), Some(at)) => Ok((a, at)),
        _ => Err(Error::Argument {
            arg: "--axis/--at".into(),
            msg: "a slice needs both --axis x|y|z and --at METRES (or use --view 3d)".into(),
        }),
    }
}

/// Parse `WIDTHxHEIGHT`.
pub fn parse_size(s: &str) -> Result<(u32, u32), Error> {
    let bad = || Error::Argument {
        arg: "--size".into(),
        msg: format!("expected WIDTHxHEIGHT (e.g. 1200x800), got {s:?}"),
    };
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if !(400..=8000).contains(&w) || !(300..=8000).contains(&h) {
        return Err(Error::Argument {
            arg: "--size".into(),
            msg: format!("{w}x{h} is outside 400x300 … 8000x8000"),
        });
    }
    Ok((w, h))
}

/// `slice_AXIS_AT.png`, the default name of a slice.
pub fn default_slice_name(axis: Axis, at: f64) -> String {
    format!("slice_{}_{}.png", axis.name(), at)
}

/// `covsim render`: writes the pictures and returns their files.
pub fn render_files(args: &RenderOptions) -> Result<Vec<PathBuf>, Error> {
    if args.view == View::ThreeD || args.gpu || args.at_time.is_some() {
        return render_view_files(args);
    }
    let dir = &args.run_dir;
    let (width, height) = parse_size(&args.size)?;
    let (axis, at) = args.plane()?;
    let summary = read_summary(dir)?;
    let grid = summary.grid.clone();
    let target = summary.target;
    let vmax = args.vmax.unwrap_or(2.0 * target);
    let traj = read_trajectory(dir)?;
    check_agent_count(dir, &summary, &traj)?;
    let voxels = crate::output::voxels::read(dir, grid.shape)?;
    let mut opts = SliceStyle {
        width,
        height,
        vmax,
        target,
        time: None,
    };
    if !args.frames {
        let field = read_field(dir, Some(&grid))?;
        let slice = extract_slice(&field, &grid, axis, at)?.with_solids(voxels.as_ref());
        let agents = agents_at(&summary, &traj, None)?;
        opts.time = Some(summary.sim_time);
        let img = render_slice(&slice, &agents, &opts)?;
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| dir.join(default_slice_name(axis, at)));
        save_rgba(&out, &img.image)?;
        return Ok(vec![out]);
    }
    let snaps = list_snapshots(dir)?;
    if snaps.is_empty() {
        return Err(Error::input(
            dir.join("snapshots"),
            "-",
            "no snapshots (run `covsim run SCENE --snapshot-every S` to keep them)",
        ));
    }
    let frames_dir = args.out.clone().unwrap_or_else(|| dir.join("frames"));
    std::fs::create_dir_all(&frames_dir).map_err(|e| Error::io(&frames_dir, e))?;
    let mut files = Vec::new();
    for (k, snap) in snaps.iter().enumerate() {
        let (field, shape) = read_npy_field(&snap.path)?;
        if shape != grid.shape {
            return Err(Error::input(
                &snap.path,
                "shape",
                format!(
                    "{shape:?} does not match summary.json grid.shape {:?}",
                    grid.shape
                ),
            ));
        }
        let slice = extract_slice(&field, &grid, axis, at)?.with_solids(voxels.as_ref());
        let agents = agents_at(&summary, &traj, Some(snap.t))?;
        opts.time = Some(snap.t);
        let img = render_slice(&slice, &agents, &opts)?;
        let out = frames_dir.join(format!("frame_{k:04}.png"));
        save_rgba(&out, &img.image)?;
        files.push(out);
    }
    Ok(files)
}

/// What a picture is, from either command's arguments.
struct PictureSpec<'a> {
    view: View,
    axis: Option<Axis>,
    at: Option<f64>,
    camera: Option<&'a str>,
    vmax: Option<f64>,
    size: (u32, u32),
    gpu: bool,
    trail: f64,
    rays: Rays,
}

fn picture(spec: &PictureSpec, run: &RunView) -> Result<Picture, Error> {
    let vmax = spec.vmax.unwrap_or(2.0 * run.target);
    if !(vmax > 0.0 && vmax.is_finite()) {
        return Err(Error::Argument {
            arg: "--vmax".into(),
            msg: format!("must be a positive number, got {vmax}"),
        });
    }
    match spec.view {
        View::Slice => {
            let (axis, at) = plane(spec.axis, spec.at)?;
            let gpu = if spec.gpu {
                Some(Box::new(GpuSlicer::new(open_gpu()?)?))
            } else {
                None
            };
            Ok(Picture::Slice {
                axis,
                at,
                opts: SliceStyle {
                    width: spec.size.0,
                    height: spec.size.1,
                    vmax,
                    target: run.target,
                    time: None,
                },
                gpu,
            })
        }
        View::ThreeD => {
            check_size(spec.size)?;
            if !(spec.trail.is_finite() && spec.trail >= 0.0) {
                return Err(Error::Argument {
                    arg: "--trail".into(),
                    msg: format!(
                        "must be a non-negative number of seconds, got {}",
                        spec.trail
                    ),
                });
            }
            let camera = match spec.camera {
                Some(s) => {
                    let (az, el, dist) = parse_camera(s)?;
                    CameraSpec {
                        angles: Some((az, el)),
                        dist,
                    }
                }
                None => CameraSpec::default(),
            };
            // Bad camera values are input errors before any GPU work.
            crate::viz::render3d::camera_for(&camera, run.grid.min, run.grid.max(), spec.size)?;
            let renderer = Renderer3d::new(open_gpu()?)?;
            Ok(Picture::View3d {
                renderer: Box::new(renderer),
                camera,
                size: spec.size,
                trail: spec.trail,
                vmax_frac: run.target / vmax,
                max_voxels: MAX_RENDER_VOXELS,
                rays: spec.rays,
            })
        }
    }
}

/// `covsim render` through [`Picture`]: `--view 3d`, `--gpu`, `--at-time`.
fn render_view_files(args: &RenderOptions) -> Result<Vec<PathBuf>, Error> {
    let dir = &args.run_dir;
    let size = parse_size(&args.size)?;
    let run = RunView::load(dir)?;
    let spec = PictureSpec {
        view: args.view,
        axis: args.axis,
        at: args.at,
        camera: args.camera.as_deref(),
        vmax: args.vmax,
        size,
        gpu: args.gpu,
        trail: args.trail,
        rays: args
            .rays
            .unwrap_or(if args.frames { Rays::Half } else { Rays::Full }),
    };
    if args.view == View::Slice {
        args.plane()?;
    }
    let fields: Vec<FieldAt> = if args.frames {
        snapshots(&run)?
    } else {
        match args.at_time {
            Some(t) => {
                let f = nearest_field(&run, t)?;
                eprintln!(
                    "t = {} s: {}",
                    fmt_num(f.t),
                    f.path.file_name().unwrap_or_default().to_string_lossy()
                );
                vec![f]
            }
            None => vec![final_field(&run)],
        }
    };
    let mut pic = picture(&spec, &run)?;
    let mut files = Vec::new();
    if args.frames {
        let default = if args.view == View::ThreeD {
            "frames3d"
        } else {
            "frames"
        };
        let frames_dir = args.out.clone().unwrap_or_else(|| dir.join(default));
        std::fs::create_dir_all(&frames_dir).map_err(|e| Error::io(&frames_dir, e))?;
        for (k, f) in fields.iter().enumerate() {
            let img = pic.draw(&run, f)?;
            let out = frames_dir.join(format!("frame_{k:04}.png"));
            save_rgba(&out, &img)?;
            files.push(out);
        }
        return Ok(files);
    }
    let f = &fields[0];
    let img = pic.draw(&run, f)?;
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = match args.view {
            View::ThreeD => "view3d".to_string(),
            View::Slice => {
                let (axis, at) = args.plane().expect("checked");
                default_slice_name(axis, at)
                    .trim_end_matches(".png")
                    .to_string()
            }
        };
        match args.at_time {
            Some(_) => dir.join(format!("{stem}_t{}.png", fmt_num(f.t))),
            None => dir.join(format!("{stem}.png")),
        }
    });
    save_rgba(&out, &img)?;
    files.push(out);
    Ok(files)
}

/// `covsim animate`: every snapshot, in time order, one frame each; returns
/// the animation's file.
pub fn animate(args: &AnimateOptions) -> Result<PathBuf, Error> {
    if Container::of(&args.out)? == Container::Mp4 {
        crate::viz::animate::find_ffmpeg()?;
    }
    let size = parse_size(&args.size)?;
    let run = RunView::load(&args.run_dir)?;
    let fields = snapshots(&run)?;
    let spec = PictureSpec {
        view: args.view,
        axis: args.axis,
        at: args.at,
        camera: args.camera.as_deref(),
        vmax: args.vmax,
        size,
        gpu: args.gpu,
        trail: args.trail,
        rays: args.rays,
    };
    let mut pic = picture(&spec, &run)?;
    let mut anim = Animation::create(&args.out, args.fps)?;
    for f in &fields {
        let img = pic.draw(&run, f)?;
        anim.push(img, &args.out)?;
    }
    anim.finish()?;
    Ok(args.out.clone())
}
