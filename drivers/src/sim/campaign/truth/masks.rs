//! The segmenter's rungs of the ladder: a frame's true visible pixels of a class as the
//! detections a perfect model of that class would report. Fruit and peduncles come one
//! detection per pepper (the frame's instance labels), stems and branches one for the frame
//! (the labels do not tell one stem from another, and the perceived plant does not ask).

use std::collections::BTreeMap;

use vader_core::camera::PixelBox;
use vader_core::hal::{PixelClass, RgbdFrame};
use vader_core::harvest::{Detector, View};
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE, STEM};
use vader_core::perception::{Detection, Mask, SegmenterError};

/// The detector's output with the classes it is told of replaced by the frame's truth: the
/// inner detector's detections of those classes dropped, the true ones added. The inner one
/// still runs for the classes it keeps (so a crop model still looks around the fruit the frame
/// model found); with every class replaced it is not asked. A frame without labels keeps the
/// inner detections as they are.
pub struct TruthMasks {
    inner: Box<dyn Detector>,
    classes: Vec<PixelClass>,
}

impl TruthMasks {
    /// `inner` with the true masks of `fruit`, `peduncle` and `stem` pixels standing in for its
    /// own, as asked.
    pub fn new(inner: Box<dyn Detector>, fruit: bool, peduncle: bool, stem: bool) -> TruthMasks {
        let classes = [
            (fruit, PixelClass::Pepper),
            (peduncle, PixelClass::Peduncle),
            (stem, PixelClass::Stem),
        ]
        .into_iter()
        .filter_map(|(on, class)| on.then_some(class))
        .collect();
        TruthMasks { inner, classes }
    }
}

/// The detection class of a labelled pixel class, for those a segmenter reports.
fn detection_class(class: PixelClass) -> Option<usize> {
    match class {
        PixelClass::Pepper => Some(FRUIT),
        PixelClass::Peduncle => Some(PEDUNCLE),
        PixelClass::Stem => Some(STEM),
        _ => None,
    }
}

impl Detector for TruthMasks {
    fn detect(&mut self, frame: &RgbdFrame) -> Result<Vec<Detection>, SegmenterError> {
        if frame.truth.is_none() {
            return self.inner.detect(frame);
        }
        let replaced: Vec<usize> = self
            .classes
            .iter()
            .filter_map(|c| detection_class(*c))
            .collect();
        let mut detections = match replaced.len() {
            3 => Vec::new(),
            _ => self.inner.detect(frame)?,
        };
        detections.retain(|d| !replaced.contains(&d.class));
        for class in &self.classes {
            detections.extend(true_detections(frame, *class));
        }
        Ok(detections)
    }
}

/// The frame's true visible pixels of `class` as detections (score 1): one per pepper instance
/// for fruit and peduncles, one in all for stems (their pixels carry no instance), in instance
/// order. Empty for a frame without labels or a class no segmenter reports.
pub fn true_detections(frame: &RgbdFrame, class: PixelClass) -> Vec<Detection> {
    let (Some(truth), Some(detected)) = (frame.truth.as_ref(), detection_class(class)) else {
        return Vec::new();
    };
    let w = frame.intrinsics.width;
    let wanted = class as u8;
    let per_pepper = class != PixelClass::Stem;
    let key = |i: usize| if per_pepper { truth.instance[i] } else { 0 };
    let mut regions: BTreeMap<u16, PixelBox> = BTreeMap::new();
    for (i, _) in truth
        .class
        .iter()
        .enumerate()
        .filter(|(_, c)| **c == wanted)
    {
        let (x, y) = (i as u32 % w, i as u32 / w);
        let r = regions.entry(key(i)).or_insert(PixelBox {
            x0: x,
            y0: y,
            x1: x + 1,
            y1: y + 1,
        });
        *r = PixelBox {
            x0: r.x0.min(x),
            y0: r.y0.min(y),
            x1: r.x1.max(x + 1),
            y1: r.y1.max(y + 1),
        };
    }
    regions
        .into_iter()
        .map(|(instance, region)| {
            let data = (region.y0..region.y1)
                .flat_map(|y| (region.x0..region.x1).map(move |x| (y * w + x) as usize))
                .map(|i| (truth.class[i] == wanted && key(i) == instance) as u8)
                .collect();
            Detection {
                class: detected,
                score: 1.0,
                bbox: [
                    region.x0 as f32,
                    region.y0 as f32,
                    region.x1 as f32,
                    region.y1 as f32,
                ],
                mask: Mask { region, data },
            }
        })
        .collect()
}

/// The true stem and branch pixels of a simulated view as one detection, if it shows any.
pub fn true_stem_detection(view: &View) -> Option<Detection> {
    true_detections(&view.frame, PixelClass::Stem).pop()
}
