//! `covsim report --sweep DIR --out docs/ensembles.md`: the paper's table
//! answered with statistics. A configuration named like one of the paper's
//! trials (`control`, `trial 1`, `trial 2`, as `scenes/paper-ensemble.toml`
//! names them) is set beside the paper's values of that trial.
//!
//! The report gives per configuration `t_90` and `t_999` with their 95 %
//! bootstrap intervals and ranges next to the paper's single values; the
//! bootstrap confidence that the paper's ordering of the trials holds (and
//! the most likely ordering), with the paired differences; the ratio of
//! agent 1's effort in trial 1 to the control with its interval; and the
//! figures of [`super::figures`]. With common random numbers
//! (`perturb.common`) every resample draws the same replicates in every
//! configuration (paired); else each configuration is resampled alone.
//! Sentences that judge (holds / does not hold, inside / outside) are
//! computed from the numbers, never written by hand.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::figures::{plot_sweep, Reference, SWEEP_FIGURES};
use super::EnsembleData;
use crate::error::Error;
use crate::sweep::collect::MemberRow;
use crate::sweep::stats::{bootstrap_ratio_ci, describe, Description, RESAMPLES};
use crate::viz::compare::fmt_opt_seconds;
use crate::viz::report::{PaperTrial, PAPER};

/// Seed of the report's bootstrap draws.
pub(super) const SEED: u64 = 0xe75e_3b1e;

/// What [`write_ensemble_report`] wrote.
#[derive(Clone, Debug)]
pub struct EnsembleReport {
    /// The markdown file.
    pub report: PathBuf,
    /// The figures beside it.
    pub images: Vec<PathBuf>,
}

pub(super) type Get = fn(&MemberRow) -> Option<f64>;

pub(super) fn t90(r: &MemberRow) -> Option<f64> {
    r.summary.t_90
}
pub(super) fn t999(r: &MemberRow) -> Option<f64> {
    r.summary.t_999
}
fn effort1(r: &MemberRow) -> Option<f64> {
    r.summary.agents.first().map(|a| a.effort)
}

/// The paper's trial configuration `c` is named after, if any.
pub fn paper_trial(data: &EnsembleData, c: usize) -> Option<&'static PaperTrial> {
    let name = data.plan().names.get(c)?;
    PAPER.iter().find(|p| p.label == name.as_str())
}

/// Values of `get` for configurations `cs`, as columns: all of each
/// configuration's values when unpaired, else only the replicates with a
/// value in every one of `cs`, aligned by replicate.
pub fn columns(data: &EnsembleData, cs: &[usize], get: Get, paired: bool) -> Vec<Vec<f64>> {
    if !paired {
        return cs
            .iter()
            .map(|&c| data.values(c, get).0.into_iter().map(|p| p.1).collect())
            .collect();
    }
    let per: Vec<Vec<(usize, f64)>> = cs.iter().map(|&c| data.values(c, get).0).collect();
    let reps: Vec<usize> = per[0]
        .iter()
        .map(|p| p.0)
        .filter(|r| per.iter().all(|v| v.iter().any(|p| p.0 == *r)))
        .collect();
    per.iter()
        .map(|v| {
            reps.iter()
                .filter_map(|r| v.iter().find(|p| p.0 == *r).map(|p| p.1))
                .collect()
        })
        .collect()
}

pub(super) fn sec(v: Option<f64>) -> String {
    fmt_opt_seconds(v)
}

fn ci(d: &Description) -> String {
    d.ci95.map_or("—".into(), |[l, h]| {
        format!("[{}, {}]", sec(Some(l)), sec(Some(h)))
    })
}

pub(super) fn pct(p: f64) -> String {
    let x = 100.0 * p;
    if x > 99.9 && x < 100.0 {
        "> 99.9 %".into()
    } else if x > 0.0 && x < 0.1 {
        "< 0.1 %".into()
    } else {
        format!("{x:.1} %")
    }
}

/// Where `x` lies among `values`: the share of them below it.
fn rank_share(values: &[f64], x: f64) -> f64 {
    values.iter().filter(|v| **v < x).count() as f64 / values.len().max(1) as f64
}

/// Read `sweep_dir`, draw its figures into `out`'s folder `img/ensembles/`
/// and write the report to `out`.
pub fn write_ensemble_report(sweep_dir: &Path, out: &Path) -> Result<EnsembleReport, Error> {
    let data = EnsembleData::load(sweep_dir)?;
    let doc_dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let img_dir = doc_dir.join("img").join("ensembles");
    let n = data.configs();
    let refs: Vec<Option<Reference>> = (0..n)
        .map(|c| {
            paper_trial(&data, c).map(|p| Reference {
                t_90: Some(p.t_90),
                t_999: Some(p.t_999),
            })
        })
        .collect();
    let images = plot_sweep(&data, &img_dir, &refs, "the paper's single run")?;
    let md = markdown(&data, sweep_dir, out);
    std::fs::write(out, md).map_err(|e| Error::io(out, e))?;
    Ok(EnsembleReport {
        report: out.to_path_buf(),
        images,
    })
}

/// The report's text.
pub fn markdown(data: &EnsembleData, sweep_dir: &Path, out: &Path) -> String {
    let plan = data.plan();
    let n = data.configs();
    let paired = plan.perturb.common;
    let rep = &data.collected.report;
    let mut s = String::new();
    let paper = paper_configs(data).is_some();
    if paper {
        let _ = writeln!(s, "# The paper's trials as ensembles\n");
    } else {
        let _ = writeln!(
            s,
            "# Ensemble report: {}\n",
            crate::viz::plots::run_name(sweep_dir)
        );
    }
    let _ = writeln!(
        s,
        "Generated by `covsim report --sweep {} --out {}` (covsim {}). Do not edit by hand: \
         rerun the sweep and this command instead.\n",
        sweep_dir.display(),
        out.display(),
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        s,
        "A single run of these dynamics cannot order configurations: a metre or a few degrees at the \
         start change the path, and t_90 with it. Here every configuration ran {} times: replicate 0 \
         from the start as written, replicates 1–{} from starts moved by a normal draw of σ = {} m per \
         axis and {}° of yaw (seed {}){}. Statistics are over the members; intervals are 95 % \
         percentile-bootstrap intervals of the mean ({} resamples{}).\n",
        plan.replicates,
        plan.replicates.saturating_sub(1),
        plan.perturb.position_sigma,
        plan.perturb.yaw_sigma_deg,
        plan.perturb.seed,
        if paired {
            ", with common random numbers: replicate r starts alike in every configuration"
        } else {
            ""
        },
        sec(Some(RESAMPLES as f64)),
        if paired {
            ", resampling replicates, so that configurations stay paired"
        } else {
            ", each configuration on its own"
        }
    );
    let _ = writeln!(
        s,
        "{} of {} members finished{}.\n",
        rep.finished,
        rep.planned,
        if rep.unfinished.is_empty() {
            String::new()
        } else {
            format!(
                " (not finished, left out: {})",
                crate::sweep::collect::abbreviate(&rep.unfinished)
            )
        }
    );
    let _ = writeln!(s, "| configuration | varied keys |\n|---|---|");
    for c in 0..n {
        let _ = writeln!(
            s,
            "| {} | {} |",
            super::figures::config_label(data, c),
            rep.configs
                .get(c)
                .map(|x| x.values.join("; "))
                .unwrap_or_default()
                .replace('|', "\\|")
        );
    }
    s.push('\n');

    times_section(&mut s, data);
    super::ordering::ordering_section(&mut s, data, paired);
    effort_section(&mut s, data, paired);

    let _ = writeln!(s, "## Figures\n");
    for name in SWEEP_FIGURES {
        let _ = writeln!(s, "![{name}](img/ensembles/{name}.png)\n");
    }
    let _ = writeln!(
        s,
        "- times: box (quartiles, median), whiskers (1.5 × IQR), a dot per member, ▲ replicate 0{}.\n\
         - effort: the same per agent.\n\
         - error: median E/E₀ with the band of 10–90 % of the members.\n",
        if paper { ", red bar the paper's value" } else { "" }
    );
    let _ = writeln!(s, "## Regenerate\n");
    // The sweep file is not in the directory: name the shipped one when
    // this is a sweep of the paper's trials.
    let file = if paper_configs(data).is_some() {
        "scenes/paper-ensemble.toml"
    } else {
        "SWEEP.toml"
    };
    let _ = writeln!(
        s,
        "```sh\ncovsim sweep {file} --out {dir}\ncovsim report --sweep {dir} --out {}\n```",
        out.display(),
        dir = sweep_dir.display()
    );
    s
}

/// The statistics `sweep.json` gives for `metric` of configuration `c`
/// (the same numbers as `covsim collect` prints).
fn collected<'a>(data: &'a EnsembleData, c: usize, metric: &str) -> Option<&'a Description> {
    data.collected
        .report
        .configs
        .get(c)?
        .metrics
        .iter()
        .find(|m| m.metric == metric)
        .map(|m| &m.stats)
}

fn times_section(s: &mut String, data: &EnsembleData) {
    let n = data.configs();
    let with_paper = (0..n).any(|c| paper_trial(data, c).is_some());
    let _ = writeln!(s, "## Coverage times (s)\n");
    if with_paper {
        let _ = writeln!(
            s,
            "| configuration | level | paper | replicate 0 | n (not reached) | mean [95 % CI] | sd | median | min – max | paper's value: share of members below | paper inside the CI |"
        );
        let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|");
    } else {
        let _ = writeln!(
            s,
            "| configuration | level | replicate 0 | n (not reached) | mean [95 % CI] | sd | median | min – max |"
        );
        let _ = writeln!(s, "|---|---|---:|---:|---:|---:|---:|---:|");
    }
    for c in 0..n {
        let p = paper_trial(data, c);
        for (level, get, paper) in [
            ("t_90", t90 as Get, p.map(|p| p.t_90)),
            ("t_999", t999 as Get, p.map(|p| p.t_999)),
        ] {
            let (vals, missing) = data.values(c, get);
            let xs: Vec<f64> = vals.iter().map(|v| v.1).collect();
            let d = collected(data, c, level).cloned().unwrap_or_else(|| {
                describe(&xs.iter().copied().map(Some).collect::<Vec<_>>(), SEED)
            });
            let r0 = vals.iter().find(|v| v.0 == 0).map(|v| v.1);
            let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let range = if xs.is_empty() {
                "—".into()
            } else {
                format!("{} – {}", sec(Some(lo)), sec(Some(hi)))
            };
            let common = format!(
                "{} ({missing}) | {} {} | {} | {} | {range}",
                d.n,
                sec(d.mean),
                ci(&d),
                sec(d.sd),
                sec(d.median),
            );
            let name = super::figures::config_label(data, c);
            if !with_paper {
                let _ = writeln!(s, "| {name} | {level} | {} | {common} |", sec(r0));
                continue;
            }
            let (share, inside) = match (paper, d.ci95) {
                (Some(pv), Some([l, h])) => (
                    pct(rank_share(&xs, pv)),
                    if pv >= l && pv <= h { "yes" } else { "no" }.to_string(),
                ),
                _ => ("—".into(), "—".into()),
            };
            let _ = writeln!(
                s,
                "| {name} | {level} | {} | {} | {common} | {share} | {inside} |",
                sec(paper),
                sec(r0),
            );
        }
    }
    s.push('\n');
}

/// The configurations of the paper's three trials, in the paper's order
/// of `t_90` (control, trial 2, trial 1), if the sweep has all three.
pub(super) fn paper_configs(data: &EnsembleData) -> Option<Vec<(usize, &'static PaperTrial)>> {
    let mut v: Vec<(usize, &'static PaperTrial)> = (0..data.configs())
        .filter_map(|c| paper_trial(data, c).map(|p| (c, p)))
        .collect();
    if v.len() != PAPER.len() {
        return None;
    }
    v.sort_by(|a, b| a.1.t_90.total_cmp(&b.1.t_90));
    Some(v)
}

fn effort_section(s: &mut String, data: &EnsembleData, paired: bool) {
    let n = data.configs();
    let agents = data.plan().agents;
    let _ = writeln!(s, "## Effort\n");
    let _ = writeln!(
        s,
        "Effort is ∫(|u|+|v|+|w|+|r|+|s|) dt of each agent up to the member's stop. Mean over the \
         members [95 % CI]; \"% of peak\" divides each mean by the largest mean of any agent in any \
         configuration{}.\n",
        if (0..n).any(|c| paper_trial(data, c).is_some()) {
            ", as the paper divides by its largest single effort"
        } else {
            ""
        }
    );
    let mut means = vec![vec![None; agents]; n];
    let mut descs = vec![vec![None; agents]; n];
    for (c, row) in descs.iter_mut().enumerate() {
        for (i, d) in row.iter_mut().enumerate() {
            let dd = collected(data, c, &format!("effort_{}", i + 1))
                .cloned()
                .unwrap_or_else(|| {
                    let (v, _) = data.values(c, |r| r.summary.agents.get(i).map(|a| a.effort));
                    describe(&v.iter().map(|p| Some(p.1)).collect::<Vec<_>>(), SEED)
                });
            means[c][i] = dd.mean;
            *d = Some(dd);
        }
    }
    let peak = means
        .iter()
        .flatten()
        .flatten()
        .copied()
        .fold(0.0_f64, f64::max);
    let with_paper = (0..n).any(|c| paper_trial(data, c).is_some());
    if with_paper {
        let _ = writeln!(s, "| configuration | agent | mean [95 % CI] | % of peak | paper, % of peak |\n|---|---:|---:|---:|---:|");
    } else {
        let _ = writeln!(
            s,
            "| configuration | agent | mean [95 % CI] | % of peak |\n|---|---:|---:|---:|"
        );
    }
    for (c, row) in descs.iter().enumerate() {
        let paper = paper_trial(data, c);
        for (i, d) in row.iter().enumerate() {
            let Some(d) = d else { continue };
            let ci = d
                .ci95
                .map_or("—".into(), |[l, h]| format!("[{l:.0}, {h:.0}]"));
            let row = format!(
                "| {} | {} | {} {ci} | {} |",
                super::figures::config_label(data, c),
                i + 1,
                d.mean.map_or("—".into(), |m| format!("{m:.0}")),
                d.mean
                    .filter(|_| peak > 0.0)
                    .map_or("—".into(), |m| format!("{:.0}", 100.0 * m / peak)),
            );
            if with_paper {
                let _ = writeln!(
                    s,
                    "{row} {} |",
                    paper
                        .and_then(|p| p.effort_pct.get(i))
                        .map_or("—".into(), |v| format!("{v:.0}"))
                );
            } else {
                let _ = writeln!(s, "{row}");
            }
        }
    }
    s.push('\n');
    let find =
        |label: &str| (0..n).find(|&c| paper_trial(data, c).is_some_and(|p| p.label == label));
    if let (Some(ctl), Some(t1)) = (find("control"), find("trial 1")) {
        let _ = writeln!(s, "### Agent 1's effort, trial 1 against control\n");
        let _ = writeln!(
            s,
            "Trial 1 weighs agent 1's effort (γ₁ = 10⁻⁴), so agent 1 should spend less. The paper's \
             percentages give 82 / 90 = {:.3}, but its control ran on to full coverage ({} s) while \
             trial 1 stopped at 99.9 %; here every member of every configuration stops at one level \
             (the sweep's `time.stop_error`), so the ratio compares the same span of coverage.\n",
            PAPER[1].effort_pct[0] / PAPER[0].effort_pct[0],
            sec(PAPER[0].t_full),
        );
        let paper_ratio = PAPER[1].effort_pct[0] / PAPER[0].effort_pct[0];
        let _ = writeln!(
            s,
            "| agent 1's effort | members | ratio of means | 95 % CI | paper's {paper_ratio:.3} inside |\n|---|---:|---:|---:|---|"
        );
        for (other, name) in [(Some(t1), "trial 1"), (find("trial 2"), "trial 2")] {
            let Some(other) = other else { continue };
            let cols = columns(data, &[ctl, other], effort1, paired);
            let (a, b) = (&cols[0], &cols[1]);
            let ratio = crate::sweep::stats::mean(b)
                .zip(crate::sweep::stats::mean(a))
                .map(|(y, x)| y / x);
            let int = bootstrap_ratio_ci(a, b, paired, RESAMPLES, 0.95, SEED ^ 7);
            let inside = match (name, int) {
                ("trial 1", Some((l, h))) if (l..=h).contains(&paper_ratio) => "yes",
                ("trial 1", Some(_)) => "no",
                _ => "—",
            };
            let _ = writeln!(
                s,
                "| {name} / control | {} | {} | {} | {inside} |",
                a.len().min(b.len()),
                ratio.map_or("—".into(), |r| format!("{r:.3}")),
                int.map_or("—".into(), |(l, h)| format!("[{l:.3}, {h:.3}]")),
            );
        }
        s.push('\n');
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_and_percentages() {
        assert_eq!(rank_share(&[1.0, 2.0, 3.0, 4.0], 2.5), 0.5);
        assert_eq!(pct(0.9999), "> 99.9 %");
        assert_eq!(pct(1.0), "100.0 %");
        assert_eq!(pct(0.0), "0.0 %");
        assert_eq!(pct(0.0004), "< 0.1 %");
    }
}
