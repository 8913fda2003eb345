//! Command output on stdout.

use crate::error::Result;

/// Writes command output to stdout; a closed pipe (`crossanchor run | head`) is not an error.
pub(crate) fn emit(s: &str) -> Result<()> {
    use std::io::Write;
    match std::io::stdout().lock().write_all(s.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.map_err(|e| crate::Error::file("stdout", e)),
    }
}
