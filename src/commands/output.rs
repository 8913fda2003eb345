//! Command output on stdout, and the memory note of the commands' last lines.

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

/// "peak memory X MB, estimated Y MB" (`estimated` in bytes), where this process's peak is
/// known: what a sweep's summary line and a run's last line say of its memory.
pub(crate) fn memory_note(estimated: f64) -> Option<String> {
    let peak = crate::machine::peak_resident()?;
    Some(format!("peak memory {:.0} MB, estimated {:.0} MB", peak as f64 / 1e6, estimated / 1e6))
}
