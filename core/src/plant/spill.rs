//! A stem mask without its spill: the pixels a segmenter's mask runs onto past the stem's
//! silhouette. Its masks run a few pixels past a thin stem's edges (the model sees the frame at
//! 320 px, its masks at a quarter of that), and the pixels past the edge read the depth of
//! whatever lies there: a leaf or plant behind the stem, or a leaf in front of it that hides part
//! of it. Back-projected, they stand as a ghost stem centimetres behind the real one, or as a
//! wall in front of it, right in the tools' way. The depth-edge test drops only the pixels at
//! the jump itself; the ones beyond it agree with their neighbours. (Measured on the
//! segmentation test's frames: of the shipped model's stem pixels on leaves, about half lie on a
//! leaf more than 2 cm behind a stem a few pixels away and a quarter on one more than 2 cm in
//! front of it.)
//!
//! A pixel is spill when its depth is more than `jump` beyond the nearest depth the mask reads
//! within `reach` pixels of it, or (once the spill behind is gone) more than `jump` short of the
//! farthest (square windows: a row pass, then a column pass of sliding extremes), *and* a pixel
//! off the mask within the same reach reads the same surface (within half of `jump`): the spill
//! is a surface in front of or behind the stem running on past the mask's edge. A stem's own
//! surface curves away by at most its radius, so `jump` above the thickest stem's radius keeps
//! all of it; and a branch joining its stem a few centimetres further back or nearer, in the
//! same mask, is kept where what surrounds it lies at another depth (the surface past a
//! branch's edges is not the branch).

use super::look::in_frame;
use crate::hal::RgbdFrame;
use crate::perception::yolo::Mask;

/// `mask` without the pixels that read more than `jump` metres beyond the nearest depth of the
/// mask within `reach_m` metres (at the mask's median depth) of them, then without those that
/// read more than `jump` short of the farthest of what is left, where a pixel off the mask, as
/// near, continues the surface they read (see the module doc). In that order: every stem has
/// something behind it, and a stem whose mask misses one of its edges continues off the mask
/// too, so only once the spill behind it is gone does its farthest depth say where the stem
/// is. Pixels without depth are kept as they are (they give the map no point either way).
pub(super) fn without_spill(mask: &Mask, frame: &RgbdFrame, reach_m: f64, jump: f64) -> Mask {
    let r = mask.region;
    if r.width() == 0 || r.height() == 0 {
        return mask.clone();
    }
    let mut read: Vec<f64> = mask
        .pixels()
        .filter_map(|(x, y)| frame.depth_at(x, y))
        .collect();
    if read.is_empty() {
        return mask.clone();
    }
    let middle = read.len() / 2;
    let median = *read.select_nth_unstable_by(middle, f64::total_cmp).1;
    let reach = (reach_m * frame.intrinsics.fx / median).ceil().max(1.0) as usize;
    let behind = drop_spill(mask, frame, reach, jump, Side::Behind);
    drop_spill(&behind, frame, reach, jump, Side::InFront)
}

/// Which side of the stem a spill lies on.
#[derive(Clone, Copy)]
enum Side {
    /// Beyond the stem: more than the jump past the nearest depth nearby.
    Behind,
    /// Before it: more than the jump short of the farthest depth nearby.
    InFront,
}

/// `mask` without its spill on `side`, the extremes taken within `reach` pixels.
fn drop_spill(mask: &Mask, frame: &RgbdFrame, reach: usize, jump: f64, side: Side) -> Mask {
    let r = mask.region;
    let (w, h) = (r.width() as usize, r.height() as usize);
    // Depth of every mask pixel, `None` off the mask and without a reading.
    let depth: Vec<Option<f64>> = (0..w * h)
        .map(|i| {
            (mask.data[i] != 0)
                .then(|| frame.depth_at(r.x0 + (i % w) as u32, r.y0 + (i / w) as u32))
                .flatten()
        })
        .collect();
    let (unread, pick): (f64, fn(f64, f64) -> f64) = match side {
        Side::Behind => (f64::INFINITY, f64::min),
        Side::InFront => (f64::NEG_INFINITY, f64::max),
    };
    let values: Vec<f64> = depth.iter().map(|d| d.unwrap_or(unread)).collect();
    let along_rows = sliding(&values, w, h, reach, true, unread, pick);
    let extreme = sliding(&along_rows, w, h, reach, false, unread, pick);
    let data = (0..w * h)
        .map(|i| {
            let spill = depth[i].is_some_and(|d| {
                let off_the_stem = match side {
                    Side::Behind => d > extreme[i] + jump,
                    Side::InFront => d < extreme[i] - jump,
                };
                off_the_stem && {
                    let at = (r.x0 as i64 + (i % w) as i64, r.y0 as i64 + (i / w) as i64);
                    continued_off_mask(mask, frame, at, reach as i64, d, jump / 2.0)
                }
            });
            (mask.data[i] != 0 && !spill) as u8
        })
        .collect();
    Mask { region: r, data }
}

/// Whether a pixel off `mask` within `reach` pixels (a square window) of frame pixel `at`
/// reads within `tolerance` metres of `depth`: the same surface, on past the mask's edge.
fn continued_off_mask(
    mask: &Mask,
    frame: &RgbdFrame,
    at: (i64, i64),
    reach: i64,
    depth: f64,
    tolerance: f64,
) -> bool {
    (at.1 - reach..=at.1 + reach).any(|y| {
        (at.0 - reach..=at.0 + reach).any(|x| {
            in_frame(frame, x, y).is_some_and(|(x, y)| {
                !mask.contains(x, y)
                    && frame
                        .depth_at(x, y)
                        .is_some_and(|d| (d - depth).abs() <= tolerance)
            })
        })
    })
}

/// The extreme (`pick`: `f64::min` or `f64::max`, `start` its identity) of `values` (a `w` x
/// `h` image, row-major) within `reach` of each pixel along its row (`rows`) or its column.
fn sliding(
    values: &[f64],
    w: usize,
    h: usize,
    reach: usize,
    rows: bool,
    start: f64,
    pick: fn(f64, f64) -> f64,
) -> Vec<f64> {
    let (lines, length) = if rows { (h, w) } else { (w, h) };
    let at = |line: usize, k: usize| if rows { line * w + k } else { k * w + line };
    let mut out = vec![start; values.len()];
    for line in 0..lines {
        for k in 0..length {
            let (lo, hi) = (k.saturating_sub(reach), (k + reach).min(length - 1));
            out[at(line, k)] = (lo..=hi).map(|j| values[at(line, j)]).fold(start, pick);
        }
    }
    out
}
