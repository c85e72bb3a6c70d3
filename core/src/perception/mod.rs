//! Perception: from palm-camera frames to pepper detections (and, with its issue's later parts,
//! poses). `yolo` decodes ultralytics segmentation models; `runtime` runs them through ONNX Runtime.

pub mod cloud;
pub mod fit;
pub mod ply;
pub mod pose;
pub mod runtime;
pub mod segmentation;
pub mod yolo;

pub use runtime::{Segmenter, SegmenterError};
pub use segmentation::{Models, Segmentation};
pub use yolo::{DecodeOptions, Detection, Letterbox, Mask, ModelInfo};
