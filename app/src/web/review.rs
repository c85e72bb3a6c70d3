//! A recorded session served to browsers (`vader review FILE --web-listen ADDR`): its updates,
//! without pixels, in deflated parts that every browser is sent once, and each recorded frame's
//! pixels, as the file keeps them, when a browser's panels show it. Each browser folds the
//! updates with its own cursor (see `vader_ui::remote`), so a seek costs only the frames at it.

use std::sync::Arc;

use tokio_tungstenite::tungstenite::Bytes;
use vader_core::record::channels::{COLOUR, DEPTH};
use vader_ui::remote::{FramePixels, RecordedPart, ServerMessage, WantedFrame, WireError, encode};

use crate::console::review::{Frames, Replay};

/// Updates per part: parts of ~0.1-5 MB of JSON, deflated ~5x, so a browser shows how far the
/// session has come and a part never holds a pixel request back for long.
const PART: usize = 512;

/// A recorded session, ready to serve.
pub struct Recorded {
    parts: Vec<Bytes>,
    frames: Arc<Frames>,
}

impl Recorded {
    /// `replay`'s updates encoded into parts (once: every browser is sent the same bytes).
    pub fn new(replay: &Replay) -> Result<Recorded, WireError> {
        let file = replay.path.file_name().map_or_else(
            || replay.path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let total = replay.updates.len();
        let parts = replay
            .updates
            .chunks(PART)
            .enumerate()
            .map(|(i, part)| {
                let message = ServerMessage::Recorded(RecordedPart {
                    file: file.clone(),
                    first: i * PART,
                    total,
                    updates: part.to_vec(),
                });
                encode(&message).map(Bytes::from)
            })
            .collect::<Result<_, _>>()?;
        Ok(Recorded {
            parts,
            frames: replay.frames.clone(),
        })
    }

    /// The session's parts, in order.
    pub fn parts(&self) -> &[Bytes] {
        &self.parts
    }

    /// The pixels of `wanted` as a message (empty images where the file has none: the browser
    /// shows the frame black, as the desktop does).
    pub fn pixels(&self, wanted: &WantedFrame) -> Option<Bytes> {
        let image = |channel| {
            self.frames
                .encoded(channel, &wanted.camera, wanted.stamp)
                .unwrap_or_default()
        };
        let pixels = FramePixels {
            camera: wanted.camera.clone(),
            stamp: wanted.stamp,
            colour: image(&COLOUR),
            depth: if wanted.depth {
                image(&DEPTH)
            } else {
                Vec::new()
            },
        };
        match encode(&ServerMessage::Pixels(pixels)) {
            Ok(bytes) => Some(Bytes::from(bytes)),
            Err(e) => {
                tracing::warn!("web: cannot send a recorded frame: {e}");
                None
            }
        }
    }
}
