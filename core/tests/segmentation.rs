//! YOLO segmentation decoding against hand-built model outputs, letterboxing and model metadata;
//! and the runtime's errors for missing or broken models.

use vader_core::perception::yolo::{DecodeOptions, Letterbox, ModelFormatError, ModelInfo, decode};
use vader_core::perception::{Segmenter, SegmenterError};

/// A tensor's shape and data.
type Output = (Vec<i64>, Vec<f32>);

fn info() -> ModelInfo {
    ModelInfo::from_metadata(Some("{0: 'pepper', 1: 'peduncle'}"), Some("[64, 64]")).unwrap()
}

/// Head and prototypes of a 64x64 model with `boxes` = (class, score, cx, cy, w, h) per anchor;
/// prototype k is +5 inside anchor k's box (in input pixels) and -5 outside, and anchor k's mask
/// coefficients select prototype k.
fn outputs(boxes: &[(usize, f32, f32, f32, f32, f32)]) -> (Output, Output) {
    let classes = 2;
    let rows = 4 + classes + 32;
    let n = boxes.len();
    let mut head = vec![0f32; rows * n];
    let (pw, ph) = (16, 16);
    let mut protos = vec![-5f32; 32 * pw * ph];
    for (a, &(class, score, cx, cy, w, h)) in boxes.iter().enumerate() {
        for (r, v) in [cx, cy, w, h].into_iter().enumerate() {
            head[r * n + a] = v;
        }
        head[(4 + class) * n + a] = score;
        head[(4 + classes + a) * n + a] = 1.0;
        for y in 0..ph {
            for x in 0..pw {
                let (ix, iy) = (x as f32 * 4.0 + 2.0, y as f32 * 4.0 + 2.0);
                if (ix - cx).abs() < w / 2.0 && (iy - cy).abs() < h / 2.0 {
                    protos[a * pw * ph + y * pw + x] = 5.0;
                }
            }
        }
    }
    (
        (vec![1, rows as i64, n as i64], head),
        (vec![1, 32, ph as i64, pw as i64], protos),
    )
}

#[test]
fn boxes_and_masks_decode_back_to_image_pixels_with_nms_and_thresholds() {
    let info = info();
    // A 128 x 96 image fits the 64 x 64 input at half scale with 8 px bars above and below.
    let letterbox = Letterbox::new(128, 96, &info);
    assert_eq!(
        (letterbox.scale, letterbox.pad_x, letterbox.pad_y),
        (0.5, 0.0, 8.0)
    );
    let ((hs, head), (ps, protos)) = outputs(&[
        (0, 0.9, 24.0, 32.0, 16.0, 16.0), // a fruit
        (0, 0.8, 25.0, 33.0, 16.0, 16.0), // the same fruit again: suppressed
        (1, 0.5, 48.0, 20.0, 8.0, 12.0),  // a peduncle
        (1, 0.2, 10.0, 50.0, 8.0, 8.0),   // below the peduncle threshold
    ]);
    let options = DecodeOptions {
        min_score: vec![0.85, 0.4],
        ..DecodeOptions::default()
    };
    let found = decode(&info, &letterbox, (&hs, &head), (&ps, &protos), &options).unwrap();
    assert_eq!(found.len(), 2, "{found:?}");
    let fruit = &found[0];
    assert_eq!((fruit.class, fruit.score), (0, 0.9));
    // Input box 16..32 x 24..40 -> image 32..64 x 32..64.
    assert_eq!(fruit.bbox, [32.0, 32.0, 64.0, 64.0]);
    let area = fruit.mask.area();
    assert!(
        (area as f64 - 32.0 * 32.0).abs() < 0.15 * 1024.0,
        "mask area {area}"
    );
    assert!(fruit.mask.contains(48, 48) && !fruit.mask.contains(70, 48));
    let peduncle = &found[1];
    assert_eq!(peduncle.class, 1);
    assert_eq!(peduncle.bbox, [88.0, 12.0, 104.0, 36.0]);
    assert!(peduncle.mask.contains(96, 24));
    assert!(
        peduncle
            .mask
            .pixels()
            .all(|(x, y)| (88..104).contains(&x) && (12..36).contains(&y))
    );
}

#[test]
fn a_class_left_out_or_under_its_threshold_hides_no_other_class_at_its_anchor() {
    let info = info();
    let letterbox = Letterbox::new(64, 64, &info);
    // One anchor whose fruit score (0.9) beats its peduncle score (0.5).
    let ((hs, mut head), (ps, protos)) = outputs(&[(0, 0.9, 32.0, 32.0, 8.0, 16.0)]);
    head[4 + 1] = 0.5;
    let decode_with = |min_score: Vec<f32>| {
        let options = DecodeOptions {
            min_score,
            ..DecodeOptions::default()
        };
        decode(&info, &letterbox, (&hs, &head), (&ps, &protos), &options).unwrap()
    };
    // Peduncles only (a crop stage): the stronger class that is not asked for does not hide it.
    let found = decode_with(vec![f32::INFINITY, 0.4]);
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!((found[0].class, found[0].score), (1, 0.5));
    // Both asked for: the anchor is the better class's, once.
    let found = decode_with(vec![0.3, 0.4]);
    assert_eq!(found.len(), 1);
    assert_eq!(found[0].class, 0);
    // The fruit under its threshold: the peduncle over its own is kept.
    let found = decode_with(vec![0.95, 0.4]);
    assert_eq!(found.len(), 1);
    assert_eq!(found[0].class, 1);
}

#[test]
fn a_class_count_other_than_two_works() {
    let info = ModelInfo::from_metadata(Some("{0: 'fruit'}"), Some("[64, 64]")).unwrap();
    let rows = 4 + 1 + 32;
    let mut head = vec![0f32; rows];
    head[..6].copy_from_slice(&[32.0, 32.0, 10.0, 10.0, 0.9, 1.0]);
    let protos = vec![1f32; 32 * 16 * 16];
    let letterbox = Letterbox::new(64, 64, &info);
    let found = decode(
        &info,
        &letterbox,
        (&[1, rows as i64, 1], &head),
        (&[1, 32, 16, 16], &protos),
        &DecodeOptions::default(),
    )
    .unwrap();
    assert_eq!(found.len(), 1);
    assert_eq!(
        found[0].mask.area(),
        100,
        "all-positive logits fill the box"
    );
}

#[test]
fn wrong_output_shapes_are_reported_not_panicked_on() {
    let info = info();
    let letterbox = Letterbox::new(64, 64, &info);
    let ((hs, head), (ps, protos)) = outputs(&[(0, 0.9, 20.0, 20.0, 8.0, 8.0)]);
    let wrong_rows = decode(
        &info,
        &letterbox,
        (&[1, 37, 1], &head[..37]),
        (&ps, &protos),
        &DecodeOptions::default(),
    );
    assert!(matches!(
        wrong_rows,
        Err(ModelFormatError::Shape { output: 0, .. })
    ));
    let wrong_protos = decode(
        &info,
        &letterbox,
        (&hs, &head),
        (&[1, 32, 8, 8], &protos[..32 * 64]),
        &DecodeOptions::default(),
    );
    assert!(matches!(
        wrong_protos,
        Err(ModelFormatError::Shape { output: 1, .. })
    ));
    let short = decode(
        &info,
        &letterbox,
        (&hs, &head[..10]),
        (&ps, &protos),
        &DecodeOptions::default(),
    );
    assert!(short.is_err());
}

#[test]
fn letterboxing_centres_the_image_on_grey() {
    let info = info();
    // A 64 x 32 image: scale 1, 16 px bars above and below.
    let rgb: Vec<u8> = (0..64 * 32).flat_map(|_| [255u8, 0, 128]).collect();
    let letterbox = Letterbox::new(64, 32, &info);
    let input = letterbox.input(&rgb, &info);
    assert_eq!(input.len(), 3 * 64 * 64);
    let at = |c: usize, x: usize, y: usize| input[c * 64 * 64 + y * 64 + x];
    assert!(
        (at(0, 10, 5) - 114.0 / 255.0).abs() < 1e-6,
        "padding is grey 114"
    );
    assert!((at(0, 10, 30) - 1.0).abs() < 1e-6 && at(1, 10, 30).abs() < 1e-6);
    assert!((at(2, 63, 47) - 128.0 / 255.0).abs() < 1e-6);
    assert!((at(1, 0, 63) - 114.0 / 255.0).abs() < 1e-6);
}

#[test]
fn model_metadata_is_parsed_or_refused_clearly() {
    let info = ModelInfo::from_metadata(
        Some("{0: 'pepper', 1: \"peduncle\", 2: 'leaf'}"),
        Some("[320, 640]"),
    )
    .unwrap();
    assert_eq!(info.names, ["pepper", "peduncle", "leaf"]);
    assert_eq!((info.input_height, info.input_width), (320, 640));
    assert_eq!(info.class("peduncle"), Some(1));
    assert_eq!(
        ModelInfo::from_metadata(Some("{0: 'a'}"), Some("320"))
            .unwrap()
            .input_width,
        320
    );
    for (names, imgsz) in [
        (None, Some("[320, 320]")),
        (Some("{0: 'a'}"), None),
        (Some("[a, b]"), Some("[320]")),
        (Some("{1: 'a'}"), Some("[320]")),
        (Some("{0: 'a'}"), Some("[300, 300]")),
        (Some("{}"), Some("[320]")),
    ] {
        assert!(
            ModelInfo::from_metadata(names, imgsz).is_err(),
            "{names:?} {imgsz:?}"
        );
    }
}

#[test]
fn missing_and_corrupt_models_fail_with_the_path() {
    let missing = std::path::Path::new("/nonexistent/model.onnx");
    let err = Segmenter::load(missing, 1).err().expect("no model there");
    assert!(
        matches!(err, SegmenterError::Model { .. }) && err.to_string().contains("no such file"),
        "{err}"
    );
    let dir = vader_testkit::scratch("seg");
    std::fs::create_dir_all(&dir).unwrap();
    let corrupt = dir.join("corrupt.onnx");
    std::fs::write(&corrupt, b"this is not a protobuf").unwrap();
    let err = Segmenter::load(&corrupt, 1)
        .err()
        .expect("garbage is refused");
    assert!(err.to_string().contains("corrupt.onnx"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
