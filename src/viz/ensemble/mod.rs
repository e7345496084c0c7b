//! Ensembles seen whole: the figures of a sweep directory (`covsim plot
//! DIR`, [`figures`]) and the paper's trials answered with statistics
//! (`covsim report --sweep DIR`, [`report`]); the controller study of a
//! sweep over `controller.kind` (`covsim report --baselines DIR`,
//! [`baselines`]).
//!
//! [`EnsembleData::load`] reads what both need: the sweep's plan, its
//! finished members' summaries and statistics ([`crate::sweep::collect::gather`],
//! nothing written) and each member's `E/E0` record from `metrics.csv`.
//! [`quantile_band`] turns those records into per-configuration quantiles
//! over time; it is a pure function, tested on hand-made series.

mod baseline_pictures;
pub mod baselines;
mod columns;
pub mod figures;
mod ordering;
pub mod report;

use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::output::reader::read_metrics;
use crate::sweep::collect::{gather, Collected, MemberRow};
use crate::sweep::stats::quantile_sorted;
use crate::sweep::Plan;

pub use figures::{plot_sweep, SWEEP_FIGURES};

/// One member's `E/E0` record: times (s, increasing) and values.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ErrorRecord {
    /// Times, s.
    pub t: Vec<f64>,
    /// `E/E0` at those times.
    pub error_norm: Vec<f64>,
}

/// A sweep directory's finished members with their records.
#[derive(Clone, Debug)]
pub struct EnsembleData {
    /// The sweep directory.
    pub dir: PathBuf,
    /// Plan, rows and statistics.
    pub collected: Collected,
    /// `errors[k]`: the record of `collected.rows[k]`.
    pub errors: Vec<ErrorRecord>,
}

impl EnsembleData {
    /// Read `dir` (a sweep directory with at least one finished member).
    pub fn load(dir: &Path) -> Result<EnsembleData, Error> {
        let collected = gather(dir)?;
        if collected.rows.is_empty() {
            return Err(Error::input(
                dir.join(Plan::FILE_NAME),
                "members",
                format!(
                    "none of its {} members has finished; run the sweep first",
                    collected.plan.members.len()
                ),
            ));
        }
        let mut errors = Vec::with_capacity(collected.rows.len());
        for r in &collected.rows {
            let name = &collected.plan.members[r.config * collected.plan.replicates + r.replicate];
            let m = read_metrics(&dir.join("runs").join(name))?;
            errors.push(ErrorRecord {
                t: m.t,
                error_norm: m.error_norm,
            });
        }
        Ok(EnsembleData {
            dir: dir.to_path_buf(),
            collected,
            errors,
        })
    }

    /// The plan.
    pub fn plan(&self) -> &Plan {
        &self.collected.plan
    }

    /// Number of configurations.
    pub fn configs(&self) -> usize {
        self.collected.plan.configs.len()
    }

    /// The finished members of configuration `c`, with their records.
    pub fn members_of(&self, c: usize) -> impl Iterator<Item = (&MemberRow, &ErrorRecord)> {
        self.collected
            .rows
            .iter()
            .zip(&self.errors)
            .filter(move |(r, _)| r.config == c)
    }

    /// `get` of every finished member of configuration `c` that has a
    /// value, with its replicate number; and how many have none.
    pub fn values(
        &self,
        c: usize,
        get: impl Fn(&MemberRow) -> Option<f64>,
    ) -> (Vec<(usize, f64)>, usize) {
        let mut out = Vec::new();
        let mut missing = 0;
        for (r, _) in self.members_of(c) {
            match get(r) {
                Some(v) => out.push((r.replicate, v)),
                None => missing += 1,
            }
        }
        (out, missing)
    }

    /// The latest time any member recorded, s (at least 1).
    pub fn t_end(&self) -> f64 {
        self.errors
            .iter()
            .filter_map(|e| e.t.last())
            .fold(1.0_f64, |a, &b| a.max(b))
    }
}

/// The `qs`-quantiles across `records` at each time of `grid` (increasing):
/// `out[k][j]` is quantile `qs[j]` at `grid[k]`. A record's value at `t`
/// is that of its last row at or before `t` (its first row before it
/// starts); after its last row it keeps its final value, an upper bound,
/// since `E` never grows (`Q` only accumulates) and a member stops once it
/// reached its stop level. Quantiles are type 7 ([`quantile_sorted`]).
pub fn quantile_band(records: &[&ErrorRecord], grid: &[f64], qs: &[f64]) -> Vec<Vec<f64>> {
    let mut cursor = vec![0usize; records.len()];
    let mut vals = Vec::with_capacity(records.len());
    let mut out = Vec::with_capacity(grid.len());
    for &t in grid {
        vals.clear();
        for (rec, k) in records.iter().zip(cursor.iter_mut()) {
            if rec.t.is_empty() {
                continue;
            }
            while *k + 1 < rec.t.len() && rec.t[*k + 1] <= t {
                *k += 1;
            }
            vals.push(rec.error_norm[*k]);
        }
        vals.sort_by(f64::total_cmp);
        out.push(
            qs.iter()
                .map(|&q| quantile_sorted(&vals, q).unwrap_or(f64::NAN))
                .collect(),
        );
    }
    out
}

/// `n + 1` times from 0 to `t_end`, evenly spaced.
pub fn time_grid(t_end: f64, n: usize) -> Vec<f64> {
    let n = n.max(1);
    (0..=n).map(|k| t_end * k as f64 / n as f64).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(t: &[f64], e: &[f64]) -> ErrorRecord {
        ErrorRecord {
            t: t.to_vec(),
            error_norm: e.to_vec(),
        }
    }

    #[test]
    fn the_band_holds_steps_and_final_values() {
        // Three members: one stops early at 0.1, one runs on, one is flat.
        let a = rec(&[0.0, 1.0, 2.0], &[1.0, 0.5, 0.1]);
        let b = rec(&[0.0, 1.0, 2.0, 3.0, 4.0], &[1.0, 0.8, 0.6, 0.4, 0.2]);
        let c = rec(&[0.0, 2.0], &[0.9, 0.9]);
        let band = quantile_band(
            &[&a, &b, &c],
            &[0.0, 0.5, 1.0, 2.5, 4.0, 9.0],
            &[0.0, 0.5, 1.0],
        );
        assert_eq!(band[0], vec![0.9, 1.0, 1.0]);
        // 0.5 s: the rows of t = 0 still hold.
        assert_eq!(band[1], vec![0.9, 1.0, 1.0]);
        assert_eq!(band[2], vec![0.5, 0.8, 0.9]);
        // 2.5 s: a holds its final 0.1, b is at 0.6.
        assert_eq!(band[3], vec![0.1, 0.6, 0.9]);
        assert_eq!(band[4], vec![0.1, 0.2, 0.9]);
        // Past every record: final values.
        assert_eq!(band[5], vec![0.1, 0.2, 0.9]);
        // Type-7 interpolation between members: 10 % of (0.1, 0.2, 0.9).
        let q = quantile_band(&[&a, &b, &c], &[9.0], &[0.1, 0.9]);
        assert!(
            (q[0][0] - 0.12).abs() < 1e-12 && (q[0][1] - 0.76).abs() < 1e-12,
            "{q:?}"
        );
    }

    #[test]
    fn the_grid_spans_the_runs() {
        assert_eq!(time_grid(10.0, 4), vec![0.0, 2.5, 5.0, 7.5, 10.0]);
        assert_eq!(time_grid(3.0, 0), vec![0.0, 3.0]);
    }
}
