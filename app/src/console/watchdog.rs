//! A session thread that dies stops the robot. Every thread of a live session that commands
//! devices or records (the harvester, the sampler, the camera preview, the jog worker, and the
//! follower and the recorder through their status) runs under [`Watchdog::guard`]. A panic is
//! caught once the thread has unwound, so the locks it held are free again (poisoned, which the
//! others' recovery then reads as the state it left), and the watchdog *latches*:
//! 1. every arm and the platform are stopped on the devices themselves;
//! 2. the harvester is sent the e-stop (a dead harvester's arms are already stopped by 1.);
//! 3. the console is told which thread died and why ([`RunStatus::Died`]), which shows the
//!    e-stop phase with the message;
//! 4. from then on the session refuses every command but the e-stop: a reset would resume a
//!    robot one of whose workers is gone. A new row starts a fresh session.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex, PoisonError};

use vader_core::harvest::Command;

use vader_ui::flow::{RunStatus, Sink, Update};

/// `sink` with an eye on the workers that report their own death: a follower status or a
/// recording report that says its thread died latches `watchdog`.
pub fn watching(sink: Sink, watchdog: Arc<Watchdog>) -> Sink {
    Arc::new(move |update: Update| {
        let died = match &update {
            Update::Teleop(status) => status.died.clone(),
            Update::Recording(_, stats) if stats.writer_died => Some(format!(
                "the recorder's {}",
                stats.error.as_deref().unwrap_or("writer thread died")
            )),
            _ => None,
        };
        sink(update);
        if let Some(why) = died {
            watchdog.latch(why);
        }
    })
}

/// Stops every arm and the platform, on the devices.
pub type StopDevices = Arc<dyn Fn() + Send + Sync>;

/// What the watchdog acts on, given once the session has built it.
#[derive(Clone)]
struct Hands {
    stop_devices: StopDevices,
    harvester: Sender<Command>,
    sink: Sink,
}

/// Latches the session in e-stop when one of its threads dies. Made before the session's parts
/// (they report to it) and armed once they exist ([`Watchdog::arm`]); a death before that is
/// acted on when it is armed. The session disarms it when it ends ([`Watchdog::disarm`]): its
/// hold on the harvester's commands would keep the harvester from seeing them close.
#[derive(Default)]
pub struct Watchdog {
    died: Mutex<Option<String>>,
    hands: Mutex<Option<Hands>>,
}

impl Watchdog {
    /// From now on a death stops the devices with `stop_devices`, e-stops the harvester on
    /// `harvester` and tells the console through `sink`.
    pub fn arm(&self, stop_devices: StopDevices, harvester: Sender<Command>, sink: Sink) {
        *self.hands.lock().unwrap_or_else(PoisonError::into_inner) = Some(Hands {
            stop_devices,
            harvester,
            sink,
        });
        if let Some(why) = self.died() {
            self.act(why, true);
        }
    }

    /// Lets go of the devices and the harvester (the session is ending).
    pub fn disarm(&self) {
        self.hands
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
    }

    /// Runs `body` as thread `thread`'s work; a panic latches the e-stop (see the module) and
    /// ends the thread's work quietly.
    pub fn guard(&self, thread: &str, body: impl FnOnce()) {
        if let Err(payload) = catch_unwind(AssertUnwindSafe(body)) {
            self.latch(format!(
                "the {thread} thread panicked: {}",
                vader_core::panic::message(payload.as_ref())
            ));
        }
    }

    /// Latches the e-stop for `why` (also for a worker found dead by its status rather than by
    /// a caught panic: the follower, the recorder's writer). Only the first reason is kept and
    /// told; every call stops the devices again.
    pub fn latch(&self, why: String) {
        let first = {
            let mut died = self.died.lock().unwrap_or_else(PoisonError::into_inner);
            let first = died.is_none();
            died.get_or_insert(why.clone());
            first
        };
        self.act(why, first);
    }

    fn act(&self, why: String, first: bool) {
        // Out of the lock: telling the console may bring news that latches again.
        let hands = self
            .hands
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone();
        let Some(hands) = hands else {
            return;
        };
        (hands.stop_devices)();
        if first {
            // A dead harvester has dropped its end: its arms are stopped above.
            let _ = hands.harvester.send(Command::EStop);
            (hands.sink)(Update::Run(RunStatus::Died(why)));
        }
    }

    /// Why the session is latched, once a thread died.
    pub fn died(&self) -> Option<String> {
        self.died
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};
    use std::sync::mpsc::channel;

    use super::*;

    #[test]
    fn a_worker_that_panics_stops_the_devices_and_latches_the_e_stop() {
        let stops = Arc::new(AtomicUsize::new(0));
        let counted = stops.clone();
        let (commands, harvester) = channel();
        let told = Arc::new(Mutex::new(Vec::new()));
        let sink_told = told.clone();
        let sink: Sink = Arc::new(move |u| sink_told.lock().unwrap().push(u));
        let dog = Arc::new(Watchdog::default());
        dog.arm(
            Arc::new(move || {
                counted.fetch_add(1, Ordering::SeqCst);
            }),
            commands,
            sink,
        );
        // A worker that holds a lock when it dies: the lock is free again afterwards.
        let shared = Arc::new(Mutex::new(0));
        let (d, s) = (dog.clone(), shared.clone());
        std::thread::spawn(move || {
            d.guard("jog", || {
                let _held = s.lock().unwrap();
                panic!("on purpose");
            })
        })
        .join()
        .expect("the thread itself ends normally");
        assert!(
            shared
                .try_lock()
                .is_err_and(|e| matches!(e, std::sync::TryLockError::Poisoned(_)))
        );
        assert_eq!(stops.load(Ordering::SeqCst), 1);
        assert_eq!(harvester.try_recv(), Ok(Command::EStop));
        let why = "the jog thread panicked: on purpose";
        assert_eq!(dog.died().as_deref(), Some(why));
        assert!(matches!(
            told.lock().unwrap().as_slice(),
            [Update::Run(RunStatus::Died(w))] if w == why
        ));
        // A second death stops the devices again but keeps the first reason.
        dog.guard("sampler", || panic!("{}", String::from("later")));
        assert_eq!(stops.load(Ordering::SeqCst), 2);
        assert_eq!(dog.died().as_deref(), Some(why));
        assert!(harvester.try_recv().is_err());
        assert_eq!(told.lock().unwrap().len(), 1);
        // A body that returns is left alone.
        dog.guard("preview", || {});
        assert_eq!(stops.load(Ordering::SeqCst), 2);
    }

    #[test]
    fn a_disarmed_watchdog_lets_the_harvester_channel_close() {
        let dog = Watchdog::default();
        let (commands, harvester) = channel::<Command>();
        dog.arm(Arc::new(|| {}), commands, Arc::new(|_| {}));
        dog.disarm();
        assert!(harvester.recv().is_err(), "no sender is left");
    }

    #[test]
    fn a_death_before_the_session_is_built_is_acted_on_when_it_is() {
        let dog = Watchdog::default();
        dog.latch("the recorder's writer thread panicked: disk".into());
        let stopped = Arc::new(AtomicUsize::new(0));
        let counted = stopped.clone();
        let (commands, harvester) = channel();
        dog.arm(
            Arc::new(move || {
                counted.fetch_add(1, Ordering::SeqCst);
            }),
            commands,
            Arc::new(|_| {}),
        );
        assert_eq!(stopped.load(Ordering::SeqCst), 1);
        assert_eq!(harvester.try_recv(), Ok(Command::EStop));
    }
}
