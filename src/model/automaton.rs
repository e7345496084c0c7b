//! The hybrid automaton of Fig. 2 (docs/model.md §7): modes and guards as pure functions.

use super::control::attitude_error;

/// The four modes: local coverage ζ0, global coverage ζ1, scan ζ2, hold ζ3;
/// spelled `local|global|scan|hold` in the output files.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Mode {
    /// ζ0: gradient coverage with the local law.
    Local,
    /// ζ1: navigating to a waypoint.
    Global,
    /// ζ2: turning on the spot to a fresh orientation.
    Scan,
    /// ζ3: waiting with zero commands.
    Hold,
}

impl Mode {
    /// All modes in index order.
    pub const ALL: [Mode; 4] = [Mode::Local, Mode::Global, Mode::Scan, Mode::Hold];

    /// Index 0..4 (for per-mode tables).
    pub fn index(self) -> usize {
        self as usize
    }

    /// The name used in the output files.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Local => "local",
            Mode::Global => "global",
            Mode::Scan => "scan",
            Mode::Hold => "hold",
        }
    }

    /// The CSV spelling ([`Mode::name`]).
    pub fn as_str(self) -> &'static str {
        self.name()
    }

    /// Parse the CSV spelling (case-insensitive, surrounding blanks ignored).
    pub fn parse(s: &str) -> Option<Mode> {
        let s = s.trim();
        Mode::ALL
            .into_iter()
            .find(|m| m.name().eq_ignore_ascii_case(s))
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `small`: `|ê_i| < ε1` (eq. 28).
pub fn small(e_hat: f64, eps1: f64) -> bool {
    e_hat.abs() < eps1
}

/// `at(Ω⋆)`: `‖p − p*‖ < ε2 ∧ ‖Ω − Ω⋆‖ < ε3`, angle differences wrapped.
pub fn at_target(
    p: [f64; 3],
    att: [f64; 3],
    p_star: [f64; 3],
    att_star: [f64; 3],
    eps2: f64,
    eps3: f64,
) -> bool {
    let dp = ((p[0] - p_star[0]).powi(2) + (p[1] - p_star[1]).powi(2) + (p[2] - p_star[2]).powi(2))
        .sqrt();
    let e = attitude_error(att_star, att);
    let da = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    dp < eps2 && da < eps3
}

/// What the guards of the current mode say.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Transition {
    /// No guard holds.
    Stay,
    /// Go to the mode (with its entry action).
    To(Mode),
}

/// The guards of Fig. 2. `target_full` (is `Ĉ_j̃ = ∞`?) is asked only where
/// the scan guards need it; `hold_done` is `clock ≥ hold_time`.
pub fn guard(
    mode: Mode,
    small: bool,
    at: bool,
    hold_done: bool,
    target_full: impl FnOnce() -> bool,
) -> Transition {
    use Mode::*;
    match mode {
        Local if small => Transition::To(Global),
        Global if at && !small => Transition::To(Local),
        Global if at && small => Transition::To(Scan),
        Scan if at && !small => Transition::To(Local),
        Scan if at && small => {
            if target_full() {
                Transition::To(Global)
            } else {
                Transition::To(Hold)
            }
        }
        Hold if hold_done => Transition::To(Scan),
        _ => Transition::Stay,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Mode::*;

    #[test]
    fn every_guard_of_fig_2() {
        let never = || panic!("Ĉ_j̃ asked where no guard needs it");
        // local
        assert_eq!(
            guard(Local, true, false, false, never),
            Transition::To(Global)
        );
        assert_eq!(guard(Local, false, true, true, never), Transition::Stay);
        // global
        assert_eq!(
            guard(Global, false, true, false, never),
            Transition::To(Local)
        );
        assert_eq!(
            guard(Global, true, true, false, never),
            Transition::To(Scan)
        );
        assert_eq!(guard(Global, true, false, true, never), Transition::Stay);
        assert_eq!(guard(Global, false, false, true, never), Transition::Stay);
        // scan
        assert_eq!(
            guard(Scan, false, true, false, never),
            Transition::To(Local)
        );
        assert_eq!(
            guard(Scan, true, true, false, || true),
            Transition::To(Global)
        );
        assert_eq!(
            guard(Scan, true, true, false, || false),
            Transition::To(Hold)
        );
        assert_eq!(guard(Scan, true, false, true, never), Transition::Stay);
        // hold
        assert_eq!(guard(Hold, true, true, false, never), Transition::Stay);
        assert_eq!(guard(Hold, false, false, true, never), Transition::To(Scan));
    }

    #[test]
    fn at_wraps_yaw() {
        let p = [1.0, 2.0, 3.0];
        let a = [0.0, 0.0, std::f64::consts::PI - 0.001];
        let t = [0.0, 0.0, -std::f64::consts::PI + 0.002];
        assert!(at_target(p, a, [1.0, 2.05, 3.0], t, 0.1, 0.01));
        assert!(!at_target(p, a, [1.0, 2.2, 3.0], t, 0.1, 0.01));
        assert!(!at_target(p, a, p, [0.0, 0.02, a[2]], 0.1, 0.01));
        assert!(small(-0.04, 0.05) && !small(-0.06, 0.05));
    }
}
