//! An ultralytics segmentation export run by ONNX Runtime, as the core's
//! [`Segmenter`]: the letterboxed frame in, the two outputs decoded by the core's `yolo`.

use std::path::{Path, PathBuf};

use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::Tensor;
use thiserror::Error;
use vader_core::perception::yolo::{ModelFormatError, decode};
use vader_core::perception::{
    DecodeOptions, Detection, Letterbox, ModelInfo, Models, Segmenter, SegmenterError,
};

use super::runtime::{RuntimeError, environment};

/// A segmentation model did not load.
#[derive(Debug, Error)]
pub enum LoadError {
    /// ONNX Runtime itself is missing or did not start.
    #[error("ONNX Runtime is not available: {0}")]
    Runtime(#[from] RuntimeError),
    /// There is no file at the model's path.
    #[error("{}: cannot load the model: no such file", path.display())]
    Missing {
        /// The model file looked for.
        path: PathBuf,
    },
    /// ONNX Runtime refused the file (not an ONNX model, or one it cannot run).
    #[error("{}: cannot load the model: {source}", path.display())]
    Model {
        /// The model file.
        path: PathBuf,
        /// ONNX Runtime's error.
        #[source]
        source: ort::Error,
    },
    /// The model runs but is not an ultralytics segmentation export.
    #[error("{}: {error}", path.display())]
    Format {
        /// The model file.
        path: PathBuf,
        /// What was wrong.
        #[source]
        error: ModelFormatError,
    },
}

/// A loaded ultralytics segmentation model.
pub struct OnnxSegmenter {
    session: Session,
    info: ModelInfo,
    path: PathBuf,
}

impl OnnxSegmenter {
    /// Loads an ultralytics segmentation model exported to ONNX, running on `threads` CPU
    /// threads, in the process's ONNX Runtime environment ([`environment`]).
    pub fn load(path: &Path, threads: usize) -> Result<OnnxSegmenter, LoadError> {
        if !path.is_file() {
            return Err(LoadError::Missing {
                path: path.to_path_buf(),
            });
        }
        let env = environment()?;
        let refused = |source: ort::Error| LoadError::Model {
            path: path.to_path_buf(),
            source,
        };
        let session = Session::builder(env)
            .map_err(refused)?
            .with_optimization_level(GraphOptimizationLevel::All)
            .map_err(|e| refused(e.into()))?
            .with_intra_threads(threads.max(1))
            .map_err(|e| refused(e.into()))?
            .commit_from_file(path)
            .map_err(refused)?;
        let metadata = session.metadata().map_err(refused)?;
        let info = ModelInfo::from_metadata(
            metadata.custom("names").as_deref(),
            metadata.custom("imgsz").as_deref(),
        )
        .map_err(|error| LoadError::Format {
            path: path.to_path_buf(),
            error,
        })?;
        drop(metadata);
        if session.inputs().len() != 1 || session.outputs().len() != 2 {
            return Err(LoadError::Format {
                path: path.to_path_buf(),
                error: ModelFormatError::Shape {
                    output: 0,
                    shape: vec![],
                    expected: format!(
                        "1 input and 2 outputs, found {} and {}",
                        session.inputs().len(),
                        session.outputs().len()
                    ),
                },
            });
        }
        Ok(OnnxSegmenter {
            session,
            info,
            path: path.to_path_buf(),
        })
    }
}

/// Inference on `model` failed with the runtime's `source`.
fn inference_failed(
    model: &Path,
    source: impl Into<Box<dyn std::error::Error + Send + Sync>>,
) -> SegmenterError {
    SegmenterError::Inference {
        model: model.to_path_buf(),
        source: source.into(),
    }
}

impl Segmenter for OnnxSegmenter {
    fn info(&self) -> &ModelInfo {
        &self.info
    }

    fn segment(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
        options: &DecodeOptions,
    ) -> Result<Vec<Detection>, SegmenterError> {
        SegmenterError::check_image(rgb, width, height)?;
        let letterbox = Letterbox::new(width, height, &self.info);
        let input = letterbox.input(rgb, &self.info);
        let shape = [
            1usize,
            3,
            self.info.input_height as usize,
            self.info.input_width as usize,
        ];
        let tensor =
            Tensor::from_array((shape, input)).map_err(|e| inference_failed(&self.path, e))?;
        let outputs = self
            .session
            .run(ort::inputs![tensor])
            .map_err(|e| inference_failed(&self.path, e))?;
        let extract = |i: usize| {
            outputs[i]
                .try_extract_tensor::<f32>()
                .map_err(|e| inference_failed(&self.path, format!("output {i}: {e}")))
        };
        let (head_shape, head) = extract(0)?;
        let (proto_shape, protos) = extract(1)?;
        decode(
            &self.info,
            &letterbox,
            (head_shape, head),
            (proto_shape, protos),
            options,
        )
        .map_err(|error| SegmenterError::Format {
            model: self.path.clone(),
            error,
        })
    }
}

/// The models of a segmentation set-up, each on `threads` threads: `model` alone, or `model` on
/// the frame with `peduncle_model` on a crop around each fruit (the paper's two-model set-up).
pub fn load_models(
    model: &Path,
    peduncle_model: Option<&Path>,
    threads: usize,
) -> Result<Models, LoadError> {
    let load = |path: &Path| -> Result<Box<dyn Segmenter>, LoadError> {
        Ok(Box::new(OnnxSegmenter::load(path, threads)?))
    };
    Ok(match peduncle_model {
        None => Models::Single(load(model)?),
        Some(p) => Models::TwoStage {
            fruit: load(model)?,
            peduncle: load(p)?,
        },
    })
}
