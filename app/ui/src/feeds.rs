//! The palm camera feeds: each camera's latest frame with the segmentation masks (fruit and
//! peduncle in their own colours), boxes, scores and the selected target, each overlay with its
//! toggle. Textures are uploaded at most [`MAX_UPLOADS_PER_SECOND`] times a second per feed, so
//! a software renderer keeps up.

use std::sync::Arc;
use std::time::Duration;

use web_time::Instant;

use vader_core::harvest::{Stage, View};
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE};

use crate::model::{ConsoleModel, Feed};

/// The most texture uploads per second and feed.
pub const MAX_UPLOADS_PER_SECOND: f64 = 4.0;

/// Fruit masks, boxes and labels.
pub const FRUIT_COLOUR: egui::Color32 = egui::Color32::from_rgb(255, 70, 40);
/// Peduncle masks, boxes and labels.
pub const PEDUNCLE_COLOUR: egui::Color32 = egui::Color32::from_rgb(40, 230, 120);
/// The selected target's marker.
pub const TARGET_COLOUR: egui::Color32 = egui::Color32::from_rgb(255, 40, 230);

/// Which overlays are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Overlays {
    /// Segmentation masks.
    pub masks: bool,
    /// Detection boxes.
    pub boxes: bool,
    /// Scores by the boxes.
    pub scores: bool,
    /// The selected target.
    pub target: bool,
}

impl Default for Overlays {
    fn default() -> Self {
        Overlays {
            masks: true,
            boxes: true,
            scores: true,
            target: true,
        }
    }
}

/// One feed's texture and what it shows.
struct Shown {
    texture: egui::TextureHandle,
    view: Arc<View>,
    masks: bool,
    uploaded: Instant,
}

/// Both feeds' textures.
pub struct Feeds {
    /// The overlays in force.
    pub overlays: Overlays,
    shown: Vec<Option<Shown>>,
}

impl Feeds {
    /// No textures yet.
    pub fn new() -> Self {
        Feeds {
            overlays: Overlays::default(),
            shown: Vec::new(),
        }
    }

    /// The overlay toggles.
    pub fn toggles(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.checkbox(&mut self.overlays.masks, "Masks");
            ui.checkbox(&mut self.overlays.boxes, "Boxes");
            ui.checkbox(&mut self.overlays.scores, "Scores");
            ui.checkbox(&mut self.overlays.target, "Target");
        });
    }

    /// Draws every camera's feed, stacked, each `width` points wide.
    pub fn show(&mut self, ui: &mut egui::Ui, model: &ConsoleModel, width: f32) {
        self.shown.resize_with(model.feeds.len(), || None);
        for (slot, feed) in model.feeds.iter().enumerate() {
            let name = format!("{} camera", model.rig.arms[slot].name);
            match feed {
                Some(feed) => self.show_feed(ui, slot, &name, feed, model, width),
                None => {
                    let (rect, _) = ui.allocate_exact_size(
                        egui::vec2(width, width * 0.5625),
                        egui::Sense::hover(),
                    );
                    ui.painter()
                        .rect_filled(rect, 2.0, egui::Color32::from_gray(20));
                    ui.painter().text(
                        rect.center(),
                        egui::Align2::CENTER_CENTER,
                        format!("{name}: no frame yet"),
                        egui::FontId::proportional(13.0),
                        egui::Color32::from_gray(150),
                    );
                }
            }
        }
    }

    fn texture(&mut self, ui: &egui::Ui, slot: usize, name: &str, feed: &Feed) -> &Shown {
        let masks = self.overlays.masks;
        let stale = match &self.shown[slot] {
            None => true,
            Some(s) => !Arc::ptr_eq(&s.view, &feed.view) || s.masks != masks,
        };
        let min_gap = Duration::from_secs_f64(1.0 / MAX_UPLOADS_PER_SECOND);
        let due = self.shown[slot]
            .as_ref()
            .is_none_or(|s| s.uploaded.elapsed() >= min_gap || s.masks != masks);
        if stale && due {
            let image = compose(&feed.view, masks);
            match &mut self.shown[slot] {
                Some(s) => {
                    s.texture.set(image, egui::TextureOptions::LINEAR);
                    s.view = feed.view.clone();
                    s.masks = masks;
                    s.uploaded = Instant::now();
                }
                None => {
                    let texture = ui
                        .ctx()
                        .load_texture(name, image, egui::TextureOptions::LINEAR);
                    self.shown[slot] = Some(Shown {
                        texture,
                        view: feed.view.clone(),
                        masks,
                        uploaded: Instant::now(),
                    });
                }
            }
        } else if stale {
            // A newer frame waits for its slot: come back for it.
            ui.ctx().request_repaint_after(min_gap);
        }
        self.shown[slot].as_ref().expect("made above")
    }

    fn show_feed(
        &mut self,
        ui: &mut egui::Ui,
        slot: usize,
        name: &str,
        feed: &Feed,
        model: &ConsoleModel,
        width: f32,
    ) {
        let overlays = self.overlays;
        let shown = self.texture(ui, slot, name, feed);
        let view = shown.view.clone();
        let k = view.frame.intrinsics;
        let size = egui::vec2(width, width * k.height as f32 / k.width as f32);
        let response = ui.add(egui::Image::new((shown.texture.id(), size)));
        let rect = response.rect;
        let scale = rect.width() / k.width as f32;
        let to_screen = |x: f32, y: f32| rect.min + egui::vec2(x * scale, y * scale);
        let painter = ui.painter_at(rect);
        for d in &view.detections {
            let colour = if d.class == PEDUNCLE {
                PEDUNCLE_COLOUR
            } else {
                FRUIT_COLOUR
            };
            let [x0, y0, x1, y1] = d.bbox;
            let r = egui::Rect::from_min_max(to_screen(x0, y0), to_screen(x1, y1));
            if overlays.boxes {
                painter.rect_stroke(
                    r,
                    0.0,
                    egui::Stroke::new(1.5, colour),
                    egui::StrokeKind::Outside,
                );
            }
            if overlays.scores {
                let label = if d.class == FRUIT {
                    "pepper"
                } else {
                    "peduncle"
                };
                painter.text(
                    r.left_top() - egui::vec2(0.0, 2.0),
                    egui::Align2::LEFT_BOTTOM,
                    format!("{label} {:.2}", d.score),
                    egui::FontId::proportional(11.0),
                    colour,
                );
            }
        }
        if overlays.target
            && let Some(target) = &model.target
        {
            let in_camera = view.frame.camera_pose.inverse() * target.centre;
            if in_camera.z > 0.0
                && let Some(px) = k.project(&in_camera)
            {
                let c = to_screen(px.x as f32, px.y as f32);
                if rect.contains(c) {
                    painter.circle_stroke(c, 14.0, egui::Stroke::new(2.0, TARGET_COLOUR));
                    painter.line_segment(
                        [c - egui::vec2(20.0, 0.0), c + egui::vec2(20.0, 0.0)],
                        egui::Stroke::new(1.0, TARGET_COLOUR),
                    );
                    painter.line_segment(
                        [c - egui::vec2(0.0, 20.0), c + egui::vec2(0.0, 20.0)],
                        egui::Stroke::new(1.0, TARGET_COLOUR),
                    );
                }
            }
        }
        let source = match feed.stage {
            Some(Stage::Scan) => "scan look",
            Some(Stage::Fine) => "fine look",
            Some(Stage::PreCut) => "pre-cut look",
            None => "live",
        };
        let age = (model.now() - view.frame.stamp).max(0.0);
        painter.text(
            rect.left_bottom() + egui::vec2(4.0, -4.0),
            egui::Align2::LEFT_BOTTOM,
            format!(
                "{name} · {source} · {} detections · {age:.1} s ago",
                view.detections.len()
            ),
            egui::FontId::proportional(12.0),
            egui::Color32::WHITE,
        );
    }
}

impl Default for Feeds {
    fn default() -> Self {
        Self::new()
    }
}

/// The frame as an image, with the masks blended in when `masks`.
pub fn compose(view: &View, masks: bool) -> egui::ColorImage {
    let k = view.frame.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    if view.frame.colour.len() != w * h * 3 {
        // Pixels not there (yet): a review frame still being read from its file.
        return egui::ColorImage::new([w, h], vec![egui::Color32::from_gray(28); w * h]);
    }
    let mut rgba: Vec<u8> = view
        .frame
        .colour
        .chunks_exact(3)
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect();
    if masks {
        for d in &view.detections {
            let colour = if d.class == PEDUNCLE {
                PEDUNCLE_COLOUR
            } else {
                FRUIT_COLOUR
            };
            let r = &d.mask.region;
            for y in r.y0..r.y1.min(h as u32) {
                for x in r.x0..r.x1.min(w as u32) {
                    if d.mask.contains(x, y) {
                        let i = (y as usize * w + x as usize) * 4;
                        for (c, m) in [colour.r(), colour.g(), colour.b()].into_iter().enumerate() {
                            rgba[i + c] = ((rgba[i + c] as u16 * 2 + m as u16 * 3) / 5) as u8;
                        }
                    }
                }
            }
        }
    }
    egui::ColorImage::from_rgba_unmultiplied([w, h], &rgba)
}
