//! Stopping on SIGINT and SIGTERM. The first signal asks a sweep to stop taking chunks: the chunks
//! in flight finish and are sealed (or are dropped, never half-written), and the command exits
//! with 130 (SIGINT) or 143 (SIGTERM) after saying how to resume. A second signal ends the
//! process at once with the same status; a resume recomputes whatever was in flight.

use crate::error::{Error, Result};
use signal_hook::consts::{SIGINT, SIGTERM};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The signal that asked to stop (0: none yet).
#[derive(Debug, Clone)]
pub(crate) struct StopFlag(Arc<AtomicUsize>);

impl StopFlag {
    /// A flag no signal sets (for library callers and tests).
    pub(crate) fn never() -> StopFlag {
        StopFlag(Arc::new(AtomicUsize::new(0)))
    }

    /// A flag that SIGINT and SIGTERM set, and after which a second signal exits at once.
    pub(crate) fn on_signals() -> Result<StopFlag> {
        let flag = StopFlag::never();
        let again = Arc::new(AtomicBool::new(false));
        for sig in [SIGINT, SIGTERM] {
            let err = |e: std::io::Error| Error::file("signal handler", format!("cannot install: {e}"));
            // Registered first, so that it sees `again` as the previous signal left it.
            signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, again.clone()).map_err(err)?;
            signal_hook::flag::register(sig, again.clone()).map_err(err)?;
            signal_hook::flag::register_usize(sig, flag.0.clone(), sig as usize).map_err(err)?;
        }
        Ok(flag)
    }

    /// The signal that asked to stop, if any.
    pub(crate) fn signal(&self) -> Option<i32> {
        match self.0.load(Ordering::Relaxed) {
            0 => None,
            s => Some(s as i32),
        }
    }
}
