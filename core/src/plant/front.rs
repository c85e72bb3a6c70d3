//! The front of a stem mask: its pixels on the stem itself, without what the mask spills onto
//! behind it. A segmenter's masks run a few pixels past a thin stem's edges (the model sees the
//! frame at 320 px, its masks at a quarter of that), and the pixels past the edge read the depth
//! of whatever lies behind: a leaf, another plant. Back-projected, they stand as a second, ghost
//! stem centimetres behind the real one. The depth-edge test drops only the pixels at the jump
//! itself; the ones beyond it agree with their neighbours.
//!
//! A pixel is spill when its depth is more than `behind` beyond the nearest depth the mask reads
//! within `reach` pixels of it (a square window: a row pass, then a column pass of sliding
//! minima), *and* a pixel off the mask within the same reach reads the same surface (within
//! half of `behind`): the spill is the surface behind the stem running on under the mask's
//! edge. A stem's own surface curves away by at most its radius, so `behind` above the thickest
//! stem's radius keeps all of it; and a branch joining its stem a few centimetres further back,
//! in the same mask, is kept where what surrounds it lies at another depth (the surface past a
//! branch's edges is not the branch).

use crate::hal::RgbdFrame;
use crate::perception::yolo::Mask;

/// `mask` without the pixels that read more than `behind` metres beyond the nearest depth of
/// the mask within `reach_m` metres (at the mask's median depth) of them and that a pixel off
/// the mask, as near, continues (see the module doc). Pixels without depth are kept as they
/// are (they give the map no point either way).
pub(super) fn front_part(mask: &Mask, frame: &RgbdFrame, reach_m: f64, behind: f64) -> Mask {
    let r = mask.region;
    let (w, h) = (r.width() as usize, r.height() as usize);
    if w == 0 || h == 0 {
        return mask.clone();
    }
    // Depth of every mask pixel, infinite off the mask and without a reading.
    let depth: Vec<f64> = (0..w * h)
        .map(|i| {
            if mask.data[i] == 0 {
                return f64::INFINITY;
            }
            frame
                .depth_at(r.x0 + (i % w) as u32, r.y0 + (i / w) as u32)
                .unwrap_or(f64::INFINITY)
        })
        .collect();
    let mut read: Vec<f64> = depth.iter().copied().filter(|d| d.is_finite()).collect();
    if read.is_empty() {
        return mask.clone();
    }
    let middle = read.len() / 2;
    let median = *read.select_nth_unstable_by(middle, f64::total_cmp).1;
    let reach = (reach_m * frame.intrinsics.fx / median).ceil().max(1.0) as usize;
    let nearest = sliding_min(&sliding_min(&depth, w, h, reach, true), w, h, reach, false);
    let data = (0..w * h)
        .map(|i| {
            let behind_the_front = depth[i].is_finite() && depth[i] > nearest[i] + behind;
            let spill = behind_the_front && {
                let (x, y) = (r.x0 as i64 + (i % w) as i64, r.y0 as i64 + (i / w) as i64);
                continued_off_mask(mask, frame, (x, y), reach as i64, depth[i], behind / 2.0)
            };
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
    let k = &frame.intrinsics;
    (at.1 - reach..=at.1 + reach).any(|y| {
        (at.0 - reach..=at.0 + reach).any(|x| {
            x >= 0
                && y >= 0
                && x < k.width as i64
                && y < k.height as i64
                && !mask.contains(x as u32, y as u32)
                && frame
                    .depth_at(x as u32, y as u32)
                    .is_some_and(|d| (d - depth).abs() <= tolerance)
        })
    })
}

/// The minimum of `values` (a `w` x `h` image, row-major) within `reach` of each pixel along its
/// row (`rows`) or its column.
fn sliding_min(values: &[f64], w: usize, h: usize, reach: usize, rows: bool) -> Vec<f64> {
    let (lines, length) = if rows { (h, w) } else { (w, h) };
    let at = |line: usize, k: usize| if rows { line * w + k } else { k * w + line };
    let mut out = vec![f64::INFINITY; values.len()];
    for line in 0..lines {
        for k in 0..length {
            let (lo, hi) = (k.saturating_sub(reach), (k + reach).min(length - 1));
            out[at(line, k)] = (lo..=hi)
                .map(|j| values[at(line, j)])
                .fold(f64::INFINITY, f64::min);
        }
    }
    out
}
