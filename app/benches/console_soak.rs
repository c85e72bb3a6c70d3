//! Memory over an hour of a busy console session, run in a few minutes: the console is fed what
//! an hour of harvesting sends it (a device sample every 50 ms of clock time, a new look with new
//! frames every 10 s, a plan every 5 s, a cycle record every 30 s, their log lines), runs a UI
//! pass every 0.5 s of clock time and renders a whole frame every minute. Prints the resident
//! memory every 5 minutes of clock time; the console keeps bounded history, so it must level off.
//!
//! `cargo bench -p vader-app --bench console_soak`

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::Arc;
use std::time::Instant;

use egui_kittest::Harness;
use vader_app::console::ConsoleApp;
use vader_app::console::model::Update;
use vader_app::console::session::Sink;
use vader_core::harvest::{CycleRecord, Event, HarvestOptions, Outcome, Phase, PhaseTimes};

/// Resident memory, MiB (Linux).
fn resident_mib() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    // `cargo bench` passes `--bench`; nothing else is taken.
    let rig = common::rig();
    let script = common::script(&rig);
    let find =
        |f: &dyn Fn(&Update) -> bool| script.iter().find(|u| f(u)).cloned().expect("scripted");
    let live = match find(&|u| matches!(u, Update::Live(_))) {
        Update::Live(l) => l,
        _ => unreachable!(),
    };
    let look = find(&|u| matches!(u, Update::Harvest(Event::Perceived { .. })));
    let plan = find(&|u| matches!(u, Update::Harvest(Event::Planned { .. })));
    let target = match find(&|u| matches!(u, Update::Harvest(Event::Target { .. }))) {
        Update::Harvest(Event::Target { estimate, .. }) => *estimate,
        _ => unreachable!(),
    };
    let mut sink: Option<Sink> = None;
    let mut h = Harness::builder()
        .with_size([1600.0, 1000.0])
        .wgpu()
        .build_eframe(|cc| {
            let (app, s) = ConsoleApp::offline(cc, rig.clone(), &HarvestOptions::default());
            for update in script.clone() {
                s(update);
            }
            sink = Some(s);
            app
        });
    let sink = sink.expect("made by the builder");
    h.run_steps(4);
    let began = Instant::now();
    println!("clock time | resident memory | wall time");
    let steps_per_second = 20;
    let phases = [Phase::PreGrasp, Phase::Approach, Phase::Cut, Phase::Store];
    for tick in 0..=3600 * steps_per_second {
        let t = tick as f64 / steps_per_second as f64;
        let mut sample = live.clone();
        sample.time = t;
        for arm in &mut sample.arms {
            arm.joints[0] += (t * 0.7).sin() * 0.3;
        }
        sink(Update::Live(sample));
        if tick % (5 * steps_per_second) == 0 {
            let phase = phases[(tick / (5 * steps_per_second)) % phases.len()];
            sink(Update::Harvest(Event::Transition {
                at: t,
                from: Phase::Home,
                to: phase,
                spent: 5.0,
                reason: "soak".into(),
            }));
            sink(plan.clone());
        }
        if tick % (10 * steps_per_second) == 0
            && let Update::Harvest(Event::Perceived {
                stage,
                estimates,
                views,
                compute,
                ..
            }) = look.clone()
        {
            let views = views.iter().map(|v| Arc::new((**v).clone())).collect();
            sink(Update::Harvest(Event::Perceived {
                at: t,
                stage,
                estimates,
                views,
                compute,
            }));
        }
        if tick % (30 * steps_per_second) == 0 {
            sink(Update::Harvest(Event::Cycle(Box::new(CycleRecord {
                index: tick / (30 * steps_per_second),
                target: target.clone(),
                fine: None,
                span: (t - 30.0, t),
                times: PhaseTimes::default(),
                outcome: Outcome::Completed,
                last_phase: Phase::Store,
                row: 0.0,
            }))));
        }
        if tick % (steps_per_second / 2) == 0 {
            h.step();
        }
        if tick % (60 * steps_per_second) == 0 {
            h.render().expect("renders");
        }
        if tick % (300 * steps_per_second) == 0 {
            println!(
                "{:>7.0} min | {:>11.1} MiB | {:>6.1} s",
                t / 60.0,
                resident_mib(),
                began.elapsed().as_secs_f64()
            );
        }
    }
}
