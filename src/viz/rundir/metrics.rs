//! `metrics.csv`: the normalized error, the separation margin and each
//! agent's mode and cumulative effort, one row per record.

use super::csv::{for_each_row, open_csv};
use super::required_file;
use crate::error::Error;
use crate::model::automaton::Mode;
use std::path::Path;

/// `metrics.csv`: one row per record.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Metrics {
    /// Times, s.
    pub t: Vec<f64>,
    /// `E/E0`.
    pub error_norm: Vec<f64>,
    /// `min_ij d_ij − r_i − r_j` (NaN where not written, e.g. one agent).
    pub min_separation_margin: Vec<f64>,
    /// `modes[i][k]`: agent `i + 1`'s mode at row `k`.
    pub modes: Vec<Vec<Mode>>,
    /// `effort[i][k]`: agent `i + 1`'s cumulative effort at row `k`.
    pub effort: Vec<Vec<f64>>,
}

impl Metrics {
    /// Number of agents (the `mode_i`/`effort_i` column pairs).
    pub fn n_agents(&self) -> usize {
        self.modes.len()
    }
}

/// Read `DIR/metrics.csv`.
pub fn read_metrics(dir: &Path) -> Result<Metrics, Error> {
    crate::output::verify::check_read(dir, "metrics.csv")?;
    let path = required_file(dir, "metrics.csv")?;
    read_metrics_file(&path)
}

/// Read a `metrics.csv` file.
pub fn read_metrics_file(path: &Path) -> Result<Metrics, Error> {
    let reader = open_csv(path)?;
    let csv = &reader.csv;
    let (c_t, c_e, c_s) = (
        csv.col("t")?,
        csv.col("error_norm")?,
        csv.col("min_separation_margin")?,
    );
    let mut agent_cols = Vec::new();
    let mut i = 1;
    while csv.columns.contains_key(&format!("mode_{i}")) {
        agent_cols.push((
            csv.col(&format!("mode_{i}"))?,
            csv.col(&format!("effort_{i}"))?,
        ));
        i += 1;
    }
    if agent_cols.is_empty() {
        return Err(Error::input(
            path,
            "mode_1",
            "column missing (expected mode_i, effort_i for each agent i from 1)",
        ));
    }
    if csv.columns.contains_key(&format!("effort_{i}")) {
        return Err(Error::input(path, format!("mode_{i}"), "column missing"));
    }
    let mut m = Metrics {
        modes: vec![Vec::new(); agent_cols.len()],
        effort: vec![Vec::new(); agent_cols.len()],
        ..Default::default()
    };
    for_each_row(reader, |csv, line, f| {
        let t = csv.num(f, line, c_t)?;
        if let Some(&last) = m.t.last() {
            if t < last {
                return Err(csv.err(line, c_t, format!("time goes backwards ({t} < {last})")));
            }
        }
        m.t.push(t);
        m.error_norm.push(csv.num(f, line, c_e)?);
        m.min_separation_margin.push(csv.lenient(f, c_s));
        for (a, &(cm, ce)) in agent_cols.iter().enumerate() {
            m.modes[a].push(csv.mode(f, line, cm)?);
            m.effort[a].push(csv.num(f, line, ce)?);
        }
        Ok(())
    })?;
    Ok(m)
}
