//! Refusals of model files, each naming the file: one that is not there, and one that ONNX
//! Runtime cannot read as a model.

use std::path::Path;

use vader_drivers::onnx::{LoadError, OnnxSegmenter};

#[test]
fn a_missing_model_is_refused_before_onnx_runtime_is_asked() {
    let missing = Path::new("/nonexistent/model.onnx");
    match OnnxSegmenter::load(missing, 1) {
        Err(LoadError::Missing { path }) => assert_eq!(path, missing),
        Err(other) => panic!("{other}"),
        Ok(_) => panic!("a model from nowhere"),
    }
}

#[test]
fn a_file_that_is_no_onnx_model_is_refused_with_its_path() {
    let dir = vader_testkit::scratch("onnx-refusals");
    std::fs::create_dir_all(&dir).unwrap();
    let corrupt = dir.join("corrupt.onnx");
    std::fs::write(&corrupt, b"this is not a protobuf").unwrap();
    match OnnxSegmenter::load(&corrupt, 1) {
        Err(LoadError::Model { path, .. }) => assert_eq!(path, corrupt),
        Err(other) => panic!("{other}"),
        Ok(_) => panic!("garbage loaded"),
    }
    std::fs::remove_dir_all(&dir).ok();
}
