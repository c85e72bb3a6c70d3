//! The two segmentation set-ups behind one call: a single model that finds fruit and peduncles,
//! or the paper's pair (a fruit model on the whole frame, then a peduncle model on a crop around
//! each fruit, its box grown by 0.6 of its larger side). Detections come back with the classes
//! [`FRUIT`] and [`PEDUNCLE`] whatever the models call theirs, and [`STEM`] (the plant's stems and
//! side branches) when the model that sees the whole frame has a `stem` class.

use crate::camera::PixelBox;

use super::segmenter::{Segmenter, SegmenterError};
use super::yolo::{DecodeOptions, Detection, Mask};

/// Class index of fruit in [`Segmentation::segment`]'s output.
pub const FRUIT: usize = 0;
/// Class index of peduncles in [`Segmentation::segment`]'s output.
pub const PEDUNCLE: usize = 1;
/// Class index of stems and branches in [`Segmentation::segment`]'s output.
pub const STEM: usize = 2;
/// The crop growth of the two-model set-up (the paper's).
pub const CROP_GROWTH: f64 = 0.6;

/// Which models run.
pub enum Models {
    /// One model with classes `pepper` and `peduncle`.
    Single(Box<dyn Segmenter>),
    /// A fruit model on the frame and a peduncle model on crops.
    TwoStage {
        /// Finds `pepper`.
        fruit: Box<dyn Segmenter>,
        /// Finds `peduncle` on crops around each fruit.
        peduncle: Box<dyn Segmenter>,
    },
}

/// Segmentation of palm-camera frames.
pub struct Segmentation {
    /// The models.
    pub models: Models,
    /// Lowest fruit score kept.
    pub fruit_score: f32,
    /// Lowest peduncle score kept.
    pub peduncle_score: f32,
    /// Lowest stem score kept.
    pub stem_score: f32,
}

fn class_of(segmenter: &dyn Segmenter, name: &'static str) -> Result<usize, SegmenterError> {
    segmenter
        .info()
        .class(name)
        .ok_or_else(|| SegmenterError::MissingClass {
            class: name,
            names: segmenter.info().names.clone(),
        })
}

/// Score thresholds for a model: each `(class, score)` given, never anything else.
fn thresholds(segmenter: &dyn Segmenter, kept: &[Option<(usize, f32)>]) -> DecodeOptions {
    let mut min_score = vec![f32::INFINITY; segmenter.info().names.len()];
    for &(class, score) in kept.iter().flatten() {
        min_score[class] = score;
    }
    DecodeOptions {
        min_score,
        ..DecodeOptions::default()
    }
}

/// Moves a crop's detection into frame coordinates.
fn uncrop(mut d: Detection, crop: PixelBox, class: usize) -> Detection {
    let (dx, dy) = (crop.x0 as f32, crop.y0 as f32);
    d.bbox = [
        d.bbox[0] + dx,
        d.bbox[1] + dy,
        d.bbox[2] + dx,
        d.bbox[3] + dy,
    ];
    let r = d.mask.region;
    d.mask = Mask {
        region: PixelBox {
            x0: r.x0 + crop.x0,
            y0: r.y0 + crop.y0,
            x1: r.x1 + crop.x0,
            y1: r.y1 + crop.y0,
        },
        data: d.mask.data,
    };
    d.class = class;
    d
}

impl Segmentation {
    /// The shipped model's operating point: the lowest fruit score kept. (The paper used 0.85 for
    /// its fine-tuned YOLO11m; the shipped nano model scores lower.)
    pub const DEFAULT_FRUIT_SCORE: f32 = 0.3;
    /// The lowest peduncle score kept by default (the paper: 0.4).
    pub const DEFAULT_PEDUNCLE_SCORE: f32 = 0.25;
    /// The lowest stem score kept by default: a missed stretch of stem is a collision, a false
    /// one only a detour.
    pub const DEFAULT_STEM_SCORE: f32 = 0.25;

    /// These models at the default score thresholds.
    pub fn new(models: Models) -> Segmentation {
        Segmentation {
            models,
            fruit_score: Self::DEFAULT_FRUIT_SCORE,
            peduncle_score: Self::DEFAULT_PEDUNCLE_SCORE,
            stem_score: Self::DEFAULT_STEM_SCORE,
        }
    }

    /// Fruit, peduncle and (with a model that knows them) stem detections on an RGB8 frame.
    pub fn segment(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
    ) -> Result<Vec<Detection>, SegmenterError> {
        match &mut self.models {
            Models::Single(model) => {
                let (f, p) = (
                    class_of(model.as_ref(), "pepper")?,
                    class_of(model.as_ref(), "peduncle")?,
                );
                let stem = model.info().class("stem");
                let options = thresholds(
                    model.as_ref(),
                    &[
                        Some((f, self.fruit_score)),
                        Some((p, self.peduncle_score)),
                        stem.map(|s| (s, self.stem_score)),
                    ],
                );
                Ok(model
                    .segment(rgb, width, height, &options)?
                    .into_iter()
                    .map(|mut d| {
                        d.class = match d.class {
                            c if c == f => FRUIT,
                            c if c == p => PEDUNCLE,
                            _ => STEM,
                        };
                        d
                    })
                    .collect())
            }
            Models::TwoStage { fruit, peduncle } => {
                let f = class_of(fruit.as_ref(), "pepper")?;
                let stem = fruit.info().class("stem");
                let options = thresholds(
                    fruit.as_ref(),
                    &[
                        Some((f, self.fruit_score)),
                        stem.map(|s| (s, self.stem_score)),
                    ],
                );
                let (fruits, stems): (Vec<_>, Vec<_>) = fruit
                    .segment(rgb, width, height, &options)?
                    .into_iter()
                    .partition(|d| d.class == f);
                let p = class_of(peduncle.as_ref(), "peduncle")?;
                let crop_options = thresholds(peduncle.as_ref(), &[Some((p, self.peduncle_score))]);
                let mut out = Vec::new();
                for mut d in fruits {
                    let crop = d.mask.region.grown(CROP_GROWTH, width, height);
                    let pixels = crop.crop_rgb(rgb, width);
                    let found =
                        peduncle.segment(&pixels, crop.width(), crop.height(), &crop_options)?;
                    d.class = FRUIT;
                    out.push(d);
                    out.extend(found.into_iter().map(|s| uncrop(s, crop, PEDUNCLE)));
                }
                out.extend(stems.into_iter().map(|mut d| {
                    d.class = STEM;
                    d
                }));
                Ok(out)
            }
        }
    }
}
