//! Segmentation models run through ONNX Runtime (the `ort` crate, which loads the library at run
//! time): finding and loading the library once per process ([`runtime`]) and the core's
//! [`Segmenter`](vader_core::perception::Segmenter) on an ultralytics ONNX export ([`model`]).
//! This is I/O (a shared library, model files), so it lives here and not in the core.

pub mod model;
pub mod runtime;

pub use model::{LoadError, OnnxSegmenter, load_models};
pub use runtime::{LibrarySearch, ONNX_RUNTIME_VERSION, RuntimeError, configure};
