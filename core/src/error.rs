//! The errors of screwsplit-core: each says what is wrong and what to do about it.

use std::path::PathBuf;

/// Result with the core [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in the core. Messages are one line, name the problem and,
/// where there is one, the fix.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed at the OS level.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not a mesh we can read.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong with it, and what to do.
        reason: String,
    },
    /// The mesh is not a closed, oriented 2-manifold solid, so it cannot be cut.
    #[error("the mesh cannot be cut: {0}")]
    BadMesh(String),
    /// The section does not give a usable cut.
    #[error("{0}")]
    Section(String),
    /// A Boolean operation failed.
    #[error("Boolean {op} failed: {reason}")]
    Boolean {
        /// Which operation.
        op: &'static str,
        /// What the engine said.
        reason: String,
    },
    /// A project file or command is invalid.
    #[error("project: {0}")]
    Project(String),
    /// The operation was cancelled by the user.
    #[error("cancelled")]
    Cancelled,
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
    /// A format error on `path`.
    pub fn format(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            reason: reason.into(),
        }
    }
}
