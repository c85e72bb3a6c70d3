//! The front of a stem mask: its pixels on the stem itself, without what the mask spills onto
//! behind it. A segmenter's masks run a few pixels past a thin stem's edges (the model sees the
//! frame at 320 px, its masks at a quarter of that), and the pixels past the edge read the depth
//! of whatever lies behind: a leaf, another plant. Back-projected, they stand as a second, ghost
//! stem centimetres behind the real one. The depth-edge test drops only the pixels at the jump
//! itself; the ones beyond it agree with their neighbours.
//!
//! A pixel is on the front when its depth is within `behind` of the nearest depth the mask reads
//! within `reach` pixels of it (a square window: a row pass, then a column pass of sliding
//! minima). A stem's own surface curves away by at most its radius, so `behind` above the
//! thickest stem's radius keeps all of it.

use crate::hal::RgbdFrame;
use crate::perception::yolo::Mask;

/// `mask` without the pixels that read more than `behind` metres beyond the nearest depth of
/// the mask within `reach_m` metres (at the mask's median depth) of them. Pixels without depth
/// are kept as they are (they give the map no point either way).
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
            (mask.data[i] != 0 && !(depth[i].is_finite() && depth[i] > nearest[i] + behind)) as u8
        })
        .collect();
    Mask { region: r, data }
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
