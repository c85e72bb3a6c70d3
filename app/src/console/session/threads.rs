//! The session's periodic threads: a named thread running a tick at a fixed wall rate under the
//! watchdog (a panic in the tick latches the e-stop instead of going unseen).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use vader_drivers::pace::Pacer;

use super::SessionError;
use crate::console::watchdog::Watchdog;

/// Runs `tick` every `1 / hz` wall seconds until `stop`, under `watchdog`.
pub(super) fn spawn_periodic(
    name: &str,
    stop: Arc<AtomicBool>,
    hz: f64,
    watchdog: Arc<Watchdog>,
    mut tick: impl FnMut() + Send + 'static,
) -> Result<JoinHandle<()>, SessionError> {
    let period = Duration::from_secs_f64(1.0 / hz.max(0.1));
    let thread = name.to_string();
    std::thread::Builder::new()
        .name(name.into())
        .spawn(move || {
            watchdog.guard(&thread, || {
                let mut pacer = Pacer::new(period);
                while !stop.load(Ordering::SeqCst) {
                    tick();
                    pacer.wait();
                }
            })
        })
        .map_err(|source| SessionError::Thread {
            name: name.into(),
            source,
        })
}
