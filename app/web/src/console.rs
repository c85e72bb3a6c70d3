//! The web console's window: a strip saying where the link stands, who this browser is and who
//! commands (with take and release), over `vader_ui`'s panels, the same as the desktop's. Each
//! frame takes what the server sent and returns what to send it.

use vader_core::harvest::Command;
use vader_ui::action::Action;
use vader_ui::remote::{ClientMessage, Rights, ServerMessage, WireError};
use vader_ui::view::ConsoleView;

use crate::client::{Client, Link};

/// The colour of the strip's warnings.
const WARN: egui::Color32 = egui::Color32::from_rgb(230, 160, 60);
/// The e-stop's colour (as on the desktop bar).
const STOP: egui::Color32 = egui::Color32::from_rgb(200, 40, 40);

/// The client and the panels it draws.
pub struct WebConsole {
    client: Client,
    view: Option<(u64, ConsoleView)>,
}

impl Default for WebConsole {
    fn default() -> Self {
        Self::new()
    }
}

impl WebConsole {
    /// A console waiting for its welcome.
    pub fn new() -> Self {
        WebConsole {
            client: Client::new(),
            view: None,
        }
    }

    /// The link's side of it.
    pub fn client(&mut self) -> &mut Client {
        &mut self.client
    }

    /// Takes one binary message from the server; one that cannot be read closes the link (the
    /// server speaks this protocol or nothing).
    pub fn receive(&mut self, bytes: &[u8]) {
        let result = vader_ui::remote::decode(bytes)
            .map_err(|e: WireError| e.to_string())
            .and_then(|m: ServerMessage| self.client.receive(m).map_err(|e| e.to_string()));
        if let Err(why) = result {
            self.client.closed(why);
        }
    }

    /// Draws a frame; returns the messages for the server. `render` is egui's wgpu state (the
    /// 3D view's renderer is registered on it when a model is new).
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        render: Option<&egui_wgpu::RenderState>,
    ) -> Vec<ClientMessage> {
        let mut out = Vec::new();
        egui::Panel::top("link").show(ui, |ui| {
            ui.horizontal(|ui| self.strip(ui, &mut out));
        });
        let generation = self.client.generation();
        let mode = self.client.mode();
        let Some(model) = self.client.model_mut() else {
            egui::CentralPanel::default().show(ui, |ui| {
                ui.centered_and_justified(|ui| ui.label("Connecting to the robot…"));
            });
            return out;
        };
        if self.view.as_ref().is_none_or(|(g, _)| *g != generation) {
            self.view = Some((generation, ConsoleView::new(render, &model.rig)));
        }
        let Some((_, view)) = &mut self.view else {
            return out;
        };
        let actions = view.show(ui, model, mode);
        out.extend(actions.into_iter().filter_map(|a| self.client.act(a)));
        out
    }

    fn strip(&mut self, ui: &mut egui::Ui, out: &mut Vec<ClientMessage>) {
        match self.client.link().clone() {
            Link::Connecting => {
                ui.label("connecting…");
                return;
            }
            Link::Closed(why) => {
                ui.colored_label(
                    WARN,
                    format!("link lost: {why}. Reload the page to reconnect."),
                );
                return;
            }
            Link::Open => {}
        }
        let Some(welcome) = self.client.welcome() else {
            return;
        };
        let (you, rights) = (welcome.you.clone(), welcome.rights);
        let holder = self.client.control().holder.clone();
        ui.label(format!("web console: {you}"));
        ui.separator();
        match (&holder, self.client.holds_control()) {
            (_, true) => {
                ui.strong("you command the robot");
                if ui.button("Release control").clicked() {
                    out.extend(self.client.release_control());
                }
            }
            (Some(other), false) => {
                ui.label(format!("{other} commands the robot"));
            }
            (None, false) if rights == Rights::Command => {
                ui.label("nobody commands from a browser");
                if ui.button("Take control").clicked() {
                    out.extend(self.client.take_control());
                }
            }
            (None, false) => {
                ui.label("nobody commands from a browser");
            }
        }
        if rights == Rights::View {
            ui.separator();
            ui.label("view only");
        }
        // The panels' bar has its own e-stop while this browser commands; without control, a
        // browser that may command still gets one here.
        if self.client.may_command() && !self.client.holds_control() {
            ui.separator();
            let estop = egui::Button::new(
                egui::RichText::new("E-STOP")
                    .strong()
                    .color(egui::Color32::WHITE),
            )
            .fill(STOP);
            if ui.add(estop).clicked() {
                out.extend(self.client.act(Action::Command(Command::EStop)));
            }
        }
        ui.separator();
        ui.label(
            "browser e-stop is a convenience; the robot's hardware e-stop is the one that counts",
        )
        .on_hover_text(
            "The browser's link can be slow or lost; only the hardware e-stop cuts power.",
        );
    }
}
