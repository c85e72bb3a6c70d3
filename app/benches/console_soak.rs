//! Memory over an hour of a busy console session, run in a few minutes: the console is fed what
//! an hour of harvesting sends it (a device sample every 50 ms of clock time, a new look with new
//! frames every 10 s, a plan every 5 s, a cycle record every 30 s, their log lines), runs a UI
//! pass every 0.5 s of clock time and renders a whole frame every minute. Prints the resident
//! memory every 5 minutes of clock time; the console keeps bounded history, so it must level off.
//!
//! `cargo bench -p vader-app --bench console_soak`

mod support;

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::Arc;
use std::time::Instant;

use vader_core::harvest::{CycleRecord, Event, Outcome, Phase, PhaseTimes};
use vader_ui::flow::Update;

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
    let (mut h, sink) = common::offline(&rig, script.clone(), [1600.0, 1000.0]);
    h.run_steps(4);
    let began = Instant::now();
    println!("clock time | resident memory | threads | wall time");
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
                attempt: 1,
                looks: 1,
                corrected: false,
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
                "{:>7.0} min | {:>11.1} MiB | {:>7} | {:>6.1} s",
                t / 60.0,
                support::resident_mib(),
                support::threads(),
                began.elapsed().as_secs_f64()
            );
        }
    }
    println!("peak resident memory {:.1} MiB", support::peak_mib());
}
