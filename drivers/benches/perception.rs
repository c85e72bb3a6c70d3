//! Perception on simulated palm-camera frames: segmentation per frame with 1 and 2 threads, and
//! the whole step for both cameras (segment both frames, build the clouds, fuse, fit).

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use vader_core::camera::look_at;
use vader_core::perception::pose::{Observation, PoseOptions, estimate};
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE};
use vader_core::perception::{Models, Segmentation};
use vader_drivers::sim::{CameraRig, Scene, SceneConfig, SimConfig, SimWorld};

fn segmentation(threads: usize) -> Segmentation {
    let model = vader_testkit::segmenter("pepper_seg.onnx", threads);
    Segmentation::new(Models::Single(Box::new(model)))
}

fn perception(c: &mut Criterion) {
    let rig = vader_testkit::rig();
    let scene = Scene::generate(&SceneConfig::default(), 5).expect("a scene");
    let world = SimWorld::new(rig, scene, SimConfig::default()).expect("a world");
    let mut cameras = CameraRig::new(&world).expect("a graphics adapter");
    // Two pre-grasp views of the first pepper, from either side.
    let target = world.scene().peppers[0].centre();
    let frames: Vec<_> = [-0.06, 0.06]
        .into_iter()
        .map(|dy| {
            let pose = look_at(
                &(target + Vector3::new(-0.24, dy, 0.1)),
                &target,
                &Vector3::z(),
            )
            .expect("a view");
            let raw = cameras.render_from(&world, &pose, 1).expect("renders");
            cameras.sensor_frame(&world, raw, pose, 1)
        })
        .collect();
    let k = frames[0].intrinsics;
    for threads in [1, 2] {
        let mut seg = segmentation(threads);
        c.bench_function(&format!("segmentation 848x480, {threads} thread(s)"), |b| {
            b.iter(|| {
                seg.segment(&frames[0].colour, k.width, k.height)
                    .expect("segments")
            })
        });
    }
    let mut seg = segmentation(2);
    c.bench_function(
        "perception step, both cameras (segment, clouds, fuse, fit)",
        |b| {
            b.iter(|| {
                let detections: Vec<_> = frames
                    .iter()
                    .map(|f| seg.segment(&f.colour, k.width, k.height).expect("segments"))
                    .collect();
                let observations: Vec<Observation> = frames
                    .iter()
                    .zip(&detections)
                    .map(|(frame, d)| Observation {
                        frame,
                        detections: d,
                        fruit_class: FRUIT,
                        peduncle_class: PEDUNCLE,
                    })
                    .collect();
                estimate(&observations, &PoseOptions::default())
            })
        },
    );
}

criterion_group!(benches, perception);
criterion_main!(benches);
