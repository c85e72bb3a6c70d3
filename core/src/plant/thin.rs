//! The thin part of a stem mask: what is left once every region too wide to be a stem or a side
//! shoot is taken out. The segmenter labels some foliage as stem; a leaf seen face-on is wider
//! (3 to 16 cm in the row) than any stem (at most 2.4 cm), and turned into cells it would stand
//! as a wall in front of the fruit, where the gripper must brush through the leaf.
//!
//! A pixel lies in a wide region when a disc as wide as the widest stem, in metres at the
//! pixel's depth, fits inside the mask around some pixel within one and a half discs' radius of
//! it (a morphological opening with a depth-scaled disc, grown a little). Distances are the 3-4 chamfer transform's,
//! which is within 8 % of the Euclidean distance and takes two passes over the mask's box;
//! written here because the image crates that have one bring far more than this needs.

use crate::hal::RgbdFrame;
use crate::perception::yolo::Mask;

/// Chamfer weights of a straight and a diagonal step: one pixel is 3.
const STRAIGHT: u32 = 3;
const DIAGONAL: u32 = 4;

/// `mask` without its regions wider than `max_width` metres: the pixels of its opening with a
/// disc of half that width, scaled per pixel by the frame's depth. Pixels without depth never
/// start a wide region (they give the map no point either way).
pub(super) fn thin_part(mask: &Mask, frame: &RgbdFrame, max_width: f64) -> Mask {
    let r = mask.region;
    let (w, h) = (r.width() as usize, r.height() as usize);
    if w == 0 || h == 0 {
        return mask.clone();
    }
    let fx = frame.intrinsics.fx;
    // Half the widest stem, in chamfer units, at each mask pixel's depth (0 without depth and
    // off the mask, where it is never read).
    let half_width: Vec<u32> = (0..w * h)
        .map(|i| {
            if mask.data[i] == 0 {
                return 0;
            }
            let (x, y) = ((i % w) as u32, (i / w) as u32);
            frame.depth_at(r.x0 + x, r.y0 + y).map_or(0, |z| {
                (max_width / 2.0 * fx / z * STRAIGHT as f64).ceil() as u32
            })
        })
        .collect();
    // Distance of each inside pixel to the nearest outside one (the box's border is outside).
    let inside = chamfer(w, h, |i| mask.data[i] != 0);
    let core: Vec<bool> = (0..w * h)
        .map(|i| half_width[i] > 0 && inside[i] > half_width[i])
        .collect();
    if !core.contains(&true) {
        return mask.clone();
    }
    // Distance of each pixel to the nearest core pixel: within the disc's reach, it is wide.
    // The reach is one and a half discs, so the corners and tips of a wide region (which the
    // opening itself rounds off and would leave as specks of stem) go with it.
    let to_core = chamfer_to(w, h, |i| core[i]);
    let data = (0..w * h)
        .map(|i| {
            let reach = (half_width[i] * 3 / 2).max(1);
            (mask.data[i] != 0 && to_core[i] > reach) as u8
        })
        .collect();
    Mask { region: r, data }
}

/// For a `w` x `h` grid, each cell's chamfer distance to the nearest cell outside `is_in`
/// (cells beyond the grid count as outside); 0 outside.
fn chamfer(w: usize, h: usize, is_in: impl Fn(usize) -> bool) -> Vec<u32> {
    let mut d: Vec<u32> = (0..w * h)
        .map(|i| if is_in(i) { u32::MAX / 2 } else { 0 })
        .collect();
    sweep(&mut d, w, h, STRAIGHT);
    d
}

/// For a `w` x `h` grid, each cell's chamfer distance to the nearest cell where `is_seed`
/// holds (a large number when there is none).
fn chamfer_to(w: usize, h: usize, is_seed: impl Fn(usize) -> bool) -> Vec<u32> {
    let mut d: Vec<u32> = (0..w * h)
        .map(|i| if is_seed(i) { 0 } else { u32::MAX / 2 })
        .collect();
    sweep(&mut d, w, h, u32::MAX / 2);
    d
}

/// The two chamfer passes over `d` in place; `border` is the distance a step off the grid
/// reaches (one step for the distance to the outside, never for the distance to seeds). The
/// passes run over a copy framed by one cell that holds what a step off the grid reaches, and
/// each row takes its three neighbours across the row before (independent of each other, so
/// the compiler can vectorise them) and then its neighbour along the row. Values stay at or
/// below `u32::MAX / 2` plus a step, so the sums cannot overflow.
fn sweep(d: &mut [u32], w: usize, h: usize, border: u32) {
    let pw = w + 2;
    let mut p = vec![border.saturating_sub(STRAIGHT); pw * (h + 2)];
    for (y, row) in d.chunks_exact(w).enumerate() {
        let start = (y + 1) * pw + 1;
        p[start..start + w].copy_from_slice(row);
    }
    let across = |row: &mut [u32], next: &[u32]| {
        for (v, n) in row[1..=w].iter_mut().zip(next.windows(3)) {
            *v = (*v)
                .min(n[0] + DIAGONAL)
                .min(n[1] + STRAIGHT)
                .min(n[2] + DIAGONAL);
        }
    };
    for y in 1..=h {
        let (before, rest) = p.split_at_mut(y * pw);
        let row = &mut rest[..pw];
        across(row, &before[(y - 1) * pw..]);
        let mut left = row[0];
        for v in &mut row[1..=w] {
            *v = (*v).min(left + STRAIGHT);
            left = *v;
        }
    }
    for y in (1..=h).rev() {
        let (upto, after) = p.split_at_mut((y + 1) * pw);
        let row = &mut upto[y * pw..];
        across(row, &after[..pw]);
        let mut right = row[w + 1];
        for v in row[1..=w].iter_mut().rev() {
            *v = (*v).min(right + STRAIGHT);
            right = *v;
        }
    }
    for (y, row) in d.chunks_exact_mut(w).enumerate() {
        let start = (y + 1) * pw + 1;
        row.copy_from_slice(&p[start..start + w]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Intrinsics, PixelBox};

    /// A 200 x 200 frame at `depth` everywhere, fx = fy = 400.
    fn frame(depth: f64) -> RgbdFrame {
        let intrinsics = Intrinsics {
            width: 200,
            height: 200,
            fx: 400.0,
            fy: 400.0,
            cx: 100.0,
            cy: 100.0,
        };
        RgbdFrame {
            stamp: 0.0,
            intrinsics,
            colour: Vec::new(),
            depth: vec![(depth / 1e-4) as u16; 200 * 200],
            depth_scale: 1e-4,
            camera_pose: nalgebra::Isometry3::identity(),
            truth: None,
        }
    }

    /// A mask over the whole frame holding the pixels where `inside` holds.
    fn mask(inside: impl Fn(u32, u32) -> bool) -> Mask {
        let region = PixelBox {
            x0: 0,
            y0: 0,
            x1: 200,
            y1: 200,
        };
        let data = (0..200)
            .flat_map(|y| (0..200).map(move |x| (x, y)))
            .map(|(x, y)| inside(x, y) as u8)
            .collect();
        Mask { region, data }
    }

    #[test]
    fn a_stem_stays_and_a_leaf_beside_it_goes() {
        // At 0.4 m, 1 px is 1 mm: a 20 mm stem (columns 20..40) and a 60 x 40 mm leaf.
        let frame = frame(0.4);
        let m = mask(|x, y| {
            (20..40).contains(&x) || ((100..160).contains(&x) && (80..120).contains(&y))
        });
        let thin = thin_part(&m, &frame, 0.03);
        assert_eq!(
            (0..200).filter(|&y| thin.contains(30, y)).count(),
            200,
            "the stem is kept whole"
        );
        let leaf_left = (100..160)
            .flat_map(|x| (80..120).map(move |y| (x, y)))
            .filter(|&(x, y)| thin.contains(x, y))
            .count();
        assert_eq!(leaf_left, 0, "the leaf is taken out, edges and all");
    }

    #[test]
    fn the_sweeps_give_the_chamfer_metric_to_the_nearest_outside_cell() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(9);
        // The 3-4 metric: diagonal steps as far as they go, straight ones for the rest.
        let metric = |dx: i64, dy: i64| {
            let (a, b) = (dx.abs().min(dy.abs()), dx.abs().max(dy.abs()));
            (DIAGONAL as i64 * a + STRAIGHT as i64 * (b - a)) as u32
        };
        for _ in 0..30 {
            let (w, h) = (rng.random_range(1..25usize), rng.random_range(1..25usize));
            let fill = rng.random_range(0.6..1.0);
            let inside: Vec<bool> = (0..w * h).map(|_| rng.random_bool(fill)).collect();
            let d = chamfer(w, h, |i| inside[i]);
            // Outside: the grid's own outside cells and the ring just off it.
            let (wi, hi) = (w as i64, h as i64);
            let outside: Vec<(i64, i64)> = (-1..=hi)
                .flat_map(|y| (-1..=wi).map(move |x| (x, y)))
                .filter(|&(x, y)| {
                    x < 0 || y < 0 || x >= wi || y >= hi || !inside[(y * wi + x) as usize]
                })
                .collect();
            for (i, &got) in d.iter().enumerate() {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                let want = outside
                    .iter()
                    .map(|&(ox, oy)| metric(ox - x, oy - y))
                    .min()
                    .unwrap();
                assert_eq!(got, want, "({x}, {y}) in a {w} x {h} grid");
            }
            // To seeds: the seeds are the outside cells within the grid, none beyond it.
            let to = chamfer_to(w, h, |i| !inside[i]);
            for (i, &got) in to.iter().enumerate() {
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                let nearest = (0..w * h)
                    .filter(|&j| !inside[j])
                    .map(|j| metric((j % w) as i64 - x, (j / w) as i64 - y))
                    .min();
                if let Some(want) = nearest {
                    assert_eq!(got, want, "({x}, {y}) in a {w} x {h} grid");
                } else {
                    assert!(got >= u32::MAX / 2);
                }
            }
        }
    }

    #[test]
    fn width_is_judged_in_metres_at_the_pixels_depth() {
        // 40 px wide: 40 mm at 0.4 m (a leaf), 20 mm at 0.2 m (a stem).
        let m = mask(|x, _| (50..90).contains(&x));
        assert_eq!(thin_part(&m, &frame(0.4), 0.03).area(), 0);
        assert_eq!(thin_part(&m, &frame(0.2), 0.03).area(), m.area());
    }
}
