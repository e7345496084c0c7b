//! `metrics.csv`: the normalized error, the separation margin and each
//! agent's mode and cumulative effort, one row per record.

use super::csv::{for_each_row, open_csv};
use super::required_file;
use crate::error::Error;
use crate::model::automaton::Mode;
use crate::output::rows::MetricsRow;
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
    let mut select = Vec::new();
    for name in MetricsRow::FIXED {
        select.push(Some(csv.col(name)?));
    }
    let c_t = select[0].unwrap_or(0);
    let mut i = 1;
    loop {
        let [mode, effort] = MetricsRow::agent_columns(i);
        if !csv.columns.contains_key(&mode) {
            break;
        }
        select.extend([Some(csv.col(&mode)?), Some(csv.col(&effort)?)]);
        i += 1;
    }
    if i == 1 {
        return Err(Error::input(
            path,
            "mode_1",
            "column missing (expected mode_i, effort_i for each agent i from 1)",
        ));
    }
    let [mode, effort] = MetricsRow::agent_columns(i);
    if csv.columns.contains_key(&effort) {
        return Err(Error::input(path, mode, "column missing"));
    }
    let mut m = Metrics {
        modes: vec![Vec::new(); i - 1],
        effort: vec![Vec::new(); i - 1],
        ..Default::default()
    };
    for_each_row(reader, &select, |csv, line, row: MetricsRow| {
        let t = row.t.0;
        if let Some(&last) = m.t.last() {
            if t < last {
                return Err(csv.err(line, c_t, format!("time goes backwards ({t} < {last})")));
            }
        }
        m.t.push(t);
        m.error_norm.push(row.error_norm.0);
        m.min_separation_margin.push(row.min_separation_margin.0);
        for (a, (mode, effort)) in row.agents.into_iter().enumerate() {
            m.modes[a].push(mode.0);
            m.effort[a].push(effort.0);
        }
        Ok(())
    })?;
    Ok(m)
}
