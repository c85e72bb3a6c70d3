//! Segmentation dataset export: rendered palm-camera views of random scenes with ultralytics YOLO
//! segmentation labels, in the two layouts of the VADER dataset and one for a single model:
//!
//! - `coarse/`: whole frames, one class (pepper), for the fruit model;
//! - `fine/`: crops around each fruit (its box grown by 0.6 x its larger side, as the pipeline
//!   crops), three classes (pepper, peduncle, stem), for the peduncle model;
//! - `full/`: whole frames, the same three classes, for one model that finds fruit, peduncles
//!   and the plant's stems and branches at once.
//!
//! Stems and branches carry no instance of their own in the simulator's labels: each separate
//! visible stretch of them is one `stem` instance (a branch hidden in its middle by a leaf is two).
//!
//! Each layout has `images/{train,val}`, `labels/{train,val}` and a `data.yaml`; `manifest.toml`
//! records every image's scene seed, lighting and camera pose so any image can be re-rendered.

pub mod polygon;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::Serialize;
use thiserror::Error;
use vader_core::camera::{Intrinsics, PixelBox, look_at};
use vader_core::hal::PixelClass;
use vader_core::robot::Rig;

use super::camera::CameraRig;
use super::render::{RawFrame, RenderError};
use super::world::SimWorld;
use super::{SimConfig, SimError};
use polygon::{Polygon, mask_pieces, mask_polygon};
use vader_core::scene::Lighting;
use vader_core::scene::{Scene, SceneConfig};

/// Every fifth image goes to the validation split.
const VAL_EVERY: usize = 5;
/// The fine layout's crop growth, as the pipeline crops for the peduncle model.
pub const FINE_CROP_GROWTH: f64 = 0.6;
/// Smallest labelled fruit, px (smaller ones are too occluded or far to label).
const MIN_FRUIT_PX: usize = 150;
/// Smallest labelled peduncle, px.
const MIN_PEDUNCLE_PX: usize = 20;
/// Smallest labelled stretch of stem or branch, px (slivers between leaves teach nothing).
const MIN_STEM_PX: usize = 40;
/// Class ids of the layouts that train the shipped model (`fine` and `full`).
const PEPPER_ID: usize = 0;
const PEDUNCLE_ID: usize = 1;
const STEM_ID: usize = 2;
/// Their class names, in id order.
const NAMES: [&str; 3] = ["pepper", "peduncle", "stem"];

/// What to export.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetOptions {
    /// Output folder (created; existing files of the same names are overwritten).
    pub out: PathBuf,
    /// Number of full frames.
    pub images: usize,
    /// Seed of the whole dataset.
    pub seed: u64,
}

/// What an export produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DatasetSummary {
    /// Full frames written (coarse layout; the full layout has the same frames).
    pub coarse_images: usize,
    /// Fruit crops written (fine layout).
    pub fine_images: usize,
    /// Fruit polygons written, all layouts.
    pub fruit_labels: usize,
    /// Peduncle polygons written (fine and full layouts).
    pub peduncle_labels: usize,
    /// Stem and branch polygons written (fine and full layouts).
    pub stem_labels: usize,
}

impl DatasetSummary {
    /// Counts one image's lines of a three-class layout, by class id.
    fn add_plant(&mut self, counts: [usize; 3]) {
        self.fruit_labels += counts[PEPPER_ID];
        self.peduncle_labels += counts[PEDUNCLE_ID];
        self.stem_labels += counts[STEM_ID];
    }
}

/// The export failed.
#[derive(Debug, Error)]
pub enum DatasetError {
    /// A file or folder could not be written.
    #[error("{path}: {error}")]
    Io {
        /// The file, as given.
        path: PathBuf,
        /// The OS error.
        error: std::io::Error,
    },
    /// An image could not be encoded.
    #[error("{path}: {error}")]
    Image {
        /// The file, as given.
        path: PathBuf,
        /// The encoder's error.
        error: image::ImageError,
    },
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The world could not be built.
    #[error(transparent)]
    World(#[from] SimError),
    /// A scene could not be generated.
    #[error(transparent)]
    Scene(#[from] vader_core::scene::SceneError),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
    move |error| DatasetError::Io {
        path: path.to_path_buf(),
        error,
    }
}

/// One image's provenance in `manifest.toml`.
#[derive(Debug, Serialize)]
struct ManifestEntry {
    name: String,
    split: &'static str,
    scene_seed: u64,
    lighting: Lighting,
    peppers: usize,
    camera_pose: Isometry3<f64>,
}

#[derive(Debug, Serialize)]
struct Manifest {
    seed: u64,
    images: Vec<ManifestEntry>,
}

/// The scene of image `index`: 1 to 5 peppers, varied foliage and occlusion, the lighting
/// conditions in turn.
pub fn scene_config(rng: &mut Pcg64Mcg, index: usize) -> SceneConfig {
    SceneConfig {
        peppers: rng.random_range(1..=5),
        leaves_per_plant: rng.random_range(6..=24),
        occlusion: rng.random_range(0.0..0.7),
        lighting: Lighting::ALL[index % Lighting::ALL.len()],
        min_separation: 0.1,
        ..SceneConfig::default()
    }
}

/// A palm-camera viewpoint on one of the scene's fruit: 15 to 45 cm away on the robot's side,
/// up to 40 degrees around and -20 to +35 degrees above it, aimed within a few centimetres of the
/// fruit and rolled as a wrist would.
pub fn viewpoint(rng: &mut Pcg64Mcg, scene: &Scene) -> Isometry3<f64> {
    loop {
        let target = scene.peppers[rng.random_range(0..scene.peppers.len())].centre();
        let distance = rng.random_range(0.15..0.45);
        let azimuth = std::f64::consts::PI + rng.random_range(-0.7..0.7);
        let elevation: f64 = rng.random_range(-0.35..0.6);
        let offset = Vector3::new(
            azimuth.cos() * elevation.cos(),
            azimuth.sin() * elevation.cos(),
            elevation.sin(),
        ) * distance;
        let aim = target + Vector3::from_fn(|_, _| rng.random_range(-0.03..0.03));
        let roll = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rng.random_range(-0.5..0.5));
        if let Some(pose) = look_at(&(target + offset), &aim, &Vector3::z()) {
            return pose
                * roll.inverse()
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-0.4..0.4));
        }
    }
}

/// Bounding box of a pepper's fruit pixels, if any.
fn fruit_box(raw: &RawFrame, intrinsics: &Intrinsics, instance: u32) -> Option<(PixelBox, usize)> {
    let w = intrinsics.width;
    let mut b = PixelBox {
        x0: u32::MAX,
        y0: u32::MAX,
        x1: 0,
        y1: 0,
    };
    let mut count = 0;
    for (i, label) in raw.label.iter().enumerate() {
        if *label == PixelClass::Pepper as u32 | instance << 8 {
            let (x, y) = (i as u32 % w, i as u32 / w);
            b = PixelBox {
                x0: b.x0.min(x),
                y0: b.y0.min(y),
                x1: b.x1.max(x + 1),
                y1: b.y1.max(y + 1),
            };
            count += 1;
        }
    }
    (count > 0).then_some((b, count))
}

/// Which classes a layout labels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Labels {
    /// Pepper only (`coarse`).
    Fruit,
    /// Pepper, peduncle and stem (`fine`, `full`).
    Plant,
}

/// YOLO label lines for every pepper's fruit (and, for [`Labels::Plant`], its peduncle, and each
/// visible stretch of stem or branch) in `region`, and how many lines of each class id.
fn label_lines(
    raw: &RawFrame,
    intrinsics: &Intrinsics,
    region: PixelBox,
    instances: u32,
    labels: Labels,
) -> (String, [usize; 3]) {
    let mut text = String::new();
    let mut counts = [0; 3];
    let w = intrinsics.width;
    let at = |x: u32, y: u32| raw.label[(y * w + x) as usize];
    let pepper_parts: &[_] = match labels {
        Labels::Fruit => &[(PEPPER_ID, PixelClass::Pepper, MIN_FRUIT_PX)],
        Labels::Plant => &[
            (PEPPER_ID, PixelClass::Pepper, MIN_FRUIT_PX),
            (PEDUNCLE_ID, PixelClass::Peduncle, MIN_PEDUNCLE_PX),
        ],
    };
    for instance in 1..=instances {
        for &(id, class, min_area) in pepper_parts {
            let wanted = class as u32 | instance << 8;
            if let Some(polygon) = mask_polygon(region, min_area, |x, y| at(x, y) == wanted) {
                write_line(&mut text, id, &polygon, region);
                counts[id] += 1;
            }
        }
    }
    if labels == Labels::Plant {
        let stem = PixelClass::Stem as u32;
        for polygon in mask_pieces(region, MIN_STEM_PX, |x, y| at(x, y) & 0xff == stem) {
            write_line(&mut text, STEM_ID, &polygon, region);
            counts[STEM_ID] += 1;
        }
    }
    (text, counts)
}

/// Appends one ultralytics segmentation label line: `class` and the polygon's points normalised
/// to `region` (the image, or the crop the label is for).
pub fn write_line(text: &mut String, class: usize, polygon: &Polygon, region: PixelBox) {
    let _ = write!(text, "{class}");
    let (w, h) = (region.width() as f64, region.height() as f64);
    for p in polygon {
        let _ = write!(
            text,
            " {:.6} {:.6}",
            (p[0] - region.x0 as f64 + 0.5) / w,
            (p[1] - region.y0 as f64 + 0.5) / h
        );
    }
    text.push('\n');
}

/// An ultralytics `data.yaml` for `images/{train,val}` with these class names, under a comment
/// saying where the data came from.
pub fn data_yaml(origin: &str, names: &[&str]) -> String {
    let mut s = format!(
        "# VADER {origin} segmentation dataset (ultralytics format)\npath: .\ntrain: images/train\nval: images/val\nnames:\n",
    );
    for (i, n) in names.iter().enumerate() {
        let _ = writeln!(s, "  {i}: {n}");
    }
    s
}

fn save_png(path: &Path, rgb: &[u8], width: u32, height: u32) -> Result<(), DatasetError> {
    image::save_buffer(path, rgb, width, height, image::ExtendedColorType::Rgb8).map_err(|error| {
        DatasetError::Image {
            path: path.to_path_buf(),
            error,
        }
    })
}

/// Renders and writes the dataset; `progress(done, total)` is called after each frame.
pub fn export(
    rig: &Rig,
    options: &DatasetOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<DatasetSummary, DatasetError> {
    let layouts = [
        ("coarse", &NAMES[..1]),
        ("fine", &NAMES[..]),
        ("full", &NAMES[..]),
    ];
    for (layout, names) in &layouts {
        for kind in ["images", "labels"] {
            for split in ["train", "val"] {
                let dir = options.out.join(layout).join(kind).join(split);
                std::fs::create_dir_all(&dir).map_err(io(&dir))?;
            }
        }
        let path = options.out.join(layout).join("data.yaml");
        std::fs::write(&path, data_yaml("simulated", names)).map_err(io(&path))?;
    }

    let mut rng = Pcg64Mcg::seed_from_u64(options.seed);
    let mut summary = DatasetSummary::default();
    let mut manifest = Manifest {
        seed: options.seed,
        images: Vec::new(),
    };
    let mut cameras: Option<CameraRig> = None;
    for index in 0..options.images {
        let config = scene_config(&mut rng, index);
        let scene_seed = rng.random::<u64>();
        let scene = Scene::generate(&config, scene_seed)?;
        let pose = viewpoint(&mut rng, &scene);
        let world = SimWorld::new(rig.clone(), scene, SimConfig::default())?;
        let cameras = match &mut cameras {
            Some(c) => {
                c.reload(&world);
                c
            }
            None => cameras.insert(CameraRig::new(&world)?),
        };
        let raw = cameras.render_from(&world, &pose, scene_seed)?;
        let intrinsics = cameras.intrinsics();
        let split = if index % VAL_EVERY == VAL_EVERY - 1 {
            "val"
        } else {
            "train"
        };
        let name = format!("{index:06}");
        let instances = world.scene().peppers.len() as u32;

        let whole = PixelBox {
            x0: 0,
            y0: 0,
            x1: intrinsics.width,
            y1: intrinsics.height,
        };
        let (coarse, counts) = label_lines(&raw, &intrinsics, whole, instances, Labels::Fruit);
        write_pair(
            &options.out.join("coarse"),
            split,
            &name,
            &raw.colour,
            intrinsics.width,
            intrinsics.height,
            &coarse,
        )?;
        summary.coarse_images += 1;
        summary.fruit_labels += counts[PEPPER_ID];
        let (full, counts) = label_lines(&raw, &intrinsics, whole, instances, Labels::Plant);
        write_pair(
            &options.out.join("full"),
            split,
            &name,
            &raw.colour,
            intrinsics.width,
            intrinsics.height,
            &full,
        )?;
        summary.add_plant(counts);

        for instance in 1..=instances {
            let Some((fruit, area)) = fruit_box(&raw, &intrinsics, instance) else {
                continue;
            };
            if area < MIN_FRUIT_PX {
                continue;
            }
            let region = fruit.grown(FINE_CROP_GROWTH, intrinsics.width, intrinsics.height);
            let (fine, counts) = label_lines(&raw, &intrinsics, region, instances, Labels::Plant);
            let pixels = region.crop_rgb(&raw.colour, intrinsics.width);
            write_pair(
                &options.out.join("fine"),
                split,
                &format!("{name}_{instance}"),
                &pixels,
                region.width(),
                region.height(),
                &fine,
            )?;
            summary.fine_images += 1;
            summary.add_plant(counts);
        }
        manifest.images.push(ManifestEntry {
            name,
            split,
            scene_seed,
            lighting: world.scene().config.lighting,
            peppers: instances as usize,
            camera_pose: pose,
        });
        progress(index + 1, options.images);
    }
    let path = options.out.join("manifest.toml");
    let text = toml::to_string(&manifest).expect("the manifest serialises");
    std::fs::write(&path, text).map_err(io(&path))?;
    Ok(summary)
}

fn write_pair(
    layout: &Path,
    split: &str,
    name: &str,
    rgb: &[u8],
    width: u32,
    height: u32,
    labels: &str,
) -> Result<(), DatasetError> {
    save_png(
        &layout
            .join("images")
            .join(split)
            .join(format!("{name}.png")),
        rgb,
        width,
        height,
    )?;
    let path = layout
        .join("labels")
        .join(split)
        .join(format!("{name}.txt"));
    std::fs::write(&path, labels).map_err(io(&path))
}
