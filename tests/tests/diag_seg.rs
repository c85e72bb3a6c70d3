//! The shipped segmentation model on held-out simulated frames (scenes and viewpoints it was not
//! trained on): recall of peppers at least half visible, and of peduncles.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vader_core::hal::PixelClass;
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE};
use vader_core::perception::{Models, Segmentation, Segmenter};
use vader_core::robot::Rig;
use vader_drivers::sim::dataset::{scene_config, viewpoint};
use vader_drivers::sim::render::RawFrame;
use vader_drivers::sim::{CameraRig, Scene, SimConfig, SimWorld};

const MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../assets/models/pepper_seg.onnx"
);

fn pixels_of(raw: &RawFrame, class: PixelClass, instance: u32) -> Vec<usize> {
    let wanted = class as u32 | instance << 8;
    raw.label
        .iter()
        .enumerate()
        .filter(|(_, l)| **l == wanted)
        .map(|(i, _)| i)
        .collect()
}

fn load() -> Segmenter {
    Segmenter::load(std::path::Path::new(MODEL), 2).unwrap()
}

/// Recall of (peppers at least half visible, peduncles of at least 30 px), over `frames` frames.
fn recall(models: Models, frames: usize) -> ((usize, usize), (usize, usize)) {
    let rig = Rig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/rig.toml")).unwrap();
    let mut segmentation = Segmentation {
        models,
        fruit_score: 0.05,
        peduncle_score: 0.25,
    };
    let (fruit_class, peduncle_class) = (FRUIT, PEDUNCLE);
    let mut rng = Pcg64Mcg::seed_from_u64(7_000_001);
    let mut cameras: Option<CameraRig> = None;
    let (mut fruit, mut peduncles) = ((0, 0), (0, 0));
    for index in 0..frames {
        let config = scene_config(&mut rng, index);
        let scene = Scene::generate(&config, rng.random::<u64>()).unwrap();
        let pose = viewpoint(&mut rng, &scene);
        let mut leafless = scene.clone();
        leafless.leaves.clear();
        let world = SimWorld::new(rig.clone(), scene, SimConfig::default()).unwrap();
        let bare = SimWorld::new(rig.clone(), leafless, SimConfig::default()).unwrap();
        let cameras = match &mut cameras {
            Some(c) => c,
            None => cameras.insert(CameraRig::new(&world).unwrap()),
        };
        cameras.reload(&bare);
        let unoccluded = cameras.render_from(&bare, &pose, 1).unwrap();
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
            let whole = pixels_of(&unoccluded, PixelClass::Pepper, instance).len();
            if whole >= 400 && visible.len() * 2 >= whole {
                fruit.1 += 1;
                let ok = overlap(fruit_class, &visible);
                fruit.0 += ok as usize;
                let best = found
                    .iter()
                    .filter(|d| d.class == fruit_class)
                    .map(|d| {
                        let hit = visible
                            .iter()
                            .filter(|&&i| d.mask.contains(i as u32 % k.width, i as u32 / k.width))
                            .count();
                        let union = d.mask.area() + visible.len() - hit;
                        (hit as f64 / union as f64, d.score)
                    })
                    .fold((0.0, 0.0f32), |a, b| if b.0 > a.0 { b } else { a });
                eprintln!(
                    "frame {index} inst {instance} px {} whole {whole} visfrac {:.2} bestIoU {:.2} score {:.2} {}",
                    visible.len(),
                    visible.len() as f64 / whole as f64,
                    best.0,
                    best.1,
                    if ok { "OK" } else { "MISS" }
                );
                if !ok {
                    image::RgbImage::from_raw(k.width, k.height, raw.colour.clone())
                        .unwrap()
                        .save(format!("/tmp/miss_{index}_{instance}.png"))
                        .unwrap();
                }
            }
            let stem = pixels_of(&raw, PixelClass::Peduncle, instance);
            if stem.len() >= 30 {
                peduncles.1 += 1;
                peduncles.0 += overlap(peduncle_class, &stem) as usize;
            }
        }
    }
    (fruit, peduncles)
}

#[test]
fn diag() {
    let (fruit, _) = recall(Models::Single(load()), 40);
    eprintln!("{:?}", fruit);
}
