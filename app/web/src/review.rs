//! Review in the browser: the recorded frames' pixels come from the serving `vader`. The panels
//! ask for what they show ([`FrameSource`]); the asks are sent a few at a time
//! ([`MAX_IN_FLIGHT`]) and the pixels, when they come, are decoded into the frames and kept in
//! a [`FrameStore`], the desktop's own.

use std::sync::Arc;

use vader_core::harvest::View;
use vader_ui::playback::frames::{self, FrameSource, FrameStore};
use vader_ui::remote::{FramePixels, MAX_FRAMES_ASKED, WantedFrame, WireError, put_pixels};

/// Frames asked for and not come yet, at most: a fast scrub asks for the frames where it
/// stops, not for every one it passes (asked again while shown, they are sent for later).
pub const MAX_IN_FLIGHT: usize = 8;

/// The recorded frames' pixels in the browser.
#[derive(Default)]
pub struct RemoteFrames {
    store: FrameStore,
    wanted: Vec<WantedFrame>,
}

impl FrameSource for RemoteFrames {
    fn get(&mut self, view: &Arc<View>, depth: bool) -> Option<Arc<View>> {
        let key = frames::key(view);
        if let Some(kept) = self.store.get(&key)
            && (!depth || !kept.frame.depth.is_empty())
        {
            return Some(kept);
        }
        if self.store.pending() >= MAX_IN_FLIGHT {
            return None;
        }
        if self.store.ask(key.clone(), view.clone()) {
            self.wanted.push(WantedFrame {
                camera: key.0,
                stamp: key.1,
                depth,
            });
        }
        None
    }
}

impl RemoteFrames {
    /// The asks to send now, as few messages as the protocol allows.
    pub fn take_wanted(&mut self) -> Vec<Vec<WantedFrame>> {
        let wanted = std::mem::take(&mut self.wanted);
        wanted
            .chunks(MAX_FRAMES_ASKED)
            .map(<[WantedFrame]>::to_vec)
            .collect()
    }

    /// Frames asked for and not come yet.
    pub fn in_flight(&self) -> usize {
        self.store.pending()
    }

    /// Takes a frame's pixels from the server. Pixels that do not decode, or the file did not
    /// have, show the frame black (as on the desktop), and a bad one says why; pixels nobody
    /// asked for are dropped.
    pub fn arrived(&mut self, pixels: &FramePixels) -> Result<(), WireError> {
        let key = (pixels.camera.clone(), pixels.stamp);
        let Some(bare) = self.store.take_pending(&key) else {
            return Ok(());
        };
        if pixels.colour.is_empty() {
            self.store.insert(key, Arc::new(frames::black(&bare)));
            return Ok(());
        }
        let mut view = (*bare).clone();
        match put_pixels(&mut view, &pixels.colour, &pixels.depth) {
            Ok(()) => {
                self.store.insert(key, Arc::new(view));
                Ok(())
            }
            Err(why) => {
                self.store.insert(key, Arc::new(frames::black(&bare)));
                Err(why)
            }
        }
    }
}
