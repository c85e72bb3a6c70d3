//! Finding ONNX Runtime: without the library the binary says where it looked and what to do; the
//! command line's `--onnx-runtime` comes before the environment; and with neither, the binary
//! finds the copy `./setup` installs from wherever it is started.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A scratch folder holding a small black `frame.png`.
fn folder_with_a_frame(name: &str) -> (PathBuf, PathBuf) {
    let dir = vader_testkit::scratch(name);
    std::fs::create_dir_all(&dir).unwrap();
    let image = dir.join("frame.png");
    image::save_buffer(
        &image,
        &[0u8; 32 * 24 * 3],
        32,
        24,
        image::ExtendedColorType::Rgb8,
    )
    .unwrap();
    (dir, image)
}

/// `vader detect image --model model` started in `cwd`, with `extra` arguments and
/// `ORT_DYLIB_PATH` as given (unset for `None`).
fn detect(cwd: &Path, image: &Path, model: &Path, extra: &[&str], ort: Option<&str>) -> Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_vader"));
    command
        .current_dir(cwd)
        .args([
            "detect",
            image.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
        ])
        .args(extra);
    match ort {
        Some(path) => command.env("ORT_DYLIB_PATH", path),
        None => command.env_remove("ORT_DYLIB_PATH"),
    };
    command.output().expect("vader runs")
}

#[test]
fn a_missing_onnx_runtime_is_reported_with_the_fix() {
    let (dir, image) = folder_with_a_frame("ort");
    let model = dir.join("model.onnx");
    std::fs::write(&model, b"placeholder").unwrap();
    let output = detect(
        &dir,
        &image,
        &model,
        &[],
        Some("/nonexistent/libonnxruntime.so"),
    );
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("ONNX Runtime is not available")
            && stderr.contains("/nonexistent/libonnxruntime.so"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_command_line_s_library_comes_before_the_environment_s() {
    let (dir, image) = folder_with_a_frame("ort-flag");
    let model = vader_testkit::model_file("pepper_seg.onnx");
    let flag = ["--onnx-runtime", "/nonexistent/flag/libonnxruntime.so"];
    let output = detect(
        &dir,
        &image,
        &model,
        &flag,
        Some("/nonexistent/env/libonnxruntime.so"),
    );
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("--onnx-runtime=/nonexistent/flag/libonnxruntime.so: no such file")
            && !stderr.contains("/nonexistent/env/"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn with_nothing_said_the_library_is_found_above_the_executable() {
    // Started outside the checkout with no ORT_DYLIB_PATH: only the search above
    // target/<profile>/vader can find the copy ./setup installed.
    let (dir, image) = folder_with_a_frame("ort-found");
    let model = vader_testkit::model_file("pepper_seg.onnx");
    let output = detect(&dir, &image, &model, &[], None);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(0), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}
