//! Instance masks to ultralytics segmentation polygons: border following (imageproc's
//! Suzuki-Abe contours), Douglas-Peucker simplification, and the joining of an instance split
//! into several pieces (by an occluding leaf) into one polygon, as ultralytics' own converter does.

use image::GrayImage;
use imageproc::contours::{BorderType, find_contours};
use imageproc::geometry::approximate_polygon_dp;
use imageproc::point::Point;
use vader_core::camera::PixelBox;

/// A polygon in pixel coordinates.
pub type Polygon = Vec<[f64; 2]>;

/// Douglas-Peucker tolerance, px: well under the label noise of a hand-drawn polygon.
const SIMPLIFY_PX: f64 = 1.0;

/// The outline of the pixels where `inside(column, row)` holds within `region`, in image pixel
/// coordinates; pieces smaller than `min_area` pixels are ignored. `None` when nothing is left.
pub fn mask_polygon(
    region: PixelBox,
    min_area: usize,
    inside: impl Fn(u32, u32) -> bool,
) -> Option<Polygon> {
    let mut pieces = mask_pieces(region, min_area, inside).into_iter();
    let first = pieces.next()?;
    Some(pieces.fold(first, join))
}

/// Each separate piece of the pixels where `inside(column, row)` holds within `region`, as its
/// own outline in image pixel coordinates, largest first; pieces smaller than `min_area` pixels
/// are left out. Stems and branches are labelled this way: every visible stretch is an instance.
pub fn mask_pieces(
    region: PixelBox,
    min_area: usize,
    inside: impl Fn(u32, u32) -> bool,
) -> Vec<Polygon> {
    let mut mask = GrayImage::new(region.width(), region.height());
    for (x, y, p) in mask.enumerate_pixels_mut() {
        if inside(region.x0 + x, region.y0 + y) {
            p.0[0] = 255;
        }
    }
    let mut pieces: Vec<(f64, Polygon)> = find_contours::<i32>(&mask)
        .into_iter()
        .filter(|c| c.border_type == BorderType::Outer && c.points.len() >= 3)
        .map(|c| {
            let simple = approximate_polygon_dp(&c.points, SIMPLIFY_PX, true);
            let polygon: Polygon = simple
                .iter()
                .map(|p: &Point<i32>| {
                    [
                        (p.x as u32 + region.x0) as f64,
                        (p.y as u32 + region.y0) as f64,
                    ]
                })
                .collect();
            // The border runs through pixel centres: the enclosed area is short by about half
            // the perimeter, so count the border pixels in.
            (area(&polygon) + c.points.len() as f64 / 2.0, polygon)
        })
        .filter(|(a, p)| *a >= min_area as f64 && p.len() >= 3)
        .collect();
    pieces.sort_by(|a, b| b.0.total_cmp(&a.0));
    pieces.into_iter().map(|(_, p)| p).collect()
}

/// Shoelace area of a closed polygon, px².
pub fn area(polygon: &[[f64; 2]]) -> f64 {
    let n = polygon.len();
    (0..n)
        .map(|i| {
            let (a, b) = (polygon[i], polygon[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        .abs()
        / 2.0
}

/// One polygon tracing `a`, then a zero-width bridge from `a`'s vertex nearest `b` to `b`, all of
/// `b`, and back.
fn join(a: Polygon, b: Polygon) -> Polygon {
    let distance = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    let mut best = (0, 0, f64::INFINITY);
    for (i, p) in a.iter().enumerate() {
        for (j, q) in b.iter().enumerate() {
            let d = distance(*p, *q);
            if d < best.2 {
                best = (i, j, d);
            }
        }
    }
    let (i, j, _) = best;
    let mut out = Vec::with_capacity(a.len() + b.len() + 2);
    out.extend_from_slice(&a[..=i]);
    out.extend(b[j..].iter().chain(&b[..=j]));
    out.extend_from_slice(&a[i..]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn whole(w: u32, h: u32) -> PixelBox {
        PixelBox {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        }
    }

    #[test]
    fn a_rectangle_becomes_its_four_corners() {
        let p = mask_polygon(whole(40, 30), 1, |x, y| {
            (10..20).contains(&x) && (5..25).contains(&y)
        })
        .unwrap();
        assert_eq!(p.len(), 4, "{p:?}");
        for corner in [[10.0, 5.0], [19.0, 5.0], [19.0, 24.0], [10.0, 24.0]] {
            assert!(p.contains(&corner), "{p:?}");
        }
    }

    #[test]
    fn a_disc_outline_has_the_disc_area() {
        let p = mask_polygon(whole(100, 100), 1, |x, y| {
            (x as f64 - 50.0).hypot(y as f64 - 50.0) < 20.0
        })
        .unwrap();
        let a = area(&p);
        let disc = std::f64::consts::PI * 400.0;
        assert!((a - disc).abs() / disc < 0.1, "area {a} vs {disc}");
        assert!(
            p.iter()
                .all(|q| ((q[0] - 50.0).hypot(q[1] - 50.0) - 19.5).abs() < 1.6)
        );
    }

    #[test]
    fn split_pieces_join_into_one_polygon_and_specks_are_dropped() {
        let left = |x: u32, y: u32| (5..15).contains(&x) && (5..15).contains(&y);
        let right = |x: u32, y: u32| (25..35).contains(&x) && (5..15).contains(&y);
        let speck = |x: u32, y: u32| x == 38 && y == 28;
        let p = mask_polygon(whole(40, 30), 4, |x, y| {
            left(x, y) || right(x, y) || speck(x, y)
        })
        .unwrap();
        assert_eq!(p.len(), 4 + 4 + 2, "both squares, one bridge: {p:?}");
        assert!(!p.contains(&[38.0, 28.0]));
        assert!(mask_polygon(whole(40, 30), 4, speck).is_none());
    }

    #[test]
    fn a_region_offsets_the_coordinates() {
        let region = PixelBox {
            x0: 100,
            y0: 50,
            x1: 140,
            y1: 80,
        };
        let p = mask_polygon(region, 1, |x, y| {
            (110..120).contains(&x) && (55..65).contains(&y)
        })
        .unwrap();
        assert!(
            p.contains(&[110.0, 55.0]) && p.contains(&[119.0, 64.0]),
            "{p:?}"
        );
    }
}
