//! The bottom panel: the timeline of phases for every harvest so far, per-phase timing and the
//! success counters (egui_plot), and the event log filtered by level and source.

use std::collections::HashSet;

use egui_plot::{Bar, BarChart, Legend, Plot};
use vader_core::harvest::Phase;

use crate::controls::phase_colour;
use crate::flow::{Level, Source};
use crate::model::ConsoleModel;

/// Which bottom view is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Tab {
    /// Phases over time, one row per cycle.
    #[default]
    Timeline,
    /// Mean time per phase and the success counters.
    Timing,
    /// The event log.
    Log,
}

/// The log's filter.
#[derive(Debug, Clone)]
pub struct LogFilter {
    /// The least level shown.
    pub level: Level,
    /// Sources shown.
    pub sources: HashSet<Source>,
}

impl Default for LogFilter {
    fn default() -> Self {
        LogFilter {
            level: Level::Info,
            sources: Source::ALL.into_iter().collect(),
        }
    }
}

/// The tab bar and the selected tab.
pub fn show(ui: &mut egui::Ui, model: &ConsoleModel, tab: &mut Tab, filter: &mut LogFilter) {
    ui.horizontal(|ui| {
        ui.selectable_value(tab, Tab::Timeline, "Timeline");
        ui.selectable_value(tab, Tab::Timing, "Timing");
        ui.selectable_value(tab, Tab::Log, "Log");
    });
    match tab {
        Tab::Timeline => timeline(ui, model),
        Tab::Timing => timing(ui, model),
        Tab::Log => log(ui, model, filter),
    }
}

/// One horizontal bar per phase visit, one row per cycle (latest at the top).
fn timeline(ui: &mut egui::Ui, model: &ConsoleModel) {
    let now = model.now();
    let mut charts: Vec<BarChart> = Vec::new();
    for phase in Phase::ALL {
        let bars: Vec<Bar> = model
            .timeline
            .iter()
            .filter(|s| s.phase == phase)
            .map(|s| {
                let end = s.span.1.unwrap_or(now);
                Bar::new(s.cycle as f64, (end - s.span.0).max(0.0))
                    .base_offset(s.span.0)
                    .width(0.7)
                    .fill(timeline_colour(phase))
                    .name(phase.label())
            })
            .collect();
        if !bars.is_empty() {
            charts.push(
                BarChart::new(phase.label(), bars)
                    .horizontal()
                    .color(timeline_colour(phase)),
            );
        }
    }
    Plot::new("timeline")
        .legend(Legend::default())
        .x_axis_label("clock time, s")
        .y_axis_label("cycle")
        .allow_scroll(false)
        .show(ui, |plot| {
            for chart in charts {
                plot.bar_chart(chart);
            }
        });
}

/// A colour per phase, the operator's states in their warning colours and the cycle's phases
/// spread round the colour wheel.
pub fn timeline_colour(phase: Phase) -> egui::Color32 {
    match phase {
        Phase::AwaitingApproval
        | Phase::Paused
        | Phase::Aborting
        | Phase::TakenOver
        | Phase::EStopped
        | Phase::Faulted
        | Phase::Done => phase_colour(phase),
        _ => {
            let i = Phase::ALL.iter().position(|p| *p == phase).unwrap_or(0);
            let hue = (i as f32 * 0.618_034).fract();
            egui::ecolor::Hsva::new(hue, 0.55, 0.85, 1.0).into()
        }
    }
}

/// Mean time per phase, and cycles completed against each failure.
fn timing(ui: &mut egui::Ui, model: &ConsoleModel) {
    let means = model.phase_means();
    let (completed, failures) = model.counters();
    ui.columns(2, |columns| {
        let phases: Vec<_> = means
            .iter()
            .map(|(phase, mean)| (phase.label(), *mean, timeline_colour(*phase), None))
            .collect();
        categories(&mut columns[0], "phase times", "mean time, s", &phases);
        let harvested = egui::Color32::from_rgb(90, 210, 120);
        let failed = egui::Color32::from_rgb(240, 120, 60);
        let outcomes: Vec<_> =
            std::iter::once(("harvested", completed as f64, harvested, Some(0.6)))
                .chain(
                    failures
                        .iter()
                        .map(|(f, n)| (f.label(), *n as f64, failed, Some(0.6))),
                )
                .collect();
        columns[1].label(format!(
            "{completed} of {} cycles harvested",
            model.cycles.len()
        ));
        categories(&mut columns[1], "outcomes", "cycles", &outcomes);
    });
}

/// A bar chart with one bar per named category (name, value, colour, width when not the
/// default), the names under the bars.
fn categories(
    ui: &mut egui::Ui,
    name: &str,
    unit: &str,
    bars: &[(&str, f64, egui::Color32, Option<f64>)],
) {
    let labels: Vec<String> = bars.iter().map(|b| b.0.to_string()).collect();
    let bars: Vec<Bar> = bars
        .iter()
        .enumerate()
        .map(|(i, &(label, value, colour, width))| {
            let bar = Bar::new(i as f64, value).name(label).fill(colour);
            match width {
                Some(w) => bar.width(w),
                None => bar,
            }
        })
        .collect();
    Plot::new(name)
        .y_axis_label(unit)
        .x_axis_formatter(move |mark, _| {
            labels
                .get(mark.value.round() as usize)
                .filter(|_| (mark.value - mark.value.round()).abs() < 1e-6)
                .cloned()
                .unwrap_or_default()
        })
        .allow_scroll(false)
        .show(ui, |plot| plot.bar_chart(BarChart::new(name, bars)));
}

fn level_colour(level: Level) -> egui::Color32 {
    match level {
        Level::Info => egui::Color32::from_gray(200),
        Level::Warn => egui::Color32::from_rgb(250, 190, 40),
        Level::Error => egui::Color32::from_rgb(240, 70, 60),
    }
}

/// The log, newest at the bottom, filtered.
fn log(ui: &mut egui::Ui, model: &ConsoleModel, filter: &mut LogFilter) {
    ui.horizontal(|ui| {
        ui.label("at least");
        for level in [Level::Info, Level::Warn, Level::Error] {
            ui.selectable_value(&mut filter.level, level, format!("{level:?}"));
        }
        ui.separator();
        for source in Source::ALL {
            let mut on = filter.sources.contains(&source);
            if ui.checkbox(&mut on, source.label()).changed() {
                if on {
                    filter.sources.insert(source);
                } else {
                    filter.sources.remove(&source);
                }
            }
        }
    });
    let shown: Vec<_> = model
        .log
        .iter()
        .filter(|e| e.level >= filter.level && filter.sources.contains(&e.source))
        .collect();
    let row = ui.text_style_height(&egui::TextStyle::Monospace);
    egui::ScrollArea::vertical()
        .stick_to_bottom(true)
        .auto_shrink(false)
        .show_rows(ui, row, shown.len(), |ui, rows| {
            for e in &shown[rows] {
                ui.label(
                    egui::RichText::new(format!(
                        "{:>8.2} s  {:<10} {}",
                        e.at,
                        e.source.label(),
                        e.text
                    ))
                    .monospace()
                    .color(level_colour(e.level)),
                );
            }
        });
}
