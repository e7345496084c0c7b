//! The rows of `metrics.csv` kept in memory as columns, for callers that
//! step a `Simulation` themselves (the Python package) and want the same
//! record without files.

use crate::sim::state::SimState;

/// `metrics.csv` as columns: one entry per recorded instant, and per agent
/// a row-major `(rows, agents)` table.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MetricsColumns {
    /// Agents per row.
    pub agents: usize,
    /// `t`, s.
    pub t: Vec<f64>,
    /// `E/E0`.
    pub error_norm: Vec<f64>,
    /// `min d_ij − r_i − r_j` at that instant (∞ with one agent, where the
    /// CSV has an empty cell).
    pub min_separation_margin: Vec<f64>,
    /// `mode_i` as [`crate::model::automaton::Mode::index`] (0 local,
    /// 1 global, 2 scan, 3 hold), `(rows, agents)`.
    pub mode: Vec<u8>,
    /// `effort_i`, `(rows, agents)`.
    pub effort: Vec<f64>,
}

impl MetricsColumns {
    /// Empty columns for `agents` agents.
    pub fn new(agents: usize) -> MetricsColumns {
        MetricsColumns {
            agents,
            ..MetricsColumns::default()
        }
    }

    /// Rows recorded.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether no row was recorded.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Append the row of `metrics.csv` for state `st` (at a decision) with
    /// the separation margin `margin` of that decision.
    pub fn record(&mut self, st: &SimState, margin: f64) {
        debug_assert_eq!(st.agents.len(), self.agents);
        self.t.push(st.t);
        self.error_norm.push(st.error_norm());
        self.min_separation_margin.push(margin);
        for a in &st.agents {
            self.mode.push(a.mode.index() as u8);
            self.effort.push(a.effort);
        }
    }
}
