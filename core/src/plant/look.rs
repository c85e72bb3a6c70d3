//! One camera's part of a look: checking the frame, turning its stem masks into platform-frame
//! points, and telling whether it sees through a cell.

use nalgebra::Point3;

use super::painted::standing_part;
use super::spill::without_spill;
use super::thin::thin_part;
use super::{PlantError, PlantOptions, StemView};
use crate::hal::RgbdFrame;
use crate::perception::cloud::erode;

/// Refuses a view the map cannot use: a depth buffer of the wrong size, a pose or depth scale
/// that is not finite, or stem masks covering more of the frame than a plant can.
pub(super) fn validate(view: &StemView<'_>, options: &PlantOptions) -> Result<(), PlantError> {
    let frame = view.frame;
    let k = &frame.intrinsics;
    let want = k.pixel_count();
    if frame.depth.len() != want {
        return Err(PlantError::FrameSize {
            camera: view.camera.to_string(),
            got: frame.depth.len(),
            want,
        });
    }
    let pose = frame.camera_pose.to_homogeneous();
    let usable = pose.iter().all(|v| v.is_finite())
        && frame.depth_scale.is_finite()
        && frame.depth_scale > 0.0
        && [k.fx, k.fy, k.cx, k.cy].iter().all(|v| v.is_finite())
        && k.fx > 0.0
        && k.fy > 0.0;
    if !usable {
        return Err(PlantError::NoPose {
            camera: view.camera.to_string(),
        });
    }
    let covered: usize = view.masks.iter().map(|m| m.area()).sum();
    let share = covered as f64 / want.max(1) as f64;
    if share > options.max_stem_share {
        return Err(PlantError::ImplausibleMask {
            camera: view.camera.to_string(),
            share: share * 100.0,
        });
    }
    Ok(())
}

/// Pixel (x, y) as the frame's indices, if it lies in the frame (walks and windows step past
/// its edges).
pub(super) fn in_frame(frame: &RgbdFrame, x: i64, y: i64) -> Option<(u32, u32)> {
    let k = &frame.intrinsics;
    (x >= 0 && y >= 0 && x < k.width as i64 && y < k.height as i64).then_some((x as u32, y as u32))
}

/// Depth at (x, y) in metres, if the pixel is in the frame and has a reading.
fn depth(frame: &RgbdFrame, x: i64, y: i64) -> Option<f64> {
    in_frame(frame, x, y).and_then(|(x, y)| frame.depth_at(x, y))
}

/// Calls `point` with every platform-frame point a view's stem pixels give: the masks without
/// their regions too wide for a stem, without what they spill onto behind or in front of the
/// stem ([`without_spill`]) and without the strips painted on a surface ([`standing_part`]),
/// eroded,
/// pixels without depth, beyond `max_range` or on a depth edge dropped, and each surface point
/// repeated behind itself along the ray, a cell at a time, for the stem's assumed thickness.
/// Returns the number of pixels used.
pub(super) fn stem_points(
    view: &StemView<'_>,
    options: &PlantOptions,
    mut point: impl FnMut(Point3<f64>),
) -> usize {
    let frame = view.frame;
    let k = &frame.intrinsics;
    let behind = (options.thickness / options.cell).floor() as usize;
    let mut used = 0;
    for mask in view.masks {
        let thin = thin_part(mask, frame, options.max_stem_width);
        let own = without_spill(
            &thin,
            frame,
            options.max_stem_width / 2.0,
            options.edge_jump,
        );
        let standing = if options.painted_within > 0.0 {
            standing_part(&own, frame, options.max_stem_width, options.painted_within)
        } else {
            own
        };
        let eroded = erode(&standing, options.erosion_px);
        for (x, y) in eroded.pixels() {
            let (xi, yi) = (x as i64, y as i64);
            let Some(z) = depth(frame, xi, yi) else {
                continue;
            };
            if z > options.max_range {
                continue;
            }
            let on_edge = [(1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|(dx, dy)| {
                depth(frame, xi + dx, yi + dy).is_some_and(|n| (n - z).abs() > options.edge_jump)
            });
            if on_edge {
                continue;
            }
            used += 1;
            // Pixel indices are the projection's coordinates, as in `perception::cloud`.
            let ray = k.back_project(x as f64, y as f64, 1.0).coords;
            for step in 0..=behind {
                let along = z + step as f64 * options.cell;
                point(frame.camera_pose * Point3::from(ray * along));
            }
        }
    }
    used
}

/// Whether the view sees through the cell centred at `centre`: the cell lies in the frame, in
/// front of the camera and within range, and every sampled pixel of its footprint reads depth
/// at least `see_through` beyond it. A pixel without a reading says nothing, so it keeps the cell.
pub(super) fn sees_through(
    view: &StemView<'_>,
    centre: &Point3<f64>,
    options: &PlantOptions,
) -> bool {
    let frame = view.frame;
    let k = &frame.intrinsics;
    let local = frame.camera_pose.inverse_transform_point(centre);
    if local.z <= 0.0 || local.z > options.max_range {
        return false;
    }
    let Some(pixel) = k.project(&local) else {
        return false;
    };
    // The footprint of the cell's inscribed sphere, sampled on a 3 x 3 grid.
    let radius = (k.fx * options.cell / 2.0 / local.z).max(1.0);
    let beyond = local.z + options.see_through;
    for dy in [-1.0, 0.0, 1.0] {
        for dx in [-1.0, 0.0, 1.0] {
            let x = (pixel.x + dx * radius).round() as i64;
            let y = (pixel.y + dy * radius).round() as i64;
            match depth(frame, x, y) {
                Some(d) if d >= beyond => {}
                _ => return false,
            }
        }
    }
    true
}
