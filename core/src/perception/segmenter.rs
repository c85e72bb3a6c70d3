//! What segmentation asks of a model: its class names and input size, and detections on an RGB
//! frame. The core decodes ultralytics' outputs ([`super::yolo`]) but runs no model itself; the
//! ONNX Runtime implementation lives with the other I/O, in `vader_drivers::onnx`, so a test or a
//! new runtime can stand behind the same trait.

use std::error::Error as StdError;
use std::path::PathBuf;

use thiserror::Error;

use super::yolo::{DecodeOptions, Detection, ModelFormatError, ModelInfo};

/// A segmentation model that turns an RGB8 frame into detections in the frame's pixels.
///
/// `Send` because the harvester's perception runs on its own thread.
pub trait Segmenter: Send {
    /// What the model says about itself: class names by index and its input size.
    fn info(&self) -> &ModelInfo;

    /// Detections on an RGB8 image of `width` x `height` pixels (`rgb` holds exactly
    /// `width * height * 3` bytes), kept by `options`' per-class scores.
    fn segment(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
        options: &DecodeOptions,
    ) -> Result<Vec<Detection>, SegmenterError>;
}

/// Segmentation of one frame could not run.
#[derive(Debug, Error)]
pub enum SegmenterError {
    /// The image buffer does not hold `width * height` RGB pixels.
    #[error("image: {bytes} bytes for a {width}x{height} RGB image")]
    Image {
        /// The buffer's length.
        bytes: usize,
        /// The width it was said to have, px.
        width: u32,
        /// The height it was said to have, px.
        height: u32,
    },
    /// The model lacks a class the set-up needs (`pepper`, `peduncle`).
    #[error("the model has no class `{class}` (it has {names:?})")]
    MissingClass {
        /// The class looked for.
        class: &'static str,
        /// The classes the model has.
        names: Vec<String>,
    },
    /// The model's outputs are not an ultralytics segmentation head.
    #[error("{}: {error}", model.display())]
    Format {
        /// The model file.
        model: PathBuf,
        /// What was wrong with them.
        #[source]
        error: ModelFormatError,
    },
    /// The runtime failed while running the model.
    #[error("{}: inference failed: {source}", model.display())]
    Inference {
        /// The model file.
        model: PathBuf,
        /// The runtime's own error.
        #[source]
        source: Box<dyn StdError + Send + Sync>,
    },
}

impl SegmenterError {
    /// Checks that `rgb` holds `width` x `height` RGB8 pixels, neither of them zero.
    pub fn check_image(rgb: &[u8], width: u32, height: u32) -> Result<(), SegmenterError> {
        if width == 0 || height == 0 || rgb.len() != width as usize * height as usize * 3 {
            return Err(SegmenterError::Image {
                bytes: rgb.len(),
                width,
                height,
            });
        }
        Ok(())
    }
}
