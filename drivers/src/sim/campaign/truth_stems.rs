//! A measuring aid for campaigns, never the default: the real pipeline with the simulator's
//! own stem labels standing in for a segmenter's stem class.
//!
//! The perceived plant ([`vader_core::plant`]) needs stem masks, and the shipped model does not
//! find stems yet. [`TruthStems`] runs the real perceiver and adds, to each view, one stem
//! detection covering the frame's true stem and branch pixels, exactly as a perfect stem class
//! would report them; everything after that (depth back-projection with the D405's noise, the
//! self-filter, clearing, keep-outs, planning) is the product path. It measures what the plant
//! model gives once a model sees stems, and campaign reports say when it was on.

use std::sync::Arc;

use vader_core::camera::PixelBox;
use vader_core::hal::PixelClass;
use vader_core::harvest::{Perceiver, Perception, PerceptionError, Stage, View};
use vader_core::perception::segmentation::STEM;
use vader_core::perception::{Detection, Mask};

/// A perceiver whose views gain the frames' true stem pixels as a stem detection.
pub struct TruthStems {
    inner: Box<dyn Perceiver>,
}

impl TruthStems {
    /// Wraps `inner` (a camera perceiver on simulated cameras).
    pub fn new(inner: Box<dyn Perceiver>) -> TruthStems {
        TruthStems { inner }
    }
}

/// The true stem and branch pixels of a simulated view as one detection, if it shows any.
pub fn true_stem_detection(view: &View) -> Option<Detection> {
    let truth = view.frame.truth.as_ref()?;
    let w = view.frame.intrinsics.width;
    let stem = PixelClass::Stem as u8;
    let mut region = PixelBox {
        x0: u32::MAX,
        y0: u32::MAX,
        x1: 0,
        y1: 0,
    };
    for (i, _) in truth.class.iter().enumerate().filter(|(_, c)| **c == stem) {
        let (x, y) = (i as u32 % w, i as u32 / w);
        region = PixelBox {
            x0: region.x0.min(x),
            y0: region.y0.min(y),
            x1: region.x1.max(x + 1),
            y1: region.y1.max(y + 1),
        };
    }
    if region.x1 <= region.x0 {
        return None;
    }
    let data = (region.y0..region.y1)
        .flat_map(|y| (region.x0..region.x1).map(move |x| (x, y)))
        .map(|(x, y)| (truth.class[(y * w + x) as usize] == stem) as u8)
        .collect();
    Some(Detection {
        class: STEM,
        score: 1.0,
        bbox: [
            region.x0 as f32,
            region.y0 as f32,
            region.x1 as f32,
            region.y1 as f32,
        ],
        mask: Mask { region, data },
    })
}

impl Perceiver for TruthStems {
    fn perceive(&mut self, stage: Stage) -> Result<Perception, PerceptionError> {
        let mut perception = self.inner.perceive(stage)?;
        for view in &mut perception.views {
            if let Some(stems) = true_stem_detection(view) {
                let mut with = View::clone(view);
                with.detections.push(stems);
                *view = Arc::new(with);
            }
        }
        Ok(perception)
    }
}
