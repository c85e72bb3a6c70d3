//! The console's frame cost at 1600x1000 with both feeds and a busy 3D scene (three peppers,
//! their clouds and fitted shapes, a plan for both arms): the UI thread's pass while the arms
//! move (a new device sample every frame), the same with a new look arriving every frame
//! (feed textures, clouds and meshes rebuilt), and a whole software-rendered frame (tessellation,
//! the 3D view's passes and egui's, on lavapipe without a GPU).

#[path = "../tests/common/mod.rs"]
mod common;

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use vader_core::harvest::Event;
use vader_ui::flow::Update;

fn frames(c: &mut Criterion) {
    let rig = common::rig();
    let updates = common::script(&rig);
    let (live, perceived) = {
        let live = updates.iter().find_map(|u| match u {
            Update::Live(l) => Some(l.clone()),
            _ => None,
        });
        let perceived = updates.iter().find_map(|u| match u {
            Update::Harvest(e @ Event::Perceived { .. }) => Some(e.clone()),
            _ => None,
        });
        (live.expect("a sample"), perceived.expect("a look"))
    };
    let (mut h, sink) = common::offline(&rig, updates, [1600.0, 1000.0]);
    h.run_steps(4);
    let mut k = 0u64;
    let mut moved = move || {
        k += 1;
        let mut sample = live.clone();
        sample.time += k as f64 * 0.05;
        for arm in &mut sample.arms {
            arm.joints[0] += (k as f64 * 0.05).sin() * 0.3;
        }
        Update::Live(sample)
    };
    let mut group = c.benchmark_group("console 1600x1000");
    group.sample_size(30);
    group.bench_function("UI pass, arms moving", |b| {
        b.iter(|| {
            sink(moved());
            h.step();
        })
    });
    group.bench_function("UI pass, a new look every frame", |b| {
        b.iter(|| {
            let Event::Perceived {
                at,
                stage,
                estimates,
                views,
                compute,
            } = perceived.clone()
            else {
                unreachable!("a look")
            };
            // New frames (not the shown ones): the feeds and the clouds are built again.
            let views = views.iter().map(|v| Arc::new((**v).clone())).collect();
            sink(Update::Harvest(Event::Perceived {
                at,
                stage,
                estimates,
                views,
                compute,
            }));
            sink(moved());
            h.step();
        })
    });
    group.sample_size(10);
    group.bench_function("whole frame rendered on lavapipe", |b| {
        b.iter(|| {
            sink(moved());
            h.step();
            h.render().expect("renders")
        })
    });
    group.finish();
}

criterion_group!(benches, frames);
criterion_main!(benches);
