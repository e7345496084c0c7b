//! What the ensemble report's sections share: the members' values as
//! columns, the paper's trials among the configurations, the bootstrap's
//! seed and the number formats.

use super::EnsembleData;
use crate::sweep::collect::MemberRow;
use crate::viz::compare::fmt_opt_seconds;
use crate::viz::paper::{PaperTrial, PAPER};

/// Seed of the report's bootstrap draws.
pub(super) const SEED: u64 = 0xe75e_3b1e;

pub(super) type Get = fn(&MemberRow) -> Option<f64>;

pub(super) fn t90(r: &MemberRow) -> Option<f64> {
    r.summary.t_90
}
pub(super) fn t999(r: &MemberRow) -> Option<f64> {
    r.summary.t_999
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
