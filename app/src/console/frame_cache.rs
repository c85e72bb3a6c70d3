//! Review's frames, decoded off the window's thread: the panels ask for the pixels of the
//! frames they show, a decoder thread reads them from the file (newest request first), and the
//! last [`CAPACITY`] stay decoded, so seeking never waits on image decoding and playing ahead
//! finds its frames ready.

use std::collections::{HashMap, HashSet, VecDeque};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use vader_core::harvest::View;
use vader_core::record::messages::nanoseconds;

use vader_ui::model::ConsoleModel;

use super::review::Frames;
use vader_ui::flow::Update;

/// Frames kept decoded.
pub const CAPACITY: usize = 48;
/// Requests beyond this many waiting are dropped, oldest first (a fast scrub).
const BACKLOG: usize = 8;

/// A frame's name: its camera and stamp, ns.
type Key = (String, u64);

fn key(view: &View) -> Key {
    (view.camera.clone(), nanoseconds(view.frame.stamp))
}

#[derive(Default)]
struct Decoded {
    views: HashMap<Key, Arc<View>>,
    order: VecDeque<Key>,
    pending: HashSet<Key>,
}

impl Decoded {
    fn insert(&mut self, key: Key, view: Arc<View>) {
        self.pending.remove(&key);
        if self.views.insert(key.clone(), view).is_none() {
            self.order.push_back(key);
        }
        while self.order.len() > CAPACITY {
            if let Some(old) = self.order.pop_front() {
                self.views.remove(&old);
            }
        }
    }
}

/// The decoded frames and the decoder thread.
pub struct FrameCache {
    decoded: Arc<Mutex<Decoded>>,
    requests: Sender<(Key, Arc<View>)>,
}

impl FrameCache {
    /// A cache reading `frames`, with its decoder thread.
    pub fn new(frames: Arc<Frames>) -> FrameCache {
        let decoded = Arc::new(Mutex::new(Decoded::default()));
        let (requests, queue) = channel();
        let shared = decoded.clone();
        std::thread::Builder::new()
            .name("review frames".into())
            .spawn(move || decode_all(&frames, &queue, &shared))
            .expect("a thread for review's frames");
        FrameCache { decoded, requests }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Decoded> {
        self.decoded.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// `view` with its pixels if they are decoded; else asks for them and gives `None`.
    fn get(&self, view: &Arc<View>) -> Option<Arc<View>> {
        let key = key(view);
        let mut decoded = self.lock();
        if let Some(done) = decoded.views.get(&key) {
            return Some(done.clone());
        }
        if decoded.pending.insert(key.clone()) {
            let _ = self.requests.send((key, view.clone()));
        }
        None
    }

    /// Asks for `view`'s pixels ahead of showing it.
    pub fn prefetch(&self, view: &Arc<View>) {
        if needs_pixels(view) {
            self.get(view);
        }
    }

    /// Puts decoded pixels into the frames `model` shows (the feeds and the latest look);
    /// `true` while some are still being decoded.
    pub fn fill(&self, model: &mut ConsoleModel) -> bool {
        let mut waiting = false;
        for feed in model.feeds.iter_mut().flatten() {
            if needs_pixels(&feed.view) {
                match self.get(&feed.view) {
                    Some(view) => feed.view = view,
                    None => waiting = true,
                }
            }
        }
        let mut changed = false;
        if let Some(look) = &mut model.look {
            for view in &mut look.views {
                if needs_pixels(view) {
                    match self.get(view) {
                        Some(done) => {
                            *view = done;
                            changed = true;
                        }
                        None => waiting = true,
                    }
                }
            }
        }
        if changed {
            model.revision += 1;
        }
        waiting
    }

    /// Asks for the frames of the next few `updates` (playing ahead).
    pub fn prefetch_ahead(&self, updates: &[(f64, Update)]) {
        for view in updates.iter().flat_map(|(_, u)| u.view_arcs()).take(4) {
            self.prefetch(view);
        }
    }

    /// Waits until nothing is being decoded, at most `timeout`; `true` when nothing is.
    pub fn settle(&self, timeout: Duration) -> bool {
        let until = Instant::now() + timeout;
        while !self.lock().pending.is_empty() {
            if Instant::now() > until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        true
    }
}

/// Whether `view` came from the file without its pixels.
fn needs_pixels(view: &View) -> bool {
    view.frame.colour.is_empty()
}

/// The decoder thread: the newest requests first, the oldest dropped beyond [`BACKLOG`].
fn decode_all(frames: &Frames, queue: &Receiver<(Key, Arc<View>)>, decoded: &Mutex<Decoded>) {
    let lock = || decoded.lock().unwrap_or_else(PoisonError::into_inner);
    while let Ok(first) = queue.recv() {
        let mut batch: Vec<_> = std::iter::once(first).chain(queue.try_iter()).collect();
        if batch.len() > BACKLOG {
            let stale: Vec<_> = batch.drain(..batch.len() - BACKLOG).collect();
            let mut d = lock();
            for (key, _) in stale {
                d.pending.remove(&key);
            }
        }
        for (key, view) in batch.into_iter().rev() {
            let done = Arc::new(frames.restore_or_black(&view));
            lock().insert(key, done);
        }
    }
}
