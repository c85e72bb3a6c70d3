//! The web console's window: a strip saying where the link stands, who this browser is and who
//! commands (with take and release), over `vader_ui`'s panels, the same as the desktop's. Each
//! frame takes what the server sent and returns what to send it.
//!
//! A lost link is tried again by itself, after 1 s, then 2, 4 and 8, then every 10 s, until a
//! welcome comes: the console starts afresh from the server's catch-up. Control is not taken
//! back by itself: the server freed it (and paused a harvest in motion) when the link was lost,
//! and taking it again is the operator's decision.

use serde::Serialize;
use vader_core::harvest::Command;
use vader_ui::action::Action;
use vader_ui::placed::{PlacedButton, place};
use vader_ui::remote::{ClientMessage, Rights, Served, ServerMessage, WireError};
use vader_ui::view::ConsoleView;

use crate::client::{Client, Link};

/// The colour of the strip's warnings.
const WARN: egui::Color32 = egui::Color32::from_rgb(230, 160, 60);
/// The longest wait between tries to reconnect, s.
const RETRY_MAX: f64 = 10.0;

/// What the page should do about its link this frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tick {
    /// Nothing: the link is open or opening.
    Nothing,
    /// Wait this long, s, then try to reconnect.
    Wait(f64),
    /// Open a new socket now (then call [`WebConsole::reconnected`]).
    Reconnect,
}

/// The shortest time between repaints while a review plays or its frames come (15 Hz, as the
/// desktop's).
const REVIEW_REPAINT: std::time::Duration = std::time::Duration::from_millis(66);
/// The e-stop's colour (as on the desktop bar).
const STOP: egui::Color32 = egui::Color32::from_rgb(200, 40, 40);

/// What the page shows now, for a browser's automation (see `vader_ui::placed`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Shown {
    /// `connecting`, `open` or why it closed.
    pub link: String,
    /// This browser's name, once welcomed.
    pub you: Option<String>,
    /// Who commands, by name.
    pub holder: Option<String>,
    /// Whether this browser commands.
    pub holding: bool,
    /// The phase the panels show, as the console names it.
    pub phase: Option<String>,
    /// Frames drawn with the session's model.
    pub frames: u64,
    /// Cameras whose frame the feeds show.
    pub feeds: usize,
    /// Every labelled button of the frame just drawn.
    pub buttons: Vec<PlacedButton>,
    /// The review cursor, when a recording is shown.
    pub review: Option<ReviewShown>,
}

/// Where a browser's review stands.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReviewShown {
    /// The cursor, s of the recording's clock.
    pub at: f64,
    /// The recording's end (so far), s.
    pub end: f64,
    /// How much of it has come, 0..1.
    pub arrived: f64,
    /// Its events' times, s.
    pub marks: Vec<f64>,
    /// Frames asked for and not come yet.
    pub in_flight: usize,
}

/// The client and the panels it draws.
pub struct WebConsole {
    client: Client,
    view: Option<(u64, ConsoleView)>,
    placed: Vec<PlacedButton>,
    frames: u64,
    /// Tries to reconnect since the last welcome.
    tries: u32,
    /// When the next try is due, page clock s (set once the link is lost).
    retry_at: Option<f64>,
    /// The page clock at the last tick, s.
    now: f64,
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
            placed: Vec::new(),
            frames: 0,
            tries: 0,
            retry_at: None,
            now: 0.0,
        }
    }

    /// What to do about the link at `now`, page clock s.
    pub fn tick(&mut self, now: f64) -> Tick {
        self.now = now;
        match self.client.link() {
            Link::Closed(_) => {
                let wait = (2f64.powi(self.tries.min(8) as i32)).min(RETRY_MAX);
                let at = *self.retry_at.get_or_insert(now + wait);
                if now >= at {
                    Tick::Reconnect
                } else {
                    Tick::Wait(at - now)
                }
            }
            Link::Open => {
                self.tries = 0;
                self.retry_at = None;
                Tick::Nothing
            }
            Link::Connecting => Tick::Nothing,
        }
    }

    /// A new socket is opening: the console starts afresh, as on a fresh load.
    pub fn reconnected(&mut self) {
        self.tries += 1;
        self.retry_at = None;
        self.client = Client::new();
        self.view = None;
    }

    /// What the page shows now.
    pub fn shown(&self) -> Shown {
        let link = match self.client.link() {
            Link::Connecting => "connecting".to_string(),
            Link::Open => "open".to_string(),
            Link::Closed(why) => why.clone(),
        };
        Shown {
            link,
            you: self.client.welcome().map(|w| w.you.clone()),
            holder: self.client.control().holder.clone(),
            holding: self.client.holds_control(),
            phase: self.client.model().map(|m| m.phase.0.to_string()),
            feeds: self
                .client
                .model()
                .map_or(0, |m| m.feeds.iter().flatten().count()),
            frames: self.frames,
            buttons: self.placed.clone(),
            review: self.client.playback().map(|p| ReviewShown {
                at: p.time(),
                end: p.end(),
                arrived: p.arrived(),
                marks: p.marks().iter().map(|m| m.at).collect(),
                in_flight: p.frames().in_flight(),
            }),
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
        vader_ui::placed::forget(ui.ctx());
        egui::Panel::top("link").show(ui, |ui| {
            ui.horizontal(|ui| self.strip(ui, &mut out));
        });
        if let Some(playback) = self.client.playback_mut() {
            egui::Panel::top("review").show(ui, |ui| {
                ui.add_space(4.0);
                playback.bar(ui);
                ui.add_space(2.0);
            });
        }
        self.placed = vader_ui::placed::placed(ui.ctx());
        let (asks, busy) = self.client.review_frame();
        out.extend(asks);
        if busy {
            ui.ctx().request_repaint_after(REVIEW_REPAINT);
        }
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
        self.frames += 1;
        self.placed.extend(vader_ui::placed::placed(ui.ctx()));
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
                let retry = match self.retry_at {
                    Some(at) if at > self.now => {
                        format!("trying again in {:.0} s", (at - self.now).ceil())
                    }
                    _ => "trying again".to_string(),
                };
                ui.colored_label(WARN, format!("link lost: {why}; {retry}"));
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
        if welcome.served == Served::Review {
            ui.label("a recorded session: this browser reviews it on a cursor of its own");
            return;
        }
        match (&holder, self.client.holds_control()) {
            (_, true) => {
                ui.strong("you command the robot");
                let release = ui.button("Release control");
                place(ui, "Release control", &release);
                if release.clicked() {
                    out.extend(self.client.release_control());
                }
            }
            (Some(other), false) => {
                ui.label(format!("{other} commands the robot"));
            }
            (None, false) if rights == Rights::Command => {
                ui.label("nobody commands from a browser");
                let take = ui.button("Take control");
                place(ui, "Take control", &take);
                if take.clicked() {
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
            let estop = ui.add(estop);
            place(ui, "E-STOP", &estop);
            if estop.clicked() {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lost_link_is_tried_again_sooner_first_then_every_ten_seconds() {
        let mut console = WebConsole::new();
        assert_eq!(console.tick(0.0), Tick::Nothing, "opening");
        console.client().closed("the robot went away".into());
        let mut now = 5.0;
        let mut waits = Vec::new();
        for _ in 0..7 {
            let Tick::Wait(wait) = console.tick(now) else {
                panic!("a wait first");
            };
            waits.push(wait);
            now += wait;
            assert_eq!(console.tick(now), Tick::Reconnect);
            console.reconnected();
            assert_eq!(console.shown().link, "connecting");
            // The new socket fails too.
            console.client().closed("refused".into());
        }
        assert_eq!(waits, [1.0, 2.0, 4.0, 8.0, 10.0, 10.0, 10.0]);
    }
}
