//! Clean stops. The first SIGINT, SIGTERM or SIGHUP asks the command to stop: the commands that
//! run for long (campaigns, the console, teleoperation, the device simulators) poll
//! [`StopRequest::requested`], stop the arms, close their recordings and exit with
//! `128 + signal` and a one-line reason. A second signal ends the process at once with the same
//! status, for a command that does not stop soon enough.
//!
//! Only those commands install the handlers ([`install`]); the quick ones keep the default (the
//! signal ends them at once, which loses nothing: they command no arm and record nothing).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
use signal_hook::flag;

/// The signals that ask for a clean stop.
const STOP_SIGNALS: [i32; 3] = [SIGINT, SIGTERM, SIGHUP];

/// Whether a stop was asked for, and by which signal.
pub struct StopRequest {
    requested: Arc<AtomicBool>,
    signal: Arc<AtomicUsize>,
}

static INSTALLED: OnceLock<Result<StopRequest, (std::io::ErrorKind, String)>> = OnceLock::new();

/// Installs the handlers (once per process; later calls return the same request, or the same
/// error).
pub fn install() -> std::io::Result<&'static StopRequest> {
    INSTALLED
        .get_or_init(|| {
            let requested = Arc::new(AtomicBool::new(false));
            let signal = Arc::new(AtomicUsize::new(0));
            for sig in STOP_SIGNALS {
                // Handlers run in the order they were registered: the shutdown only fires once
                // the flag below was set, by the signal before.
                flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&requested))
                    .and_then(|_| flag::register_usize(sig, Arc::clone(&signal), sig as usize))
                    .and_then(|_| flag::register(sig, Arc::clone(&requested)))
                    .map_err(|e| (e.kind(), format!("cannot handle signal {sig}: {e}")))?;
            }
            Ok(StopRequest { requested, signal })
        })
        .as_ref()
        .map_err(|(kind, message)| std::io::Error::new(*kind, message.clone()))
}

impl StopRequest {
    /// Whether a signal asked for a stop.
    pub fn requested(&self) -> bool {
        self.requested.load(Ordering::SeqCst)
    }

    /// The flag itself, for loops that take an `&AtomicBool` (a campaign's workers).
    pub fn flag(&self) -> &AtomicBool {
        &self.requested
    }

    /// The signal's name, once one came.
    pub fn signal(&self) -> Option<&'static str> {
        match self.signal.load(Ordering::SeqCst) as i32 {
            SIGINT => Some("SIGINT"),
            SIGTERM => Some("SIGTERM"),
            SIGHUP => Some("SIGHUP"),
            _ => None,
        }
    }

    /// The command's exit status once it stopped: success when no signal came, else a line on
    /// `out` naming the signal and `what` was done about it, and `128 + signal`.
    pub fn exit(&self, what: &str, out: &mut dyn std::io::Write) -> std::io::Result<i32> {
        if let Some(signal) = self.signal() {
            writeln!(out, "stopped by {signal}: {what}")?;
        }
        Ok(self.exit_code())
    }

    /// The exit status of a process stopped by the signal (`128 + signal`, as a shell reports
    /// it), or 0 when none came.
    pub fn exit_code(&self) -> i32 {
        match self.signal.load(Ordering::SeqCst) {
            0 => 0,
            sig => 128 + sig as i32,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_signal_asks_and_names_itself() {
        let stop = install().unwrap();
        assert!(!stop.requested());
        assert_eq!((stop.signal(), stop.exit_code()), (None, 0));
        signal_hook::low_level::raise(SIGTERM).unwrap();
        assert!(stop.requested(), "the process lives on, asked to stop");
        assert_eq!((stop.signal(), stop.exit_code()), (Some("SIGTERM"), 143));
        assert!(std::ptr::eq(stop, install().unwrap()), "installed once");
    }
}
