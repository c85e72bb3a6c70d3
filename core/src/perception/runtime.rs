//! Running segmentation models through ONNX Runtime (the `ort` crate, loading the library at run
//! time). The library comes from the PyPI `onnxruntime` wheel, which the project's set-up unpacks
//! into `.deps/python`; it is found there, or wherever `ORT_DYLIB_PATH` points.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::environment::Environment;
use ort::session::Session;
use ort::session::builder::GraphOptimizationLevel;
use ort::value::Tensor;
use thiserror::Error;

use super::yolo::{DecodeOptions, Detection, Letterbox, ModelFormatError, ModelInfo, decode};

/// The ONNX Runtime release the project installs (ort 2.0.0-rc.15 with `api-31` needs >= 1.31).
pub const ONNX_RUNTIME_VERSION: &str = "1.31.1";

/// Segmentation could not run.
#[derive(Debug, Error)]
pub enum SegmenterError {
    /// The ONNX Runtime library is missing or does not load.
    #[error("ONNX Runtime is not available: {0}")]
    Runtime(String),
    /// The model file cannot be read or is not a valid ONNX model.
    #[error("{path}: cannot load the model: {message}")]
    Model {
        /// The model file.
        path: PathBuf,
        /// What ONNX Runtime said.
        message: String,
    },
    /// The model is not an ultralytics segmentation export.
    #[error("{path}: {error}")]
    Format {
        /// The model file.
        path: PathBuf,
        /// What was wrong.
        error: ModelFormatError,
    },
    /// The image buffer does not match its size.
    #[error("image: {0}")]
    Image(String),
    /// Inference failed.
    #[error("inference failed: {0}")]
    Inference(String),
}

/// Where the project's set-up puts the wheel's library, relative to the workspace root.
const WHEEL_LIBRARY_DIR: &str = ".deps/python/onnxruntime/capi";

fn library_in(dir: &Path) -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                n.starts_with("libonnxruntime.so")
                    || n == "onnxruntime.dll"
                    || n.starts_with("libonnxruntime.") && n.ends_with(".dylib")
            })
        })
        .collect();
    found.sort();
    found.pop()
}

/// Folders searched for the library, in order: the workspace this was built from, then the
/// workspace above the running executable (`target/<profile>/vader`).
fn search_dirs() -> Vec<PathBuf> {
    let mut dirs = vec![
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(WHEEL_LIBRARY_DIR),
    ];
    if let Some(root) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent()?.parent()?.parent().map(Path::to_path_buf))
    {
        dirs.push(root.join(WHEEL_LIBRARY_DIR));
    }
    dirs
}

/// The path of the ONNX Runtime library, or a message saying where it was looked for and how to
/// install it.
pub fn find_library() -> Result<PathBuf, String> {
    if let Some(path) = std::env::var_os("ORT_DYLIB_PATH") {
        let path = PathBuf::from(path);
        return if path.is_file() {
            Ok(path)
        } else {
            Err(format!(
                "ORT_DYLIB_PATH={} is not a file; point it at libonnxruntime.so, or unset it to use the copy ./setup installs",
                path.display()
            ))
        };
    }
    let dirs = search_dirs();
    dirs.iter().find_map(|d| library_in(d)).ok_or_else(|| {
        let looked: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
        format!(
            "no libonnxruntime in {}; run ./setup (or `python3 -m pip install --target .deps/python --no-deps onnxruntime=={ONNX_RUNTIME_VERSION}` in the checkout), or set ORT_DYLIB_PATH to the library file",
            looked.join(", ")
        )
    })
}

/// The process's ONNX Runtime environment, loaded on first use.
pub fn environment() -> Result<&'static Environment, SegmenterError> {
    static ENVIRONMENT: OnceLock<Result<Environment, String>> = OnceLock::new();
    ENVIRONMENT
        .get_or_init(|| {
            let path = find_library()?;
            ort::init_from(&path)
                .map_err(|e| format!("{}: {e}", path.display()))?
                .with_name("vader")
                .build()
                .map_err(|e| format!("{}: {e}", path.display()))
        })
        .as_ref()
        .map_err(|e| SegmenterError::Runtime(e.clone()))
}

/// A loaded segmentation model.
pub struct Segmenter {
    session: Session,
    info: ModelInfo,
    path: PathBuf,
}

impl Segmenter {
    /// Loads an ultralytics segmentation model exported to ONNX, running on `threads` CPU threads.
    pub fn load(path: &Path, threads: usize) -> Result<Segmenter, SegmenterError> {
        if !path.is_file() {
            return Err(SegmenterError::Model {
                path: path.to_path_buf(),
                message: "no such file".into(),
            });
        }
        let env = environment()?;
        let model_error = |e: ort::Error| SegmenterError::Model {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let session = Session::builder(env)
            .map_err(model_error)?
            .with_optimization_level(GraphOptimizationLevel::All)
            .map_err(|e| model_error(e.into()))?
            .with_intra_threads(threads.max(1))
            .map_err(|e| model_error(e.into()))?
            .commit_from_file(path)
            .map_err(model_error)?;
        let metadata = session.metadata().map_err(model_error)?;
        let info = ModelInfo::from_metadata(
            metadata.custom("names").as_deref(),
            metadata.custom("imgsz").as_deref(),
        )
        .map_err(|error| SegmenterError::Format {
            path: path.to_path_buf(),
            error,
        })?;
        drop(metadata);
        if session.inputs().len() != 1 || session.outputs().len() != 2 {
            return Err(SegmenterError::Format {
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
        Ok(Segmenter {
            session,
            info,
            path: path.to_path_buf(),
        })
    }

    /// What the model says about itself.
    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// Segments an RGB8 image of `width` x `height`.
    pub fn segment(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
        options: &DecodeOptions,
    ) -> Result<Vec<Detection>, SegmenterError> {
        if width == 0 || height == 0 || rgb.len() != width as usize * height as usize * 3 {
            return Err(SegmenterError::Image(format!(
                "{} bytes for a {width}x{height} RGB image",
                rgb.len()
            )));
        }
        let letterbox = Letterbox::new(width, height, &self.info);
        let input = letterbox.input(rgb, &self.info);
        let shape = [
            1usize,
            3,
            self.info.input_height as usize,
            self.info.input_width as usize,
        ];
        let tensor = Tensor::from_array((shape, input))
            .map_err(|e| SegmenterError::Inference(e.to_string()))?;
        let outputs = self
            .session
            .run(ort::inputs![tensor])
            .map_err(|e| SegmenterError::Inference(e.to_string()))?;
        let extract = |i: usize| {
            outputs[i]
                .try_extract_tensor::<f32>()
                .map_err(|e| SegmenterError::Inference(format!("output {i}: {e}")))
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
            path: self.path.clone(),
            error,
        })
    }
}
