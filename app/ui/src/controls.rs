//! The operator's controls: the always-visible e-stop (also on Escape), start, pause and
//! resume, approve and reject, abort, take over and release, skip (and take over) highlighted
//! when a target needs help, and the e-stop's reset. A button
//! that does not apply now is disabled, and says why when hovered.

use vader_core::harvest::{Command, Phase};

use crate::action::Action;
use crate::flow::RunStatus;
use crate::model::{ConsoleModel, approval_label};
use crate::placed::place;

/// The key that presses the e-stop from anywhere in the console.
pub const E_STOP_KEY: egui::Key = egui::Key::Escape;

fn command_button(
    ui: &mut egui::Ui,
    model: &ConsoleModel,
    label: &str,
    command: Command,
    actions: &mut Vec<Action>,
) {
    button_for(ui, model, label, command, None, actions);
}

/// A command's button, filled with `highlight` when the harvester waits for it.
fn button_for(
    ui: &mut egui::Ui,
    model: &ConsoleModel,
    label: &str,
    command: Command,
    highlight: Option<egui::Color32>,
    actions: &mut Vec<Action>,
) {
    let admissible = model.admissible(command);
    let mut button = egui::Button::new(label).min_size(egui::vec2(84.0, 28.0));
    if let Some(fill) = highlight {
        button = button.fill(fill);
    }
    let response = ui.add_enabled(admissible.is_ok(), button);
    place(ui, label, &response);
    let response = match admissible {
        Err(why) => response.on_disabled_hover_text(why.to_string()),
        Ok(()) => response,
    };
    if response.clicked() {
        actions.push(Action::Command(command));
    }
}

/// The phase's colour in the console.
pub fn phase_colour(phase: Phase) -> egui::Color32 {
    match phase {
        Phase::EStopped | Phase::Faulted => egui::Color32::from_rgb(230, 40, 40),
        Phase::AwaitingApproval | Phase::NeedsHelp => egui::Color32::from_rgb(250, 190, 40),
        Phase::Paused | Phase::Aborting => egui::Color32::from_rgb(240, 140, 40),
        Phase::TakenOver => egui::Color32::from_rgb(80, 170, 255),
        Phase::Done => egui::Color32::from_gray(160),
        _ => egui::Color32::from_rgb(90, 210, 120),
    }
}

/// The control bar; returns what was pressed (the e-stop key included).
pub fn bar(ui: &mut egui::Ui, model: &ConsoleModel) -> Vec<Action> {
    let mut actions = Vec::new();
    if ui.input(|i| i.key_pressed(E_STOP_KEY)) {
        actions.push(Action::Command(Command::EStop));
    }
    ui.horizontal(|ui| {
        let latched = model.phase.0 == Phase::EStopped
            && matches!(model.run, RunStatus::Running | RunStatus::Died(_));
        let e_stop = egui::Button::new(
            egui::RichText::new(if latched { "E-STOPPED" } else { "E-STOP" })
                .strong()
                .size(18.0)
                .color(egui::Color32::WHITE),
        )
        .fill(egui::Color32::from_rgb(200, 20, 20))
        .min_size(egui::vec2(120.0, 36.0));
        let e_stop = ui.add(e_stop);
        place(ui, "E-STOP", &e_stop);
        if e_stop
            .on_hover_text("stops both arms and the platform at once (Esc)")
            .clicked()
        {
            actions.push(Action::Command(Command::EStop));
        }
        if latched && model.run == RunStatus::Running {
            command_button(ui, model, "Reset e-stop", Command::ResetEStop, &mut actions);
        } else if model.phase.0 == Phase::Faulted && model.run == RunStatus::Running {
            // The same reset: the harvester reconnects the lost device and parks the arms.
            command_button(ui, model, "Reconnect", Command::ResetEStop, &mut actions);
        }
        ui.separator();
        let start = ui.add_enabled(
            model.run == RunStatus::Ready,
            egui::Button::new("Start").min_size(egui::vec2(84.0, 28.0)),
        );
        place(ui, "Start", &start);
        let start = match &model.run {
            RunStatus::Ready => start,
            RunStatus::Running => start.on_disabled_hover_text("the harvest is running"),
            RunStatus::Finished(_) => start.on_disabled_hover_text("the harvest is over"),
            RunStatus::Failed(why) | RunStatus::Died(why) => {
                start.on_disabled_hover_text(why.as_str())
            }
        };
        if start.clicked() {
            actions.push(Action::Start);
        }
        let over = model.row_over();
        let next = ui
            .add_enabled(
                over,
                egui::Button::new("Next row").min_size(egui::vec2(84.0, 28.0)),
            )
            .on_hover_text("a new simulated row (the scene's next seed)")
            .on_disabled_hover_text("this row's harvest is not over");
        if next.clicked() {
            actions.push(Action::NextRow);
        }
        if model.phase.0 == Phase::Paused {
            command_button(ui, model, "Resume", Command::Resume, &mut actions);
        } else {
            command_button(ui, model, "Pause", Command::Pause, &mut actions);
        }
        command_button(ui, model, "Approve", Command::Approve, &mut actions);
        command_button(ui, model, "Reject", Command::Reject, &mut actions);
        command_button(ui, model, "Abort", Command::Abort, &mut actions);
        // A target that needs help waits for one of these two.
        let help = (model.phase.0 == Phase::NeedsHelp && model.help.is_some())
            .then(|| phase_colour(Phase::NeedsHelp).gamma_multiply(0.6));
        if model.phase.0 == Phase::TakenOver {
            command_button(ui, model, "Release", Command::Release, &mut actions);
        } else {
            button_for(
                ui,
                model,
                "Take over",
                Command::TakeOver,
                help,
                &mut actions,
            );
        }
        if help.is_some() {
            button_for(ui, model, "Skip", Command::Skip, help, &mut actions);
        }
        ui.separator();
        status(ui, model);
    });
    actions
}

/// Where the harvest stands: the phase and how long it has lasted, what awaits approval or
/// help, and how the run ended; the whole bar in review, where nothing can be commanded.
pub fn status(ui: &mut egui::Ui, model: &ConsoleModel) {
    let (phase, since) = model.phase;
    ui.label(
        egui::RichText::new(phase.label())
            .strong()
            .size(16.0)
            .color(phase_colour(phase)),
    );
    ui.label(format!("{:.1} s", (model.now() - since).max(0.0)));
    if let Some(what) = model.awaiting {
        let detail = match (&model.plan, what) {
            (Some(plan), vader_core::harvest::Approval::Plan) => {
                format!(
                    ": {} ({:.1} s, shown in 3D)",
                    plan.what,
                    plan.schedule.duration()
                )
            }
            _ => String::new(),
        };
        ui.label(
            egui::RichText::new(format!("approve the {}{detail}?", approval_label(what)))
                .color(phase_colour(Phase::AwaitingApproval)),
        );
    }
    if let (Phase::NeedsHelp, Some(needed)) = (phase, &model.help) {
        let countdown = match needed.skip_at {
            Some(at) => format!("; skipped in {:.0} s", (at - model.now()).max(0.0)),
            None => String::new(),
        };
        ui.label(
            egui::RichText::new(format!(
                "{} attempts failed ({}): take over or skip{countdown}",
                needed.attempts, needed.why
            ))
            .color(phase_colour(Phase::NeedsHelp)),
        );
    }
    match &model.run {
        RunStatus::Finished(why) | RunStatus::Failed(why) => {
            ui.label(why.as_str());
        }
        RunStatus::Died(why) => {
            ui.label(
                egui::RichText::new(format!("{why}: the arms are stopped; start the next row"))
                    .strong()
                    .color(phase_colour(Phase::EStopped)),
            );
        }
        RunStatus::Ready | RunStatus::Running => {}
    }
}
