//! Stopping on SIGINT, SIGTERM, SIGHUP and SIGQUIT: one handler for every command, on a thread of
//! its own. Where work checks the flag often (a sweep's chunks, a merge's), the first signal asks
//! it to stop: the chunks in flight are sealed and the command ends with `128 + n` after saying
//! how to continue. Anywhere else (a table build, a report, a benchmark), and on a second signal,
//! the process ends at once with the same status and message, its temporaries removed.

use crate::error::{Error, Result, signal_name};
use signal_hook::consts::{SIGHUP, SIGINT, SIGQUIT, SIGTERM};
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// The signal that asked to stop (0: none yet).
#[derive(Debug, Clone)]
pub(crate) struct StopFlag(Arc<AtomicUsize>);

/// The flag the handler sets, once installed.
static HANDLED: OnceLock<StopFlag> = OnceLock::new();
/// How many places are checking [`HANDLED`] now (see [`StopFlag::checking`]).
static CHECKING: AtomicUsize = AtomicUsize::new(0);
/// The command that continues what a stop interrupts, for the message.
static CONTINUE: Mutex<Option<String>> = Mutex::new(None);

/// Set once a signal ends the process ([`end_now`]), before its temporaries are removed.
static ENDING: AtomicBool = AtomicBool::new(false);

/// The signals the handler takes.
const SIGNALS: [i32; 4] = [SIGINT, SIGTERM, SIGHUP, SIGQUIT];

impl StopFlag {
    /// A flag no signal sets (for library callers and tests).
    pub(crate) fn never() -> StopFlag {
        StopFlag(Arc::new(AtomicUsize::new(0)))
    }

    /// The flag the signals set: installs the one handler on first use.
    pub(crate) fn on_signals() -> Result<StopFlag> {
        if let Some(f) = HANDLED.get() {
            return Ok(f.clone());
        }
        let flag = StopFlag::never();
        let mut signals = signal_hook::iterator::Signals::new(SIGNALS)
            .map_err(|e| Error::file("signal handler", format!("cannot install: {e}")))?;
        let set = flag.clone();
        std::thread::Builder::new()
            .name("signals".into())
            .spawn(move || {
                for sig in signals.forever() {
                    let first = set.0.compare_exchange(0, sig as usize, Ordering::SeqCst, Ordering::SeqCst).is_ok();
                    if !(first && CHECKING.load(Ordering::SeqCst) > 0) {
                        end_now(sig);
                    }
                }
            })
            .map_err(|e| Error::file("signal handler", format!("cannot start its thread: {e}")))?;
        Ok(HANDLED.get_or_init(|| flag).clone())
    }

    /// The flag the signals set if the handler is installed (by the command line), else one no
    /// signal sets.
    pub(crate) fn handled() -> StopFlag {
        HANDLED.get().cloned().unwrap_or_else(StopFlag::never)
    }

    /// The signal that asked to stop, if any.
    pub(crate) fn signal(&self) -> Option<i32> {
        match self.0.load(Ordering::Relaxed) {
            0 => None,
            s => Some(s as i32),
        }
    }

    /// While the guard lives, the caller checks this flag often: a first signal only sets it.
    /// (A flag no signal sets changes nothing: a signal then ends the process at once.)
    pub(crate) fn checking(&self) -> Checking {
        let handled = HANDLED.get().is_some_and(|h| Arc::ptr_eq(&h.0, &self.0));
        if handled {
            CHECKING.fetch_add(1, Ordering::SeqCst);
        }
        Checking(handled)
    }

    /// [`Error::Stopped`] if a signal asked to stop, with `resume` as the way to continue.
    pub(crate) fn check(&self, resume: impl FnOnce() -> String) -> Result<()> {
        match self.signal() {
            Some(signal) => Err(Error::Stopped { signal, resume: resume() }),
            None => Ok(()),
        }
    }
}

/// See [`StopFlag::checking`].
pub(crate) struct Checking(bool);

impl Drop for Checking {
    fn drop(&mut self) {
        if self.0 {
            CHECKING.fetch_sub(1, Ordering::SeqCst);
        }
    }
}

/// Names the command that continues the work a signal would stop (the command line itself by
/// default).
pub(crate) fn continue_with(command: String) {
    *CONTINUE.lock().unwrap_or_else(|e| e.into_inner()) = Some(command);
}

/// Where a command ends in an error: if a signal is ending the process, waits for the handler to exit with
/// the signal's status. (A worker that found its temporaries removed returns an error, which
/// would otherwise end the process first with status 1 and the wrong message.)
pub(crate) fn settle() {
    while ENDING.load(Ordering::SeqCst) {
        std::thread::park();
    }
}

/// Ends the process on signal `sig`: removes the temporaries in flight, says so on one line, and
/// exits with `128 + sig`.
fn end_now(sig: i32) -> ! {
    ENDING.store(true, Ordering::SeqCst);
    let _held = crate::fsutil::remove_temporaries();
    let again = CONTINUE.lock().ok().and_then(|c| c.clone()).unwrap_or_else(|| {
        let args: Vec<String> = std::env::args().skip(1).collect();
        format!("crossanchor {}", args.join(" "))
    });
    // (Not `eprintln!`, which panics on a closed stderr: the exit must come, or `settle` waits.)
    let _ = writeln!(
        std::io::stderr(),
        "error: stopped by {}: temporaries removed, every finished file kept; continue with `{again}`",
        signal_name(sig)
    );
    std::process::exit(128 + sig)
}
