//! The live camera preview: the palm cameras' frames at a fixed rate, segmented as perception
//! would segment them, on cameras of its own (perception's frames, and so a seed's harvest, do
//! not depend on what the preview does).

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use thiserror::Error;
use vader_core::hal::{HalError, RgbdCamera};
use vader_core::harvest::View;
use vader_core::perception::{Segmentation, SegmenterError};

use super::SessionError;
use super::threads::spawn_periodic;
use crate::console::watchdog::Watchdog;
use vader_ui::flow::{Level, Sink, Source, Update, log};

/// Why a preview frame could not be shown.
#[derive(Debug, Error)]
pub enum PreviewError {
    /// The camera gave no frame.
    #[error("{camera}: {source}")]
    Capture {
        /// The camera's name.
        camera: String,
        /// Its driver's error.
        #[source]
        source: HalError,
    },
    /// A panic while segmenting left the segmenter unusable.
    #[error("the segmenter is broken")]
    SegmenterBroken,
    /// The segmenter refused the frame or failed on it.
    #[error("segmentation: {0}")]
    Segmentation(#[source] SegmenterError),
}

/// The live preview's cameras and segmenter.
pub(super) struct FeedSource {
    /// The cameras previewed, each in turn.
    pub(super) cameras: Vec<Box<dyn RgbdCamera>>,
    /// The segmenter run on each frame (none: the frames are shown as they are).
    pub(super) segmentation: Option<Arc<Mutex<Segmentation>>>,
}

/// Shows each camera's frame `hz` times a wall second, segmented as perception would; the first
/// failure is logged, later ones are not (a lost camera would fill the log).
pub(super) fn spawn_feed(
    mut source: FeedSource,
    sink: Sink,
    stop: Arc<AtomicBool>,
    hz: f64,
    watchdog: Arc<Watchdog>,
) -> Result<JoinHandle<()>, SessionError> {
    let mut reported = false;
    spawn_periodic("camera preview", stop, hz, watchdog, move || {
        for camera in &mut source.cameras {
            match preview(camera.as_mut(), source.segmentation.as_ref()) {
                Ok(view) => sink(Update::Feed(Arc::new(view))),
                Err(e) if !reported => {
                    reported = true;
                    log(&sink, 0.0, Level::Error, Source::Device, e.to_string());
                }
                Err(_) => {}
            }
        }
    })
}

/// One camera's frame now, with what the segmenter finds on it.
fn preview(
    camera: &mut dyn RgbdCamera,
    segmentation: Option<&Arc<Mutex<Segmentation>>>,
) -> Result<View, PreviewError> {
    let frame = camera.capture().map_err(|source| PreviewError::Capture {
        camera: camera.name().to_string(),
        source,
    })?;
    let detections = match segmentation {
        Some(s) => {
            let mut s = s.lock().map_err(|_| PreviewError::SegmenterBroken)?;
            let (w, h) = (frame.intrinsics.width, frame.intrinsics.height);
            s.segment(&frame.colour, w, h)
                .map_err(PreviewError::Segmentation)?
        }
        None => Vec::new(),
    };
    Ok(View {
        camera: camera.name().to_string(),
        frame,
        detections,
    })
}
