//! Command output on stdout.

use crate::error::Result;
use std::io::Write;

/// Writes command output to stdout; a closed pipe (`crossanchor run | head`) is not an error.
pub(crate) fn emit(s: &str) -> Result<()> {
    emit_with(|w| w.write_all(s.as_bytes()))
}

/// Lets `write` write command output to stdout (buffered); a closed pipe (`crossanchor learn
/// ... | head -1`) ends the output quietly, not as an error.
pub(crate) fn emit_with(write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let stdout = std::io::stdout();
    let mut w = std::io::BufWriter::new(stdout.lock());
    match write(&mut w).and_then(|()| w.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => r.map_err(|e| crate::Error::file("stdout", e)),
    }
}
