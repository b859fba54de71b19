//! The errors of screwsplit-core: each says what is wrong and what to do about it.

use std::path::PathBuf;

/// Result with the core [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in the core. Messages are one line, name the problem and,
/// where there is one, the fix.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed at the OS level. (The OS error is part of the
    /// message, not a `source()`, so a printed error chain says it once.)
    #[error("{}: {err}", short_path(path))]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        err: std::io::Error,
    },
    /// The file is not a mesh we can read.
    #[error("{}: {reason}", short_path(path))]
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
    /// A parameter is out of its range (`crate::limits`): the message names it, the value
    /// and the range.
    #[error("{0}")]
    Invalid(String),
    /// The operation was cancelled by the user.
    #[error("cancelled")]
    Cancelled,
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, err: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            err,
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

/// Input quoted in a message is cut to this many characters.
pub const MAX_QUOTED_CHARS: usize = 60;

/// `text` as a message quotes it: in double quotes, control characters escaped, at most
/// [`MAX_QUOTED_CHARS`] characters (then `…`), so a message stays one short line whatever
/// the input.
pub fn quote(text: &str) -> String {
    let mut out = String::from("\"");
    for (i, c) in text.chars().enumerate() {
        if i == MAX_QUOTED_CHARS {
            out.push('…');
            break;
        }
        match c {
            '"' => out.push_str("\\\""),
            c if c.is_control() => out.extend(c.escape_default()),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// A path as a message shows it: whole when short, else `…` and its last
/// [`MAX_QUOTED_CHARS`] characters (the file name is the telling part); control
/// characters escaped.
pub fn short_path(path: &std::path::Path) -> String {
    let s = path.display().to_string();
    let n = s.chars().count();
    let tail: String = if n > MAX_QUOTED_CHARS {
        std::iter::once('…')
            .chain(s.chars().skip(n - MAX_QUOTED_CHARS))
            .collect()
    } else {
        s
    };
    tail.chars()
        .flat_map(|c| {
            if c.is_control() {
                c.escape_default().collect::<Vec<_>>()
            } else {
                vec![c]
            }
        })
        .collect()
}
