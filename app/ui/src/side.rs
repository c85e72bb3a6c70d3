//! The side panel: the target and the pepper queue, the devices and the GELLO link in plain
//! words, the settings, and teleop: the leaders' alignment and the jog controls.

use nalgebra::Vector3;
use vader_core::harvest::{Command, Gates, Phase, Setting, TargetRule};
use vader_core::teleop::Role;
use vader_core::teleop::{Engagement, TeleopOptions};

use crate::action::{Action, Jog};
use crate::flow::LiveSample;
use crate::model::{ConsoleModel, PepperStatus};

/// A camera frame older than this is flagged, s of clock time.
const STALE_FRAME: f64 = 5.0;

/// Jog step of a joint, rad.
const JOINT_STEP: f64 = 2.0 * std::f64::consts::PI / 180.0;
/// Jog step of the tool, m.
const CARTESIAN_STEP: f64 = 0.005;

/// The jog panel's choices kept between frames.
#[derive(Debug, Clone, Copy, Default)]
pub struct JogState {
    /// The arm jogged, in the rig's order.
    pub arm: usize,
}

/// The pepper queue with each pepper's status.
pub fn queue(ui: &mut egui::Ui, model: &ConsoleModel) {
    if let Some(t) = &model.target {
        ui.label(format!(
            "target: ({:.3}, {:.3}, {:.3}) m, quality {:.2}",
            t.centre.x, t.centre.y, t.centre.z, t.quality
        ));
    }
    if model.queue.is_empty() {
        ui.weak("no pepper seen yet");
        return;
    }
    egui::Grid::new("queue").striped(true).show(ui, |ui| {
        for (i, p) in model.queue.iter().enumerate() {
            let (text, colour) = match &p.status {
                PepperStatus::Queued => ("queued".to_string(), egui::Color32::GRAY),
                PepperStatus::Target => ("target".into(), egui::Color32::from_rgb(255, 40, 230)),
                PepperStatus::Harvested => ("harvested".into(), GREEN),
                PepperStatus::Failed(f, _) => (
                    format!("failed: {f}"),
                    egui::Color32::from_rgb(240, 120, 60),
                ),
                PepperStatus::Skipped(f, _) => (format!("skipped: {f}"), egui::Color32::GRAY),
            };
            ui.label(format!("#{}", i + 1));
            ui.label(format!("y {:+.2} z {:.2}", p.centre.y, p.centre.z));
            let label = ui.colored_label(colour, text);
            if let PepperStatus::Failed(_, why) | PepperStatus::Skipped(_, why) = &p.status {
                label.on_hover_text(why.as_str());
            }
            ui.end_row();
        }
    });
}

/// Every device's state in plain words; how the drivers opened, the link and the recording
/// show before the first device report too.
pub fn devices(ui: &mut egui::Ui, model: &ConsoleModel) {
    if model.live.is_none() {
        ui.weak("no device report yet");
    }
    egui::Grid::new("devices").striped(true).show(ui, |ui| {
        if let Some(live) = &model.live {
            live_rows(ui, model, live);
        }
        driver_rows(ui, model);
        link_rows(ui, model);
        recording_row(ui, model);
    });
}

/// The rows of the latest device report: arms, tools, cameras and the platform.
fn live_rows(ui: &mut egui::Ui, model: &ConsoleModel, live: &LiveSample) {
    for (arm, status) in model.rig.arms.iter().zip(&live.arms) {
        ui.label(format!("{} arm", arm.name));
        match &status.fault {
            Some(fault) => ui.colored_label(RED, fault),
            None => ui.label(format!("{:?}", status.motion).to_lowercase()),
        };
        ui.end_row();
    }
    for (name, tool) in ["gripper", "cutter"].iter().zip(&live.tools) {
        ui.label(*name);
        ui.label(format!(
            "{:.0} % open (commanded {:.0} %)",
            tool.open_percent, tool.target_percent
        ));
        ui.end_row();
    }
    for (arm, feed) in model.rig.arms.iter().zip(&model.feeds) {
        ui.label(format!("{} camera", arm.name));
        match feed {
            Some(f) => {
                let age = (live.time - f.view.frame.stamp).max(0.0);
                let text = format!("frame {age:.1} s ago");
                if age > STALE_FRAME {
                    ui.colored_label(AMBER, text)
                        .on_hover_text("no new frame: the camera is silent or the preview is off")
                } else {
                    ui.label(text)
                }
            }
            None => ui.weak("no frame yet"),
        };
        ui.end_row();
    }
    ui.label("platform");
    ui.label(if live.platform.moving {
        format!(
            "driving to {:+.2} m (at {:+.2} m)",
            live.platform.target, live.platform.position
        )
    } else {
        format!("at {:+.2} m along the row", live.platform.position)
    });
    ui.end_row();
}

/// The real drivers' rows of the devices grid: each device's driver and whether it answered
/// when the session opened it (simulated devices have none).
fn driver_rows(ui: &mut egui::Ui, model: &ConsoleModel) {
    for line in model.devices.iter().filter(|l| l.driver != "sim") {
        ui.label(format!("{} driver", line.device));
        match &line.state {
            Ok(state) => ui.label(format!("{}: {state}", line.driver)),
            Err(why) => ui.colored_label(RED, format!("{}: {why}", line.driver)),
        };
        ui.end_row();
    }
}

/// Where the session is recorded, what is written, and what the disk could not keep up with.
fn recording_row(ui: &mut egui::Ui, model: &ConsoleModel) {
    ui.label("recording");
    match &model.recording {
        None => {
            ui.weak("off");
        }
        Some((path, stats)) => {
            let text = format!("{} ({} messages)", path.display(), stats.written);
            let label = match (&stats.error, stats.dropped) {
                (Some(e), _) => ui.colored_label(RED, format!("stopped: {e}")),
                (None, 0) => ui.label(text),
                (None, dropped) => ui.colored_label(AMBER, format!("{text}, {dropped} dropped")),
            };
            label.on_hover_text(path.display().to_string());
        }
    }
    ui.end_row();
}

/// The GELLO link's rows of the devices grid: where it listens, who is connected, the round
/// trip, and the latest problem.
fn link_rows(ui: &mut egui::Ui, model: &ConsoleModel) {
    ui.label("GELLO link");
    let Some(info) = &model.link else {
        ui.weak("off: jog is the teleop");
        ui.end_row();
        return;
    };
    ui.label(format!("listening on {}", info.url))
        .on_hover_text(format!(
            "vader gello --connect {} --token {}",
            info.url, info.token
        ));
    ui.end_row();
    ui.label("GELLO token");
    ui.monospace(&info.token);
    ui.end_row();
    let Some(status) = &model.teleop else {
        return;
    };
    let link = &status.link;
    ui.label("GELLO stations");
    if link.stations.is_empty() {
        ui.weak("none connected");
    } else {
        ui.vertical(|ui| {
            for s in &link.stations {
                let role = match s.role {
                    Role::Control => "in control",
                    Role::Watch => "watching",
                };
                ui.label(format!("{} ({}) {role}", s.name, s.peer));
            }
        });
    }
    ui.end_row();
    if let Some(rtt) = link.rtt {
        ui.label("round trip");
        let median = link.rtt_median.unwrap_or(rtt);
        ui.label(format!(
            "{:.2} ms (median {:.2} ms), {} samples",
            rtt.as_secs_f64() * 1e3,
            median.as_secs_f64() * 1e3,
            link.samples
        ));
        ui.end_row();
    }
    ui.label("follower loop");
    ui.label(format!(
        "100 Hz, period jitter p99 {:.2} ms",
        status.jitter.p99.as_secs_f64() * 1e3
    ));
    ui.end_row();
    if let Some(problem) = link.last_problem.as_ref().or(status.problem.as_ref()) {
        ui.label("link problem");
        ui.colored_label(AMBER, problem).on_hover_text(format!(
            "{} refused, {} rejected so far",
            link.refused, link.rejected
        ));
        ui.end_row();
    }
}

const GREEN: egui::Color32 = egui::Color32::from_rgb(90, 210, 120);
const AMBER: egui::Color32 = egui::Color32::from_rgb(250, 190, 40);
const RED: egui::Color32 = egui::Color32::from_rgb(230, 60, 60);

/// The takeover alignment: for each arm, where it stands with its leader and each joint's
/// mismatch as a bar (green: aligned; amber: converging; red: beyond 0.8 rad, refused).
pub fn alignment(ui: &mut egui::Ui, model: &ConsoleModel) {
    let Some(status) = model.teleop.as_ref().filter(|s| s.enabled) else {
        if model.link.is_some() {
            ui.weak("GELLO: the leaders drive the arms once you take over");
        }
        return;
    };
    let refuse = TeleopOptions::default().refuse_beyond;
    let engage = TeleopOptions::default().engage_within;
    for (arm, teleop) in model.rig.arms.iter().zip(&status.arms) {
        let colour = match teleop.engagement {
            Engagement::Engaged => GREEN,
            Engagement::Converging => AMBER,
            Engagement::NoLeader => egui::Color32::GRAY,
            _ => RED,
        };
        ui.colored_label(colour, format!("{} arm: {}", arm.name, teleop.engagement));
        if !matches!(
            teleop.engagement,
            Engagement::NoLeader | Engagement::Stale(_)
        ) {
            for (j, m) in teleop.mismatch.iter().enumerate() {
                ui.horizontal(|ui| {
                    // Rounded first, so a hair's mismatch does not read "-0.00".
                    let shown = (m * 100.0).round() / 100.0 + 0.0;
                    ui.monospace(format!("J{} {shown:+.2} rad", j + 1));
                    mismatch_bar(ui, m.abs(), engage, refuse);
                });
            }
        }
    }
}

/// One joint's mismatch as a bar on a 0..1 rad scale, with the refusal threshold marked.
fn mismatch_bar(ui: &mut egui::Ui, mismatch: f64, engage: f64, refuse: f64) {
    let (rect, _) = ui.allocate_exact_size(egui::vec2(140.0, 10.0), egui::Sense::hover());
    let painter = ui.painter();
    painter.rect_filled(rect, 2.0, egui::Color32::from_gray(45));
    let scale = |v: f64| rect.left() + rect.width() * (v.min(1.0) as f32);
    let colour = if mismatch <= engage {
        GREEN
    } else if mismatch <= refuse {
        AMBER
    } else {
        RED
    };
    let bar = egui::Rect::from_min_max(rect.min, egui::pos2(scale(mismatch), rect.max.y));
    painter.rect_filled(bar, 2.0, colour);
    let x = scale(refuse);
    painter.line_segment(
        [egui::pos2(x, rect.top()), egui::pos2(x, rect.bottom())],
        egui::Stroke::new(1.5, egui::Color32::WHITE),
    );
}

/// The settings; changes become commands.
pub fn settings(ui: &mut egui::Ui, model: &mut ConsoleModel, actions: &mut Vec<Action>) {
    let before = model.settings;
    let s = &mut model.settings;
    egui::ComboBox::from_label("approval gates")
        .selected_text(gates_label(s.gates))
        .show_ui(ui, |ui| {
            for g in [Gates::None, Gates::Targets, Gates::Plans] {
                ui.selectable_value(&mut s.gates, g, gates_label(g));
            }
        });
    egui::ComboBox::from_label("target rule")
        .selected_text(rule_label(s.rule))
        .show_ui(ui, |ui| {
            for r in [TargetRule::Centre, TargetRule::Highest] {
                ui.selectable_value(&mut s.rule, r, rule_label(r));
            }
        });
    ui.add(
        egui::Slider::new(&mut s.speed_percent, 10..=100)
            .suffix(" %")
            .text("arm speed"),
    );
    let now = model.settings;
    let mut set = |setting| actions.push(Action::Command(Command::Set(setting)));
    if now.gates != before.gates {
        set(Setting::Gates(now.gates));
    }
    if now.rule != before.rule {
        set(Setting::Rule(now.rule));
    }
    if now.speed_percent != before.speed_percent {
        set(Setting::SpeedPercent(now.speed_percent));
    }
}

fn gates_label(g: Gates) -> &'static str {
    match g {
        Gates::None => "none (autonomous)",
        Gates::Targets => "each target",
        Gates::Plans => "each planned motion",
    }
}

fn rule_label(r: TargetRule) -> &'static str {
    match r {
        TargetRule::Centre => "closest to the centre",
        TargetRule::Highest => "highest first",
    }
}

/// Joint and Cartesian jog of one arm, and its tool; only while the arms are taken over.
pub fn jog(
    ui: &mut egui::Ui,
    model: &ConsoleModel,
    state: &mut JogState,
    actions: &mut Vec<Action>,
) {
    let held = model.phase.0 == Phase::TakenOver && model.admissible(Command::Release).is_ok();
    alignment(ui, model);
    ui.separator();
    let following = model.teleop.as_ref().is_some_and(|s| s.following());
    let held = held && !following;
    ui.horizontal(|ui| {
        for (i, arm) in model.rig.arms.iter().enumerate() {
            ui.selectable_value(&mut state.arm, i, arm.name.as_str());
        }
    });
    let arm = state.arm.min(model.rig.arms.len().saturating_sub(1));
    ui.add_enabled_ui(held, |ui| {
        let joints = model
            .live
            .as_ref()
            .and_then(|l| l.arms.get(arm))
            .map(|a| a.joints);
        egui::Grid::new("jog joints").show(ui, |ui| {
            for j in 0..7 {
                ui.label(format!("J{}", j + 1));
                if ui.button("−").clicked() {
                    actions.push(Action::Jog(Jog::Joint {
                        arm,
                        joint: j,
                        delta: -JOINT_STEP,
                    }));
                }
                ui.label(joints.map_or("-".into(), |q| format!("{:+7.1}°", q[j].to_degrees())));
                if ui.button("+").clicked() {
                    actions.push(Action::Jog(Jog::Joint {
                        arm,
                        joint: j,
                        delta: JOINT_STEP,
                    }));
                }
                ui.end_row();
            }
        });
        ui.horizontal(|ui| {
            for (label, axis) in [
                ("x", Vector3::x()),
                ("y", Vector3::y()),
                ("z", Vector3::z()),
            ] {
                for (sign, text) in [(-1.0, "−"), (1.0, "+")] {
                    if ui
                        .button(format!("{text}{label}"))
                        .on_hover_text(format!("move the tool 5 mm along {text}{label}"))
                        .clicked()
                    {
                        actions.push(Action::Jog(Jog::Cartesian {
                            arm,
                            delta: axis * sign * CARTESIAN_STEP,
                        }));
                    }
                }
            }
        });
        ui.horizontal(|ui| {
            for (label, open_percent) in [("Open tool", 100.0), ("Close tool", 0.0)] {
                if ui.button(label).clicked() {
                    actions.push(Action::Jog(Jog::Tool { arm, open_percent }));
                }
            }
        });
    });
    if following {
        ui.weak("a GELLO leader drives the arms: jog is off");
    } else if !held {
        ui.weak("take over first: jog drives the arms only in teleop");
    }
}
