//! Reinforcement-learning environments over [`Simulation`]: what turns a
//! simulation into an environment of one agent per UAV, independent of how
//! environments are stepped (one at a time, or many at once) and of the
//! Python wrapping (`covsim.env.CoverageEnv`, `covsim.env.CoverageVecEnv`).
//!
//! - [`Controller`]: who flies and what an action means (validated here,
//!   once, for every environment).
//! - [`EnvConfig`]: the options of an environment (episode length, patch,
//!   neighbours, reward scale and effort weight, start perturbation),
//!   checked into an [`EnvSpec`].
//! - [`layout`]: the observation and global-state layouts with their true
//!   bounds ([`layout::ObsLayout`]); the patch's channels are defined once
//!   there ([`layout::PATCH_CHANNELS`]).
//! - [`spec`]: [`EnvSpec`], the per-simulation work of a step: episode
//!   scenes (the sweeps' perturbation, `sweep::perturb`), actions to
//!   commands, observations and the global state assembled into flat `f32`
//!   buffers, rewards.
//!
//! [`Simulation`]: crate::sim::simulation::Simulation

pub mod layout;
pub mod spec;

pub use layout::{patch_channels, ObsLayout, PATCH_CHANNELS, PATCH_CHANNELS_CLUTTER};
pub use spec::{EnvSpec, Tally};

use crate::error::Error;
use crate::scene::ControllerKind;

/// Who flies the agents, and what an action means.
///
/// A new controller kind is a variant here: its name in [`Controller::ALL`]
/// and [`Controller::name`], and what [`Controller::takes_actions`] and
/// [`Controller::adds_to_automaton`] say of it. The scene's own kinds
/// (`[controller] kind`, docs/model.md §14) are here by their names too:
/// `"paper"` and the baselines fly the episode under that kind whatever
/// the scene file says, and ignore actions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Controller {
    /// The action is the command; the scene's controller still runs (modes,
    /// waypoints, observed) but its commands are replaced.
    None,
    /// The paper's automaton flies; actions are ignored.
    Paper,
    /// The action is added to the scene's controller's command.
    Residual,
    /// A baseline kind flies (`controller.kind` set to it); actions are ignored.
    Baseline(ControllerKind),
}

impl Controller {
    /// Every controller, in the order of [`Controller::names`].
    pub const ALL: [Controller; 7] = [
        Controller::None,
        Controller::Paper,
        Controller::Residual,
        Controller::Baseline(ControllerKind::Lawnmower),
        Controller::Baseline(ControllerKind::Random),
        Controller::Baseline(ControllerKind::GlobalOnly),
        Controller::Baseline(ControllerKind::Lloyd),
    ];

    /// Its name (`controller=` of the environments).
    pub fn name(self) -> &'static str {
        match self {
            Controller::None => "none",
            Controller::Paper => "paper",
            Controller::Residual => "residual",
            Controller::Baseline(k) => k.name(),
        }
    }

    /// Every name, in order.
    pub fn names() -> Vec<&'static str> {
        Controller::ALL.iter().map(|c| c.name()).collect()
    }

    /// The controller called `name`; an [`Error::Argument`] naming
    /// `controller` for any other.
    pub fn parse(name: &str) -> Result<Controller, Error> {
        Controller::ALL
            .into_iter()
            .find(|c| c.name() == name)
            .ok_or_else(|| Error::Argument {
                arg: "controller".into(),
                msg: format!(
                    "unknown controller {name:?}; expected one of {}",
                    Controller::names().join(", ")
                ),
            })
    }

    /// Whether actions change the commands.
    pub fn takes_actions(self) -> bool {
        !matches!(self, Controller::Paper | Controller::Baseline(_))
    }

    /// Whether an action is added to the automaton's command (rather than
    /// replacing it).
    pub fn adds_to_automaton(self) -> bool {
        matches!(self, Controller::Residual)
    }

    /// The scene kind this controller sets (`None`: the scene's own, for
    /// `"none"` and `"residual"`).
    pub fn scene_kind(self) -> Option<ControllerKind> {
        match self {
            Controller::Paper => Some(ControllerKind::Paper),
            Controller::Baseline(k) => Some(k),
            Controller::None | Controller::Residual => None,
        }
    }
}

/// The options of an environment, before they are checked against a scene
/// ([`EnvSpec::new`]).
#[derive(Clone, Debug, PartialEq)]
pub struct EnvConfig {
    /// Who flies.
    pub controller: Controller,
    /// Episode length in seconds (default the scene's `time.t_max`);
    /// `max_steps` wins when both are set.
    pub t_max: Option<f64>,
    /// Episode length in steps.
    pub max_steps: Option<u64>,
    /// Samples per edge of the patch cube (1..=16).
    pub patch: usize,
    /// Neighbour slots (default every other agent).
    pub max_neighbours: Option<usize>,
    /// Weight of an agent's effort over the step in its reward.
    pub effort_weight: f64,
    /// Factor on every step's reward.
    pub reward_scale: f64,
    /// Standard deviation of each start coordinate, m.
    pub position_sigma: f64,
    /// Standard deviation of each start yaw, degrees.
    pub yaw_sigma_deg: f64,
}

impl Default for EnvConfig {
    fn default() -> EnvConfig {
        EnvConfig {
            controller: Controller::None,
            t_max: None,
            max_steps: None,
            patch: 5,
            max_neighbours: None,
            effort_weight: 0.0,
            reward_scale: 1.0,
            position_sigma: 1.0,
            yaw_sigma_deg: 10.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn controllers_parse_by_name_and_refuse_others_naming_the_argument() {
        for c in Controller::ALL {
            assert_eq!(Controller::parse(c.name()).unwrap(), c);
        }
        let e = Controller::parse("pid").unwrap_err().to_string();
        assert!(
            e.contains("controller") && e.contains("\"pid\"") && e.contains("residual"),
            "{e}"
        );
        assert!(!Controller::Paper.takes_actions() && Controller::Residual.adds_to_automaton());
        assert!(Controller::None.takes_actions() && !Controller::None.adds_to_automaton());
        let lloyd = Controller::parse("lloyd").unwrap();
        assert_eq!(lloyd.scene_kind(), Some(ControllerKind::Lloyd));
        assert!(!lloyd.takes_actions() && Controller::Residual.scene_kind().is_none());
    }
}
