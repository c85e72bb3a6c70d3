//! YOLO segmentation decoding against hand-built model outputs, letterboxing and model metadata;
//! and what [`Segmentation`] makes of its models' answers (class names, thresholds, crops),
//! with scripted models standing behind the [`Segmenter`] trait. (ONNX Runtime's own refusals
//! are tested with its implementation, in `drivers/tests/onnx.rs`.)

mod common;

use std::sync::{Arc, Mutex};

use vader_core::camera::PixelBox;
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE, STEM};
use vader_core::perception::yolo::{DecodeOptions, Letterbox, ModelFormatError, ModelInfo, decode};
use vader_core::perception::{Detection, Models, Segmentation, Segmenter, SegmenterError};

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

/// What a scripted model was asked: the image size and the per-class score floors.
type Asked = Arc<Mutex<Vec<((u32, u32), Vec<f32>)>>>;

/// A model that answers every frame with the same detections and notes what it was asked.
struct Scripted {
    info: ModelInfo,
    answer: Vec<Detection>,
    asked: Asked,
}

impl Scripted {
    fn boxed(names: &str, answer: Vec<Detection>) -> (Box<dyn Segmenter>, Asked) {
        let asked = Asked::default();
        let info = ModelInfo::from_metadata(Some(names), Some("[64, 64]")).unwrap();
        let model = Scripted {
            info,
            answer,
            asked: asked.clone(),
        };
        (Box::new(model), asked)
    }
}

impl Segmenter for Scripted {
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
        let floors = options.min_score.clone();
        self.asked.lock().unwrap().push(((width, height), floors));
        Ok(self.answer.clone())
    }
}

/// A detection of `class` whose box and mask cover `region`.
fn detection(class: usize, region: PixelBox) -> Detection {
    common::detection(class, region, 1)
}

fn pixel_box(x0: u32, y0: u32, x1: u32, y1: u32) -> PixelBox {
    PixelBox { x0, y0, x1, y1 }
}

#[test]
fn one_model_s_classes_come_back_as_fruit_peduncle_and_stem_whatever_their_order() {
    let region = pixel_box(10, 10, 20, 20);
    let (model, asked) = Scripted::boxed(
        "{0: 'stem', 1: 'pepper', 2: 'peduncle'}",
        vec![
            detection(1, region),
            detection(2, region),
            detection(0, region),
        ],
    );
    let mut segmentation = Segmentation::new(Models::Single(model));
    segmentation.fruit_score = 0.5;
    segmentation.peduncle_score = 0.4;
    segmentation.stem_score = 0.3;
    let found = segmentation.segment(&vec![0; 64 * 48 * 3], 64, 48).unwrap();
    let classes: Vec<usize> = found.iter().map(|d| d.class).collect();
    assert_eq!(classes, [FRUIT, PEDUNCLE, STEM]);
    // Each class is kept at its own floor, in the model's class order.
    assert_eq!(*asked.lock().unwrap(), [((64, 48), vec![0.3, 0.5, 0.4])]);
}

#[test]
fn the_two_model_set_up_asks_for_peduncles_on_a_grown_crop_and_maps_them_back() {
    // A 40 x 50 fruit at (100, 100) in a 640 x 480 frame: grown by 0.6 of 50 = 30 px a side.
    let fruit_region = pixel_box(100, 100, 140, 150);
    let (fruit, fruit_asked) = Scripted::boxed(
        "{0: 'pepper', 1: 'stem'}",
        vec![
            detection(0, fruit_region),
            detection(1, pixel_box(0, 0, 5, 400)),
        ],
    );
    let (peduncle, peduncle_asked) = Scripted::boxed(
        "{0: 'pepper', 1: 'peduncle'}",
        vec![detection(1, pixel_box(10, 5, 20, 15))],
    );
    let mut segmentation = Segmentation::new(Models::TwoStage { fruit, peduncle });
    let found = segmentation
        .segment(&vec![0; 640 * 480 * 3], 640, 480)
        .unwrap();
    assert_eq!(found.len(), 3, "{found:?}");
    assert_eq!(
        (found[0].class, found[0].mask.region),
        (FRUIT, fruit_region)
    );
    assert_eq!(found[1].class, PEDUNCLE);
    assert_eq!(found[1].mask.region, pixel_box(80, 75, 90, 85));
    assert_eq!(found[1].bbox, [80.0, 75.0, 90.0, 85.0]);
    assert_eq!(found[2].class, STEM);
    // The frame model never keeps its own peduncles (it has none); the crop model keeps only them.
    let stem = Segmentation::DEFAULT_STEM_SCORE;
    let fruit_floor = Segmentation::DEFAULT_FRUIT_SCORE;
    assert_eq!(
        *fruit_asked.lock().unwrap(),
        [((640, 480), vec![fruit_floor, stem])]
    );
    let peduncle_floor = Segmentation::DEFAULT_PEDUNCLE_SCORE;
    assert_eq!(
        *peduncle_asked.lock().unwrap(),
        [((100, 110), vec![f32::INFINITY, peduncle_floor])]
    );
}

#[test]
fn a_model_without_the_needed_class_is_refused_by_name() {
    let (model, asked) = Scripted::boxed("{0: 'leaf', 1: 'peduncle'}", vec![]);
    let mut segmentation = Segmentation::new(Models::Single(model));
    match segmentation.segment(&[0; 8 * 8 * 3], 8, 8) {
        Err(SegmenterError::MissingClass { class, names }) => {
            assert_eq!(class, "pepper");
            assert_eq!(names, ["leaf", "peduncle"]);
        }
        other => panic!("{other:?}"),
    }
    assert!(asked.lock().unwrap().is_empty(), "nothing ran");
}
