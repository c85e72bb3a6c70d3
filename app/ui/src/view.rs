//! The console's panels in one window, the same on the desktop and the web: the control bar on
//! top, the camera feeds on the left, the 3D view in the middle, the queue, devices, settings
//! and teleop on the right, and the timeline, timing and log at the bottom. A frame draws the
//! model and returns what the operator asked for; where that goes is the caller's business.

use vader_core::robot::Rig;

use crate::action::Action;
use crate::bottom::{self, LogFilter, Tab};
use crate::controls;
use crate::feeds::Feeds;
use crate::model::ConsoleModel;
use crate::render::SceneRenderer;
use crate::scene3d::SceneView;
use crate::side::{self, JogState};

/// Whether the console drives a session or shows a recorded one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// A running session: the controls command it.
    Live,
    /// A recording, or a link that may only watch: the bar shows where the harvest stands and
    /// commands nothing.
    Watch,
}

/// Which side view is open.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
enum SideTab {
    #[default]
    Queue,
    Devices,
    Settings,
    Jog,
}

/// The panels' own state between frames (the model is the caller's: it is folded from
/// whatever the caller receives).
pub struct ConsoleView {
    scene: SceneView,
    feeds: Feeds,
    tab: Tab,
    filter: LogFilter,
    side: SideTab,
    jog: JogState,
}

impl ConsoleView {
    /// The panels for `rig`, the 3D view's renderer registered with egui's wgpu state (none:
    /// the 3D view stays blank, as in tests without a GPU).
    pub fn new(render: Option<&egui_wgpu::RenderState>, rig: &Rig) -> Self {
        if let Some(rs) = render {
            let renderer = SceneRenderer::new(&rs.device, rs.target_format);
            rs.renderer.write().callback_resources.insert(renderer);
        }
        ConsoleView {
            scene: SceneView::new(rig),
            feeds: Feeds::new(),
            tab: Tab::default(),
            filter: LogFilter::default(),
            side: SideTab::default(),
            jog: JogState::default(),
        }
    }

    /// Forgets the feeds' textures (a new row's session starts with new cameras' frames).
    pub fn clear_feeds(&mut self) {
        self.feeds = Feeds::new();
    }

    /// Draws every panel over `model` and returns what the operator asked for this frame (in
    /// [`Mode::Watch`] the bar commands nothing; the settings panel still says what changed).
    pub fn show(&mut self, ui: &mut egui::Ui, model: &mut ConsoleModel, mode: Mode) -> Vec<Action> {
        crate::placed::forget(ui.ctx());
        let mut actions = Vec::new();
        let live = mode == Mode::Live;
        egui::Panel::top("controls").show(ui, |ui| {
            ui.add_space(4.0);
            if live {
                actions.extend(controls::bar(ui, model));
            } else {
                ui.horizontal(|ui| controls::status(ui, model));
            }
            ui.add_space(4.0);
        });
        egui::Panel::bottom("history")
            .resizable(true)
            .default_size(230.0)
            .show(ui, |ui| {
                bottom::show(ui, model, &mut self.tab, &mut self.filter);
            });
        egui::Panel::left("feeds")
            .resizable(true)
            .default_size(440.0)
            .show(ui, |ui| {
                self.feeds.toggles(ui);
                let width = ui.available_width();
                egui::ScrollArea::vertical().show(ui, |ui| {
                    self.feeds.show(ui, model, width);
                });
            });
        egui::Panel::right("state")
            .resizable(true)
            .default_size(330.0)
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.selectable_value(&mut self.side, SideTab::Queue, "Queue");
                    ui.selectable_value(&mut self.side, SideTab::Devices, "Devices");
                    ui.selectable_value(&mut self.side, SideTab::Settings, "Settings");
                    if live {
                        ui.selectable_value(&mut self.side, SideTab::Jog, "Teleop");
                    }
                });
                ui.separator();
                egui::ScrollArea::vertical().show(ui, |ui| match self.side {
                    SideTab::Queue => side::queue(ui, model),
                    SideTab::Devices => side::devices(ui, model),
                    SideTab::Settings => side::settings(ui, model, &mut actions),
                    SideTab::Jog => side::jog(ui, model, &mut self.jog, &mut actions),
                });
            });
        egui::CentralPanel::default().show(ui, |ui| {
            self.scene.show(ui, model);
        });
        actions
    }
}
