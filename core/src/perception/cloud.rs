//! Point clouds from masked depth: erode the mask (its edge pixels mix fruit and background
//! depth), back-project with the intrinsics, move into the platform frame with the camera pose,
//! voxel-downsample, and drop statistical outliers.
//!
//! The clouds here are small (a fruit after a 4 mm voxel grid is a few hundred points), so the
//! outlier filter's neighbour search is a brute-force scan, faster at this size than building a
//! k-d tree.

use std::collections::BTreeMap;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::yolo::Mask;
use crate::hal::RgbdFrame;

/// Cloud filtering settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CloudOptions {
    /// Mask erosion radius, px.
    pub erosion_px: u32,
    /// Voxel edge, m (the paper used 0.01; 4 mm keeps the curvature a 5 mm pose needs).
    pub voxel: f64,
    /// Neighbours per point of the outlier filter.
    pub outlier_neighbours: usize,
    /// Points whose mean neighbour distance exceeds the mean by this many standard deviations
    /// are dropped.
    pub outlier_sigma: f64,
}

impl Default for CloudOptions {
    fn default() -> Self {
        CloudOptions {
            erosion_px: 2,
            voxel: 0.004,
            outlier_neighbours: 20,
            outlier_sigma: 2.0,
        }
    }
}

/// The mask shrunk by `radius` pixels (a pixel stays if its whole square neighbourhood is inside).
/// Separable, and each pass in one sweep: a pixel stays when the run of inside pixels ending
/// `radius` past it, along the row and then down the column, is a whole neighbourhood long.
pub fn erode(mask: &Mask, radius: u32) -> Mask {
    if radius == 0 {
        return mask.clone();
    }
    let r = mask.region;
    let (w, h) = (r.width() as usize, r.height() as usize);
    let rad = radius as usize;
    let span = 2 * rad + 1;
    let mut data = vec![0u8; mask.data.len()];
    if w < span || h < span {
        return Mask { region: r, data };
    }
    let mut rows = vec![0u8; mask.data.len()];
    for (from, to) in mask.data.chunks_exact(w).zip(rows.chunks_exact_mut(w)) {
        let mut run = 0;
        for (x, &inside) in from.iter().enumerate() {
            run = if inside != 0 { run + 1 } else { 0 };
            if run >= span {
                to[x - rad] = 1;
            }
        }
    }
    // Down every column at once, a row at a time.
    let mut runs = vec![0usize; w];
    for (y, row) in rows.chunks_exact(w).enumerate() {
        for (run, &inside) in runs.iter_mut().zip(row) {
            *run = if inside != 0 { *run + 1 } else { 0 };
        }
        if y + 1 >= span {
            let out = &mut data[(y - rad) * w..(y - rad + 1) * w];
            for (o, &run) in out.iter_mut().zip(&runs) {
                *o = (run >= span) as u8;
            }
        }
    }
    Mask { region: r, data }
}

/// Platform-frame points of the mask's pixels that have depth.
pub fn back_project(frame: &RgbdFrame, mask: &Mask) -> Vec<Point3<f64>> {
    let k = &frame.intrinsics;
    mask.pixels()
        .filter(|&(x, y)| x < k.width && y < k.height)
        .filter_map(|(x, y)| {
            let z = frame.depth_at(x, y)?;
            Some(frame.camera_pose * k.back_project(x as f64, y as f64, z))
        })
        .filter(|p| p.coords.iter().all(|v| v.is_finite()))
        .collect()
}

/// One point per occupied voxel of edge `voxel`: the centroid of the points in it, in voxel order.
pub fn voxel_downsample(points: &[Point3<f64>], voxel: f64) -> Vec<Point3<f64>> {
    if voxel <= 0.0 {
        return points.to_vec();
    }
    let mut cells: BTreeMap<(i64, i64, i64), (Point3<f64>, usize)> = BTreeMap::new();
    for p in points {
        let key = (
            (p.x / voxel).floor() as i64,
            (p.y / voxel).floor() as i64,
            (p.z / voxel).floor() as i64,
        );
        let cell = cells.entry(key).or_insert((Point3::origin(), 0));
        cell.0.coords += p.coords;
        cell.1 += 1;
    }
    cells
        .values()
        .map(|(sum, n)| Point3::from(sum.coords / *n as f64))
        .collect()
}

/// Drops points whose mean distance to their `k` nearest neighbours is more than `sigma`
/// standard deviations above the cloud's mean (PCL's statistical outlier removal).
pub fn remove_outliers(points: &[Point3<f64>], k: usize, sigma: f64) -> Vec<Point3<f64>> {
    if points.len() <= k + 1 || k == 0 {
        return points.to_vec();
    }
    let mut distances = vec![0.0; points.len()];
    let mut nearest = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        nearest.clear();
        nearest.extend(
            points
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, q)| (q - p).norm_squared()),
        );
        nearest.select_nth_unstable_by(k - 1, f64::total_cmp);
        distances[i] = nearest[..k].iter().map(|d| d.sqrt()).sum::<f64>() / k as f64;
    }
    let n = distances.len() as f64;
    let mean = distances.iter().sum::<f64>() / n;
    let std = (distances.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n).sqrt();
    let limit = mean + sigma * std;
    points
        .iter()
        .zip(&distances)
        .filter(|(_, d)| **d <= limit)
        .map(|(p, _)| *p)
        .collect()
}

/// The filtered platform-frame cloud of one mask: erode, back-project, downsample, de-noise.
pub fn mask_cloud(frame: &RgbdFrame, mask: &Mask, options: &CloudOptions) -> Vec<Point3<f64>> {
    let eroded = erode(mask, options.erosion_px);
    let raw = back_project(frame, &eroded);
    let sparse = voxel_downsample(&raw, options.voxel);
    remove_outliers(&sparse, options.outlier_neighbours, options.outlier_sigma)
}

/// Mean of a cloud, `None` when empty.
pub fn centroid(points: &[Point3<f64>]) -> Option<Point3<f64>> {
    (!points.is_empty()).then(|| {
        Point3::from(
            points
                .iter()
                .map(|p| p.coords)
                .sum::<nalgebra::Vector3<f64>>()
                / points.len() as f64,
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::PixelBox;

    #[test]
    fn erosion_matches_the_square_neighbourhood_rule_on_random_masks() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
        for _ in 0..40 {
            let (w, h) = (rng.random_range(1..30u32), rng.random_range(1..30u32));
            let region = PixelBox {
                x0: 3,
                y0: 7,
                x1: 3 + w,
                y1: 7 + h,
            };
            let fill = rng.random_range(0.5..0.98);
            let data = (0..w * h).map(|_| rng.random_bool(fill) as u8).collect();
            let mask = Mask { region, data };
            let radius = rng.random_range(1..4u32);
            let eroded = erode(&mask, radius);
            let rad = radius as i64;
            for y in region.y0..region.y1 {
                for x in region.x0..region.x1 {
                    let whole = (-rad..=rad).all(|dy| {
                        (-rad..=rad).all(|dx| {
                            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                            nx >= 0 && ny >= 0 && mask.contains(nx as u32, ny as u32)
                        })
                    });
                    assert_eq!(eroded.contains(x, y), whole, "({x}, {y}), radius {radius}");
                }
            }
        }
    }

    #[test]
    fn erosion_peels_the_border() {
        let region = PixelBox {
            x0: 10,
            y0: 10,
            x1: 20,
            y1: 18,
        };
        let mask = Mask {
            region,
            data: vec![1; 80],
        };
        let eroded = erode(&mask, 2);
        assert_eq!(eroded.area(), 6 * 4);
        assert!(eroded.contains(12, 12) && !eroded.contains(11, 12));
    }

    #[test]
    fn voxels_average_their_points_and_outliers_go() {
        let mut points: Vec<Point3<f64>> = (0..1000)
            .map(|i| {
                Point3::new(
                    (i % 10) as f64 * 0.001,
                    (i / 10 % 10) as f64 * 0.001,
                    (i / 100) as f64 * 0.001,
                )
            })
            .collect();
        let sparse = voxel_downsample(&points, 0.005);
        assert_eq!(sparse.len(), 8);
        assert!(
            sparse
                .iter()
                .any(|p| (p - Point3::new(0.002, 0.002, 0.002)).norm() < 1e-12)
        );
        points.push(Point3::new(0.5, 0.5, 0.5));
        let kept = remove_outliers(&points, 20, 2.0);
        assert_eq!(kept.len(), 1000);
        assert!(kept.iter().all(|p| p.x < 0.1));
    }
}
