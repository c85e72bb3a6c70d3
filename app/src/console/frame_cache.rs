//! Review's frames on the desktop, decoded off the window's thread: the panels ask for the
//! pixels of the frames they show, a decoder thread reads them from the file (newest request
//! first) into a shared [`FrameStore`], so seeking never waits on image decoding and playing
//! ahead finds its frames ready.

use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use vader_core::harvest::View;
use vader_ui::playback::frames::{self, FrameKey, FrameSource, FrameStore};

use super::review::Frames;

/// Requests beyond this many waiting are dropped, oldest first (a fast scrub).
const BACKLOG: usize = 8;

/// The decoded frames and the decoder thread.
pub struct FrameCache {
    store: Arc<Mutex<FrameStore>>,
    requests: Sender<(FrameKey, Arc<View>)>,
}

impl FrameCache {
    /// A cache reading `frames`, with its decoder thread.
    pub fn new(frames: Arc<Frames>) -> FrameCache {
        let store = Arc::new(Mutex::new(FrameStore::default()));
        let (requests, queue) = channel();
        let shared = store.clone();
        std::thread::Builder::new()
            .name("review frames".into())
            .spawn(move || decode_all(&frames, &queue, &shared))
            .expect("a thread for review's frames");
        FrameCache { store, requests }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, FrameStore> {
        self.store.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Waits until nothing is being decoded, at most `timeout` (tests, benchmarks); `true`
    /// when nothing is.
    pub fn settle(&self, timeout: Duration) -> bool {
        let until = Instant::now() + timeout;
        while self.lock().pending() > 0 {
            if Instant::now() > until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        true
    }
}

impl FrameSource for FrameCache {
    /// The file holds colour and depth together: both are decoded, whatever the panel needs.
    fn get(&mut self, view: &Arc<View>, _depth: bool) -> Option<Arc<View>> {
        let key = frames::key(view);
        let mut store = self.lock();
        if let Some(done) = store.get(&key) {
            return Some(done);
        }
        if store.ask(key.clone(), view.clone()) {
            let _ = self.requests.send((key, view.clone()));
        }
        None
    }
}

/// The decoder thread: the newest requests first, the oldest dropped beyond [`BACKLOG`].
fn decode_all(frames: &Frames, queue: &Receiver<(FrameKey, Arc<View>)>, store: &Mutex<FrameStore>) {
    let lock = || store.lock().unwrap_or_else(PoisonError::into_inner);
    while let Ok(first) = queue.recv() {
        let mut batch: Vec<_> = std::iter::once(first).chain(queue.try_iter()).collect();
        if batch.len() > BACKLOG {
            let stale: Vec<_> = batch.drain(..batch.len() - BACKLOG).collect();
            let mut s = lock();
            for (key, _) in stale {
                s.take_pending(&key);
            }
        }
        for (key, view) in batch.into_iter().rev() {
            let done = Arc::new(frames.restore_or_black(&view));
            lock().insert(key, done);
        }
    }
}
