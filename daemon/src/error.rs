//! Why the coordinator stopped with an error: always a fault of the set-up
//! (the model, the strategy, the state directory, the bus, the runtime),
//! never of a robot's input, which is dropped and counted instead.

use std::path::PathBuf;

/// The coordinator's errors.
#[derive(Debug, thiserror::Error)]
pub enum CoordError {
    /// A file or folder of the state directory could not be used.
    #[error("{what} {}", path.display())]
    Io {
        /// What was being done ("reading", "writing", …).
        what: &'static str,
        /// On which path.
        path: PathBuf,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
    /// The state could not be encoded.
    #[error("encoding the state")]
    Encode(#[source] postcard::Error),
    /// A saved state that this build cannot use.
    #[error("{}: {reason}", path.display())]
    BadState {
        /// The snapshot file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The strategy or its model could not be set up.
    #[error(transparent)]
    Strategy(#[from] p2x_core::explore::registry::RegistryError),
    /// The strategy cannot plan for a fleet.
    #[error("strategy {0} has no fleet mode")]
    NoFleetMode(&'static str),
    /// The bus failed.
    #[error(transparent)]
    Bus(#[from] p2x_protocol::bus::BusError),
    /// The bus stopped delivering.
    #[error("the {0} bus closed")]
    BusClosed(&'static str),
    /// The tokio runtime could not start.
    #[error("starting the coordinator's tokio runtime")]
    Runtime(#[source] std::io::Error),
    /// A planning step panicked on its worker.
    #[error("the planning worker failed")]
    Worker(#[from] tokio::task::JoinError),
    /// An agent of a lockstep mission failed.
    #[error(transparent)]
    Agent(#[from] p2x_agent::AgentError),
    /// A lockstep mission was asked for with nothing to run.
    #[error("a lockstep mission needs robots and a positive tick")]
    EmptyLockstep,
}

/// A result of the coordinator.
pub type Result<T, E = CoordError> = std::result::Result<T, E>;

impl CoordError {
    /// The error of `what` on `path`, for `map_err`.
    pub(crate) fn io(what: &'static str, path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.to_path_buf();
        move |source| Self::Io { what, path, source }
    }
    /// A snapshot at `path` this build cannot use, and why.
    pub(crate) fn bad_state(path: &std::path::Path, reason: impl std::fmt::Display) -> Self {
        Self::BadState { path: path.to_path_buf(), reason: reason.to_string() }
    }
}
