//! The ordering section of `covsim report --sweep`: the bootstrap
//! confidence that the configurations' mean times fall in the paper's order
//! (for a sweep of the paper's trials) and the most likely order, with every
//! pairwise difference of the means; paired by replicate when the sweep used
//! common random numbers.

use std::fmt::Write as _;

use super::columns::{columns, paper_configs, pct, sec, t90, t999, Get, SEED};
use super::EnsembleData;
use crate::sweep::collect::MAX_DIFFERENCES;
use crate::sweep::stats::{bootstrap_means, order_confidence, RESAMPLES};

/// Every ordering of `items` (up to 5 of them), in lexicographic order.
fn permutations(items: &[usize]) -> Vec<Vec<usize>> {
    if items.len() <= 1 {
        return vec![items.to_vec()];
    }
    let mut out = Vec::new();
    for (i, &x) in items.iter().enumerate() {
        let mut rest = items.to_vec();
        rest.remove(i);
        for mut p in permutations(&rest) {
            p.insert(0, x);
            out.push(p);
        }
    }
    out
}

/// Orderings are enumerated up to this many configurations (5! = 120).
const MAX_ORDERED: usize = 5;

pub(super) fn ordering_section(s: &mut String, data: &EnsembleData, paired: bool) {
    let n = data.configs();
    if n < 2 {
        return;
    }
    let trials = paper_configs(data);
    let label = |c: usize| super::figures::config_label(data, c);
    let order_text = |o: &[usize]| o.iter().map(|&c| label(c)).collect::<Vec<_>>().join(" < ");
    // The paper's order of the trials, or the configurations in file order.
    let order: Vec<usize> = match &trials {
        Some(t) => t.iter().map(|t| t.0).collect(),
        None => (0..n).collect(),
    };
    if let Some(trials) = &trials {
        let _ = writeln!(s, "## Does the paper's ordering hold?\n");
        let _ = writeln!(
            s,
            "The paper's single runs give t_90 {} ({}) and t_999 in the same order ({}). The confidence \
             below is the share of bootstrap resamples in which the members' means fall in that order; \
             \"replicates\" counts the paired replicates whose own times fall in it.\n",
            order_text(&order),
            trials
                .iter()
                .map(|t| sec(Some(t.1.t_90)))
                .collect::<Vec<_>>()
                .join(" < "),
            trials
                .iter()
                .map(|t| sec(Some(t.1.t_999)))
                .collect::<Vec<_>>()
                .join(" < ")
        );
        let _ = writeln!(
            s,
            "| level | means (s) | confidence in the paper's order | replicates in the paper's order | most likely order | its confidence |"
        );
        let _ = writeln!(s, "|---|---|---:|---:|---|---:|");
    } else {
        let _ = writeln!(s, "## Ordering of the configurations\n");
        let _ = writeln!(
            s,
            "The most likely order of the members' mean times, and the share of bootstrap resamples in \
             which the means fall in it.\n"
        );
        let _ = writeln!(
            s,
            "| level | means (s) | most likely order | its confidence |"
        );
        let _ = writeln!(s, "|---|---|---|---:|");
    }
    let mut verdicts = Vec::new();
    for (k, (level, get)) in [("t_90", t90 as Get), ("t_999", t999 as Get)]
        .into_iter()
        .enumerate()
    {
        let cols = columns(data, &order, get, paired);
        let refs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
        let seed = SEED ^ (100 + k as u64);
        let conf = order_confidence(&refs, paired, RESAMPLES, seed);
        let reps = if paired && !cols[0].is_empty() {
            let m = cols[0].len();
            let hold = (0..m)
                .filter(|&r| cols.windows(2).all(|w| w[0][r] < w[1][r]))
                .count();
            format!("{hold} of {m}")
        } else {
            "—".into()
        };
        // The most likely ordering of the means.
        let mut best: Option<(Vec<usize>, f64)> = None;
        if order.len() <= MAX_ORDERED {
            let idx: Vec<usize> = (0..order.len()).collect();
            for p in permutations(&idx) {
                let g: Vec<&[f64]> = p.iter().map(|&i| refs[i]).collect();
                if let Some(c) = order_confidence(&g, paired, RESAMPLES, seed) {
                    if best.as_ref().is_none_or(|b| c > b.1) {
                        best = Some((p.iter().map(|&i| order[i]).collect(), c));
                    }
                }
            }
        }
        let means: Vec<String> = cols
            .iter()
            .map(|c| sec(crate::sweep::stats::mean(c)))
            .collect();
        let best_text = best.as_ref().map_or("—".into(), |b| order_text(&b.0));
        let best_conf = best.as_ref().map_or("—".into(), |b| pct(b.1));
        if trials.is_some() {
            let _ = writeln!(
                s,
                "| {level} | {} | {} | {reps} | {best_text} | {best_conf} |",
                means.join(" / "),
                conf.map_or("—".into(), pct),
            );
        } else {
            let _ = writeln!(
                s,
                "| {level} | {} | {best_text} | {best_conf} |",
                means.join(" / ")
            );
        }
        verdicts.push((level, conf, best_text, best_conf));
    }
    s.push('\n');
    if order.len() > MAX_DIFFERENCES {
        let _ = writeln!(
            s,
            "Pairwise differences left out: {} configurations, more than {MAX_DIFFERENCES}.\n",
            order.len()
        );
        return;
    }
    let _ = writeln!(
        s,
        "Pairwise, mean of b − mean of a{}:\n",
        if paired { " (paired by replicate)" } else { "" }
    );
    let _ = writeln!(
        s,
        "| level | a | b | mean b − a (s) | 95 % CI | b slower in |\n|---|---|---|---:|---:|---:|"
    );
    for (k, (level, get)) in [("t_90", t90 as Get), ("t_999", t999 as Get)]
        .into_iter()
        .enumerate()
    {
        for i in 0..order.len() {
            for j in i + 1..order.len() {
                let (a, b) = (order[i], order[j]);
                let cols = columns(data, &[a, b], get, paired);
                let seed = SEED ^ (200 + 1000 * k as u64 + 31 * i as u64 + j as u64);
                let means = bootstrap_means(&[&cols[0], &cols[1]], paired, RESAMPLES, seed);
                let diffs: Option<Vec<f64>> =
                    means.map(|m| m.iter().map(|x| x[1] - x[0]).collect());
                let d = crate::sweep::stats::mean(&cols[1])
                    .zip(crate::sweep::stats::mean(&cols[0]))
                    .map(|(y, x)| y - x);
                let (int, slower) = match diffs {
                    Some(mut v) => {
                        v.sort_by(f64::total_cmp);
                        let q = |p| crate::sweep::stats::quantile_sorted(&v, p).unwrap_or(f64::NAN);
                        let share = v.iter().filter(|x| **x > 0.0).count() as f64 / v.len() as f64;
                        (
                            format!("[{:+.0}, {:+.0}]", q(0.025), q(0.975)),
                            format!("{} of resamples", pct(share)),
                        )
                    }
                    None => ("—".into(), "—".into()),
                };
                let _ = writeln!(
                    s,
                    "| {level} | {} | {} | {} | {int} | {slower} |",
                    label(a),
                    label(b),
                    d.map_or("—".into(), |x| format!("{x:+.0}"))
                );
            }
        }
    }
    s.push('\n');
    if trials.is_none() {
        return;
    }
    for (level, conf, best_text, best_conf) in verdicts {
        let Some(c) = conf else { continue };
        let holds = if c >= 0.95 {
            "holds, with at least 95 % confidence"
        } else if c >= 0.5 {
            "is the more likely, but below 95 % confidence"
        } else if c >= 0.05 {
            "is not supported: less likely than not"
        } else {
            "is rejected: it holds in under 5 % of resamples"
        };
        let _ = writeln!(
            s,
            "- **{level}**: the paper's order {holds} ({}). The most likely order of the means is {best_text} ({best_conf}).",
            pct(c),
        );
    }
    s.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutations_are_all_orderings() {
        let p = permutations(&[0, 1, 2]);
        assert_eq!(p.len(), 6);
        assert_eq!(p[0], vec![0, 1, 2]);
        assert_eq!(p[5], vec![2, 1, 0]);
        assert_eq!(permutations(&[4]), vec![vec![4]]);
    }
}
