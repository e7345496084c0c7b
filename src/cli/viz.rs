//! The `plot`, `compare`, `render`, `animate` and `report` subcommands:
//! their clap arguments, turned into the library's plain options
//! ([`covsim::viz::RenderOptions`], [`covsim::viz::AnimateOptions`]) or
//! calls, and what each prints.

use std::path::PathBuf;

use covsim::viz::render3d::gpu::Rays;
use covsim::viz::slice::Axis;
use covsim::viz::{AnimateOptions, RenderOptions, View};
use covsim::Error;

/// `covsim plot DIR`: the paper's figures of one run, or an ensemble's
/// figures of a sweep directory.
#[derive(clap::Args, Debug, Clone)]
pub struct PlotArgs {
    /// Run directory written by `covsim run`, or sweep directory written by
    /// `covsim sweep` (one with plan.json).
    pub run_dir: PathBuf,
    /// Output folder (default DIR/plots).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `covsim compare RUN_DIR...`: overlay several runs and print a table.
#[derive(clap::Args, Debug, Clone)]
pub struct CompareArgs {
    /// Run directories written by `covsim run`.
    #[arg(required = true, num_args = 1..)]
    pub run_dirs: Vec<PathBuf>,
    /// Output figure.
    #[arg(long, default_value = "compare.png")]
    pub out: PathBuf,
}

/// The slice plane's normal, for clap.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum AxisArg {
    /// Plane x = const.
    X,
    /// Plane y = const.
    Y,
    /// Plane z = const.
    Z,
}

impl From<AxisArg> for Axis {
    fn from(a: AxisArg) -> Axis {
        match a {
            AxisArg::X => Axis::X,
            AxisArg::Y => Axis::Y,
            AxisArg::Z => Axis::Z,
        }
    }
}

/// `covsim render RUN_DIR --axis x|y|z --at METRES`: a slice of Q;
/// `--view 3d`: the 3-D view.
#[derive(clap::Args, Debug, Clone)]
pub struct RenderArgs {
    /// Run directory written by `covsim run`.
    pub run_dir: PathBuf,
    /// Normal of the slice plane (slices).
    #[arg(long, value_enum)]
    pub axis: Option<AxisArg>,
    /// Coordinate of the plane along --axis, m (the nearest voxel layer is shown).
    #[arg(long, allow_negative_numbers = true)]
    pub at: Option<f64>,
    /// Output PNG (default RUN_DIR/slice_AXIS_AT.png or RUN_DIR/view3d.png);
    /// with --frames, the frames folder (default RUN_DIR/frames or RUN_DIR/frames3d).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Render every snapshot in RUN_DIR/snapshots/ as frames/frame_0000.png, …
    #[arg(long)]
    pub frames: bool,
    /// Top of the colour scale (default 2·C*, so C* sits mid-scale).
    #[arg(long)]
    pub vmax: Option<f64>,
    /// Picture size WIDTHxHEIGHT in pixels.
    #[arg(long, default_value = "1200x800")]
    pub size: String,
    /// What to draw: a 2-D slice (needs --axis and --at) or the 3-D view (needs a GPU adapter).
    #[arg(long, value_enum, default_value_t = ViewArg::Slice)]
    pub view: ViewArg,
    /// 3-D camera: azimuth and elevation in degrees, distance from the domain's
    /// centre in metres (default: a 3/4 view that shows the whole domain).
    #[arg(long, value_name = "AZ,EL[,DIST]", allow_hyphen_values = true)]
    pub camera: Option<String>,
    /// Show the snapshot (or final field) nearest this time, s.
    #[arg(long, value_name = "T")]
    pub at_time: Option<f64>,
    /// Draw the slice's field area on the GPU (the rest stays on the CPU).
    #[arg(long)]
    pub gpu: bool,
    /// Length of the agents' trails in the 3-D view, s.
    #[arg(long, default_value_t = 300.0)]
    pub trail: f64,
    /// Rays of the 3-D view: one per pixel, or one per 2 × 2 pixels
    /// (default: full for one picture, half with --frames).
    #[arg(long, value_enum)]
    pub rays: Option<RaysArg>,
}

/// What `render` and `animate` draw.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum ViewArg {
    /// A 2-D slice of Q.
    Slice,
    /// The 3-D view of the uncovered region.
    #[value(name = "3d")]
    ThreeD,
}

/// `covsim report`: regenerate docs/reproduction.md from the paper trials,
/// or docs/ensembles.md from a sweep of them (`--sweep`).
#[derive(clap::Args, Debug, Clone)]
pub struct ReportArgs {
    /// Folder holding paper-control/, paper-trial1/, paper-trial2/.
    #[arg(long, default_value = "runs", conflicts_with_all = ["sweep", "baselines"])]
    pub runs: PathBuf,
    /// A sweep directory varying controller.kind (scenes/sweeps/baselines.toml):
    /// write docs/baselines.md, the controller study, its figures in the
    /// report's folder's img/baselines/.
    #[arg(long, conflicts_with = "sweep")]
    pub baselines: Option<PathBuf>,
    /// With --baselines: the time of the 3-D pictures, s (default the paper
    /// kind's median t_90, to 100 s).
    #[arg(long, requires = "baselines")]
    pub picture_at: Option<f64>,
    /// A sweep directory (e.g. of scenes/paper-ensemble.toml): write
    /// the ensemble report instead, its figures in the report's folder's
    /// img/ensembles/.
    #[arg(long)]
    pub sweep: Option<PathBuf>,
    /// A one-at-a-time sweep directory (of scenes/sweeps/calibration*.toml):
    /// write docs/calibration.md instead, its figures in img/calibration/.
    #[arg(long, conflicts_with = "sweep")]
    pub calibration: Option<PathBuf>,
    /// With --calibration: the fit's directory (of a sweep file with [fit]).
    #[arg(long, requires = "calibration")]
    pub fit: Option<PathBuf>,
    /// The report to write (images go to its folder's img/); default
    /// docs/reproduction.md, docs/ensembles.md with --sweep, or
    /// docs/baselines.md with --baselines, or docs/calibration.md with
    /// --calibration.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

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

impl From<ViewArg> for View {
    fn from(v: ViewArg) -> View {
        match v {
            ViewArg::Slice => View::Slice,
            ViewArg::ThreeD => View::ThreeD,
        }
    }
}

impl From<RenderArgs> for RenderOptions {
    fn from(a: RenderArgs) -> RenderOptions {
        RenderOptions {
            run_dir: a.run_dir,
            axis: a.axis.map(Axis::from),
            at: a.at,
            out: a.out,
            frames: a.frames,
            vmax: a.vmax,
            size: a.size,
            view: a.view.into(),
            camera: a.camera,
            at_time: a.at_time,
            gpu: a.gpu,
            trail: a.trail,
            rays: a.rays.map(Rays::from),
        }
    }
}

impl From<AnimateArgs> for AnimateOptions {
    fn from(a: AnimateArgs) -> AnimateOptions {
        AnimateOptions {
            run_dir: a.run_dir,
            out: a.out,
            view: a.view.into(),
            axis: a.axis.map(Axis::from),
            at: a.at,
            camera: a.camera,
            vmax: a.vmax,
            size: a.size,
            fps: a.fps,
            gpu: a.gpu,
            trail: a.trail,
            rays: a.rays.into(),
        }
    }
}

/// Run `covsim plot`: prints the files written.
pub fn plot(args: PlotArgs) -> Result<(), Error> {
    let out = args.out.unwrap_or_else(|| args.run_dir.join("plots"));
    for f in covsim::viz::plot_dir(&args.run_dir, &out)? {
        println!("{}", f.display());
    }
    Ok(())
}

/// Run `covsim compare`: writes the figure, prints the markdown table.
pub fn compare(args: CompareArgs) -> Result<(), Error> {
    let table = covsim::viz::compare::compare_runs(&args.run_dirs, &args.out)?;
    print!("{table}");
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

/// Run `covsim render`: prints the files written.
pub fn render(args: RenderArgs) -> Result<(), Error> {
    for f in covsim::viz::render_files(&args.into())? {
        println!("{}", f.display());
    }
    Ok(())
}

/// Run `covsim animate`: prints the animation's file.
pub fn animate(args: AnimateArgs) -> Result<(), Error> {
    let out = covsim::viz::animate(&args.into())?;
    println!("{}", out.display());
    Ok(())
}

/// Run `covsim report`.
pub fn report(args: ReportArgs) -> Result<(), Error> {
    if let Some(dir) = &args.baselines {
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("docs/baselines.md"));
        let r =
            covsim::viz::ensemble::baselines::write_baselines_report(dir, &out, args.picture_at)?;
        println!("{}", r.report.display());
        return Ok(());
    }
    if let Some(dir) = &args.calibration {
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("docs/calibration.md"));
        let r = covsim::viz::calibration::write_calibration_report(dir, args.fit.as_deref(), &out)?;
        println!("{}", r.report.display());
        return Ok(());
    }
    if let Some(dir) = &args.sweep {
        let out = args
            .out
            .unwrap_or_else(|| PathBuf::from("docs/ensembles.md"));
        let r = covsim::viz::ensemble::report::write_ensemble_report(dir, &out)?;
        println!("{}", r.report.display());
        return Ok(());
    }
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from("docs/reproduction.md"));
    let outcome = covsim::viz::report::write_report(&args.runs, &out)?;
    println!("{}", outcome.report.display());
    for (key, why) in &outcome.missing {
        eprintln!(
            "warning: {key}: {why}; make it with `{}`",
            covsim::viz::report::make_command(&args.runs, key)
        );
    }
    Ok(())
}
