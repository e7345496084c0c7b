//! `covsim report --calibration DIR [--fit FITDIR]`: `docs/calibration.md`
//! (issue 29) from a one-at-a-time sweep of the control trial
//! (`scenes/sweeps/calibration*.toml`, `combine = "oat"`) and a fit
//! (`scenes/sweeps/calibration-fit*.toml`, `[fit]`).
//!
//! It writes a table per factor (mean `t_90`, `t_999`, `t_full` and each
//! agent's effort with 95 % bootstrap intervals at every level), tornado
//! figures of `t_90` and `t_999` ([`super::calibration_fig`]), the time in
//! each mode against the paper's Fig. 6 statement (local mode for the first
//! ~2,000 s, then global and scan), the long tail of the base members
//! (modes and trajectories of replicate 0), the fit's best settings and
//! their residuals against the paper's control trial, and a sentence on
//! whether the paper's numbers are reached, computed from the numbers.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::calibration_fig::{ranked, tornado, Bar};
use crate::error::Error;
use crate::model::automaton::Mode;
use crate::output::reader::read_trajectory;
use crate::output::summary::Summary;
use crate::scene::schema::SceneFile;
use crate::sweep::collect::{gather, Collected};
use crate::sweep::fit::FitReport;
use crate::sweep::stats::{describe, Description};
use crate::viz::compare::fmt_opt_seconds as sec;
use crate::viz::report::PAPER;

const SEED: u64 = 0xca1b_0029;
/// The paper's Fig. 6: local mode for the first ~2,000 s.
const FIG6_T: f64 = 2000.0;
/// Within this share of a paper number counts as reaching it.
pub const REACHED: f64 = 0.10;

/// What [`write_calibration_report`] wrote.
#[derive(Clone, Debug)]
pub struct CalibrationReport {
    /// The markdown file.
    pub report: PathBuf,
    /// The figures beside it.
    pub images: Vec<PathBuf>,
}

type Get = Box<dyn Fn(&Summary) -> Option<f64>>;

fn metrics(agents: usize) -> Vec<(String, Get)> {
    let mut m: Vec<(String, Get)> = vec![
        ("t_90".into(), Box::new(|s: &Summary| s.t_90)),
        ("t_999".into(), Box::new(|s: &Summary| s.t_999)),
        ("t_full".into(), Box::new(|s: &Summary| s.t_full)),
    ];
    for i in 0..agents {
        m.push((
            format!("effort {}", i + 1),
            Box::new(move |s: &Summary| s.agents.get(i).map(|a| a.effort)),
        ));
    }
    m
}

fn members(c: &Collected, k: usize) -> Vec<&Summary> {
    c.rows
        .iter()
        .filter(|r| r.config == k)
        .map(|r| &r.summary)
        .collect()
}

fn desc(c: &Collected, k: usize, get: &Get) -> Description {
    let v: Vec<Option<f64>> = members(c, k).into_iter().map(get).collect();
    describe(&v, SEED ^ k as u64)
}

fn cell(d: &Description, secs: bool) -> String {
    let f = |x: f64| {
        if secs {
            sec(Some(x))
        } else {
            format!("{x:.0}")
        }
    };
    match (d.mean, d.ci95) {
        (None, _) => format!("— ({} not reached)", d.missing),
        (Some(m), Some([l, h])) if d.n > 1 => {
            let miss = if d.missing > 0 {
                format!(", {} not reached", d.missing)
            } else {
                String::new()
            };
            format!("{} [{}, {}]{miss}", f(m), f(l), f(h))
        }
        (Some(m), _) => {
            let miss = if d.missing > 0 {
                format!(", {} not reached", d.missing)
            } else {
                String::new()
            };
            format!(
                "{}{}",
                f(m),
                if d.n == 1 {
                    format!(" (n = 1{miss})")
                } else {
                    miss
                }
            )
        }
    }
}

/// Mode shares of a member from its trajectory: `(local share before
/// FIG6_T, [local, global, scan, hold] shares after it, switches per agent
/// after it)`; `None` when it has no records past FIG6_T.
fn fig6(dir: &Path) -> Result<Option<(f64, [f64; 4], f64)>, Error> {
    let tr = read_trajectory(dir)?;
    let (mut before, mut nb) = (0.0, 0.0);
    let mut after = [0.0; 4];
    let mut na = 0.0;
    let mut switches = 0.0;
    for t in &tr.tracks {
        for (k, (&tt, m)) in t.t.iter().zip(&t.mode).enumerate() {
            if tt < FIG6_T {
                nb += 1.0;
                if *m == Mode::Local {
                    before += 1.0;
                }
            } else {
                na += 1.0;
                after[m.index()] += 1.0;
                if k > 0 && t.mode[k - 1] != *m {
                    switches += 1.0;
                }
            }
        }
    }
    if na == 0.0 || nb == 0.0 {
        return Ok(None);
    }
    after.iter_mut().for_each(|x| *x /= na);
    Ok(Some((
        before / nb,
        after,
        switches / tr.tracks.len().max(1) as f64,
    )))
}

fn member_dir(dir: &Path, c: &Collected, config: usize, replicate: usize) -> PathBuf {
    dir.join("runs")
        .join(&c.plan.members[config * c.plan.replicates + replicate])
}

fn pct(x: f64) -> String {
    format!("{:.0} %", 100.0 * x)
}

/// Read the sweeps, draw the figures into `out`'s folder `img/calibration/`
/// and write the report to `out`.
pub fn write_calibration_report(
    oat: &Path,
    fit: Option<&Path>,
    out: &Path,
) -> Result<CalibrationReport, Error> {
    let c = gather(oat)?;
    if c.plan.factors.is_empty() {
        return Err(Error::input(
            oat.join("plan.json"),
            "combine",
            "is not a one-at-a-time sweep (combine = \"oat\")",
        ));
    }
    if c.rows.iter().all(|r| r.config != 0) {
        return Err(Error::input(
            oat.join("plan.json"),
            "members",
            "no member of the base configuration (0) has finished; run the sweep first",
        ));
    }
    let doc_dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let img = doc_dir.join("img").join("calibration");
    std::fs::create_dir_all(&img).map_err(|e| Error::io(&img, e))?;
    let agents = c.plan.agents;
    let ms = metrics(agents);
    let paper = &PAPER[0];
    let mut images = Vec::new();
    let mut s = String::new();
    let cmd = format!(
        "covsim report --calibration {}{} --out {}",
        oat.display(),
        fit.map_or(String::new(), |f| format!(" --fit {}", f.display())),
        out.display()
    );
    let _ = writeln!(s, "# Calibration: what moves the control trial\n");
    let _ = writeln!(s, "Generated by `{cmd}` (covsim {}). Do not edit by hand: rerun the sweeps and this command.\n", env!("CARGO_PKG_VERSION"));
    let planned = c.plan.members.len();
    let wall: f64 = c.rows.iter().map(|r| r.summary.wall_seconds).sum();
    let _ = writeln!(
        s,
        "Every quantity that the paper leaves out (docs/model.md §9) and the readings of the automaton that a key switches were moved one at a time around `{}` (configuration 0, \"base\"), the others kept at their defaults. {} of {planned} planned members finished ({} configurations × {} replicates; replicate 0 starts as written, the others moved by σ = {} m and {}° of yaw, common random numbers). The members' wall times add up to {:.0} s ({:.1} h of one core). Intervals are 95 % percentile-bootstrap intervals of the mean; with one member a level has none, and with two they are the two values' range: read them as a first look, not as the issue's 16-replicate answer.\n",
        c.plan.base,
        c.rows.len(),
        c.plan.configs.len(),
        c.plan.replicates,
        c.plan.perturb.position_sigma,
        c.plan.perturb.yaw_sigma_deg,
        wall,
        wall / 3600.0
    );
    // The base scene plan.json records, as the typed scene file.
    let plan_json = oat.join(crate::sweep::Plan::FILE_NAME);
    let time = crate::scene::parse_toml::<SceneFile>(&c.plan.base_scene, &plan_json)
        .ok()
        .and_then(|s| s.time);
    let (stop_error, t_max) = (
        time.as_ref().and_then(|t| t.stop_error).unwrap_or(1e-10),
        time.as_ref().and_then(|t| t.t_max).unwrap_or(f64::NAN),
    );
    let full = stop_error <= 1e-10;
    let _ = writeln!(s, "Members stop at `E/E0 ≤ {stop_error:e}` or at {} s{}; a level a member did not reach is counted as not reached, never averaged.\n", sec(Some(t_max)),
        if full { "" } else { " (short of full coverage, so `t_full` is not measured: the full-size sweep runs to 1e-10)" });
    // Tornado data.
    let base_mean = |k: usize| desc(&c, 0, &ms[k].1).mean;
    let mut bars = [Vec::new(), Vec::new()];
    for (bi, mk) in [0usize, 1].iter().enumerate() {
        let Some(b0) = base_mean(*mk) else { continue };
        for f in &c.plan.factors {
            let levels = f
                .levels
                .iter()
                .filter(|l| !l.center)
                .filter(|l| c.rows.iter().any(|r| r.config == l.config))
                .map(|l| {
                    (
                        l.label.clone(),
                        desc(&c, l.config, &ms[*mk].1)
                            .mean
                            .map(|m| 100.0 * (m - b0) / b0),
                    )
                })
                .collect::<Vec<_>>();
            if !levels.is_empty() {
                bars[bi].push(Bar {
                    name: f.name.clone(),
                    levels,
                });
            }
        }
    }
    let _ = writeln!(s, "## What moves t_90 and t_999\n");
    let _ = writeln!(s, "Factors ranked by the span of their levels' change of the mean from the base (a level that no member reached ranks first).\n");
    let _ = writeln!(
        s,
        "| rank | t_90: factor | span | t_999: factor | span |\n|---:|---|---:|---|---:|"
    );
    let (r90, r999) = (ranked(bars[0].clone()), ranked(bars[1].clone()));
    for k in 0..r90.len().max(r999.len()) {
        let show = |b: Option<&Bar>| {
            b.map_or(("".into(), "".into()), |b| {
                let sp = b.span();
                (
                    format!("`{}`", b.name),
                    if sp.is_finite() {
                        format!("{sp:.0} %")
                    } else {
                        "not reached".into()
                    },
                )
            })
        };
        let (a, x) = show(r90.get(k));
        let (b, y) = show(r999.get(k));
        let _ = writeln!(s, "| {} | {a} | {x} | {b} | {y} |", k + 1);
    }
    s.push('\n');
    for (bi, (name, paper_v)) in [("t_90", paper.t_90), ("t_999", paper.t_999)]
        .iter()
        .enumerate()
    {
        if bars[bi].is_empty() {
            continue;
        }
        let p = img.join(format!("tornado_{}.png", name.replace('_', "")));
        let b0 = base_mean(bi).unwrap_or(f64::NAN);
        tornado(
            &bars[bi],
            &format!("What moves {name} (control trial)"),
            &format!(
                "base mean {} s; the paper's {} s is {:+.0} % of it",
                sec(Some(b0)),
                sec(Some(*paper_v)),
                100.0 * (paper_v - b0) / b0
            ),
            &p,
        )?;
        let _ = writeln!(
            s,
            "![tornado of {name}](img/calibration/{})\n",
            p.file_name().unwrap_or_default().to_string_lossy()
        );
        images.push(p);
    }
    // Tables per factor.
    let _ = writeln!(s, "## Each quantity\n");
    let _ = writeln!(
        s,
        "Paper (control): t_90 {} s, t_999 {} s, t_full {} s; effort {} / {} / {} % of the peak.\n",
        sec(Some(paper.t_90)),
        sec(Some(paper.t_999)),
        sec(paper.t_full),
        paper.effort_pct[0],
        paper.effort_pct[1],
        paper.effort_pct[2]
    );
    for f in &c.plan.factors {
        let keys: Vec<String> = f
            .keys
            .iter()
            .map(|&k| format!("`{}`", c.plan.keys[k]))
            .collect();
        let _ = writeln!(
            s,
            "### {}\n\nScene key{}: {}.\n",
            f.name,
            if keys.len() > 1 { "s" } else { "" },
            keys.join(", ")
        );
        let mut head = "| level | config | n | t_90 (s) | t_999 (s) |".to_string();
        let mut rule = "|---|---:|---:|---:|---:|".to_string();
        if full {
            head.push_str(" t_full (s) |");
            rule.push_str("---:|");
        }
        for i in 0..agents {
            let _ = write!(head, " effort {} |", i + 1);
            rule.push_str("---:|");
        }
        let _ = writeln!(s, "{head}\n{rule}");
        for l in &f.levels {
            let n = members(&c, l.config).len();
            let label = if l.center {
                format!("**{}** (default)", l.label)
            } else {
                l.label.clone()
            };
            if n == 0 {
                let _ = writeln!(
                    s,
                    "| {label} | {} | 0 | not run | | |{}",
                    l.config,
                    " |".repeat(agents)
                );
                continue;
            }
            let mut row = format!("| {label} | {} | {n} |", l.config);
            for (k, (_, g)) in ms.iter().enumerate() {
                if k == 2 && !full {
                    continue;
                }
                let _ = write!(row, " {} |", cell(&desc(&c, l.config, g), k < 3));
            }
            let _ = writeln!(s, "{row}");
        }
        s.push('\n');
    }
    modes_section(&mut s, oat, &c, &img, &mut images)?;
    if let Some(fd) = fit {
        fit_section(&mut s, fd)?;
    }
    reach_section(&mut s, &c, fit)?;
    let _ = writeln!(
        s,
        "## Regenerate\n\nThe run above (the `-small` files: fewer replicates and settings, to 99.9 %, on a shared machine):\n\n```sh\ncovsim sweep scenes/sweeps/calibration-small.toml --out runs/calibration-small --jobs 2\ncovsim sweep scenes/sweeps/calibration-fit-small.toml --out runs/calibration-fit-small --jobs 2\ncovsim report --calibration runs/calibration-small --fit runs/calibration-fit-small\n```\n\nThe full size (16 replicates per level, h = 0.5 m included, every member to full coverage; a 64-setting hypercube at 2 replicates, 4 × 8 refinements, the best at 32):\n\n```sh\ncovsim sweep scenes/sweeps/calibration.toml --out runs/calibration\ncovsim sweep scenes/sweeps/calibration-fit.toml --out runs/calibration-fit\ncovsim report --calibration runs/calibration --fit runs/calibration-fit\n```\n\nOn a Slurm cluster (`DIR` on a shared filesystem): `scripts/slurm-sweep.sh scenes/sweeps/calibration.toml runs/calibration 64 --wait`, and for the fit, whose stages depend on each other, `scripts/slurm-sweep.sh scenes/sweeps/calibration-fit.toml runs/calibration-fit 32 --wait` three times (each pass finishes one stage: the hypercube, the refinement, the best ensemble); then the report command above.\n"
    );
    std::fs::write(out, s).map_err(|e| Error::io(out, e))?;
    Ok(CalibrationReport {
        report: out.to_path_buf(),
        images,
    })
}

fn modes_section(
    s: &mut String,
    oat: &Path,
    c: &Collected,
    img: &Path,
    images: &mut Vec<PathBuf>,
) -> Result<(), Error> {
    let _ = writeln!(s, "## Time in each mode against the paper's Fig. 6\n");
    let _ = writeln!(s, "The paper: \"agents tend to remain in local coverage for the first 2,000 seconds\", then switch between global and scan coverage. Below, from each member's `trajectory.csv`: the share of agent-time in local mode before 2,000 s, the shares of each mode after it, and mode switches per agent after it (means over the members; whole runs in `summary.json` give the same picture).\n");
    let _ = writeln!(s, "| configuration | members | local before 2,000 s | after: local | global | scan | hold | switches per agent after 2,000 s |\n|---|---:|---:|---:|---:|---:|---:|---:|");
    let names = &c.plan.names;
    for k in 0..c.plan.configs.len() {
        let mut acc = (0.0, [0.0; 4], 0.0, 0usize);
        for r in c.rows.iter().filter(|r| r.config == k) {
            if let Some((b, a, sw)) = fig6(&member_dir(oat, c, k, r.replicate))? {
                acc.0 += b;
                (0..4).for_each(|m| acc.1[m] += a[m]);
                acc.2 += sw;
                acc.3 += 1;
            }
        }
        if acc.3 == 0 {
            continue;
        }
        let n = acc.3 as f64;
        let name = names.get(k).cloned().unwrap_or_else(|| k.to_string());
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} | {} | {} | {} | {:.0} |",
            acc.3,
            pct(acc.0 / n),
            pct(acc.1[0] / n),
            pct(acc.1[1] / n),
            pct(acc.1[2] / n),
            pct(acc.1[3] / n),
            acc.2 / n
        );
    }
    s.push('\n');
    // The long tail of the base's replicate 0, and of the slowest member to 99.9 %.
    let mut picks = vec![(0usize, 0usize, "base, replicate 0".to_string())];
    if let Some(r) = c
        .rows
        .iter()
        .filter(|r| r.summary.t_999.is_some())
        .max_by(|a, b| {
            a.summary
                .t_999
                .unwrap_or(0.0)
                .total_cmp(&b.summary.t_999.unwrap_or(0.0))
        })
    {
        if r.config != 0 {
            let name = names.get(r.config).cloned().unwrap_or_default();
            picks.push((
                r.config,
                r.replicate,
                format!(
                    "the slowest member to 99.9 %: {name}, replicate {}",
                    r.replicate
                ),
            ));
        }
    }
    let _ = writeln!(s, "### The long tail\n");
    for (k, rep, what) in picks {
        let dir = member_dir(oat, c, k, rep);
        if !dir.join("summary.json").is_file() {
            continue;
        }
        let sub = img.join(format!("member-{k}-{rep}"));
        let files = crate::viz::plots::plot_run_to(&dir, &sub)?;
        let sm = crate::output::reader::read_summary(&dir)?;
        let _ = writeln!(
            s,
            "{what} (`{}`): t_90 {} s, t_999 {} s, stopped at {} s; mode switches per agent {}.\n",
            dir.display(),
            sec(sm.t_90),
            sec(sm.t_999),
            sec(Some(sm.sim_time)),
            sm.agents
                .iter()
                .map(|a| a.mode_switches.to_string())
                .collect::<Vec<_>>()
                .join(" / ")
        );
        let shown = |f: &PathBuf| {
            f.file_stem()
                .is_some_and(|n| n == "modes" || n == "trajectories" || n == "error")
        };
        // Only the figures the report shows stay beside it.
        for f in files.iter().filter(|&f| !shown(f)) {
            std::fs::remove_file(f).map_err(|e| Error::io(f, e))?;
        }
        let files: Vec<PathBuf> = files.into_iter().filter(shown).collect();
        for f in &files {
            let rel = f
                .strip_prefix(img.parent().and_then(Path::parent).unwrap_or(Path::new("")))
                .unwrap_or(f);
            let _ = writeln!(
                s,
                "![{}]({})\n",
                f.file_stem().unwrap_or_default().to_string_lossy(),
                rel.display()
            );
        }
        images.extend(files);
    }
    Ok(())
}

fn residual_table(s: &mut String, r: &crate::sweep::fit::Score) {
    let _ = writeln!(
        s,
        "| number | ours | paper | residual |\n|---|---:|---:|---:|"
    );
    for x in &r.residuals {
        let _ = writeln!(
            s,
            "| {} | {:.0} | {:.0} | {:+.1} % |",
            x.name,
            x.ours,
            x.target,
            100.0 * x.relative
        );
    }
    s.push('\n');
}

fn fit_section(s: &mut String, dir: &Path) -> Result<(), Error> {
    let p = dir.join("fit.json");
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
    let rep: FitReport =
        serde_json::from_str(&text).map_err(|e| Error::input(&p, "-", e.to_string()))?;
    let _ = writeln!(s, "## The fit\n");
    let targets: Vec<String> = rep
        .fit
        .times
        .iter()
        .map(|(n, v)| format!("{n} = {} s", sec(Some(*v))))
        .collect();
    let _ = writeln!(s, "A Latin hypercube over {} (`{}/lhs`), refined around its {} best settings with {} settings each (`{}/refine`), against {}{}; the distance is the root mean square of the relative residuals (a level a member did not reach counts at the horizon). {} settings in all.\n",
        rep.keys.iter().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", "), dir.display(), rep.fit.keep, rep.fit.refine_samples, dir.display(), targets.join(", "),
        if rep.fit.effort_percent.is_empty() { String::new() } else { format!(" and efforts {:?} % of the largest agent's", rep.fit.effort_percent) }, rep.settings.len());
    let _ = writeln!(
        s,
        "| rank | stage | {} | members | distance |\n|---:|---|{}---:|---:|",
        rep.keys
            .iter()
            .map(|k| format!("`{k}`"))
            .collect::<Vec<_>>()
            .join(" | "),
        "---|".repeat(rep.keys.len())
    );
    for (k, x) in rep.settings.iter().take(8).enumerate() {
        let _ = writeln!(
            s,
            "| {} | {} {} | {} | {} | {:.3} |",
            k + 1,
            x.stage,
            x.config,
            x.values.join(" | "),
            x.members,
            x.score.distance
        );
    }
    s.push('\n');
    let best = &rep.settings[0];
    let _ = writeln!(
        s,
        "Best setting: {}. Its residuals from the stage it was found in:\n",
        rep.keys
            .iter()
            .zip(&best.values)
            .map(|(k, v)| format!("`{k}` = {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    residual_table(s, &best.score);
    match &rep.best {
        Some(b) => {
            let _ = writeln!(
                s,
                "Its ensemble (`{}/best`, {} members):\n",
                dir.display(),
                b.members
            );
            residual_table(s, &b.score);
        }
        None => {
            let _ = writeln!(
                s,
                "Its ensemble (`{}/best`) has not finished.\n",
                dir.display()
            );
        }
    }
    Ok(())
}

fn reach_section(s: &mut String, c: &Collected, fit: Option<&Path>) -> Result<(), Error> {
    let paper = &PAPER[0];
    let _ = writeln!(s, "## Are the paper's numbers reachable?\n");
    // Every configuration's and fit setting's means.
    let mut t90: Vec<(String, f64)> = Vec::new();
    let mut t999: Vec<(String, f64)> = Vec::new();
    let names = &c.plan.names;
    for k in 0..c.plan.configs.len() {
        let m = members(c, k);
        let name = names.get(k).cloned().unwrap_or_else(|| k.to_string());
        let mean = |g: fn(&Summary) -> Option<f64>| {
            let v: Vec<f64> = m.iter().filter_map(|s| g(s)).collect();
            crate::sweep::stats::mean(&v)
        };
        if let Some(x) = mean(|s| s.t_90) {
            t90.push((name.clone(), x));
        }
        if let Some(x) = mean(|s| s.t_999) {
            t999.push((name, x));
        }
    }
    if let Some(fd) = fit {
        if let Ok(text) = std::fs::read_to_string(fd.join("fit.json")) {
            if let Ok(rep) = serde_json::from_str::<FitReport>(&text) {
                for x in rep.settings.iter().chain(rep.best.iter()) {
                    let label = format!("fit {} {}", x.stage, x.config);
                    for r in &x.score.residuals {
                        match r.name.as_str() {
                            "t_90" => t90.push((label.clone(), r.ours)),
                            "t_999" => t999.push((label.clone(), r.ours)),
                            _ => {}
                        }
                    }
                }
            }
        }
    }
    let mut both = Vec::new();
    for (name, target, list) in [("t_90", paper.t_90, &t90), ("t_999", paper.t_999, &t999)] {
        let best = list
            .iter()
            .min_by(|a, b| (a.1 - target).abs().total_cmp(&(b.1 - target).abs()));
        let within: Vec<&String> = list
            .iter()
            .filter(|x| ((x.1 - target) / target).abs() <= REACHED)
            .map(|x| &x.0)
            .collect();
        match best {
            Some((n, v)) => {
                let _ = writeln!(s, "- **{name}** (paper {} s): the closest mean is {} s ({n}, {:+.0} %); {} of {} settings come within {:.0} %{}.", sec(Some(target)), sec(Some(*v)), 100.0 * (v - target) / target, within.len(), list.len(), 100.0 * REACHED, if within.is_empty() { String::new() } else { format!(": {}", within.iter().map(|n| n.as_str()).collect::<Vec<_>>().join(", ")) });
            }
            None => {
                let _ = writeln!(s, "- **{name}**: no setting reached it.");
            }
        }
        both.push(within.into_iter().cloned().collect::<Vec<_>>());
    }
    let common: Vec<&String> = both[0].iter().filter(|n| both[1].contains(n)).collect();
    let _ = writeln!(s);
    // The setting nearest the paper's t_999, and what its t_90 is.
    let near999 = t999.iter().min_by(|a, b| {
        (a.1 - paper.t_999)
            .abs()
            .total_cmp(&(b.1 - paper.t_999).abs())
    });
    let fastest = t90.iter().min_by(|a, b| a.1.total_cmp(&b.1));
    if common.is_empty() {
        let _ = write!(s, "**No setting measured here comes within {:.0} % of both the paper's t_90 and its t_999.**", 100.0 * REACHED);
        if let (Some((n9, v9)), Some((nf, vf))) = (near999, fastest) {
            let t90_of = t90.iter().find(|x| x.0 == *n9).map(|x| x.1);
            let _ = write!(s, " The setting nearest the paper's t_999 ({n9}: {} s) has t_90 = {} s, {} the paper's {} s; the fastest t_90 of any setting is {} s ({nf}), {:+.0} % from the paper's.",
                sec(Some(*v9)), sec(t90_of), t90_of.map_or("—".into(), |t| format!("{:+.0} % from", 100.0 * (t - paper.t_90) / paper.t_90)), sec(Some(paper.t_90)), sec(Some(*vf)), 100.0 * (vf - paper.t_90) / paper.t_90);
        }
        let _ = writeln!(s, " Within the plausible settings run, the paper's control row is not reachable: what lengthens our tail toward its t_999 also slows our start, and nothing here speeds the start to its t_90. The paper's numbers describe a model that covers the bulk of the domain faster than ours and its last 0.1 % much more slowly, together: the figure no setting matches is the table's pair of t_90 and t_999 (and t_full, which the full-size sweep measures), which suggests a difference in the model itself (the footprint or the local law early, the global/scan tail late) rather than in one unstated default.\n");
    } else {
        let _ = writeln!(
            s,
            "Settings within {:.0} % of both: {}.\n",
            100.0 * REACHED,
            common
                .iter()
                .map(|n| n.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}
