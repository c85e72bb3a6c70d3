//! The part of a stem mask that stands free: without the strips the segmenter paints on a
//! surface. The segmenter takes a leaf's midrib or petiole, or a fruit's flank for
//! stem; those pixels read the depth of the leaf or fruit itself, and turned into
//! cells they stand right where the tools reach in (measured on crowded plants: every tenth cell
//! on a leaf, against none with the true stem masks, and a third more free candidates refused).
//!
//! A stem stands in front of what lies behind it, so the surface just past the mask's two edges
//! across the stem reads farther than the stem does; a strip painted on a leaf has the same
//! leaf on both sides, at its own depth. A pixel is painted on when, along the direction in
//! which the mask around it is narrowest (of the row, the column and the two diagonals), the
//! surface off the mask on both sides, carried across in a straight line (a leaf may slope),
//! passes within `within` of the pixel's depth, neither side being more than three times that
//! away. Each depth is a mean of three pixels (the pixel and its two neighbours along the
//! direction; the first three off the mask on each side), because the D405's noise alone (3 mm
//! at 0.4 m) would hide a 5 mm agreement in half the pixels. A stem touching a leaf behind it
//! is still kept: its surface lies at least its diameter in front of the leaf at the centre
//! line, and its edge pixels are eroded anyway.

use super::look::in_frame;
use crate::hal::RgbdFrame;
use crate::perception::yolo::Mask;

/// Directions searched, one pixel step each: the row, the column and the two diagonals.
const DIRECTIONS: [(i64, i64); 4] = [(1, 0), (0, 1), (1, 1), (1, -1)];

/// `mask` without the pixels painted on a surface (see the module doc), the mask being searched
/// up to `max_width` metres across at each pixel's depth. Pixels without depth, and those whose
/// mask runs wider than that or out of the frame in every direction, are kept.
pub(super) fn standing_part(mask: &Mask, frame: &RgbdFrame, max_width: f64, within: f64) -> Mask {
    let r = mask.region;
    let w = r.width() as usize;
    let data = mask
        .data
        .iter()
        .enumerate()
        .map(|(i, &bit)| {
            let at = (r.x0 as i64 + (i % w) as i64, r.y0 as i64 + (i / w) as i64);
            (bit != 0 && !painted_on(mask, frame, at, max_width, within)) as u8
        })
        .collect();
    Mask { region: r, data }
}

/// Whether mask pixel `at` is painted on a surface: across the mask's narrowest direction there,
/// the surface off the mask on both sides, interpolated to the pixel, passes within `within`
/// metres of its depth (see the module doc).
fn painted_on(mask: &Mask, frame: &RgbdFrame, at: (i64, i64), max_width: f64, within: f64) -> bool {
    let Some(depth) = frame.depth_at(at.0 as u32, at.1 as u32) else {
        return false;
    };
    let reach = (max_width * frame.intrinsics.fx / depth).ceil() as i64;
    let narrowest = DIRECTIONS
        .iter()
        .filter_map(|&(dx, dy)| {
            let ahead = exit(mask, frame, at, (dx, dy), reach)?;
            let behind = exit(mask, frame, at, (-dx, -dy), reach)?;
            Some(((dx, dy), ahead, behind))
        })
        // A diagonal step is about one and a half straight ones.
        .min_by_key(|((dx, dy), ahead, behind)| (ahead.0 + behind.0) * (2 + (dx * dy).abs()));
    let Some(((dx, dy), (n_ahead, Some(ahead)), (n_behind, Some(behind)))) = narrowest else {
        return false;
    };
    let Some(own) = mean_depth(frame, mask, true, along(at, (dx, dy), [-1, 0, 1])) else {
        return false;
    };
    // The surface off the mask, carried across in a straight line to the pixel.
    let t = n_behind as f64 / (n_ahead + n_behind) as f64;
    let across = behind + (ahead - behind) * t;
    (across - own).abs() <= within
        && (ahead - own).abs() <= 3.0 * within
        && (behind - own).abs() <= 3.0 * within
}

/// Walking from `at` in `step`, the first pixel off the mask within `reach` steps: how many
/// steps away, and the mean depth of it and the next two along the walk that are off the mask
/// too (`None` when none of them reads). `None` when the mask runs on that far or the walk
/// leaves the frame first.
fn exit(
    mask: &Mask,
    frame: &RgbdFrame,
    at: (i64, i64),
    step: (i64, i64),
    reach: i64,
) -> Option<(i64, Option<f64>)> {
    (1..=reach).find_map(|n| {
        let (x, y) = (at.0 + step.0 * n, at.1 + step.1 * n);
        let Some((u, v)) = in_frame(frame, x, y) else {
            return Some(None);
        };
        (!mask.contains(u, v)).then(|| {
            Some((
                n,
                mean_depth(frame, mask, false, along((x, y), step, [0, 1, 2])),
            ))
        })
    })?
}

/// The mean depth of those of `pixels` that are inside the frame, on the mask (`on_mask`) or
/// off it, and read a depth; `None` when none does.
fn mean_depth(
    frame: &RgbdFrame,
    mask: &Mask,
    on_mask: bool,
    pixels: impl IntoIterator<Item = (i64, i64)>,
) -> Option<f64> {
    let (sum, count) = pixels
        .into_iter()
        .filter_map(|(x, y)| in_frame(frame, x, y))
        .filter(|&(x, y)| mask.contains(x, y) == on_mask)
        .filter_map(|(x, y)| frame.depth_at(x, y))
        .fold((0.0, 0usize), |(s, c), d| (s + d, c + 1));
    (count > 0).then(|| sum / count as f64)
}

/// `n` pixels from `from` along `step`, for each `n` of `steps`.
fn along(from: (i64, i64), step: (i64, i64), steps: [i64; 3]) -> [(i64, i64); 3] {
    steps.map(|n| (from.0 + step.0 * n, from.1 + step.1 * n))
}
