//! Finding ONNX Runtime: without the library the binary says where it looked and what to do.

use std::process::Command;

#[test]
fn a_missing_onnx_runtime_is_reported_with_the_fix() {
    let dir = vader_testkit::scratch("ort");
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
    let model = dir.join("model.onnx");
    std::fs::write(&model, b"placeholder").unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_vader"))
        .args([
            "detect",
            image.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
        ])
        .env("ORT_DYLIB_PATH", "/nonexistent/libonnxruntime.so")
        .output()
        .expect("vader runs");
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("ONNX Runtime is not available")
            && stderr.contains("/nonexistent/libonnxruntime.so"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
