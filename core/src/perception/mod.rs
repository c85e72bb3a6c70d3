//! Perception: from palm-camera frames to pepper detections, point clouds and fitted poses.
//! `yolo` decodes ultralytics segmentation models and `segmenter` is what running one asks of a
//! runtime (ONNX Runtime's is `vader_drivers::onnx`); `segmentation` combines one or two models.

pub mod cloud;
pub mod fit;
pub mod ply;
pub mod pose;
pub mod segmentation;
pub mod segmenter;
pub mod yolo;

pub use segmentation::{Models, Segmentation};
pub use segmenter::{Segmenter, SegmenterError};
pub use yolo::{DecodeOptions, Detection, Letterbox, Mask, ModelInfo};
