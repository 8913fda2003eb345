//! The library's error type. Every error renders as one line that names the offending key or file
//! and says what to do about it.

use std::path::PathBuf;

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration value (flag, spec key, body parameter) is invalid.
    #[error("{key}: {msg}")]
    Config { key: String, msg: String },
    /// A file could not be read or written.
    #[error("{}: {msg}", path.display())]
    File { path: PathBuf, msg: String },
    /// A line of an input file is malformed.
    #[error("{}:{line}: {msg}", path.display())]
    Line { path: PathBuf, line: usize, msg: String },
    /// A sweep stopped on a signal after sealing its chunks in flight; `resume` continues it.
    #[error("stopped by {}: every finished chunk is kept; continue with `{resume}`", signal_name(*signal))]
    Stopped { signal: i32, resume: String },
    /// A table operation failed.
    #[error("{context}: {source}")]
    Polars {
        context: String,
        #[source]
        source: polars::error::PolarsError,
    },
}

impl Error {
    pub(crate) fn config(key: impl Into<String>, msg: impl Into<String>) -> Self {
        Error::Config { key: cut(key.into(), KEY_CHARS), msg: cut(msg.into(), MSG_CHARS) }
    }

    pub(crate) fn file(path: impl Into<PathBuf>, msg: impl std::fmt::Display) -> Self {
        Error::File { path: path.into(), msg: cut(msg.to_string(), MSG_CHARS) }
    }

    /// The process's exit status for this error: 128 + the signal for [`Error::Stopped`] (130
    /// for SIGINT, 143 for SIGTERM, 129 for SIGHUP, 131 for SIGQUIT), 1 otherwise.
    pub fn exit_status(&self) -> u8 {
        match self {
            Error::Stopped { signal, .. } => 128u8.wrapping_add(*signal as u8),
            _ => 1,
        }
    }

    /// A [`Error::Stopped`] with `resume` as the command that continues it; any other error
    /// unchanged.
    pub(crate) fn with_resume(self, resume: String) -> Self {
        match self {
            Error::Stopped { signal, .. } => Error::Stopped { signal, resume },
            e => e,
        }
    }

    pub(crate) fn polars(context: impl Into<String>, source: polars::error::PolarsError) -> Self {
        Error::Polars { context: context.into(), source }
    }
}

/// The longest key an error quotes, in characters (a longer one is cut, saying so).
const KEY_CHARS: usize = 120;
/// The longest message an error gives, in characters.
const MSG_CHARS: usize = 2000;

/// `s` cut to its first `n` characters, with how long it was, when it is longer.
fn cut(s: String, n: usize) -> String {
    match s.char_indices().nth(n) {
        Some((at, _)) => format!("{}... ({} bytes in all)", &s[..at], s.len()),
        None => s,
    }
}

/// A signal's name, for messages.
pub(crate) fn signal_name(signal: i32) -> &'static str {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGQUIT, SIGTERM};
    match signal {
        SIGINT => "SIGINT",
        SIGTERM => "SIGTERM",
        SIGHUP => "SIGHUP",
        SIGQUIT => "SIGQUIT",
        _ => "a signal",
    }
}
