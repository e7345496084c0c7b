//! The paper's numbers (Bentz & Panagou, ICUAS 2017, Sec. VI): its three
//! trials and what it reports of each, which the reproduction report
//! (`viz::report`) and the ensemble report (`viz::ensemble::report`) set
//! beside ours.

/// One of the paper's trials (Sec. VI) with its reported numbers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PaperTrial {
    /// Run directory name and scene stem, e.g. `paper-control`.
    pub key: &'static str,
    /// Short name, e.g. `control`.
    pub label: &'static str,
    /// What differs from the control trial.
    pub weights: &'static str,
    /// 90 % error reduction, s.
    pub t_90: f64,
    /// 99.9 % error reduction, s.
    pub t_999: f64,
    /// Full coverage (`E/E0 ≤ 1e-10`), s, where reported.
    pub t_full: Option<f64>,
    /// Effort of agents 1/2/3 as % of the peak.
    pub effort_pct: [f64; 3],
}

/// The paper's table (docs/model.md, "Defaults").
pub const PAPER: [PaperTrial; 3] = [
    PaperTrial {
        key: "paper-control",
        label: "control",
        weights: "γ = 0, Λ0 = 0.5 for all",
        t_90: 1402.0,
        t_999: 19292.0,
        t_full: Some(27398.0),
        effort_pct: [90.0, 93.0, 90.0],
    },
    PaperTrial {
        key: "paper-trial1",
        label: "trial 1",
        weights: "γ1 = 1e-4 (agent 1 only)",
        t_90: 1846.0,
        t_999: 21308.0,
        t_full: None,
        effort_pct: [82.0, 100.0, 97.0],
    },
    PaperTrial {
        key: "paper-trial2",
        label: "trial 2",
        weights: "Λ0 = 1 for agent 1",
        t_90: 1722.0,
        t_999: 19594.0,
        t_full: None,
        effort_pct: [87.0, 92.0, 92.0],
    },
];
