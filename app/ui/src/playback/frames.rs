//! Review's frames: a recorded update comes without its pixels, which stay where the recording
//! is (the file on the desktop, the serving `vader` for the web console). The panels show the
//! frames of the feeds and the latest look; [`fill`] puts the pixels into those from a
//! [`FrameSource`], which asks for the ones it does not have and gives them once they came. The
//! last [`CAPACITY`] frames stay in a [`FrameStore`], so scrubbing back and forth and playing
//! ahead find theirs ready.

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;

use vader_core::harvest::View;
use vader_core::record::messages::nanoseconds;

use crate::flow::Update;
use crate::model::ConsoleModel;

/// Frames kept with their pixels.
pub const CAPACITY: usize = 48;

/// Views asked for ahead of the cursor while playing.
const AHEAD: usize = 4;

/// A frame's name: its camera and stamp, ns (as the recording files its images).
pub type FrameKey = (String, u64);

/// The name of `view`'s frame.
pub fn key(view: &View) -> FrameKey {
    (view.camera.clone(), nanoseconds(view.frame.stamp))
}

/// Where a recorded frame's pixels come from.
pub trait FrameSource {
    /// `view` with its pixels if they are at hand; else asks for them and gives `None` (asked
    /// again, it does not ask twice). `depth`: whether the panel needs its depth too (a look's
    /// point cloud does; a feed does not).
    fn get(&mut self, view: &Arc<View>, depth: bool) -> Option<Arc<View>>;
}

/// Whether `view` came from the recording without its pixels.
pub fn needs_pixels(view: &View) -> bool {
    view.frame.colour.is_empty()
}

/// Puts the pixels of the frames `model` shows (the feeds and the latest look) in from
/// `source`; `true` while some are still on their way.
pub fn fill(source: &mut impl FrameSource, model: &mut ConsoleModel) -> bool {
    let mut waiting = false;
    for feed in model.feeds.iter_mut().flatten() {
        if needs_pixels(&feed.view) {
            match source.get(&feed.view, false) {
                Some(view) => feed.view = view,
                None => waiting = true,
            }
        }
    }
    let mut changed = false;
    if let Some(look) = &mut model.look {
        for view in &mut look.views {
            if needs_pixels(view) {
                match source.get(view, true) {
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
        // The 3D view rebuilds the look's point cloud.
        model.revision += 1;
    }
    waiting
}

/// Asks for the frames of the next few `updates` (playing ahead).
pub fn prefetch_ahead(source: &mut impl FrameSource, updates: &[(f64, Update)]) {
    let ahead = updates
        .iter()
        .flat_map(|(_, update)| {
            let depth = !matches!(update, Update::Feed(_));
            update
                .view_arcs()
                .into_iter()
                .map(move |view| (view, depth))
        })
        .take(AHEAD);
    for (view, depth) in ahead {
        if needs_pixels(view) {
            source.get(view, depth);
        }
    }
}

/// The last [`CAPACITY`] frames given their pixels, by name, and the ones asked for.
#[derive(Default)]
pub struct FrameStore {
    views: HashMap<FrameKey, Arc<View>>,
    order: VecDeque<FrameKey>,
    /// Asked for and not come yet, with the view to put the pixels into.
    pending: HashMap<FrameKey, Arc<View>>,
}

impl FrameStore {
    /// The frame `key` with its pixels, if it is kept.
    pub fn get(&self, key: &FrameKey) -> Option<Arc<View>> {
        self.views.get(key).cloned()
    }

    /// Notes `view` as asked for; `false` if it was already.
    pub fn ask(&mut self, key: FrameKey, view: Arc<View>) -> bool {
        if self.pending.contains_key(&key) {
            return false;
        }
        self.pending.insert(key, view);
        true
    }

    /// The view without pixels asked for as `key`, and no longer pending.
    pub fn take_pending(&mut self, key: &FrameKey) -> Option<Arc<View>> {
        self.pending.remove(key)
    }

    /// Frames asked for and not come yet.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Keeps `view`, with its pixels, as `key` (the oldest kept goes beyond [`CAPACITY`]).
    pub fn insert(&mut self, key: FrameKey, view: Arc<View>) {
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

/// `view` with black pixels of its size: what a frame whose pixels are missing shows.
pub fn black(view: &View) -> View {
    let mut black = view.clone();
    let k = view.frame.intrinsics;
    let pixels = (k.width * k.height) as usize;
    black.frame.colour = vec![0; pixels * 3];
    black.frame.depth = vec![0; pixels];
    black
}
