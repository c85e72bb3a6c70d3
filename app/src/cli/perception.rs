//! `vader fit`: perception tools on files.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use nalgebra::{Unit, Vector3};
use serde_json::json;
use vader_core::perception::cloud::centroid;
use vader_core::perception::fit::{Cost, FitOptions, fit};
use vader_core::perception::ply::read_points;
use vader_core::perception::pose::coarse_frame;

use super::exit;

/// The fit's data term on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum CostArg {
    /// Radial distance to the surface (the default: more accurate on one-sided views).
    Radial,
    /// The paper's Solina-Bajcsy residual.
    Solina,
}

/// Fits a superellipsoid to a PLY cloud and prints the result as JSON.
pub fn fit_cloud(
    cloud: &Path,
    axis_hint: Option<&[f64]>,
    cost: CostArg,
    out: &mut dyn Write,
) -> Result<i32> {
    let points = read_points(cloud)?;
    let hint = match axis_hint {
        None => Vector3::z_axis(),
        Some([x, y, z]) => Unit::try_new(Vector3::new(*x, *y, *z), 1e-9)
            .filter(|v| v.iter().all(|c| c.is_finite()))
            .context("--axis-hint must be a finite, non-zero vector")?,
        Some(other) => bail!(
            "--axis-hint needs 3 comma-separated values, got {}",
            other.len()
        ),
    };
    let start = coarse_frame(
        &centroid(&points).expect("read_points returns points"),
        &hint,
    );
    let options = FitOptions {
        cost: match cost {
            CostArg::Radial => Cost::Radial,
            CostArg::Solina => Cost::Solina,
        },
        ..FitOptions::default()
    };
    let started = std::time::Instant::now();
    let Some(result) = fit(&points, &start, &options) else {
        writeln!(
            out,
            "{}",
            json!({ "error": "too few finite points to fit", "points": points.len() })
        )?;
        return Ok(exit::NEGATIVE);
    };
    let elapsed = started.elapsed();
    let q = result.pose.rotation;
    let axis = q * Vector3::z();
    let report = json!({
        "center": result.pose.translation.vector.as_slice(),
        "axes": [result.shape.a, result.shape.b, result.shape.c],
        "exponents": [result.shape.e1, result.shape.e2],
        "rotation": { "quaternion_xyzw": [q.i, q.j, q.k, q.w] },
        "axis": axis.as_slice(),
        "cost": format!("{cost:?}").to_lowercase(),
        "points": points.len(),
        "rms_distance": result.rms_distance,
        "iterations": result.iterations,
        "time_ms": elapsed.as_secs_f64() * 1e3,
    });
    writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
    Ok(exit::OK)
}

/// The shipped segmentation model (pepper, peduncle and stem on the frame).
pub fn default_model() -> std::path::PathBuf {
    super::shipped("assets/models/pepper_seg.onnx")
}

/// The shipped model of the crop stage: the two-class model the shipped one was fine-tuned
/// from, which finds more peduncles on crops (see the README's model table).
pub fn default_peduncle_model() -> std::path::PathBuf {
    super::shipped("assets/models/peduncle_seg.onnx")
}

/// The crop stage's model: `peduncle_model` when given, else the shipped crop model when
/// `model` is the shipped one, else `model` itself (a model of one's own serves both stages).
pub fn crop_model(model: &Path, peduncle_model: Option<PathBuf>) -> PathBuf {
    peduncle_model.unwrap_or_else(|| {
        if model == default_model() {
            default_peduncle_model()
        } else {
            model.to_path_buf()
        }
    })
}

/// Overlay colours per class index (pepper red, peduncle blue, others yellow).
const TINTS: [[u8; 3]; 3] = [[230, 40, 40], [40, 90, 240], [240, 220, 40]];

/// Runs segmentation (and, with depth, pose estimation in the camera's optical frame) on image
/// files; prints JSON and writes an overlay PNG.
pub fn detect(
    rig: &vader_core::robot::Rig,
    image_path: &Path,
    depth_path: Option<&Path>,
    model: &Path,
    peduncle_model: Option<&Path>,
    overlay: Option<&Path>,
    out: &mut dyn Write,
) -> Result<i32> {
    use vader_core::camera::Intrinsics;
    use vader_core::hal::RgbdFrame;
    use vader_core::perception::Segmentation;
    use vader_core::perception::pose::{Observation, PoseOptions, estimate};
    use vader_core::perception::segmentation::{FRUIT, PEDUNCLE};

    let rgb = image::open(image_path)
        .with_context(|| format!("cannot read {}", image_path.display()))?
        .to_rgb8();
    let (width, height) = rgb.dimensions();
    let models = vader_drivers::onnx::load_models(model, peduncle_model, 2)?;
    let mut segmentation = Segmentation::new(models);
    let started = std::time::Instant::now();
    let detections = segmentation.segment(rgb.as_raw(), width, height)?;
    let segment_ms = started.elapsed().as_secs_f64() * 1e3;

    let peppers = match depth_path {
        None => Vec::new(),
        Some(path) => {
            let depth = image::open(path)
                .with_context(|| format!("cannot read {}", path.display()))?
                .to_luma16();
            if depth.dimensions() != (width, height) {
                bail!(
                    "{}: depth is {}x{}, the image {width}x{height}",
                    path.display(),
                    depth.width(),
                    depth.height()
                );
            }
            let camera = &rig.config.camera;
            let intrinsics = Intrinsics {
                width,
                height,
                ..Intrinsics::from(camera)
            };
            let frame = RgbdFrame {
                stamp: 0.0,
                intrinsics,
                colour: rgb.as_raw().clone(),
                depth: depth.into_raw(),
                depth_scale: camera.depth_scale,
                camera_pose: nalgebra::Isometry3::identity(),
                truth: None,
            };
            let observations = [Observation {
                frame: &frame,
                detections: &detections,
                fruit_class: FRUIT,
                peduncle_class: PEDUNCLE,
            }];
            estimate(&observations, &PoseOptions::default())
        }
    };

    let mut canvas = rgb.clone();
    for d in &detections {
        let tint = TINTS[d.class.min(TINTS.len() - 1)];
        for (x, y) in d.mask.pixels() {
            let p = canvas.get_pixel_mut(x, y);
            for (channel, t) in p.0.iter_mut().zip(tint) {
                *channel = ((*channel as u16 + t as u16) / 2) as u8;
            }
        }
        let [x0, y0, x1, y1] = d.bbox;
        let rect = imageproc::rect::Rect::at(x0 as i32, y0 as i32)
            .of_size(((x1 - x0) as u32).max(1), ((y1 - y0) as u32).max(1));
        imageproc::drawing::draw_hollow_rect_mut(&mut canvas, rect, image::Rgb(tint));
    }
    let overlay = overlay
        .map(Path::to_path_buf)
        .unwrap_or_else(|| image_path.with_extension("overlay.png"));
    canvas
        .save(&overlay)
        .with_context(|| format!("cannot write {}", overlay.display()))?;

    let report = json!({
        "image": image_path.display().to_string(),
        "model": model.display().to_string(),
        "peduncle_model": peduncle_model.map(|p| p.display().to_string()),
        "size": [width, height],
        "segmentation_ms": segment_ms,
        "overlay": overlay.display().to_string(),
        "detections": detections.iter().map(|d| json!({
            "class": if d.class == FRUIT { "pepper" } else { "peduncle" },
            "score": d.score,
            "box": d.bbox,
            "mask_pixels": d.mask.area(),
        })).collect::<Vec<_>>(),
        "frame": if depth_path.is_some() { "camera optical frame (z forward, x right, y down), m" } else { "none: no depth given" },
        "peppers": peppers.iter().map(|p| json!({
            "centre": p.centre.coords.as_slice(),
            "axis": p.axis.as_slice(),
            "cut_point": p.cut_point.map(|c| c.coords.as_slice().to_vec()),
            "source": format!("{:?}", p.source),
            "quality": p.quality,
            "points": p.points,
        })).collect::<Vec<_>>(),
    });
    writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
    Ok(exit::OK)
}
