//! The library's error type. Bad input (exit 2) is kept apart from runtime
//! failures (exit 1) so that `main` can map them to exit codes.

use std::path::PathBuf;

/// Every error the library reports.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A scene or input file is invalid: names the file, the key and the problem.
    #[error("{file}: {key}: {msg}")]
    Input {
        /// The offending file.
        file: PathBuf,
        /// The key (dotted path) or `-` when none applies.
        key: String,
        /// What is wrong.
        msg: String,
    },
    /// A command-line argument is invalid.
    #[error("argument {arg}: {msg}")]
    Argument {
        /// The argument.
        arg: String,
        /// What is wrong.
        msg: String,
    },
    /// A run directory is locked by another live process (`output::lock`).
    #[error("{}: locked by {holder}; another run is writing there (wait for it to end, or choose another directory)", dir.display())]
    Locked {
        /// The run directory.
        dir: PathBuf,
        /// Who holds it: pid, host, how long, command line.
        holder: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The path involved.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A GPU could not be found, created or used.
    #[error("gpu: {0}")]
    Gpu(String),
    /// A non-finite number appeared in the simulation.
    #[error("non-finite {quantity}{} at t = {time} s", if *agent == 0 { String::new() } else { format!(" of agent {agent}") })]
    NonFinite {
        /// The quantity (state, command, field, …).
        quantity: String,
        /// 1-based agent number, or 0 for the field.
        agent: usize,
        /// Simulated time, s.
        time: f64,
    },
    /// Anything else.
    #[error("{0}")]
    Other(String),
}

impl Error {
    /// Whether this error is the user's input (exit status 2).
    pub fn is_input(&self) -> bool {
        matches!(
            self,
            Error::Input { .. } | Error::Argument { .. } | Error::Locked { .. }
        )
    }

    /// Shorthand for an [`Error::Input`].
    pub fn input(
        file: impl Into<PathBuf>,
        key: impl Into<String>,
        msg: impl Into<String>,
    ) -> Error {
        Error::Input {
            file: file.into(),
            key: key.into(),
            msg: msg.into(),
        }
    }

    /// Shorthand for an [`Error::Io`].
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Error {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}
