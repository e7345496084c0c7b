//! The `plot`, `compare`, `render` and `report` subcommands: their clap
//! arguments and entry points. `main` only has to embed the argument structs
//! in its `Command` enum and call [`plot`], [`compare`], [`render`] or
//! [`report`]; each returns the library [`Error`] (input errors → exit 2).

use crate::error::Error;
use crate::viz::compare::compare_runs;
use crate::viz::draw::save_rgba;
use crate::viz::plots::plot_run_to;
use crate::viz::report::write_report;
use crate::viz::rundir::{
    check_agent_count, list_snapshots, read_field, read_npy_field, read_summary, read_trajectory,
    Summary, Trajectory,
};
use crate::viz::slice::{extract_slice, render_slice, Axis, RenderOptions, SliceAgent};
use std::path::{Path, PathBuf};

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
    pub rays: Option<crate::viz::cli_render::RaysArg>,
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

impl RenderArgs {
    /// The arguments of `covsim render RUN_DIR` with every default (no plane yet).
    pub fn new(run_dir: impl Into<PathBuf>) -> RenderArgs {
        RenderArgs {
            run_dir: run_dir.into(),
            axis: None,
            at: None,
            out: None,
            frames: false,
            vmax: None,
            size: "1200x800".into(),
            view: ViewArg::Slice,
            camera: None,
            at_time: None,
            gpu: false,
            trail: 300.0,
            rays: None,
        }
    }

    /// The plane of a slice: `--axis` and `--at`, both required.
    pub fn plane(&self) -> Result<(Axis, f64), Error> {
        match (self.axis, self.at) {
            (Some(a), Some(at)) => Ok((a.into(), at)),
            _ => Err(Error::Argument {
                arg: "--axis/--at".into(),
                msg: "a slice needs both --axis x|y|z and --at METRES (or use --view 3d)".into(),
            }),
        }
    }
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

/// The figures of `dir` into `out`: a sweep directory's (one with
/// `plan.json`) or a run directory's; returns the files written.
pub fn plot_dir(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, Error> {
    if dir.join(crate::sweep::Plan::FILE_NAME).is_file() {
        let data = crate::viz::ensemble::EnsembleData::load(dir)?;
        crate::viz::ensemble::plot_sweep(&data, out, &[], "")
    } else {
        plot_run_to(dir, out)
    }
}

/// Run `covsim plot`.
pub fn plot(args: &PlotArgs) -> Result<(), Error> {
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.run_dir.join("plots"));
    for f in plot_dir(&args.run_dir, &out)? {
        println!("{}", f.display());
    }
    Ok(())
}

/// Run `covsim compare`: writes the figure, prints the markdown table.
pub fn compare(args: &CompareArgs) -> Result<(), Error> {
    let table = compare_runs(&args.run_dirs, &args.out)?;
    print!("{table}");
    eprintln!("wrote {}", args.out.display());
    Ok(())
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

/// The agents' poses at the record nearest `t` (the last record when `None`).
/// `trajectory.csv` must have a track for each agent of `summary` (see
/// [`check_agent_count`]); an error otherwise.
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

/// `slice_AXIS_AT.png`, the default name of a slice.
pub fn default_slice_name(axis: Axis, at: f64) -> String {
    format!("slice_{}_{}.png", axis.name(), at)
}

/// Run `covsim render`; returns the files written.
pub fn render(args: &RenderArgs) -> Result<Vec<PathBuf>, Error> {
    let files = render_files(args)?;
    for f in &files {
        println!("{}", f.display());
    }
    Ok(files)
}

/// [`render`] without printing.
pub fn render_files(args: &RenderArgs) -> Result<Vec<PathBuf>, Error> {
    if args.view == ViewArg::ThreeD || args.gpu || args.at_time.is_some() {
        return crate::viz::cli_render::render_view_files(args);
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
    let mut opts = RenderOptions {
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

/// Run `covsim report`.
pub fn report(args: &ReportArgs) -> Result<(), Error> {
    if let Some(dir) = &args.baselines {
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("docs/baselines.md"));
        let r =
            crate::viz::ensemble::baselines::write_baselines_report(dir, &out, args.picture_at)?;
        println!("{}", r.report.display());
        return Ok(());
    }
    if let Some(dir) = &args.calibration {
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("docs/calibration.md"));
        let r = crate::viz::calibration::write_calibration_report(dir, args.fit.as_deref(), &out)?;
        println!("{}", r.report.display());
        return Ok(());
    }
    if let Some(dir) = &args.sweep {
        let out = args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("docs/ensembles.md"));
        let r = crate::viz::ensemble::report::write_ensemble_report(dir, &out)?;
        println!("{}", r.report.display());
        return Ok(());
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("docs/reproduction.md"));
    let outcome = write_report(&args.runs, &out)?;
    println!("{}", outcome.report.display());
    for (key, why) in &outcome.missing {
        eprintln!(
            "warning: {key}: {why}; make it with `{}`",
            crate::viz::report::make_command(&args.runs, key)
        );
    }
    Ok(())
}

/// Whether `p` looks like a run directory (has `summary.json`).
pub fn is_run_dir(p: &Path) -> bool {
    p.join("summary.json").is_file()
}
