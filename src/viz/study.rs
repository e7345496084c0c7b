//! `covsim study`: the grid-convergence study of issue 10. Runs one scene at
//! several voxel sizes, time steps and gradient quadratures and writes
//! `docs/convergence.md` with its figures: `t_90`, `t_99`, the chatter
//! fraction over the first seconds of local mode and the first-step bias
//! (the first command on the scene's start field).
//!
//! Each configuration is two runs of the library's run loop: a short one
//! recorded at every step (chatter, bias) and one to `E/E0 ≤ 0.01` recorded
//! every 10 s (`t_90`, `t_99`). Members go to `RUNS/<h>m-dt<dt>-<quadrature>/`
//! with their resolved `scene.toml`, so each can be rerun with `covsim run`.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use crate::error::Error;
use crate::field::open_backend;
use crate::field::BackendKind;
use crate::model::quadrature::Quadrature;
use crate::output::run::{run, RunOptions};
use crate::output::summary::Summary;
use crate::scene::Scene;
use crate::viz::compare::{compare_figure, load_runs};

/// What to study.
#[derive(Clone, Debug)]
pub struct StudyOptions {
    /// The scene.
    pub scene: PathBuf,
    /// Where the member runs go.
    pub runs_dir: PathBuf,
    /// The report to write (figures go to its folder's `img/`).
    pub out: PathBuf,
    /// Voxel edges, m.
    pub voxels: Vec<f64>,
    /// Time steps, s (the first is paired with every voxel; the others with
    /// the voxels above `dt_voxel_min`).
    pub dts: Vec<f64>,
    /// The smallest voxel the extra time steps run at.
    pub dt_voxel_min: f64,
    /// Quadratures.
    pub quadratures: Vec<Quadrature>,
    /// Window of the chatter count, s.
    pub window: f64,
    /// The `covsim bench` table of the scene under each quadrature, measured
    /// by the caller in one run (markdown), if any.
    pub cost_table: Option<String>,
}

/// One configuration's results.
#[derive(Clone, Debug)]
pub struct StudyRow {
    /// Voxel edge, m.
    pub voxel: f64,
    /// Time step, s.
    pub dt: f64,
    /// Quadrature.
    pub quadrature: Quadrature,
    /// `t_90`, `t_99`, s (`None`: not reached).
    pub t_90: Option<f64>,
    /// See `t_90`.
    pub t_99: Option<f64>,
    /// Share of local-mode steps (both ends local) in the window that flip the
    /// sign of a velocity component above 0.2 m/s.
    pub chatter: f64,
    /// First command: largest `‖(u, v, w)‖` over agents, m/s.
    pub bias_speed: f64,
    /// First command: largest `|r|`, `|s|` over agents, rad/s.
    pub bias_rate: f64,
    /// Steps per wall second of the long run.
    pub steps_per_second: f64,
    /// The long run's directory.
    pub dir: PathBuf,
}

/// The commands of `trajectory.csv` at `path`, per agent (in file order);
/// read with the run directory's CSV reader.
pub use crate::output::reader::read_commands_file as read_commands;
pub use crate::output::reader::CommandRow;

/// The share of steps of `agents` (recorded at every step) up to `t_end` whose
/// command flips the sign of a velocity component larger than `threshold`
/// from one step to the next, over the steps an agent spends in local mode
/// at both ends. `None` when there is no such step.
pub fn chatter_fraction(agents: &[Vec<CommandRow>], t_end: f64, threshold: f64) -> Option<f64> {
    let (mut n, mut flips) = (0usize, 0usize);
    for track in agents {
        let rows: Vec<&CommandRow> = track.iter().filter(|r| r.t <= t_end).collect();
        for w in rows.windows(2) {
            let (p, c) = (&w[0], &w[1]);
            if !p.local || !c.local {
                continue;
            }
            n += 1;
            let flip = (0..3).any(|k| p.vel[k].abs() > threshold && p.vel[k] * c.vel[k] < 0.0);
            flips += flip as usize;
        }
    }
    (n > 0).then(|| flips as f64 / n as f64)
}

fn member_name(h: f64, dt: f64, q: Quadrature) -> String {
    format!("{h}m-dt{dt}-{q}")
}

/// Write the scene `text` with `[domain] voxel`, `[time] dt`, `stop_error`,
/// `t_max` and `[coverage] quadrature` replaced into `dir/scene.toml`.
fn member_scene(
    base: &Path,
    text: &str,
    dir: &Path,
    set: (f64, f64, Quadrature, f64, f64),
) -> Result<Scene, Error> {
    let (h, dt, q, stop, t_max) = set;
    let mut doc: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| Error::input(base, "-", e.message().to_string()))?;
    let mut put = |table: &str, key: &str, v: toml::Value| {
        let t = doc
            .entry(table)
            .or_insert_with(|| toml::Value::Table(Default::default()));
        if let Some(t) = t.as_table_mut() {
            t.insert(key.into(), v);
        }
    };
    put("domain", "voxel", toml::Value::Float(h));
    put("time", "dt", toml::Value::Float(dt));
    put("time", "stop_error", toml::Value::Float(stop));
    put("time", "t_max", toml::Value::Float(t_max));
    put(
        "coverage",
        "quadrature",
        toml::Value::String(q.name().into()),
    );
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let path = dir.join("member.toml");
    let out = toml::to_string(&doc)?;
    std::fs::write(&path, out).map_err(|e| Error::io(&path, e))?;
    Scene::load(&path)
}

/// Run `scene` into `opts.out_dir`, unless a finished run of the same
/// member scene is already there (a study rerun reuses its members).
fn run_member(scene: &Scene, opts: &RunOptions) -> Result<(), Error> {
    let done = opts.out_dir.join("summary.json").exists()
        && std::fs::read(opts.out_dir.join("scene.toml")).ok() == std::fs::read(&scene.source).ok();
    if done {
        eprintln!("study: reusing {}", opts.out_dir.display());
        return Ok(());
    }
    let mut field = open_backend(
        BackendKind::Cpu,
        scene.domain.grid(),
        scene.target,
        scene.subdomain_side(),
        scene.load_initial()?,
    )?;
    // Not done: whatever an earlier, stopped study left there is replaced.
    let opts = RunOptions {
        overwrite: true,
        ..opts.clone()
    };
    run(scene, field.as_mut(), &opts, &AtomicBool::new(false))?;
    // The field and checkpoint of a fine grid are large and not needed here.
    for f in ["field.npy", "checkpoint"] {
        let _ = std::fs::remove_file(opts.out_dir.join(f));
    }
    Ok(())
}

/// Run every configuration of `o` (printing progress on stderr).
pub fn run_study(o: &StudyOptions) -> Result<Vec<StudyRow>, Error> {
    let text = std::fs::read_to_string(&o.scene).map_err(|e| Error::io(&o.scene, e))?;
    let base_t_max = Scene::load(&o.scene)?.time.t_max;
    let mut rows = Vec::new();
    for (i, &dt) in o.dts.iter().enumerate() {
        for &h in &o.voxels {
            if i > 0 && h < o.dt_voxel_min {
                continue;
            }
            for &q in &o.quadratures {
                let name = member_name(h, dt, q);
                eprintln!("study: {name} …");
                // Short run, every step recorded: chatter and first-step bias.
                let short = o.runs_dir.join(format!("{name}-start"));
                let sc = member_scene(&o.scene, &text, &short, (h, dt, q, 0.01, o.window))?;
                let mut ro = RunOptions::new(&short);
                (ro.record_every, ro.quiet, ro.checkpoint_every) = (dt, true, f64::INFINITY);
                run_member(&sc, &ro)?;
                let traj = read_commands(&short.join("trajectory.csv"))?;
                let chatter = chatter_fraction(&traj, o.window, 0.2).unwrap_or(0.0);
                let (mut bias_speed, mut bias_rate) = (0.0f64, 0.0f64);
                for track in &traj {
                    if let Some(r) = track.first() {
                        let v = r.vel;
                        bias_speed =
                            bias_speed.max((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt());
                        bias_rate = bias_rate.max(r.rates[1].abs()).max(r.rates[2].abs());
                    }
                }
                // Long run to E/E0 ≤ 0.01.
                let long = o.runs_dir.join(&name);
                let sc = member_scene(&o.scene, &text, &long, (h, dt, q, 0.01, base_t_max))?;
                let mut ro = RunOptions::new(&long);
                (ro.record_every, ro.quiet, ro.checkpoint_every) = (10.0, true, f64::INFINITY);
                run_member(&sc, &ro)?;
                let s = Summary::read(&long.join("summary.json"))?;
                rows.push(StudyRow {
                    voxel: h,
                    dt,
                    quadrature: q,
                    t_90: s.t_90,
                    t_99: s.t_99,
                    chatter,
                    bias_speed,
                    bias_rate,
                    steps_per_second: s.steps as f64 / s.wall_seconds,
                    dir: long,
                });
            }
        }
    }
    Ok(rows)
}

fn secs(t: Option<f64>) -> String {
    t.map_or("—".into(), |t| format!("{t:.0}"))
}

/// The study's markdown: the table, the grid-convergence of `t_90` per
/// quadrature, and the figure references.
pub fn study_markdown(o: &StudyOptions, rows: &[StudyRow], figures: &[(String, String)]) -> String {
    let mut s = format!(
        "# Grid convergence of the local-mode gradient (issue 10)\n\nGenerated by `covsim study {}` (covsim {}). Do not edit by hand down to the note that the rest is not generated (`covsim study` keeps that part as it is).\n\n",
        o.scene.display(),
        env!("CARGO_PKG_VERSION")
    );
    s.push_str(
        "Each configuration runs the scene on the CPU backend to `E/E0 ≤ 0.01`. *Chatter* is the share of local-mode steps in the first ");
    s.push_str(&format!(
        "{:.0} s that flip the sign of a velocity component above 0.2 m/s from one step to the next. *First-step bias* is the first command on the start field: for an empty field and agents inside `D` the continuous `a1..a5` vanish, so any command there is discretization error.\n\n",
        o.window
    ));
    s.push_str("| voxel h (m) | dt (s) | quadrature | t_90 (s) | t_99 (s) | chatter | first-step ‖(u,v,w)‖ (m/s) | first-step max(|r|,|s|) (rad/s) | steps/s of the long run |\n|---:|---:|---|---:|---:|---:|---:|---:|---:|\n");
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.1} % | {:.3} | {:.4} | {:.0} |\n",
            r.voxel,
            r.dt,
            r.quadrature,
            secs(r.t_90),
            secs(r.t_99),
            100.0 * r.chatter,
            r.bias_speed,
            r.bias_rate,
            r.steps_per_second
        ));
    }
    s.push_str("\n## t_90 between grids\n\n| quadrature | dt (s) | pair | t_90 change |\n|---|---:|---|---:|\n");
    for &q in &o.quadratures {
        for &dt in &o.dts {
            let sel: Vec<&StudyRow> = rows
                .iter()
                .filter(|r| r.quadrature == q && r.dt == dt)
                .collect();
            for w in sel.windows(2) {
                if let (Some(a), Some(b)) = (w[0].t_90, w[1].t_90) {
                    s.push_str(&format!(
                        "| {q} | {dt} | {} m → {} m | {:+.1} % |\n",
                        w[0].voxel,
                        w[1].voxel,
                        100.0 * (b - a) / b
                    ));
                }
            }
        }
    }
    s.push_str("\n(The change is `(t_90(fine) − t_90(coarse)) / t_90(fine)`, i.e. how far the coarse grid is from the finer one.)\n");
    if o.dts.len() > 1 {
        s.push_str("\n## t_90 between time steps\n\n| quadrature | voxel h (m) | pair | t_90 change |\n|---|---:|---|---:|\n");
        for &q in &o.quadratures {
            for &h in &o.voxels {
                let sel: Vec<&StudyRow> = rows
                    .iter()
                    .filter(|r| r.quadrature == q && r.voxel == h)
                    .collect();
                for w in sel.windows(2) {
                    if let (Some(a), Some(b)) = (w[0].t_90, w[1].t_90) {
                        s.push_str(&format!(
                            "| {q} | {h} | dt {} s → {} s | {:+.1} % |\n",
                            w[0].dt,
                            w[1].dt,
                            100.0 * (b - a) / b
                        ));
                    }
                }
            }
        }
    }
    s.push_str("\n## Spread\n\n| quadrature | configurations | t_90 min – max (s) | spread around the mean |\n|---|---:|---:|---:|\n");
    for &q in &o.quadratures {
        let t: Vec<f64> = rows
            .iter()
            .filter(|r| r.quadrature == q)
            .filter_map(|r| r.t_90)
            .collect();
        if t.is_empty() {
            continue;
        }
        let (lo, hi) = t
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
        let mean = t.iter().sum::<f64>() / t.len() as f64;
        s.push_str(&format!(
            "| {q} | {} | {lo:.0} – {hi:.0} | ±{:.1} % |\n",
            t.len(),
            50.0 * (hi - lo) / mean
        ));
    }
    s.push_str("\nEach figure is one run of a chaotic system: two runs that differ by a rounding error part ways within seconds (a 1e-6 m change of one start position does it), so differences of a few per cent between single runs are within the run-to-run scatter. Ensembles of perturbed runs are what separate them.\n");
    if let Some(table) = &o.cost_table {
        s.push_str("\n## Cost per step\n\n`covsim bench` on this scene, CPU backend, one run (local-mode steps from the start pose):\n\n");
        s.push_str(table);
    }
    for (title, file) in figures {
        s.push_str(&format!("\n## {title}\n\n![{title}]({file})\n"));
    }
    s
}

/// Run the study and write its report and figures.
pub fn write_study(o: &StudyOptions) -> Result<Vec<StudyRow>, Error> {
    let rows = run_study(o)?;
    let dir = o.out.parent().unwrap_or_else(|| Path::new("."));
    let img = dir.join("img");
    std::fs::create_dir_all(&img).map_err(|e| Error::io(&img, e))?;
    let mut figures = Vec::new();
    for &q in &o.quadratures {
        let dirs: Vec<PathBuf> = rows
            .iter()
            .filter(|r| r.quadrature == q && r.dt == o.dts[0])
            .map(|r| r.dir.clone())
            .collect();
        if dirs.is_empty() {
            continue;
        }
        let file = format!("convergence-{q}.png");
        compare_figure(&load_runs(&dirs)?, &img.join(&file))?;
        figures.push((
            format!(
                "E/E0 and effort at each voxel size, {q}, dt = {} s",
                o.dts[0]
            ),
            format!("img/{file}"),
        ));
    }
    let old = std::fs::read_to_string(&o.out).ok();
    let md = with_kept_part(&study_markdown(o, &rows, &figures), old.as_deref());
    std::fs::write(&o.out, md).map_err(|e| Error::io(&o.out, e))?;
    Ok(rows)
}

/// The line from which a report's hand-written part runs to its end (the
/// obstacle sections of `docs/convergence.md`, which come from
/// `tests/occlusion_convergence.rs` and the obstacle scenes' runs, not from
/// the study): `covsim study` keeps it and all that follows.
pub const KEPT_BELOW: &str =
    "<!-- Not generated by covsim study: it keeps this line and everything below as they are. -->";

/// The `generated` report followed by the part of its previous text `old`
/// from the [`KEPT_BELOW`] line on, when it has one.
pub fn with_kept_part(generated: &str, old: Option<&str>) -> String {
    let mut s = generated.trim_end().to_string();
    s.push('\n');
    if let Some(kept) = old.and_then(|o| o.find(KEPT_BELOW).map(|i| &o[i..])) {
        s.push('\n');
        s.push_str(kept);
    }
    s
}

#[cfg(test)]
mod kept_tests {
    use super::*;

    #[test]
    fn the_hand_written_part_survives_a_rewrite() {
        let old = format!("# old\n\nold table\n\n{KEPT_BELOW}\n\n## Among obstacles\n\nkept\n");
        let new = with_kept_part("# new\n\nnew table\n\n", Some(&old));
        assert_eq!(
            new,
            format!("# new\n\nnew table\n\n{KEPT_BELOW}\n\n## Among obstacles\n\nkept\n")
        );
        // Again: the same text.
        assert_eq!(with_kept_part("# new\n\nnew table\n", Some(&new)), new);
        // Without the line, or without an old report: the generated part alone.
        assert_eq!(with_kept_part("# new\n", Some("# old\nx\n")), "# new\n");
        assert_eq!(with_kept_part("# new\n", None), "# new\n");
    }
}
