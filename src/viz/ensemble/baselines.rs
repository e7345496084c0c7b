//! `covsim report --baselines DIR --out docs/baselines.md`: the controller
//! study of a sweep that varies `controller.kind` (issue 28,
//! `scenes/sweeps/baselines.toml`). Per kind: `t_90`, `t_99`, `t_999` and
//! the team's effort to each level with 95 % bootstrap intervals, next to
//! the perfect-efficiency bound; the share of members that reach each
//! level; paired differences against `paper`; the E/E0 band and the other
//! figures of [`super::figures`]; one 3-D picture per kind at the same time
//! (replicate 0 run again to that time); and which kind wins at 90 %, at
//! 99.9 % and per unit of effort. Every judging sentence is computed from
//! the numbers.
#![allow(clippy::needless_range_loop)] // configuration c's kind, members and values side by side

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::figures::{plot_sweep, SWEEP_FIGURES};
use super::EnsembleData;
use crate::error::Error;
use crate::model::sensing::footprint_integral;
use crate::sweep::collect::MemberRow;
use crate::sweep::stats::{bootstrap_mean_ci, bootstrap_means, mean, quantile_sorted, RESAMPLES};
use crate::viz::compare::fmt_opt_seconds;

/// Seed of the report's bootstrap draws.
const SEED: u64 = 0xba5e_11e5;

/// The levels: name, `E/E0` fraction covered.
const LEVELS: [(&str, f64); 3] = [("t_90", 0.9), ("t_99", 0.99), ("t_999", 0.999)];

/// What [`write_baselines_report`] wrote.
#[derive(Clone, Debug)]
pub struct BaselinesReport {
    /// The markdown file.
    pub report: PathBuf,
    /// The figures and pictures.
    pub images: Vec<PathBuf>,
}

/// One member's times and team efforts to each level (`None`: not reached).
#[derive(Clone, Debug)]
struct MemberLevels {
    config: usize,
    replicate: usize,
    t: [Option<f64>; 3],
    effort: [Option<f64>; 3],
    wall: f64,
    steps: u64,
}

fn level_time(r: &MemberRow, l: usize) -> Option<f64> {
    [r.summary.t_90, r.summary.t_99, r.summary.t_999][l]
}

/// The kind configuration `c` flies (the value of `controller.kind`).
fn kind_of(data: &EnsembleData, c: usize) -> Option<String> {
    let plan = data.plan();
    let k = plan.keys.iter().position(|k| k == "controller.kind")?;
    Some(plan.configs.get(c)?.get(k)?.trim_matches('"').to_string())
}

/// The team's cumulative effort at `t` from `metrics.csv`: the first row
/// at or after `t` (records are `record_every` apart).
fn effort_at(m: &crate::output::reader::Metrics, t: f64) -> Option<f64> {
    let k = m.t.iter().position(|&x| x >= t - 1e-9)?;
    Some(m.effort.iter().map(|e| e[k]).sum())
}

fn load_levels(data: &EnsembleData) -> Result<Vec<MemberLevels>, Error> {
    let plan = data.plan();
    let mut out = Vec::new();
    for r in &data.collected.rows {
        let name = &plan.members[r.config * plan.replicates + r.replicate];
        let m = crate::output::reader::read_metrics(&data.dir.join("runs").join(name))?;
        let t: [Option<f64>; 3] = std::array::from_fn(|l| level_time(r, l));
        out.push(MemberLevels {
            config: r.config,
            replicate: r.replicate,
            t,
            effort: std::array::from_fn(|l| t[l].and_then(|t| effort_at(&m, t))),
            wall: r.summary.wall_seconds,
            steps: r.summary.steps,
        });
    }
    Ok(out)
}

/// `level · V · C* / Σ_i ∫ S_i dV`: no team can deposit faster (docs/model.md §9).
fn bound(data: &EnsembleData, level: f64) -> Option<f64> {
    let s = &data.collected.rows.first()?.summary;
    let voxels = s
        .coverable_voxels
        .map(|v| v as f64)
        .unwrap_or_else(|| s.grid.shape.iter().product::<usize>() as f64);
    let total: f64 = s
        .agents_params
        .iter()
        .map(|p| footprint_integral(p.range, p.half_angle_deg.to_radians()))
        .sum();
    (total > 0.0).then(|| level * voxels * s.grid.voxel.powi(3) * s.target / total)
}

fn sec(v: Option<f64>) -> String {
    fmt_opt_seconds(v)
}

fn pct(p: f64) -> String {
    format!("{:.0} %", 100.0 * p)
}

/// Per configuration, its members' values of `get` by replicate.
fn by_rep(
    levels: &[MemberLevels],
    c: usize,
    get: impl Fn(&MemberLevels) -> Option<f64>,
) -> Vec<(usize, Option<f64>)> {
    levels
        .iter()
        .filter(|m| m.config == c)
        .map(|m| (m.replicate, get(m)))
        .collect()
}

/// The median with members that never got there counted as later than any
/// that did (`None` when half or more never got there).
fn censored_median(vals: &[(usize, Option<f64>)]) -> Option<f64> {
    let mut v: Vec<f64> = vals.iter().map(|x| x.1.unwrap_or(f64::INFINITY)).collect();
    v.sort_by(f64::total_cmp);
    quantile_sorted(&v, 0.5).filter(|m| m.is_finite())
}

fn mean_ci(xs: &[f64], seed: u64) -> String {
    match (mean(xs), bootstrap_mean_ci(xs, RESAMPLES, 0.95, seed)) {
        (Some(m), Some((lo, hi))) => {
            format!("{} [{}, {}]", sec(Some(m)), sec(Some(lo)), sec(Some(hi)))
        }
        (Some(m), None) => sec(Some(m)),
        _ => "—".into(),
    }
}

/// Rank of a configuration at a level: more members there first, then the
/// lower censored median, then the lower mean.
fn rank_key(vals: &[(usize, Option<f64>)]) -> (usize, f64, f64) {
    let got: Vec<f64> = vals.iter().filter_map(|x| x.1).collect();
    (
        vals.len() - got.len(),
        censored_median(vals).unwrap_or(f64::INFINITY),
        mean(&got).unwrap_or(f64::INFINITY),
    )
}

/// Paired difference `b − a` over the replicates where both have a value:
/// (n, mean, 95 % CI, share of resamples with b above a).
fn paired(
    a: &[(usize, Option<f64>)],
    b: &[(usize, Option<f64>)],
    seed: u64,
) -> Option<(usize, f64, (f64, f64), f64)> {
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for (r, va) in a {
        if let (Some(va), Some(Some(vb))) = (va, b.iter().find(|p| p.0 == *r).map(|p| p.1)) {
            x.push(*va);
            y.push(vb);
        }
    }
    let d = mean(&y)? - mean(&x)?;
    let means = bootstrap_means(&[&x, &y], true, RESAMPLES, seed)?;
    let mut diffs: Vec<f64> = means.iter().map(|m| m[1] - m[0]).collect();
    diffs.sort_by(f64::total_cmp);
    let q = |p| quantile_sorted(&diffs, p).unwrap_or(f64::NAN);
    let above = diffs.iter().filter(|v| **v > 0.0).count() as f64 / diffs.len() as f64;
    Some((x.len(), d, (q(0.025), q(0.975)), above))
}

/// Read `sweep_dir`, draw the figures and the pictures at `picture_at` (s;
/// default the paper kind's median `t_90`, rounded to 100 s) into `out`'s
/// folder `img/baselines/`, and write the report to `out`.
pub fn write_baselines_report(
    sweep_dir: &Path,
    out: &Path,
    picture_at: Option<f64>,
) -> Result<BaselinesReport, Error> {
    let data = EnsembleData::load(sweep_dir)?;
    let kinds: Vec<Option<String>> = (0..data.configs()).map(|c| kind_of(&data, c)).collect();
    if kinds.iter().any(Option::is_none) {
        return Err(Error::input(
            sweep_dir.join(crate::sweep::Plan::FILE_NAME),
            "keys",
            "the sweep does not vary controller.kind (use covsim report --sweep)",
        ));
    }
    let kinds: Vec<String> = kinds.into_iter().flatten().collect();
    let levels = load_levels(&data)?;
    let doc_dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let img_dir = doc_dir.join("img").join("baselines");
    let mut images = plot_sweep(&data, &img_dir, &[], "")?;
    let paper = kinds.iter().position(|k| k == "paper");
    let at = picture_at.unwrap_or_else(|| {
        let t = paper
            .and_then(|p| censored_median(&by_rep(&levels, p, |m| m.t[0])))
            .unwrap_or(2000.0);
        (t / 100.0).round().max(1.0) * 100.0
    });
    let pictures = super::baseline_pictures::draw(&data, &kinds, &img_dir, at);
    if let Ok(p) = &pictures {
        images.extend(p.iter().cloned());
    }
    let md = markdown(&data, &kinds, &levels, sweep_dir, out, at, &pictures);
    std::fs::write(out, md).map_err(|e| Error::io(out, e))?;
    Ok(BaselinesReport {
        report: out.to_path_buf(),
        images,
    })
}

/// The report's text.
fn markdown(
    data: &EnsembleData,
    kinds: &[String],
    levels: &[MemberLevels],
    sweep_dir: &Path,
    out: &Path,
    at: f64,
    pictures: &Result<Vec<PathBuf>, Error>,
) -> String {
    let plan = data.plan();
    let rep = &data.collected.report;
    let n = data.configs();
    let paper = kinds.iter().position(|k| k == "paper");
    let horizon = data
        .collected
        .rows
        .iter()
        .map(|r| r.summary.sim_time)
        .fold(0.0, f64::max);
    let mut s = String::new();
    let _ = writeln!(s, "# Does the paper's controller beat the baselines?\n");
    let _ = writeln!(
        s,
        "Generated by `covsim report --baselines {} --out {}` (covsim {}). Do not edit by hand: \
         rerun the sweep and this command instead.\n",
        sweep_dir.display(),
        out.display(),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        s,
        "Base scene `{}`, each controller kind of docs/model.md §14 ({}) flown {} times: replicate 0 \
         from the start as written, replicates 1–{} from starts moved by σ = {} m per axis and {}° of \
         yaw (seed {}){}. Every member runs to 99.9 % coverage (E/E0 ≤ 1e-3) or its horizon \
         (the longest member ran {} s). {} of {} members finished{}. Intervals are 95 % percentile \
         bootstrap intervals of the mean ({} resamples).\n",
        plan.base,
        kinds.join(", "),
        plan.replicates,
        plan.replicates.saturating_sub(1),
        plan.perturb.position_sigma,
        plan.perturb.yaw_sigma_deg,
        plan.perturb.seed,
        if plan.perturb.common {
            ", with common random numbers: replicate r starts alike under every kind, so kinds are compared replicate by replicate"
        } else {
            ""
        },
        sec(Some(horizon)),
        rep.finished,
        rep.planned,
        if rep.unfinished.is_empty() {
            String::new()
        } else {
            format!(
                " (left out: {})",
                crate::sweep::collect::abbreviate(&rep.unfinished)
            )
        },
        RESAMPLES
    );
    if plan.replicates < 32 {
        let _ = writeln!(
            s,
            "**A reduced study**: {} replicates per kind, not the 32 of `scenes/sweeps/baselines.toml` \
             (replicate r of a smaller sweep is replicate r of the full one). Intervals are wide \
             accordingly; the cost table below gives what the full size takes.\n",
            plan.replicates
        );
    }

    // Times.
    let _ = writeln!(s, "## Times to each level (s)\n");
    let _ = writeln!(
        s,
        "\"reached\" counts the members that got there before their horizon; mean and interval are \
         over those; the median counts the others as later than any (— when half or more never got \
         there). The bound is the perfect-efficiency bound `level · V · C* / Σ_i ∫S_i dV`: every \
         agent's whole footprint on need at every instant.\n"
    );
    let _ = writeln!(
        s,
        "| kind | level | reached | mean [95 % CI] | median | min – max | mean / bound |\n|---|---|---:|---:|---:|---:|---:|"
    );
    for (l, (name, frac)) in LEVELS.iter().enumerate() {
        let b = bound(data, *frac);
        let _ = writeln!(s, "| *bound* | {name} | — | {} | — | — | 1.0 |", sec(b));
        for c in 0..n {
            let v = by_rep(levels, c, |m| m.t[l]);
            let got: Vec<f64> = v.iter().filter_map(|x| x.1).collect();
            let lo = got.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = got.iter().cloned().fold(0.0, f64::max);
            let _ = writeln!(
                s,
                "| {} | {name} | {} of {} | {} | {} | {} | {} |",
                kinds[c],
                got.len(),
                v.len(),
                mean_ci(&got, SEED ^ (l * 31 + c) as u64),
                sec(censored_median(&v)),
                if got.is_empty() {
                    "—".into()
                } else {
                    format!("{} – {}", sec(Some(lo)), sec(Some(hi)))
                },
                match (mean(&got), b) {
                    (Some(m), Some(b)) => format!("{:.1}", m / b),
                    _ => "—".into(),
                }
            );
        }
    }
    s.push('\n');

    // Effort.
    let _ = writeln!(s, "## Effort to each level\n");
    let _ = writeln!(
        s,
        "The team's effort Σ_i ∫(|u|+|v|+|w|+|r|+|s|) dt up to the time the level is reached \
         (from `metrics.csv`, the first record at or after it), over the members that reach it.\n"
    );
    let _ = writeln!(
        s,
        "| kind | to 90 % | to 99 % | to 99.9 % |\n|---|---:|---:|---:|"
    );
    for c in 0..n {
        let cells: Vec<String> = (0..3)
            .map(|l| {
                let got: Vec<f64> = by_rep(levels, c, |m| m.effort[l])
                    .iter()
                    .filter_map(|x| x.1)
                    .collect();
                mean_ci(&got, SEED ^ (1000 + l * 31 + c) as u64)
            })
            .collect();
        let _ = writeln!(s, "| {} | {} |", kinds[c], cells.join(" | "));
    }
    s.push('\n');

    // Against paper.
    if let Some(p) = paper {
        let _ = writeln!(s, "## Against `paper`, replicate by replicate\n");
        let _ = writeln!(
            s,
            "Mean of (kind − paper) over the replicates where both reached the level, with its paired \
             bootstrap interval; \"slower\" is the share of resamples in which the kind's mean is the \
             larger; \"faster in\" counts the replicates where the kind got there first (a kind that \
             got there when paper did not counts as first, and the reverse).\n"
        );
        let _ = writeln!(
            s,
            "| kind | quantity | pairs | mean kind − paper | 95 % CI | kind slower | kind first in |\n|---|---|---:|---:|---:|---:|---:|"
        );
        for c in (0..n).filter(|&c| c != p) {
            for (l, (name, _)) in LEVELS.iter().enumerate() {
                for (what, eff) in [(*name, false), ("effort", true)] {
                    let get = |m: &MemberLevels| if eff { m.effort[l] } else { m.t[l] };
                    let (a, b) = (by_rep(levels, p, get), by_rep(levels, c, get));
                    let first = b
                        .iter()
                        .filter_map(|(r, vb)| {
                            let va = a.iter().find(|x| x.0 == *r)?.1;
                            Some(match (va, vb) {
                                (Some(x), Some(y)) => y < &x,
                                (None, Some(_)) => true,
                                _ => false,
                            })
                        })
                        .collect::<Vec<bool>>();
                    let label = if eff {
                        format!("effort to {}", ["90 %", "99 %", "99.9 %"][l])
                    } else {
                        what.to_string()
                    };
                    let seed = SEED ^ (5000 + c * 97 + l * 7 + eff as usize) as u64;
                    let row = match paired(&a, &b, seed) {
                        Some((k, d, (lo, hi), above)) => {
                            format!("{k} | {d:+.0} | [{lo:+.0}, {hi:+.0}] | {} ", pct(above))
                        }
                        None => "0 | — | — | — ".into(),
                    };
                    let _ = writeln!(
                        s,
                        "| {} | {label} | {row}| {} of {} |",
                        kinds[c],
                        first.iter().filter(|x| **x).count(),
                        first.len()
                    );
                }
            }
        }
        s.push('\n');
    }

    // Verdicts.
    let _ = writeln!(s, "## Who wins\n");
    for (title, l, eff) in [
        ("At 90 % (t_90)", 0, false),
        ("At 99.9 % (t_999)", 2, false),
        ("Per unit of effort (the team's effort to 99.9 %)", 2, true),
        ("Per unit of effort to 90 %", 0, true),
    ] {
        let get = |m: &MemberLevels| if eff { m.effort[l] } else { m.t[l] };
        let mut order: Vec<usize> = (0..n).collect();
        let keys: Vec<_> = (0..n).map(|c| rank_key(&by_rep(levels, c, get))).collect();
        order.sort_by(|&a, &b| {
            keys[a]
                .0
                .cmp(&keys[b].0)
                .then(keys[a].1.total_cmp(&keys[b].1))
                .then(keys[a].2.total_cmp(&keys[b].2))
        });
        let (w, r) = (order[0], order.get(1).copied());
        let unit = if eff { "" } else { " s" };
        let fmt = |c: usize| {
            let v = by_rep(levels, c, get);
            let got: Vec<f64> = v.iter().filter_map(|x| x.1).collect();
            format!(
                "{} ({} of {} reached, median {}{unit})",
                kinds[c],
                got.len(),
                v.len(),
                sec(censored_median(&v))
            )
        };
        if by_rep(levels, w, get).iter().all(|x| x.1.is_none()) {
            // Nobody got there: no winner to name (the horizon came first).
            let _ = writeln!(
                s,
                "- **{title}: no kind** gets there in any member before its horizon."
            );
            continue;
        }
        let mut line = format!("- **{title}: {}** wins", kinds[w]);
        let _ = write!(line, ": {}", fmt(w));
        if let Some(r) = r {
            let cmp = paired(&by_rep(levels, r, get), &by_rep(levels, w, get), SEED ^ 77);
            let _ = write!(line, "; next {}", fmt(r));
            match cmp {
                Some((k, d, (lo, hi), _)) if hi < 0.0 => {
                    let _ = write!(
                        line,
                        ". Over the {k} replicates both reached, the winner is lower by {:.0}{unit} on average \
                         [{:.0}, {:.0}]: the interval excludes zero.",
                        -d, -hi, -lo
                    );
                }
                Some((k, d, (lo, hi), _)) => {
                    let _ = write!(
                        line,
                        ". Over the {k} replicates both reached, the difference is {:+.0}{unit} [{lo:+.0}, {hi:+.0}]: \
                         the two are not told apart at 95 %.",
                        d
                    );
                }
                None if keys[w].0 < keys[r].0 => {
                    let _ = write!(line, ". The winner reaches the level in more members.");
                }
                None => {
                    let _ = write!(line, ". Too few pairs to compare.");
                }
            }
        }
        let _ = writeln!(s, "{line}");
    }
    let _ = writeln!(
        s,
        "\nThe order of all kinds (more members reaching first, then the median): see the tables above.\n"
    );

    // Figures.
    let _ = writeln!(s, "## Figures\n");
    for name in SWEEP_FIGURES {
        let _ = writeln!(s, "![{name}](img/baselines/{name}.png)\n");
    }
    let _ = writeln!(
        s,
        "- error: median E/E₀ per kind with the band of 10–90 % of the members (a member that \
         stopped keeps its final value).\n- times: t_90 and t_999 boxes, a dot per member, ▲ replicate 0.\n\
         - effort: per agent, to each member's stop.\n"
    );
    let _ = writeln!(
        s,
        "### The field at {} s, one picture per kind\n",
        sec(Some(at))
    );
    match pictures {
        Ok(files) => {
            let _ = writeln!(
                s,
                "Replicate 0 of each kind run again to {} s (the same start for all); the 3-D view \
                 of what is still under C*, with the agents and their last 300 s of track.\n",
                sec(Some(at))
            );
            for (c, f) in files.iter().enumerate() {
                let name = f
                    .file_name()
                    .map(|x| x.to_string_lossy().to_string())
                    .unwrap_or_default();
                let _ = writeln!(
                    s,
                    "**{}**\n\n![{}](img/baselines/{name})\n",
                    kinds.get(c).map(String::as_str).unwrap_or("?"),
                    name
                );
            }
        }
        Err(e) => {
            let _ = writeln!(s, "Not drawn: {e}.\n");
        }
    }

    // Cost.
    let _ = writeln!(s, "## Cost\n");
    let _ = writeln!(
        s,
        "Wall time of each member as its `summary.json` records it (one thread per member, the \
         machine shared with other work), and the simulated steps per wall second.\n"
    );
    let _ = writeln!(
        s,
        "| kind | members | mean wall s per member | steps per wall s |\n|---|---:|---:|---:|"
    );
    let mut total = 0.0;
    for c in 0..n {
        let ms: Vec<&MemberLevels> = levels.iter().filter(|m| m.config == c).collect();
        let wall: f64 = ms.iter().map(|m| m.wall).sum();
        let steps: u64 = ms.iter().map(|m| m.steps).sum();
        total += wall;
        let _ = writeln!(
            s,
            "| {} | {} | {:.1} | {:.0} |",
            kinds[c],
            ms.len(),
            wall / ms.len().max(1) as f64,
            steps as f64 / wall.max(1e-9)
        );
    }
    let members = levels.len().max(1);
    let _ = writeln!(
        s,
        "\nAll members: {:.0} s of member wall time ({:.1} min on two parallel jobs); the full 5 × 32 \
         study at this cost per member: about {:.0} min with `--jobs 2`.\n",
        total,
        total / 2.0 / 60.0,
        total / members as f64 * (32 * n) as f64 / 2.0 / 60.0
    );
    let _ = writeln!(s, "## Regenerate\n");
    let _ = writeln!(
        s,
        "```sh\ncovsim sweep scenes/sweeps/baselines.toml --out runs/baselines --jobs 2\n\
         covsim report --baselines runs/baselines --out {}\n```\n\nThe pictures need a wgpu \
         adapter (lavapipe will do); without one the report says so and goes on.",
        out.display()
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn censored_medians_and_ranks_count_members_that_never_got_there() {
        let v = vec![(0, Some(3.0)), (1, None), (2, Some(1.0))];
        assert_eq!(censored_median(&v), Some(3.0));
        let w = vec![(0, None), (1, None), (2, Some(1.0))];
        assert_eq!(censored_median(&w), None);
        // Fewer unreached first, then the median.
        assert!(rank_key(&v) < rank_key(&w));
        let all = vec![(0, Some(5.0)), (1, Some(6.0)), (2, Some(7.0))];
        assert!(rank_key(&all) < rank_key(&v));
    }

    #[test]
    fn paired_differences_use_only_replicates_both_reached() {
        let a = vec![(0, Some(10.0)), (1, Some(12.0)), (2, None), (3, Some(11.0))];
        let b = vec![
            (0, Some(7.0)),
            (1, Some(9.0)),
            (2, Some(1.0)),
            (3, Some(8.0)),
        ];
        let (n, d, (lo, hi), above) = paired(&a, &b, 1).unwrap();
        assert_eq!(n, 3);
        assert!((d + 3.0).abs() < 1e-12 && (lo + 3.0).abs() < 1e-12 && (hi + 3.0).abs() < 1e-12);
        assert_eq!(above, 0.0);
    }
}
