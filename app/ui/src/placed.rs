//! Where the console drew each of its labelled buttons in the frame just drawn, in points. A
//! browser's automation (the web console's end-to-end test, a kiosk script) reads it to click
//! a button where it is: the web console draws on a canvas, with no DOM to find a button in.
//! [`ConsoleView::show`](crate::view::ConsoleView::show) forgets the previous frame's first,
//! so the list is always one frame's.

use serde::{Deserialize, Serialize};

/// Where egui keeps the list between the panels and whoever reads it.
const KEY: &str = "vader placed buttons";

/// One button: its label and its rectangle (min x, min y, max x, max y), points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlacedButton {
    /// The label drawn on it.
    pub label: String,
    /// Where, points.
    pub rect: [f32; 4],
    /// Whether it takes clicks now.
    pub enabled: bool,
}

/// Notes that `response` is the button labelled `label`.
pub fn place(ui: &egui::Ui, label: &str, response: &egui::Response) {
    let r = response.rect;
    let button = PlacedButton {
        label: label.to_string(),
        rect: [r.min.x, r.min.y, r.max.x, r.max.y],
        enabled: response.enabled(),
    };
    ui.ctx().data_mut(|d| {
        d.get_temp_mut_or_default::<Vec<PlacedButton>>(egui::Id::unique(KEY))
            .push(button)
    });
}

/// Starts a frame's list afresh.
pub fn forget(ctx: &egui::Context) {
    ctx.data_mut(|d| d.remove::<Vec<PlacedButton>>(egui::Id::unique(KEY)));
}

/// The buttons placed so far this frame.
pub fn placed(ctx: &egui::Context) -> Vec<PlacedButton> {
    ctx.data(|d| d.get_temp::<Vec<PlacedButton>>(egui::Id::unique(KEY)))
        .unwrap_or_default()
}
