//! Review's playback, the same on the desktop and the web: a cursor on the recorded session's
//! clock, moved by play (at a chosen speed), the scrub bar and the jumps to events (phase
//! changes, operator commands, cycle outcomes, campaign trials), all on the file's clock. The
//! console's model is the recorded updates folded up to the cursor: forward it folds the next
//! ones in, backward it folds again from the start (updates are in memory without their pixels
//! and cheap to fold); the frames shown get their pixels from a [`frames::FrameSource`], so a
//! seek does not stall. A session may arrive in parts (the web console's does): [`Playback::extend`]
//! adds the next, and the bar says how much has come.

pub mod frames;

use vader_core::harvest::{Event, Outcome};
use web_time::Instant;

use crate::flow::Update;
use crate::model::ConsoleModel;
use crate::placed::place;
use frames::FrameSource;

/// Playback speeds offered.
const SPEEDS: [f64; 6] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0];

/// Something worth jumping to.
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    /// Clock time, s.
    pub at: f64,
    /// In words.
    pub what: String,
}

/// One harvest attempt of the session.
#[derive(Debug, Clone, PartialEq)]
pub struct Harvest {
    /// When it started and ended, clock time, s.
    pub span: (f64, f64),
    /// Its outcome in words.
    pub outcome: String,
}

/// The recorded session's name as the bar shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct Named {
    /// Its file's name.
    pub file: String,
    /// Where it is, shown when hovered.
    pub place: String,
    /// How to get back to the live robot from here.
    pub to_live: String,
}

/// The review cursor and what has been folded into the model.
pub struct Playback<S> {
    named: Named,
    updates: Vec<(f64, Update)>,
    /// How many updates the session has in all (more than `updates` while it arrives).
    total: usize,
    marks: Vec<Mark>,
    harvests: Vec<Harvest>,
    applied: usize,
    time: f64,
    playing: bool,
    speed: f64,
    last: Option<Instant>,
    frames: S,
    /// Whether shown frames were still on their way at the last update.
    decoding: bool,
}

impl<S: FrameSource> Playback<S> {
    /// Playback of `updates` (each with its clock time, s, in order; `total` in all, the rest
    /// to come by [`Playback::extend`]), paused at the start, its pixels from `frames`.
    pub fn new(named: Named, updates: Vec<(f64, Update)>, total: usize, frames: S) -> Self {
        let mut playback = Playback {
            named,
            updates: Vec::new(),
            total,
            marks: Vec::new(),
            harvests: Vec::new(),
            applied: 0,
            time: 0.0,
            playing: false,
            speed: 1.0,
            last: None,
            frames,
            decoding: false,
        };
        playback.extend(updates);
        playback
    }

    /// Adds the session's next updates (in order, after those it has).
    pub fn extend(&mut self, more: Vec<(f64, Update)>) {
        self.marks
            .extend(more.iter().filter_map(|(t, u)| mark(*t, u)));
        self.harvests
            .extend(more.iter().filter_map(|(t, u)| harvest(*t, u)));
        self.updates.extend(more);
        self.total = self.total.max(self.updates.len());
    }

    /// How much of the session has come, 0..1.
    pub fn arrived(&self) -> f64 {
        self.updates.len() as f64 / self.total.max(1) as f64
    }

    /// The pixels' source.
    pub fn frames(&self) -> &S {
        &self.frames
    }

    /// The same, to hand it what came.
    pub fn frames_mut(&mut self) -> &mut S {
        &mut self.frames
    }

    /// The cursor, s of clock time.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The session's last recorded time (so far), s.
    pub fn end(&self) -> f64 {
        self.updates.last().map_or(0.0, |(t, _)| *t)
    }

    /// The events to jump to.
    pub fn marks(&self) -> &[Mark] {
        &self.marks
    }

    /// The session's harvest attempts, in order.
    pub fn harvests(&self) -> &[Harvest] {
        &self.harvests
    }

    /// Moves the cursor to `t` (clamped to the session).
    pub fn seek(&mut self, t: f64) {
        self.time = t.clamp(0.0, self.end());
    }

    /// Starts or stops playing.
    pub fn set_playing(&mut self, playing: bool) {
        self.playing = playing;
        self.last = None;
    }

    /// Advances a playing cursor by the wall time since the last call, then brings `model` to
    /// the cursor (`fresh` makes an empty model for a seek backwards).
    pub fn update(&mut self, model: &mut ConsoleModel, fresh: impl FnOnce() -> ConsoleModel) {
        if self.playing {
            let now = Instant::now();
            if let Some(last) = self.last {
                self.seek(self.time + (now - last).as_secs_f64() * self.speed);
            }
            self.last = Some(now);
            // Played to the end of what has come: the end if it all has.
            if self.time >= self.end() && self.arrived() >= 1.0 {
                self.set_playing(false);
            }
        }
        let due = self.updates.partition_point(|(t, _)| *t <= self.time);
        if due < self.applied {
            *model = fresh();
            self.applied = 0;
        }
        for (_, update) in &self.updates[self.applied..due] {
            model.apply(update.clone());
        }
        self.applied = due;
        self.decoding = frames::fill(&mut self.frames, model);
        if self.playing {
            frames::prefetch_ahead(&mut self.frames, &self.updates[due..]);
        }
    }

    /// Whether the window must keep repainting: the cursor moves, frames are on their way, or
    /// the session is still arriving.
    pub fn busy(&self) -> bool {
        self.playing || self.decoding || self.arrived() < 1.0
    }

    /// Whether the cursor is moving.
    pub fn playing(&self) -> bool {
        self.playing
    }

    /// The review bar: which file, where the cursor stands and how to get back to live; then
    /// play/pause, speed, the jumps and the scrub bar.
    pub fn bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal(|ui| {
            ui.strong("REVIEW");
            ui.label(egui::RichText::new(&self.named.file).monospace())
                .on_hover_text(&self.named.place);
            ui.label(format!("at {:.1} s of {:.1} s", self.time, self.end()));
            if self.arrived() < 1.0 {
                ui.add(
                    egui::ProgressBar::new(self.arrived() as f32)
                        .desired_width(160.0)
                        .text(format!("reading {:.0} %", 100.0 * self.arrived())),
                );
            }
            ui.weak(format!(
                "a recording: nothing here moves the robot. {}",
                self.named.to_live
            ));
        });
        ui.horizontal(|ui| {
            if button(ui, "To start") {
                self.seek(0.0);
            }
            if button(ui, "Previous event") {
                let t = self.time;
                if let Some(m) = self.marks.iter().rev().find(|m| m.at < t - 1e-6) {
                    self.seek(m.at);
                }
            }
            let label = if self.playing { "Pause review" } else { "Play" };
            if button(ui, label) {
                self.set_playing(!self.playing);
            }
            if button(ui, "Next event") {
                let t = self.time;
                if let Some(m) = self.marks.iter().find(|m| m.at > t + 1e-6) {
                    self.seek(m.at);
                }
            }
            egui::ComboBox::from_label("speed")
                .selected_text(format!("{}x", self.speed))
                .show_ui(ui, |ui| {
                    for s in SPEEDS {
                        ui.selectable_value(&mut self.speed, s, format!("{s}x"));
                    }
                });
            let mut t = self.time;
            let end = self.end().max(1e-3);
            let slider = egui::Slider::new(&mut t, 0.0..=end)
                .suffix(" s")
                .fixed_decimals(1)
                .text(format!("of {end:.1} s"));
            let scrub = ui.add_sized([ui.available_width() - 120.0, 18.0], slider);
            // Only the operator's own moves: the slider rounds what it shows, which must not
            // move the cursor.
            let touched = scrub.dragged() || scrub.clicked() || scrub.has_focus();
            if scrub.changed() && touched {
                self.seek(t);
            }
        });
        ui.horizontal_wrapped(|ui| {
            let at = self.time;
            if let Some(m) = self.marks.iter().rev().find(|m| m.at <= at + 1e-6) {
                ui.weak(format!("last event: {:.1} s {}", m.at, m.what));
            }
            if !self.harvests.is_empty() {
                ui.separator();
                ui.label("harvests:");
            }
            let mut jump = None;
            for (i, h) in self.harvests.iter().enumerate() {
                let text = format!("{} {} ({:.1} s)", i + 1, h.outcome, h.span.1 - h.span.0);
                if ui
                    .small_button(text)
                    .on_hover_text("jump to its start")
                    .clicked()
                {
                    jump = Some(h.span.0);
                }
            }
            if let Some(t) = jump {
                self.seek(t);
            }
        });
    }
}

/// A labelled button of the bar, placed for automation; whether it was clicked.
fn button(ui: &mut egui::Ui, label: &str) -> bool {
    let response = ui.button(label);
    place(ui, label, &response);
    response.clicked()
}

/// The harvest attempt an update at `at` ends, if it ends one.
fn harvest(at: f64, update: &Update) -> Option<Harvest> {
    let Update::Harvest(Event::Cycle(c)) = update else {
        return None;
    };
    Some(Harvest {
        span: (at - (c.span.1 - c.span.0), at),
        outcome: match &c.outcome {
            Outcome::Completed => "harvested".to_string(),
            Outcome::Failed { failure, .. } => format!("failed: {failure}"),
        },
    })
}

/// The jump mark of an update at `at` on the file's clock, if it is an event.
fn mark(at: f64, update: &Update) -> Option<Mark> {
    let event = match update {
        Update::Harvest(event) => event,
        Update::Trial(trial) => {
            return Some(Mark {
                at,
                what: format!("trial {} (seed {}) begins", trial.index, trial.seed),
            });
        }
        _ => return None,
    };
    let what = match event {
        Event::Transition { to, reason, .. } => format!("{to}: {reason}"),
        Event::Command {
            command, result, ..
        } => match result {
            Ok(()) => format!("operator: {command}"),
            Err(why) => format!("operator: {command} (refused: {why})"),
        },
        Event::Cycle(c) => match &c.outcome {
            Outcome::Completed => format!("cycle {} harvested", c.index + 1),
            Outcome::Failed { failure, detail } => {
                format!("cycle {} failed: {failure} ({detail})", c.index + 1)
            }
        },
        _ => return None,
    };
    Some(Mark { at, what })
}
