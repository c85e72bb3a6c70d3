//! The shipped segmentation model on held-out simulated frames (scenes and viewpoints it was not
//! trained on): recall of peppers at least half visible (half their silhouette, whatever hides
//! the rest: leaves, other fruit or the frame's edge), and of peduncles.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use nalgebra::Isometry3;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vader_core::camera::Intrinsics;
use vader_core::hal::PixelClass;
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE, STEM};
use vader_core::perception::{Models, Segmentation, Segmenter, SegmenterError};
use vader_core::scene::Pepper;
use vader_drivers::sim::dataset::{scene_config, viewpoint};
use vader_drivers::sim::render::RawFrame;
use vader_drivers::sim::{CameraRig, Scene, SimConfig, SimWorld};
use vader_testkit::segmenter;

fn pixels_of(raw: &RawFrame, class: PixelClass, instance: u32) -> Vec<usize> {
    let wanted = class as u32 | instance << 8;
    raw.label
        .iter()
        .enumerate()
        .filter(|(_, l)| **l == wanted)
        .map(|(i, _)| i)
        .collect()
}

/// The frame model, boxed for a [`Models`] set-up.
fn load() -> Box<dyn Segmenter> {
    Box::new(segmenter("pepper_seg.onnx", 2))
}

/// Pixels of a pepper's whole silhouette from a camera at `pose` with intrinsics `k`, as (inside
/// the frame, in all, with the parts beyond the frame's edges): "half visible" must count the part
/// the frame cuts off. The fruit is convex, so its silhouette is, row by row, the span between the
/// outermost projections of its surface; rows between sampled ones take their neighbours' span.
fn silhouette(pepper: &Pepper, pose: &Isometry3<f64>, k: &Intrinsics) -> (usize, usize) {
    let (w, h) = (k.width as i64, k.height as i64);
    // Rows from -h to 2h (the frame and a frame's height either side), as (min u, max u).
    let mut spans: Vec<Option<(i64, i64)>> = vec![None; 3 * h as usize];
    let (steps_eta, steps_omega) = (300, 600);
    for i in 0..=steps_eta {
        let eta = -FRAC_PI_2 + PI * i as f64 / steps_eta as f64;
        for j in 0..steps_omega {
            let omega = -PI + TAU * j as f64 / steps_omega as f64;
            let surface = pepper.pose * pepper.shape.surface_point(eta, omega);
            let Some(px) = k.project(&pose.inverse_transform_point(&surface)) else {
                continue;
            };
            let (u, row) = (px.x.floor() as i64, px.y.floor() as i64 + h);
            if (0..3 * h).contains(&row) {
                let span = &mut spans[row as usize];
                *span = Some(span.map_or((u, u), |(a, b)| (a.min(u), b.max(u))));
            }
        }
    }
    let rows: Vec<usize> = (0..spans.len()).filter(|&r| spans[r].is_some()).collect();
    let (Some(&first), Some(&last)) = (rows.first(), rows.last()) else {
        return (0, 0);
    };
    let (mut inside, mut whole) = (0, 0);
    let mut previous = spans[first].expect("a sampled row");
    for (row, span) in spans.iter().enumerate().take(last + 1).skip(first) {
        let (a, b) = match span {
            Some(s) => *s,
            None => previous,
        };
        previous = (a, b);
        whole += (b - a + 1) as usize;
        let v = row as i64 - h;
        if (0..h).contains(&v) {
            inside += (b.min(w - 1) - a.max(0) + 1).max(0) as usize;
        }
    }
    (inside, whole)
}

/// Recall of (peppers at least half visible, peduncles of at least 30 px), over `frames` frames.
/// What a model found on the held-out frames, as (found, there) pairs.
struct Recall {
    /// Peppers at least half visible, matched at mask IoU >= 0.5.
    fruit: (usize, usize),
    /// Peduncles with 30 pixels in view, matched at mask IoU >= 0.5.
    peduncles: (usize, usize),
    /// Stem and branch pixels inside a stem mask, of all stem pixels (a stem is one long
    /// instance that leaves cross, so pixels measure what the perceived plant gets).
    stem_pixels: (usize, usize),
    /// Stem-mask pixels that are stem in truth, of all stem-mask pixels.
    stem_precision: (usize, usize),
    /// Each counted peduncle, in frame order, and whether it was found: the same frames give
    /// the same list, so two set-ups compare peduncle by peduncle.
    peduncle_found: Vec<bool>,
}

fn share((found, there): (usize, usize)) -> f64 {
    found as f64 / there.max(1) as f64
}

fn recall(models: Models, frames: usize) -> Recall {
    let rig = vader_testkit::rig();
    let mut segmentation = Segmentation::new(models);
    let (fruit_class, peduncle_class) = (FRUIT, PEDUNCLE);
    let mut rng = Pcg64Mcg::seed_from_u64(7_000_001);
    let mut cameras: Option<CameraRig> = None;
    let mut out = Recall {
        fruit: (0, 0),
        peduncles: (0, 0),
        stem_pixels: (0, 0),
        stem_precision: (0, 0),
        peduncle_found: Vec::new(),
    };
    for index in 0..frames {
        let config = scene_config(&mut rng, index);
        let scene = Scene::generate(&config, rng.random::<u64>()).unwrap();
        let pose = viewpoint(&mut rng, &scene);
        let world = SimWorld::new(rig.clone(), scene, SimConfig::default()).unwrap();
        let cameras = match &mut cameras {
            Some(c) => c,
            None => cameras.insert(CameraRig::new(&world).unwrap()),
        };
        cameras.reload(&world);
        let raw = cameras.render_from(&world, &pose, 1).unwrap();
        let k = cameras.intrinsics();
        let found = segmentation
            .segment(&raw.colour, k.width, k.height)
            .unwrap();
        let overlap = |class: usize, pixels: &[usize]| {
            found.iter().filter(|d| d.class == class).any(|d| {
                let hit = pixels
                    .iter()
                    .filter(|&&i| d.mask.contains(i as u32 % k.width, i as u32 / k.width))
                    .count();
                let union = d.mask.area() + pixels.len() - hit;
                hit as f64 / union as f64 >= 0.5
            })
        };
        for instance in 1..=world.scene().peppers.len() as u32 {
            let visible = pixels_of(&raw, PixelClass::Pepper, instance);
            // Half visible: at least half the silhouette, whatever hides the rest (leaves, other
            // fruit, the frame's edge).
            let (in_frame, whole) =
                silhouette(&world.scene().peppers[instance as usize - 1], &pose, &k);
            if in_frame >= 400 && visible.len() * 2 >= whole {
                out.fruit.1 += 1;
                out.fruit.0 += overlap(fruit_class, &visible) as usize;
            }
            let stem = pixels_of(&raw, PixelClass::Peduncle, instance);
            if stem.len() >= 30 {
                let found = overlap(peduncle_class, &stem);
                out.peduncles.1 += 1;
                out.peduncles.0 += found as usize;
                out.peduncle_found.push(found);
            }
        }
        let is_stem = |i: usize| raw.label[i] & 0xff == PixelClass::Stem as u32;
        let stems: Vec<_> = found.iter().filter(|d| d.class == STEM).collect();
        let in_stem_mask = |i: usize| {
            stems
                .iter()
                .any(|d| d.mask.contains(i as u32 % k.width, i as u32 / k.width))
        };
        for i in 0..raw.label.len() {
            let (truth, predicted) = (is_stem(i), in_stem_mask(i));
            out.stem_pixels.1 += truth as usize;
            out.stem_pixels.0 += (truth && predicted) as usize;
            out.stem_precision.1 += predicted as usize;
            out.stem_precision.0 += (truth && predicted) as usize;
        }
    }
    out
}

#[test]
fn the_shipped_model_finds_the_visible_peppers() {
    let found = recall(Models::Single(load()), 40);
    let (fruit, peduncles) = (found.fruit, found.peduncles);
    let fruit_recall = share(fruit);
    eprintln!(
        "pepper recall {}/{} = {fruit_recall:.3}; peduncle recall {}/{} = {:.3} (mask IoU >= 0.5); \
         stem pixels found {:.3} of {}, stem masks {:.3} true",
        fruit.0,
        fruit.1,
        peduncles.0,
        peduncles.1,
        share(peduncles),
        share(found.stem_pixels),
        found.stem_pixels.1,
        share(found.stem_precision),
    );
    assert!(fruit.1 >= 40, "enough peppers in view ({})", fruit.1);
    // The target (measured 65/66 on these 40 frames, 125/126 on 80).
    assert!(fruit_recall >= 0.95, "pepper recall {fruit_recall}");
    // Regression floors for the perceived plant's input (measured 0.789 of stem pixels found
    // and 0.827 of stem-mask pixels true on these 40 frames; 0.791 and 0.831 on 80).
    assert!(
        share(found.stem_pixels) >= 0.7,
        "stem pixels found {:?}",
        found.stem_pixels
    );
    assert!(
        share(found.stem_precision) >= 0.75,
        "stem masks {:?}",
        found.stem_precision
    );
}

#[test]
fn the_two_model_set_up_finds_peduncles_on_crops() {
    let Recall {
        fruit,
        peduncles,
        peduncle_found,
        ..
    } = recall(
        Models::TwoStage {
            fruit: load(),
            // The crop stage's model: the two-class model the frame model was tuned from.
            peduncle: Box::new(segmenter("peduncle_seg.onnx", 2)),
        },
        20,
    );
    let peduncle_recall = share(peduncles);
    eprintln!(
        "two-stage: pepper recall {}/{}; peduncle recall {}/{} = {peduncle_recall:.3}",
        fruit.0, fruit.1, peduncles.0, peduncles.1
    );
    // Regression floors (measured: pepper 27/27, peduncle 25/32; 119/148 on 80 frames): crops find nearly twice the
    // peduncles the whole frame does.
    assert!(fruit.0 as f64 >= 0.9 * fruit.1 as f64);
    assert!(
        peduncle_recall >= 0.75,
        "peduncle recall on crops {peduncle_recall}"
    );
    // Peduncle by peduncle on the same frames: most the frame model misses are found on their
    // crop (measured: 9 of the frame model's 15 misses on these 20 frames).
    let alone = recall(Models::Single(load()), 20).peduncle_found;
    assert_eq!(alone.len(), peduncle_found.len(), "the same frames");
    let missed = alone.iter().filter(|found| !**found).count();
    let rescued = alone
        .iter()
        .zip(&peduncle_found)
        .filter(|(alone, crop)| !**alone && **crop)
        .count();
    eprintln!("the frame model misses {missed} peduncles; the crops find {rescued} of them");
    assert!(
        rescued * 2 > missed,
        "the crops found {rescued} of the {missed} peduncles the frame model missed"
    );
}

#[test]
fn the_model_describes_itself_and_refuses_bad_images() {
    let mut model = load();
    let info = model.info().clone();
    assert_eq!(info.names, ["pepper", "peduncle", "stem"]);
    let crops = segmenter("peduncle_seg.onnx", 1);
    assert_eq!(crops.info().names, ["pepper", "peduncle"]);
    assert_eq!((info.input_width, info.input_height), (320, 320));
    let options = vader_core::perception::DecodeOptions::default();
    let err = model.segment(&[0u8; 100], 848, 480, &options).unwrap_err();
    assert!(
        matches!(
            err,
            SegmenterError::Image {
                bytes: 100,
                width: 848,
                height: 480
            }
        ),
        "{err}"
    );
    assert!(matches!(
        model.segment(&[], 0, 0, &options),
        Err(SegmenterError::Image { .. })
    ));
    // Any image size letterboxes: a grey square has no fruit.
    let grey = vec![128u8; 200 * 150 * 3];
    assert!(
        model
            .segment(&grey, 200, 150, &options)
            .unwrap()
            .iter()
            .all(|d| d.score < 0.5)
    );
}
