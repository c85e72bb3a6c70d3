//! The campaign's PNG figure: peppers harvested by their first attempt, harvested on a retry,
//! and failed, by their position along the row (y), stacked bars per 5 cm bin, like the
//! paper's figure of success by horizontal position; each bar is labelled with its final and
//! first-attempt success.
//!
//! Drawn with `image` and `imageproc` rectangles and lines; text uses the public-domain 8x8
//! bitmap glyphs of `font8x8` at twice their size, so the figure needs no font file.

use std::path::Path;

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};
use imageproc::drawing::{draw_filled_rect_mut, draw_line_segment_mut};
use imageproc::rect::Rect;
use vader_drivers::sim::campaign::TrialRecord;

const WIDTH: u32 = 960;
const HEIGHT: u32 = 540;
const LEFT: i32 = 90;
const RIGHT: i32 = 30;
const TOP: i32 = 70;
const BOTTOM: i32 = 90;
const INK: Rgb<u8> = Rgb([40, 40, 40]);
const GRID: Rgb<u8> = Rgb([225, 225, 225]);
const HARVESTED: Rgb<u8> = Rgb([70, 160, 80]);
const RETRIED: Rgb<u8> = Rgb([160, 215, 140]);
const FAILED: Rgb<u8> = Rgb([210, 80, 60]);

/// Text at (x, y), top-left, `scale` pixels per glyph pixel.
fn text(image: &mut RgbImage, x: i32, y: i32, s: &str, scale: i32, colour: Rgb<u8>) {
    for (k, c) in s.chars().enumerate() {
        let glyph = font8x8::legacy::BASIC_LEGACY
            .get(c as usize)
            .copied()
            .unwrap_or([0; 8]);
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) != 0 {
                    let px = x + (k as i32 * 8 + col) * scale;
                    let py = y + row as i32 * scale;
                    draw_filled_rect_mut(
                        image,
                        Rect::at(px, py).of_size(scale as u32, scale as u32),
                        colour,
                    );
                }
            }
        }
    }
}

/// Width of `s` in pixels at `scale`.
fn text_width(s: &str, scale: i32) -> i32 {
    s.chars().count() as i32 * 8 * scale
}

/// Peppers in one bin along the row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bin {
    /// Where the bin starts along y, m.
    pub start: f64,
    /// Harvested by the first attempt.
    pub first: usize,
    /// Harvested by a later attempt.
    pub retried: usize,
    /// Not harvested.
    pub failed: usize,
}

impl Bin {
    fn total(&self) -> usize {
        self.first + self.retried + self.failed
    }
}

/// The peppers per bin of `width` m over `[from, to)` along y.
pub fn bins(records: &[TrialRecord], from: f64, to: f64, width: f64) -> Vec<Bin> {
    let count = ((to - from) / width).ceil().max(1.0) as usize;
    let mut bins: Vec<Bin> = (0..count)
        .map(|i| Bin {
            start: from + i as f64 * width,
            first: 0,
            retried: 0,
            failed: 0,
        })
        .collect();
    for p in records.iter().flat_map(|r| &r.peppers) {
        let i = (((p.centre[1] - from) / width).floor().max(0.0) as usize).min(count - 1);
        let bin = &mut bins[i];
        match (p.harvested, p.first_attempt()) {
            (true, true) => bin.first += 1,
            (true, false) => bin.retried += 1,
            (false, _) => bin.failed += 1,
        }
    }
    bins
}

/// Draws the figure for `records` over the workspace's `y` range and writes it to `path`.
pub fn write(records: &[TrialRecord], y_range: [f64; 2], title: &str, path: &Path) -> Result<()> {
    let bins = bins(records, y_range[0], y_range[1], 0.05);
    let mut image = RgbImage::from_pixel(WIDTH, HEIGHT, Rgb([255, 255, 255]));
    let plot_w = WIDTH as i32 - LEFT - RIGHT;
    let plot_h = HEIGHT as i32 - TOP - BOTTOM;
    let tallest = bins.iter().map(Bin::total).max().unwrap_or(0).max(1);
    // A round tick step giving at most 6 ticks.
    let step = [1, 2, 5, 10, 20, 25, 50, 100, 200, 250, 500, 1000]
        .into_iter()
        .find(|s| tallest.div_ceil(*s) <= 6)
        .unwrap_or(tallest.div_ceil(5));
    let top_count = tallest.div_ceil(step) * step;
    let y_of =
        |count: usize| TOP + plot_h - (count as f64 / top_count as f64 * plot_h as f64) as i32;
    for tick in (0..=top_count).step_by(step) {
        let y = y_of(tick);
        draw_line_segment_mut(
            &mut image,
            (LEFT as f32, y as f32),
            ((LEFT + plot_w) as f32, y as f32),
            GRID,
        );
        let label = tick.to_string();
        text(
            &mut image,
            LEFT - 10 - text_width(&label, 2),
            y - 8,
            &label,
            2,
            INK,
        );
    }
    let slot = plot_w as f64 / bins.len() as f64;
    for (i, bin) in bins.iter().enumerate() {
        let x0 = LEFT + (i as f64 * slot + slot * 0.12) as i32;
        let w = (slot * 0.76) as u32;
        // Stacked from the axis up: first attempt, retried, failed.
        let mut below = 0;
        for (count, colour) in [
            (bin.first, HARVESTED),
            (bin.retried, RETRIED),
            (bin.failed, FAILED),
        ] {
            if count > 0 {
                let (y_top, y_bottom) = (y_of(below + count), y_of(below));
                draw_filled_rect_mut(
                    &mut image,
                    Rect::at(x0, y_top).of_size(w, (y_bottom - y_top).max(1) as u32),
                    colour,
                );
            }
            below += count;
        }
        let total = bin.total();
        if total > 0 {
            let percent = |n: usize| 100.0 * n as f64 / total as f64;
            let rate = format!(
                "{:.0}/{:.0}%",
                percent(bin.first + bin.retried),
                percent(bin.first)
            );
            let cx = x0 + w as i32 / 2;
            text(
                &mut image,
                cx - text_width(&rate, 1) / 2,
                y_of(total) - 12,
                &rate,
                1,
                INK,
            );
        }
        let label = format!("{:.2}", bin.start);
        text(
            &mut image,
            LEFT + (i as f64 * slot) as i32 - text_width(&label, 1) / 2,
            TOP + plot_h + 8,
            &label,
            1,
            INK,
        );
    }
    let end = format!("{:.2}", y_range[1]);
    text(
        &mut image,
        LEFT + plot_w - text_width(&end, 1) / 2,
        TOP + plot_h + 8,
        &end,
        1,
        INK,
    );
    draw_line_segment_mut(
        &mut image,
        (LEFT as f32, (TOP + plot_h) as f32),
        ((LEFT + plot_w) as f32, (TOP + plot_h) as f32),
        INK,
    );
    draw_line_segment_mut(
        &mut image,
        (LEFT as f32, TOP as f32),
        (LEFT as f32, (TOP + plot_h) as f32),
        INK,
    );
    text(&mut image, LEFT, 16, title, 2, INK);
    let axis = "pepper position along the row, y (m)";
    text(
        &mut image,
        LEFT + (plot_w - text_width(axis, 2)) / 2,
        HEIGHT as i32 - 50,
        axis,
        2,
        INK,
    );
    text(&mut image, 10, TOP - 24, "peppers", 2, INK);
    let legend_x = LEFT + plot_w - 560;
    for (k, (label, colour)) in [
        ("first attempt", HARVESTED),
        ("retried", RETRIED),
        ("failed", FAILED),
    ]
    .into_iter()
    .enumerate()
    {
        let x = legend_x + k as i32 * 200;
        draw_filled_rect_mut(&mut image, Rect::at(x, 46).of_size(16, 16), colour);
        text(&mut image, x + 22, 46, label, 2, INK);
    }
    let key = "bars: final / first-attempt success";
    text(&mut image, LEFT, HEIGHT as i32 - 24, key, 1, INK);
    image
        .save(path)
        .with_context(|| format!("cannot write {}", path.display()))
}
