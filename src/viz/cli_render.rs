//! The command-line side of the GPU renders: `covsim render` with
//! `--view 3d`, `--gpu` or `--at-time`, and `covsim animate`. Both build a
//! [`Picture`] from their arguments and draw the fields [`crate::viz::frames`]
//! picks.

use std::path::PathBuf;

use crate::error::Error;
use crate::viz::animate::{Animation, Container};
use crate::viz::cli::{default_slice_name, parse_size, AxisArg, RenderArgs, ViewArg};
use crate::viz::draw::{fmt_num, save_rgba};
use crate::viz::frames::{
    final_field, nearest_field, open_gpu, snapshots, FieldAt, Picture, RunView, MAX_RENDER_VOXELS,
};
use crate::viz::gpu_slice::GpuSlicer;
use crate::viz::render3d::camera::parse_camera;
use crate::viz::render3d::gpu::{Rays, Renderer3d};
use crate::viz::render3d::{check_size, CameraSpec};
use crate::viz::slice::{Axis, RenderOptions};

/// `covsim animate RUN_DIR --out FILE.gif|FILE.mp4`: every snapshot as a frame.
#[derive(clap::Args, Debug, Clone)]
pub struct AnimateArgs {
    /// Run directory written by `covsim run --snapshot-every S`.
    pub run_dir: PathBuf,
    /// The animation: `.gif`, or `.mp4` (needs ffmpeg).
    #[arg(long)]
    pub out: PathBuf,
    /// What to draw: a 2-D slice (needs --axis and --at) or the 3-D view.
    #[arg(long, value_enum, default_value_t = ViewArg::Slice)]
    pub view: ViewArg,
    /// Normal of the slice plane.
    #[arg(long, value_enum)]
    pub axis: Option<AxisArg>,
    /// Coordinate of the plane along --axis, m.
    #[arg(long, allow_negative_numbers = true)]
    pub at: Option<f64>,
    /// 3-D camera AZ,EL[,DIST] (degrees, degrees, metres).
    #[arg(long, value_name = "AZ,EL[,DIST]", allow_hyphen_values = true)]
    pub camera: Option<String>,
    /// Top of the colour scale (default 2·C*).
    #[arg(long)]
    pub vmax: Option<f64>,
    /// Frame size WIDTHxHEIGHT in pixels.
    #[arg(long, default_value = "960x640")]
    pub size: String,
    /// Frames per second.
    #[arg(long, default_value_t = 8.0)]
    pub fps: f64,
    /// Draw a slice's field area on the GPU.
    #[arg(long)]
    pub gpu: bool,
    /// Length of the agents' trails in the 3-D view, s.
    #[arg(long, default_value_t = 300.0)]
    pub trail: f64,
    /// Rays of the 3-D view: one per pixel, or one per 2 × 2 pixels.
    #[arg(long, value_enum, default_value_t = RaysArg::Half)]
    pub rays: RaysArg,
}

/// `--rays`: how many rays the 3-D view casts.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum RaysArg {
    /// One per pixel.
    Full,
    /// One per 2 × 2 pixels, upsampled (a quarter of the GPU work).
    Half,
}

impl From<RaysArg> for Rays {
    fn from(r: RaysArg) -> Rays {
        match r {
            RaysArg::Full => Rays::Full,
            RaysArg::Half => Rays::Half,
        }
    }
}

/// What a picture is, from either command's arguments.
struct PictureSpec<'a> {
    view: ViewArg,
    axis: Option<AxisArg>,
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
        ViewArg::Slice => {
            let (axis, at) = match (spec.axis, spec.at) {
                (Some(a), Some(at)) => (Axis::from(a), at),
                _ => {
                    return Err(Error::Argument {
                        arg: "--axis/--at".into(),
                        msg: "a slice needs both --axis x|y|z and --at METRES (or use --view 3d)"
                            .into(),
                    })
                }
            };
            let gpu = if spec.gpu {
                Some(Box::new(GpuSlicer::new(open_gpu()?)?))
            } else {
                None
            };
            Ok(Picture::Slice {
                axis,
                at,
                opts: RenderOptions {
                    width: spec.size.0,
                    height: spec.size.1,
                    vmax,
                    target: run.target,
                    time: None,
                },
                gpu,
            })
        }
        ViewArg::ThreeD => {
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
pub fn render_view_files(args: &RenderArgs) -> Result<Vec<PathBuf>, Error> {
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
        rays: args.rays.map(Rays::from).unwrap_or(if args.frames {
            Rays::Half
        } else {
            Rays::Full
        }),
    };
    if args.view == ViewArg::Slice {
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
        let default = if args.view == ViewArg::ThreeD {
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
            ViewArg::ThreeD => "view3d".to_string(),
            ViewArg::Slice => {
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

/// Run `covsim animate`: every snapshot, in time order, one frame each.
pub fn animate(args: &AnimateArgs) -> Result<PathBuf, Error> {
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
        rays: args.rays.into(),
    };
    let mut pic = picture(&spec, &run)?;
    let mut anim = Animation::create(&args.out, args.fps)?;
    for f in &fields {
        let img = pic.draw(&run, f)?;
        anim.push(img, &args.out)?;
    }
    anim.finish()?;
    println!("{}", args.out.display());
    Ok(args.out.clone())
}
