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
    /// A call into the GPU API (wgpu) failed: what was asked, and wgpu's error.
    #[error("gpu: {what}: {source}")]
    GpuApi {
        /// What covsim asked of the GPU.
        what: String,
        /// wgpu's error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A thread (a sweep's, a bench's, the checkpoint writer's) could not be
    /// started or its pool built.
    #[error("{what}: {source}")]
    Thread {
        /// Which thread.
        what: String,
        /// The operating system's (or rayon's) error.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A thread pool (rayon's) could not be built.
    #[error("{0}")]
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
    /// Writing JSON failed (`summary.json`, `plan.json`, `sweep.json`, reports).
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    /// Writing TOML failed (sweep files a fit writes, study scenes).
    #[error("{0}")]
    TomlWrite(#[from] toml::ser::Error),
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

    /// Shorthand for an [`Error::Thread`].
    pub fn thread(what: &str, e: impl std::error::Error + Send + Sync + 'static) -> Error {
        Error::Thread {
            what: what.into(),
            source: Box::new(e),
        }
    }

    /// The text of a GPU error without its `gpu: ` prefix (for handing one
    /// error to every member of a batch as [`Error::Gpu`]); any other error's
    /// whole text.
    pub fn gpu_message(&self) -> String {
        match self {
            Error::Gpu(m) => m.clone(),
            Error::GpuApi { what, source } => format!("{what}: {source}"),
            other => other.to_string(),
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

/// A key path with agents counted from 1, as in override keys and
/// `summary.json`'s `effort_1`: `agents[0].range` → `agents.1.range`
/// (serde and array paths count from 0; messages never do).
pub fn agents_from_one(key: &str) -> String {
    let mut out = String::with_capacity(key.len());
    let mut rest = key;
    while let Some(i) = rest.find("agents[") {
        // Only the `agents` key itself, not `x_agents[`.
        let whole = i == 0 || !rest[..i].ends_with(|c: char| c.is_alphanumeric() || c == '_');
        let tail = &rest[i + 7..];
        match tail.find(']').map(|j| (j, tail[..j].parse::<usize>())) {
            Some((j, Ok(n))) if whole => {
                out.push_str(&rest[..i]);
                out.push_str(&format!("agents.{}", n + 1));
                rest = &tail[j + 1..];
            }
            _ => {
                out.push_str(&rest[..i + 7]);
                rest = tail;
            }
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn agents_count_from_one_in_keys() {
        use super::agents_from_one as f;
        assert_eq!(f("agents[0].range"), "agents.1.range");
        assert_eq!(f("agents[11].position[2]"), "agents.12.position[2]");
        assert_eq!(f("agents_params[0].range"), "agents_params[0].range");
        assert_eq!(f("vary[0].values[1]"), "vary[0].values[1]");
        assert_eq!(f("agents"), "agents");
    }
}
