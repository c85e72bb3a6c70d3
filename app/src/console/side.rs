//! The side panel: the target and the pepper queue, the devices in plain words, the settings,
//! and the jog controls for arms held in teleop.

use eframe::egui;
use nalgebra::Vector3;
use vader_core::harvest::{Command, Gates, Phase, Setting, TargetRule};

use super::controls::Action;
use super::model::{ConsoleModel, PepperStatus};
use super::session::Jog;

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
                PepperStatus::Harvested => {
                    ("harvested".into(), egui::Color32::from_rgb(90, 210, 120))
                }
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

/// Every device's state in plain words.
pub fn devices(ui: &mut egui::Ui, model: &ConsoleModel) {
    let Some(live) = &model.live else {
        ui.weak("no device report yet");
        return;
    };
    egui::Grid::new("devices").striped(true).show(ui, |ui| {
        for (arm, status) in model.rig.arms.iter().zip(&live.arms) {
            ui.label(format!("{} arm", arm.name));
            match &status.fault {
                Some(fault) => ui.colored_label(egui::Color32::from_rgb(230, 60, 60), fault),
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
                        ui.colored_label(egui::Color32::from_rgb(250, 190, 40), text)
                            .on_hover_text(
                                "no new frame: the camera is silent or the preview is off",
                            )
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
        ui.label("teleop link");
        ui.weak("no GELLO leader connected: jog in teleop");
        ui.end_row();
    });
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
    if !held {
        ui.weak("take over first: jog drives the arms only in teleop");
    }
}
