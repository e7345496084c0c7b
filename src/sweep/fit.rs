//! `[fit]`: fit a Latin hypercube's settings to target numbers, then refine.
//!
//! ```toml
//! combine = "lhs"
//! [lhs]
//! samples = 64
//! [fit]
//! t_90 = 1402.0            # targets, s (any of t_90, t_99, t_999, t_full)
//! t_999 = 19292.0
//! t_full = 27398.0
//! effort_percent = [90.0, 93.0, 90.0]  # each agent's mean effort, % of the largest
//! keep = 4                 # best settings refined (default 4)
//! refine_samples = 8       # a local hypercube of this many around each (default 8)
//! shrink = 0.25            # its half-width, of each range (default 0.25)
//! best_replicates = 32     # the best setting's final ensemble (default 32)
//! ```
//!
//! `covsim sweep FIT.toml --out DIR` runs three ordinary sweeps: `DIR/lhs`
//! (the file's hypercube), `DIR/refine` (for each of the `keep` best,
//! `refine_samples` settings of a Latin hypercube in the box of half-width
//! `shrink × (hi − lo)` around it, clipped to the ranges; list-valued
//! factors keep the best's value) and `DIR/best` (the best of both at
//! `best_replicates` replicates). Each stage's sweep file is written into its
//! folder first (`DIR/refine/sweep.toml`: `combine = "zip"` over the chosen
//! values), so every stage can be rerun, collected and plotted alone, and a
//! rerun of the whole skips what is done. `DIR/fit.json` lists every
//! setting's distance and residuals.
//!
//! The distance of a setting is the root mean square of its relative
//! residuals `(ours − target) / target` over the targets given, `ours` the
//! mean over its members; a member that never reached a level counts at
//! the horizon `time.t_max` (so a setting that cannot reach it scores no
//! better than its horizon allows).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::collect::MemberRow;
use super::design::{latin_hypercube, Axis};
use crate::error::Error;
use crate::output::summary::Summary;

/// `[fit]` as written.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitKeys {
    t_90: Option<f64>,
    t_99: Option<f64>,
    t_999: Option<f64>,
    t_full: Option<f64>,
    effort_percent: Option<Vec<f64>>,
    keep: Option<i64>,
    refine_samples: Option<i64>,
    shrink: Option<f64>,
    best_replicates: Option<i64>,
}

/// A validated `[fit]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    /// `(name, target)` of the times, s.
    pub times: Vec<(String, f64)>,
    /// Each agent's effort, % of the largest agent's (empty: not fitted).
    pub effort_percent: Vec<f64>,
    /// Settings refined.
    pub keep: usize,
    /// Settings per refined box.
    pub refine_samples: usize,
    /// Half-width of a box, of each range.
    pub shrink: f64,
    /// Replicates of the best setting.
    pub best_replicates: usize,
}

impl Fit {
    /// Validate `[fit]` of a hypercube over `axes`.
    pub fn from_keys(k: FitKeys, axes: &[Axis], file: &Path) -> Result<Fit, Error> {
        let err = |key: &str, m: String| Error::input(file, format!("fit.{key}"), m);
        let mut times = Vec::new();
        for (n, v) in [
            ("t_90", k.t_90),
            ("t_99", k.t_99),
            ("t_999", k.t_999),
            ("t_full", k.t_full),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(err(
                        n,
                        format!("must be a positive number of seconds, got {v}"),
                    ));
                }
                times.push((n.to_string(), v));
            }
        }
        let effort_percent = k.effort_percent.unwrap_or_default();
        if let Some(v) = effort_percent
            .iter()
            .find(|v| !(v.is_finite() && **v > 0.0 && **v <= 100.0))
        {
            return Err(err(
                "effort_percent",
                format!("each must be in (0, 100], got {v}"),
            ));
        }
        if times.is_empty() && effort_percent.is_empty() {
            return Err(err(
                "t_90",
                "no target: give t_90, t_99, t_999, t_full or effort_percent".into(),
            ));
        }
        let count = |key: &str, v: Option<i64>, d: i64| match v.unwrap_or(d) {
            n if n >= 1 => Ok(n as usize),
            n => Err(err(key, format!("must be at least 1, got {n}"))),
        };
        let shrink = k.shrink.unwrap_or(0.25);
        if !(shrink.is_finite() && shrink > 0.0 && shrink <= 1.0) {
            return Err(err("shrink", format!("must be in (0, 1], got {shrink}")));
        }
        if axes.is_empty() {
            return Err(err("keep", "a fit needs at least one [[vary]] axis".into()));
        }
        Ok(Fit {
            times,
            effort_percent,
            keep: count("keep", k.keep, 4)?,
            refine_samples: count("refine_samples", k.refine_samples, 8)?,
            shrink,
            best_replicates: count("best_replicates", k.best_replicates, 32)?,
        })
    }

    /// The residuals `(name, ours, target, (ours − target) / target)` of one
    /// setting's members, and their root mean square; `t_max` stands for a
    /// level a member did not reach.
    pub fn score(&self, members: &[&Summary], t_max: f64) -> Score {
        let mut residuals = Vec::new();
        let get = |s: &Summary, n: &str| match n {
            "t_90" => s.t_90,
            "t_99" => s.t_99,
            "t_999" => s.t_999,
            _ => s.t_full,
        };
        for (n, target) in &self.times {
            let v: Vec<f64> = members.iter().map(|s| get(s, n).unwrap_or(t_max)).collect();
            let ours = crate::sweep::stats::mean(&v).unwrap_or(f64::NAN);
            residuals.push(Residual {
                name: n.clone(),
                ours,
                target: *target,
                relative: (ours - target) / target,
            });
        }
        if !self.effort_percent.is_empty() {
            let n = self.effort_percent.len();
            let means: Vec<f64> = (0..n)
                .map(|i| {
                    let v: Vec<f64> = members
                        .iter()
                        .filter_map(|s| s.agents.get(i).map(|a| a.effort))
                        .collect();
                    crate::sweep::stats::mean(&v).unwrap_or(f64::NAN)
                })
                .collect();
            let peak = means.iter().copied().fold(f64::NAN, f64::max);
            for (i, target) in self.effort_percent.iter().enumerate() {
                let ours = 100.0 * means[i] / peak;
                residuals.push(Residual {
                    name: format!("effort_{} %", i + 1),
                    ours,
                    target: *target,
                    relative: (ours - target) / target,
                });
            }
        }
        let distance = (residuals
            .iter()
            .map(|r| r.relative * r.relative)
            .sum::<f64>()
            / residuals.len() as f64)
            .sqrt();
        Score {
            distance,
            residuals,
        }
    }
}

/// One number against its target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Residual {
    /// `t_90`, …, `effort_1 %`.
    pub name: String,
    /// The members' mean.
    pub ours: f64,
    /// The target.
    pub target: f64,
    /// `(ours − target) / target`.
    pub relative: f64,
}

/// A setting's distance from the targets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// Root mean square of the relative residuals.
    pub distance: f64,
    /// Each target's residual.
    pub residuals: Vec<Residual>,
}

/// The settings of the refinement: for each of `best` (unit coordinates on
/// `axes`, a list-valued axis given as `None`: kept), `samples` settings of
/// a Latin hypercube in the box of half-width `shrink` around it, clipped
/// to `[0, 1)`. Seeded by `seed` and the box's number.
pub fn refine_points(
    best: &[Vec<Option<f64>>],
    samples: usize,
    shrink: f64,
    seed: u64,
) -> Vec<Vec<Option<f64>>> {
    let mut out = Vec::new();
    for (b, centre) in best.iter().enumerate() {
        let pts = latin_hypercube(
            samples,
            centre.len(),
            seed.wrapping_add(1 + b as u64).wrapping_mul(0x9e37_79b9),
        );
        for p in pts {
            out.push(
                centre
                    .iter()
                    .zip(&p)
                    .map(|(c, &u)| {
                        c.map(|c| {
                            let lo = (c - shrink).max(0.0);
                            let hi = (c + shrink).min(1.0 - f64::EPSILON);
                            lo + u * (hi - lo)
                        })
                    })
                    .collect(),
            );
        }
    }
    out
}

/// The rows of configuration `c`.
pub fn rows_of(rows: &[MemberRow], c: usize) -> Vec<&Summary> {
    rows.iter()
        .filter(|r| r.config == c)
        .map(|r| &r.summary)
        .collect()
}

/// The stage folders of a fit in `dir`.
pub fn stage_dirs(dir: &Path) -> [PathBuf; 3] {
    [dir.join("lhs"), dir.join("refine"), dir.join("best")]
}

/// Whether `dir` is a fit's top folder (no plan of its own, a stage's
/// plan in `lhs/`): what `covsim collect` of a fit run by shards (Slurm's
/// collect job of `scripts/slurm-sweep.sh`) is given.
pub fn is_fit_dir(dir: &Path) -> bool {
    !dir.join("plan.json").exists() && stage_dirs(dir)[0].join("plan.json").is_file()
}

/// `covsim collect` of a fit's top folder: each stage that has begun
/// (`lhs`, `refine`, `best`, in order), collected in its own folder.
pub fn collect_stages(dir: &Path) -> Result<Vec<(String, super::collect::Collected)>, Error> {
    let mut out = Vec::new();
    for (name, d) in ["lhs", "refine", "best"].into_iter().zip(stage_dirs(dir)) {
        if d.join("plan.json").is_file() {
            out.push((name.to_string(), super::collect::collect(&d)?));
        }
    }
    Ok(out)
}

/// One setting of a fit's stages, scored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scored {
    /// `lhs`, `refine` or `best`.
    pub stage: String,
    /// Its configuration in that stage's sweep.
    pub config: usize,
    /// The value of each key (inline TOML).
    pub values: Vec<String>,
    /// Its finished members.
    pub members: usize,
    /// Distance and residuals.
    pub score: Score,
}

/// `DIR/fit.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// The varied keys.
    pub keys: Vec<String>,
    /// The fit's targets and refinement.
    pub fit: Fit,
    /// Every setting of `lhs` and `refine`, best first.
    pub settings: Vec<Scored>,
    /// The best setting's final ensemble (`best`), once it has run.
    pub best: Option<Scored>,
}

/// What the stages did.
#[derive(Debug, Default)]
pub struct FitOutcome {
    /// Each stage run (`lhs`, `refine`, `best`) and its outcome.
    pub stages: Vec<(String, super::SweepOutcome)>,
    /// The report, when every stage is complete.
    pub report: Option<FitReport>,
}

fn scored(stage: &str, c: &super::collect::Collected, fit: &Fit, t_max: f64) -> Vec<Scored> {
    (0..c.plan.configs.len())
        .filter_map(|k| {
            let rows = rows_of(&c.rows, k);
            (!rows.is_empty()).then(|| Scored {
                stage: stage.into(),
                config: k,
                values: c.plan.configs[k].clone(),
                members: rows.len(),
                score: fit.score(&rows, t_max),
            })
        })
        .collect()
}

/// The text of a stage's sweep file: `sweep`'s base, perturbation, `[time]`
/// and `replicates`, and `combine = "zip"` over `settings` (a value per key).
fn stage_file(
    sweep: &super::Sweep,
    settings: &[Vec<toml::Value>],
    replicates: usize,
    what: &str,
) -> Result<String, Error> {
    let base = sweep
        .file
        .parent()
        .unwrap_or_else(|| Path::new("."))
        .join(&sweep.base);
    let base = std::fs::canonicalize(&base).map_err(|e| Error::io(&base, e))?;
    let mut t = toml::Table::new();
    t.insert("base".into(), base.display().to_string().into());
    t.insert("replicates".into(), (replicates as i64).into());
    t.insert("combine".into(), "zip".into());
    let p = &sweep.perturb;
    let mut pt = toml::Table::new();
    pt.insert("position_sigma".into(), p.position_sigma.into());
    pt.insert("yaw_sigma_deg".into(), p.yaw_sigma_deg.into());
    pt.insert("seed".into(), (p.seed as i64).into());
    pt.insert("common".into(), p.common.into());
    t.insert("perturb".into(), pt.into());
    let mut tt = toml::Table::new();
    tt.insert("t_max".into(), sweep.base_scene.time.t_max.into());
    tt.insert("stop_error".into(), sweep.base_scene.time.stop_error.into());
    t.insert("time".into(), tt.into());
    let vary: Vec<toml::Value> = sweep
        .keys
        .iter()
        .enumerate()
        .map(|(k, key)| {
            let mut v = toml::Table::new();
            v.insert("key".into(), key.clone().into());
            v.insert(
                "values".into(),
                toml::Value::Array(settings.iter().map(|s| s[k].clone()).collect()),
            );
            v.into()
        })
        .collect();
    t.insert("vary".into(), toml::Value::Array(vary));
    let body = toml::to_string(&t)?;
    Ok(format!(
        "# Written by covsim sweep {} ({what}); do not edit: rerun that sweep.\n{body}",
        sweep.file.display()
    ))
}

/// The values of setting `c` of a stage's collected plan, parsed back.
fn values_of(
    c: &super::collect::Collected,
    k: usize,
    file: &Path,
) -> Result<Vec<toml::Value>, Error> {
    c.plan.configs[k]
        .iter()
        .map(|s| {
            toml::from_str::<toml::Table>(&format!("v = {s}"))
                .ok()
                .and_then(|mut t| t.remove("v"))
                .ok_or_else(|| {
                    Error::input(file, "configs", format!("cannot read back the value {s}"))
                })
        })
        .collect()
}

/// Run the stages of `sweep`'s `[fit]` into `out_dir` (see the module
/// documentation); a stage whose members are not all finished (another
/// shard's, a failure, a signal) stops the fit there: rerun it.
pub fn run_fit(
    sweep: &super::Sweep,
    out_dir: &Path,
    o: &super::SweepOptions,
    exec: &dyn super::SweepExecutor,
    stop: &std::sync::atomic::AtomicBool,
) -> Result<FitOutcome, Error> {
    use super::collect::collect;
    let fit = sweep
        .fit
        .clone()
        .ok_or_else(|| Error::Other("not a fit".into()))?;
    let [d_lhs, d_refine, d_best] = stage_dirs(out_dir);
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let mut out = FitOutcome::default();
    let t_max = sweep.base_scene.time.t_max;
    let stage = |s: &super::Sweep,
                 dir: &Path,
                 name: &str,
                 out: &mut FitOutcome|
     -> Result<Option<super::collect::Collected>, Error> {
        let r = super::run_sweep(s, dir, o, exec, stop)?;
        let complete = r.failed.is_empty() && r.interrupted == 0;
        out.stages.push((name.into(), r));
        if !complete {
            return Ok(None);
        }
        let c = collect(dir)?;
        Ok(c.report.unfinished.is_empty().then_some(c))
    };
    let Some(lhs) = stage(sweep, &d_lhs, "lhs", &mut out)? else {
        return Ok(out);
    };
    let mut settings = scored("lhs", &lhs, &fit, t_max);
    settings.sort_by(|a, b| a.score.distance.total_cmp(&b.score.distance));
    // Refine around the best `keep`.
    let centres: Vec<Vec<Option<f64>>> = settings
        .iter()
        .take(fit.keep)
        .map(|s| {
            let v = values_of(&lhs, s.config, &d_lhs)?;
            Ok(sweep
                .axes
                .iter()
                .zip(&v)
                .map(|(a, x)| x.as_float().and_then(|x| a.unit(x)))
                .collect())
        })
        .collect::<Result<_, Error>>()?;
    let seed = sweep.lhs.map_or(1, |l| l.1);
    let mut rows = Vec::new();
    for (b, pts) in refine_points(&centres, fit.refine_samples, fit.shrink, seed)
        .chunks(fit.refine_samples)
        .enumerate()
    {
        let best = values_of(&lhs, settings[b].config, &d_lhs)?;
        for p in pts {
            rows.push(
                p.iter()
                    .zip(&sweep.axes)
                    .zip(&best)
                    .map(|((u, a), v)| u.map_or(v.clone(), |u| a.at(u)))
                    .collect::<Vec<_>>(),
            );
        }
    }
    let f_refine = out_dir.join("refine.toml");
    let text = stage_file(sweep, &rows, sweep.replicates, "refinement")?;
    crate::atomic::write_atomic(&f_refine, |w| std::io::Write::write_all(w, text.as_bytes()))?;
    let s_refine = super::Sweep::load(&f_refine)?;
    let Some(refine) = stage(&s_refine, &d_refine, "refine", &mut out)? else {
        return Ok(out);
    };
    settings.extend(scored("refine", &refine, &fit, t_max));
    settings.sort_by(|a, b| a.score.distance.total_cmp(&b.score.distance));
    // The best of both, at best_replicates.
    let top = settings[0].clone();
    let (src, dir) = if top.stage == "lhs" {
        (&lhs, &d_lhs)
    } else {
        (&refine, &d_refine)
    };
    let best_values = values_of(src, top.config, dir)?;
    let f_best = out_dir.join("best.toml");
    let text = stage_file(
        sweep,
        &[best_values],
        fit.best_replicates,
        "the best setting",
    )?;
    crate::atomic::write_atomic(&f_best, |w| std::io::Write::write_all(w, text.as_bytes()))?;
    let s_best = super::Sweep::load(&f_best)?;
    let best = stage(&s_best, &d_best, "best", &mut out)?;
    let report = FitReport {
        keys: sweep.keys.clone(),
        fit: fit.clone(),
        settings,
        best: best.and_then(|c| scored("best", &c, &fit, t_max).into_iter().next()),
    };
    let json = serde_json::to_string_pretty(&report)?;
    crate::atomic::write_atomic(&out_dir.join("fit.json"), |w| {
        std::io::Write::write_all(w, json.as_bytes())
    })?;
    out.report = Some(report);
    Ok(out)
}

/// `covsim sweep FIT.toml`: [`run_fit`], a line per stage and the best
/// setting's residuals; the exit status as `covsim sweep`'s.
pub fn run_fit_cli(
    sweep: &super::Sweep,
    out_dir: &Path,
    o: &super::SweepOptions,
    exec: &dyn super::SweepExecutor,
    stop: &std::sync::atomic::AtomicBool,
    started: std::time::Instant,
) -> Result<u8, Error> {
    let r = run_fit(sweep, out_dir, o, exec, stop)?;
    let mut failed = false;
    for (name, s) in &r.stages {
        eprintln!(
            "{}: {name}: {} members: {} ran, {} resumed, {} already done, {} interrupted, {} failed",
            out_dir.display(), s.members, s.ran, s.resumed, s.skipped, s.interrupted, s.failed.len()
        );
        for (m, e) in &s.failed {
            eprintln!("{name}/{m}: error: {e}");
            failed = true;
        }
    }
    eprintln!("{:.1} s", started.elapsed().as_secs_f64());
    let Some(rep) = &r.report else {
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            return Ok(130);
        }
        eprintln!("the fit stopped at a stage whose members are not all finished (another shard's, or failed): rerun once they are");
        return Ok(if failed { 1 } else { 0 });
    };
    let show = |s: &Scored| {
        let kv: Vec<String> = rep
            .keys
            .iter()
            .zip(&s.values)
            .map(|(k, v)| format!("{k} = {v}"))
            .collect();
        let res: Vec<String> = s
            .score
            .residuals
            .iter()
            .map(|x| {
                format!(
                    "{} {:.0} vs {:.0} ({:+.1} %)",
                    x.name,
                    x.ours,
                    x.target,
                    100.0 * x.relative
                )
            })
            .collect();
        format!(
            "{} {} ({} members): distance {:.3}\n  {}\n  {}",
            s.stage,
            s.config,
            s.members,
            s.score.distance,
            kv.join(", "),
            res.join(", ")
        )
    };
    println!(
        "best of {} settings: {}",
        rep.settings.len(),
        show(&rep.settings[0])
    );
    if let Some(b) = &rep.best {
        println!("its ensemble: {}", show(b));
    }
    println!("wrote {}", out_dir.join("fit.json").display());
    Ok(if failed { 1 } else { 0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refinement_boxes_stay_around_their_centres_and_inside() {
        let best = vec![
            vec![Some(0.1), None, Some(0.9)],
            vec![Some(0.5), None, Some(0.5)],
        ];
        let pts = refine_points(&best, 8, 0.2, 3);
        assert_eq!(pts.len(), 16);
        for (k, p) in pts.iter().enumerate() {
            let c = &best[k / 8];
            assert_eq!(p[1], None, "a list-valued factor keeps the best's value");
            for a in [0, 2] {
                let (x, m) = (p[a].unwrap(), c[a].unwrap());
                assert!(
                    (x - m).abs() <= 0.2 + 1e-12 && (0.0..1.0).contains(&x),
                    "{x} around {m}"
                );
            }
        }
        // One per stratum of the clipped box: box 1 axis 0 is [0.3, 0.7).
        let mut s: Vec<usize> = pts[8..]
            .iter()
            .map(|p| ((p[0].unwrap() - 0.3) / 0.05) as usize)
            .collect();
        s.sort_unstable();
        assert_eq!(s, (0..8).collect::<Vec<_>>());
        assert_eq!(pts, refine_points(&best, 8, 0.2, 3));
    }
}
