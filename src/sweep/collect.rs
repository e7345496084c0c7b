//! `covsim collect DIR`: the members' summaries of a sweep directory as
//! `DIR/members.csv` (one row per finished member) and their statistics as
//! `DIR/sweep.json`, also printed as a table.
//!
//! Per configuration: n, mean, standard deviation, median and a seeded
//! bootstrap 95 % interval of the mean of `t_90`, `t_99`, `t_999` and each
//! agent's effort; for every pair of configurations, the difference of the
//! mean `t_90` with its interval. A member that never reached a level has
//! an empty cell and is counted as missing for it, never averaged in.
//! Members not finished (interrupted, failed, not run yet) are listed and
//! left out. The result depends only on the members' summaries: sharded
//! and unsharded sweeps collect to the same `sweep.json`.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::stats::{bootstrap_diff_ci, bootstrap_mean_ci, describe, mean, Description, RESAMPLES};
use super::Plan;
use crate::error::Error;
use crate::output::rows::Num;
use crate::output::summary::Summary;

/// Pairwise `t_90` differences are given up to this many configurations
/// (2,016 pairs); a larger grid leaves them out.
pub const MAX_DIFFERENCES: usize = 64;

/// Seed of every bootstrap interval (combined with the configuration and
/// the quantity), so that a collect always prints the same numbers.
pub const BOOTSTRAP_SEED: u64 = 0x5eed_c0c5;

/// One finished member's row of `members.csv`.
#[derive(Clone, Debug)]
pub struct MemberRow {
    /// Configuration number.
    pub config: usize,
    /// Replicate number.
    pub replicate: usize,
    /// Its summary.
    pub summary: Summary,
}

/// One quantity's statistics in one configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricStats {
    /// `t_90`, `t_99`, `t_999`, `effort_1`, …
    pub metric: String,
    /// The numbers.
    #[serde(flatten)]
    pub stats: Description,
}

/// One configuration's statistics.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ConfigStats {
    /// Its number.
    pub config: usize,
    /// Its name (`names = [...]` in the sweep file).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// `key = value` of every varied key.
    pub values: Vec<String>,
    /// Finished members.
    pub members: usize,
    /// Per quantity.
    pub metrics: Vec<MetricStats>,
}

/// The difference of mean `t_90` between two configurations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Difference {
    /// The first configuration.
    pub a: usize,
    /// The second.
    pub b: usize,
    /// `mean t_90(b) − mean t_90(a)`, s.
    pub mean_b_minus_a: Option<f64>,
    /// Its 95 % bootstrap interval.
    pub ci95: Option<[f64; 2]>,
    /// Whether replicates were paired (common random numbers): then the
    /// difference is the mean of `t_90(b, r) − t_90(a, r)` over the
    /// replicates `r` that reached 90 % in both, and its interval resamples
    /// those replicates.
    #[serde(default)]
    pub paired: bool,
    /// Values behind it: pairs when paired, else the smaller group's size.
    #[serde(default)]
    pub n: usize,
}

/// `sweep.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepReport {
    /// Members the plan has.
    pub planned: usize,
    /// Members with a finished run.
    pub finished: usize,
    /// Names of the members without one.
    pub unfinished: Vec<String>,
    /// Varied keys.
    pub keys: Vec<String>,
    /// Bootstrap resamples per interval.
    pub bootstrap_resamples: usize,
    /// Per configuration.
    pub configs: Vec<ConfigStats>,
    /// Every pair `a < b`.
    pub t_90_differences: Vec<Difference>,
}

/// What a collect found and wrote.
#[derive(Clone, Debug)]
pub struct Collected {
    /// The sweep directory's plan.
    pub plan: Plan,
    /// Finished members, in order.
    pub rows: Vec<MemberRow>,
    /// The statistics.
    pub report: SweepReport,
}

/// Read every member of `dir`'s plan, write `members.csv` and `sweep.json`.
pub fn collect(dir: &Path) -> Result<Collected, Error> {
    let c = gather(dir)?;
    let members = dir.join("members.csv");
    let csv = members_csv(&c.plan, &c.rows).map_err(|e| Error::io(&members, e.into()))?;
    crate::atomic::write_atomic(&members, |w| std::io::Write::write_all(w, &csv))?;
    let json = serde_json::to_string_pretty(&c.report)?;
    crate::atomic::write_atomic(&dir.join("sweep.json"), |w| {
        std::io::Write::write_all(w, json.as_bytes())?;
        std::io::Write::write_all(w, b"\n")
    })?;
    Ok(c)
}

/// [`collect`] without writing: the plan, the finished members' rows and
/// their statistics. A finished member whose outputs do not match the
/// checksums its `summary.json` records is refused (an input error naming
/// the file and how to recover), never counted.
pub fn gather(dir: &Path) -> Result<Collected, Error> {
    let plan = Plan::read(dir)?;
    let mut rows = Vec::new();
    let mut unfinished = Vec::new();
    let r = plan.replicates.max(1);
    for (k, name) in plan.members.iter().enumerate() {
        let p = dir.join("runs").join(name).join("summary.json");
        let s = if p.exists() {
            Some(Summary::read(&p)?)
        } else {
            None
        };
        if let Some(s) = s.as_ref().filter(|s| s.finished()) {
            let mdir = dir.join("runs").join(name);
            crate::output::verify::verify_all(&mdir, s)
                .map_err(|c| crate::output::verify::corrupt_error(&mdir, &c))?;
        }
        match s {
            Some(s) if s.finished() => rows.push(MemberRow {
                config: k / r,
                replicate: k % r,
                summary: s,
            }),
            _ => unfinished.push(name.clone()),
        }
    }
    let report = report(&plan, &rows, unfinished);
    Ok(Collected { plan, rows, report })
}

/// A quantity read from a member's summary (`None`: not reached).
type Quantity = (String, Box<dyn Fn(&Summary) -> Option<f64>>);

/// The quantities summarized per configuration, with their values per row.
fn quantities(agents: usize) -> Vec<Quantity> {
    let mut q: Vec<Quantity> = vec![
        ("t_90".into(), Box::new(|s: &Summary| s.t_90)),
        ("t_99".into(), Box::new(|s: &Summary| s.t_99)),
        ("t_999".into(), Box::new(|s: &Summary| s.t_999)),
    ];
    for i in 0..agents {
        q.push((
            format!("effort_{}", i + 1),
            Box::new(move |s: &Summary| s.agents.get(i).map(|a| a.effort)),
        ));
    }
    q
}

/// The statistics of `rows` under `plan`.
pub fn report(plan: &Plan, rows: &[MemberRow], unfinished: Vec<String>) -> SweepReport {
    let qs = quantities(plan.agents);
    let mut configs = Vec::new();
    for (c, values) in plan.configs.iter().enumerate() {
        let mine: Vec<&MemberRow> = rows.iter().filter(|r| r.config == c).collect();
        let metrics = qs
            .iter()
            .enumerate()
            .map(|(j, (name, get))| {
                let v: Vec<Option<f64>> = mine.iter().map(|r| get(&r.summary)).collect();
                MetricStats {
                    metric: name.clone(),
                    stats: describe(&v, seed(c, j)),
                }
            })
            .collect();
        configs.push(ConfigStats {
            config: c,
            name: plan.names.get(c).cloned(),
            values: plan
                .keys
                .iter()
                .zip(values)
                .map(|(k, v)| format!("{k} = {v}"))
                .collect(),
            members: mine.len(),
            metrics,
        });
    }
    let paired = plan.perturb.common;
    // Each configuration's t_90 by replicate, read once.
    let mut by = vec![vec![None; plan.replicates.max(1)]; plan.configs.len()];
    for r in rows {
        if let Some(slot) = by.get_mut(r.config).and_then(|v| v.get_mut(r.replicate)) {
            *slot = r.summary.t_90;
        }
    }
    let t90 = |c: usize| -> Vec<f64> { by[c].iter().flatten().copied().collect() };
    let mut diffs = Vec::new();
    let pairs = if plan.configs.len() <= MAX_DIFFERENCES {
        plan.configs.len()
    } else {
        0 // too many pairs: left out, and the table says so
    };
    for a in 0..pairs {
        for b in a + 1..pairs {
            let s = seed(a, 1000 + b);
            diffs.push(if paired {
                let d: Vec<f64> = by[a]
                    .iter()
                    .zip(&by[b])
                    .filter_map(|(x, y)| Some((*y)? - (*x)?))
                    .collect();
                Difference {
                    a,
                    b,
                    mean_b_minus_a: mean(&d),
                    ci95: bootstrap_mean_ci(&d, RESAMPLES, 0.95, s).map(|(l, h)| [l, h]),
                    paired,
                    n: d.len(),
                }
            } else {
                let (xa, xb) = (t90(a), t90(b));
                Difference {
                    a,
                    b,
                    mean_b_minus_a: mean(&xb).zip(mean(&xa)).map(|(y, x)| y - x),
                    ci95: bootstrap_diff_ci(&xa, &xb, RESAMPLES, 0.95, s).map(|(l, h)| [l, h]),
                    paired,
                    n: xa.len().min(xb.len()),
                }
            });
        }
    }
    SweepReport {
        planned: plan.members.len(),
        finished: rows.len(),
        unfinished,
        keys: plan.keys.clone(),
        bootstrap_resamples: RESAMPLES,
        configs,
        t_90_differences: diffs,
    }
}

fn seed(config: usize, quantity: usize) -> u64 {
    BOOTSTRAP_SEED ^ ((config as u64) << 32) ^ quantity as u64
}

/// One line of `members.csv`, the cells in order: `config, replicate`, the
/// varied keys' values, `t_90, t_99, t_999, t_full`, `effort_1..N`,
/// `weighted_effort_1..N`, `min_separation_margin, collisions,
/// min_obstacle_clearance, obstacle_collisions, wall_seconds` (see
/// [`MembersLine::header`]). A level not reached (and the clearance of a
/// scene without obstacles) is an empty cell; numbers in their shortest
/// exact form ([`Num`]). Written by the `csv` crate as a flat tuple (a
/// value is quoted when it holds a comma, a quote or a line break).
#[derive(Clone, Debug, PartialEq)]
pub struct MembersLine<'a> {
    /// Configuration number.
    pub config: usize,
    /// Replicate number.
    pub replicate: usize,
    /// The varied keys' values, as the plan spells them.
    pub values: &'a [String],
    /// `t_90, t_99, t_999, t_full`, s.
    pub levels: [Option<Num>; 4],
    /// Each agent's effort.
    pub effort: Vec<Option<Num>>,
    /// Each agent's weighted effort.
    pub weighted_effort: Vec<Option<Num>>,
    /// The run's smallest separation margin, m.
    pub min_separation_margin: Option<Num>,
    /// Collisions between agents.
    pub collisions: u64,
    /// The smallest clearance to the obstacles, m.
    pub min_obstacle_clearance: Option<Num>,
    /// Collisions with the obstacles.
    pub obstacle_collisions: u64,
    /// The member's wall time, s.
    pub wall_seconds: Num,
}

impl MembersLine<'_> {
    /// The header for the varied `keys` and `n` agents.
    pub fn header(keys: &[String], n: usize) -> Vec<String> {
        let mut head: Vec<String> = vec!["config".into(), "replicate".into()];
        head.extend(keys.iter().cloned());
        head.extend(["t_90", "t_99", "t_999", "t_full"].map(String::from));
        head.extend((1..=n).map(|i| format!("effort_{i}")));
        head.extend((1..=n).map(|i| format!("weighted_effort_{i}")));
        head.extend(
            [
                "min_separation_margin",
                "collisions",
                "min_obstacle_clearance",
                "obstacle_collisions",
                "wall_seconds",
            ]
            .map(String::from),
        );
        head
    }

    /// The line of member `r` under `plan` (`n` agents).
    pub fn of<'a>(plan: &'a Plan, r: &MemberRow, n: usize) -> MembersLine<'a> {
        let s = &r.summary;
        let num = |v: Option<f64>| v.map(Num);
        MembersLine {
            config: r.config,
            replicate: r.replicate,
            values: plan.configs.get(r.config).map_or(&[], Vec::as_slice),
            levels: [s.t_90, s.t_99, s.t_999, s.t_full].map(num),
            effort: (0..n)
                .map(|i| num(s.agents.get(i).map(|a| a.effort)))
                .collect(),
            weighted_effort: (0..n)
                .map(|i| num(s.agents.get(i).map(|a| a.weighted_effort)))
                .collect(),
            min_separation_margin: num(s.min_separation_margin),
            collisions: s.collisions,
            min_obstacle_clearance: num(s.min_obstacle_clearance),
            obstacle_collisions: s.obstacle_collisions,
            wall_seconds: Num(s.wall_seconds),
        }
    }
}

impl Serialize for MembersLine<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let cells = 2 + self.values.len() + 4 + 2 * self.effort.len() + 5;
        let mut t = s.serialize_tuple(cells)?;
        t.serialize_element(&self.config)?;
        t.serialize_element(&self.replicate)?;
        for v in self.values {
            t.serialize_element(v)?;
        }
        for x in self
            .levels
            .iter()
            .chain(&self.effort)
            .chain(&self.weighted_effort)
        {
            t.serialize_element(x)?;
        }
        t.serialize_element(&self.min_separation_margin)?;
        t.serialize_element(&self.collisions)?;
        t.serialize_element(&self.min_obstacle_clearance)?;
        t.serialize_element(&self.obstacle_collisions)?;
        t.serialize_element(&self.wall_seconds)?;
        t.end()
    }
}

/// The bytes of `members.csv`: [`MembersLine::header`], then one
/// [`MembersLine`] per finished member.
pub fn members_csv(plan: &Plan, rows: &[MemberRow]) -> csv::Result<Vec<u8>> {
    let mut w = crate::output::rows::writer(Vec::new());
    w.write_record(MembersLine::header(&plan.keys, plan.agents))?;
    for r in rows {
        w.serialize(MembersLine::of(plan, r, plan.agents))?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

fn fmt(v: Option<f64>) -> String {
    match v {
        None => "—".into(),
        Some(x) if x.abs() >= 1e5 || (x != 0.0 && x.abs() < 1e-2) => format!("{x:.3e}"),
        Some(x) => format!("{x:.1}"),
    }
}

/// `sweep.json` as a table for the terminal.
pub fn table(r: &SweepReport) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{} of {} members finished{}",
        r.finished,
        r.planned,
        if r.unfinished.is_empty() {
            String::new()
        } else {
            format!(" (not: {})", abbreviate(&r.unfinished))
        }
    );
    for c in &r.configs {
        let vals = if c.values.is_empty() {
            String::new()
        } else {
            format!(": {}", c.values.join(", "))
        };
        let name = c
            .name
            .as_ref()
            .map_or(String::new(), |n| format!(" \"{n}\""));
        let _ = writeln!(
            o,
            "\nconfiguration {}{name}{vals} ({} members)",
            c.config, c.members
        );
        let _ = writeln!(
            o,
            "  {:<10} {:>4} {:>7} {:>11} {:>10} {:>11}  95% CI of the mean",
            "", "n", "missing", "mean", "sd", "median"
        );
        for m in &c.metrics {
            let s = &m.stats;
            let ci = s.ci95.map_or("—".into(), |[l, h]| {
                format!("[{}, {}]", fmt(Some(l)), fmt(Some(h)))
            });
            let _ = writeln!(
                o,
                "  {:<10} {:>4} {:>7} {:>11} {:>10} {:>11}  {ci}",
                m.metric,
                s.n,
                s.missing,
                fmt(s.mean),
                fmt(s.sd),
                fmt(s.median)
            );
        }
    }
    if r.configs.len() > MAX_DIFFERENCES {
        let _ = writeln!(
            o,
            "\npairwise t_90 differences left out: {} configurations, more than {MAX_DIFFERENCES}",
            r.configs.len()
        );
    }
    if !r.t_90_differences.is_empty() {
        let paired = r.t_90_differences.iter().any(|d| d.paired);
        let _ = writeln!(
            o,
            "\nmean t_90 of b − mean t_90 of a, s (95% bootstrap CI{}):",
            if paired {
                "; paired by replicate, common random numbers"
            } else {
                ""
            }
        );
        for d in &r.t_90_differences {
            let ci = d.ci95.map_or("—".into(), |[l, h]| {
                format!("[{}, {}]", fmt(Some(l)), fmt(Some(h)))
            });
            let _ = writeln!(
                o,
                "  {} − {}: {:>10}  {ci}",
                d.b,
                d.a,
                fmt(d.mean_b_minus_a)
            );
        }
    }
    o
}

/// At most six names; more as the first five and a count.
pub fn abbreviate(names: &[String]) -> String {
    if names.len() <= 6 {
        names.join(", ")
    } else {
        format!("{}, … {} more", names[..5].join(", "), names.len() - 5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn members_lines_quote_only_what_needs_it() {
        let values = vec![
            "[1.0, 2.0]".to_string(),
            "\"midpoint\"".into(),
            "2.5".into(),
        ];
        let line = MembersLine {
            config: 1,
            replicate: 0,
            values: &values,
            levels: [Some(Num(2113.0)), Some(Num(0.1)), None, None],
            effort: vec![Some(Num(1e-7))],
            weighted_effort: vec![None],
            min_separation_margin: Some(Num(-0.5)),
            collisions: 2,
            min_obstacle_clearance: None,
            obstacle_collisions: 0,
            wall_seconds: Num(1.25),
        };
        let mut w = crate::output::rows::writer(Vec::new());
        w.serialize(&line).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(
            text,
            "1,0,\"[1.0, 2.0]\",\"\"\"midpoint\"\"\",2.5,2113,0.1,,,0.0000001,,-0.5,2,,0,1.25\n"
        );
        let keys = vec!["a,b".to_string()];
        assert_eq!(
            MembersLine::header(&keys, 1)[..4],
            ["config", "replicate", "a,b", "t_90"]
        );
    }

    fn plan(configs: usize) -> Plan {
        Plan {
            format: 1,
            base: "s.toml".into(),
            replicates: 2,
            combine: crate::sweep::Combine::Grid,
            perturb: crate::sweep::Perturb {
                position_sigma: 0.0,
                yaw_sigma_deg: 0.0,
                seed: 1,
                common: false,
            },
            keys: vec!["planner.u_max".into()],
            names: vec![],
            configs: (0..configs).map(|c| vec![c.to_string()]).collect(),
            members: (0..2 * configs).map(|k| format!("m{k}")).collect(),
            agents: 1,
            options: None,
            scenes: vec![],
            files: vec![],
            base_scene: String::new(),
            factors: Vec::new(),
        }
    }

    #[test]
    fn pairwise_differences_stop_at_a_large_grid() {
        let r = report(&plan(3), &[], vec![]);
        assert_eq!(r.t_90_differences.len(), 3);
        let r = report(&plan(MAX_DIFFERENCES), &[], vec![]);
        assert_eq!(
            r.t_90_differences.len(),
            MAX_DIFFERENCES * (MAX_DIFFERENCES - 1) / 2
        );
        let r = report(&plan(MAX_DIFFERENCES + 1), &[], vec![]);
        assert!(r.t_90_differences.is_empty());
        assert!(table(&r).contains("pairwise t_90 differences left out: 65 configurations"));
    }

    #[test]
    fn seeds_differ_per_configuration_and_quantity() {
        assert_ne!(seed(0, 1), seed(1, 0));
        assert_ne!(seed(0, 0), seed(0, 1));
        assert_eq!(seed(2, 3), seed(2, 3));
    }
}
