//! Perceived-plant benchmarks on a rendered row (the paper's 3-pepper scene, seed 4): one look
//! folded into the map (both palm cameras at home, the frames' true stem pixels standing in for
//! the stem class), the planner's shapes built from the map (the stem fit), a full dual-arm
//! collision check with the map in the world, and RRT* from home to a pepper's pre-grasp with
//! the map in the world (to the first solution).

use std::sync::Arc;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vader_core::collision::CollisionWorld;
use vader_core::grasp::{GraspOptions, ToolRole, candidates, choose};
use vader_core::harvest::{View, integrate_views, keep_out};
use vader_core::perception::pose::PepperEstimate;
use vader_core::planning::{ArmSpace, Budget, PlannerOptions, plan};
use vader_core::plant::{PlantMap, PlantOptions};
use vader_core::robot::{IkOptions, Joints};
use vader_drivers::sim::campaign::paper_scene;
use vader_drivers::sim::campaign::truth::true_stem_detection;
use vader_drivers::sim::{CameraRig, Scene, SimConfig, SimWorld};

fn plant(c: &mut Criterion) {
    let rig = vader_testkit::rig();
    let scene = Scene::generate(&paper_scene(3), 4).expect("the scene generates");
    let world = SimWorld::new(rig.clone(), scene.clone(), SimConfig::default()).expect("builds");
    let mut cameras = CameraRig::new(&world).expect("a graphics adapter (lavapipe without a GPU)");
    let views: Vec<Arc<View>> = (0..rig.arms.len())
        .map(|arm| {
            let mut view = View {
                camera: format!("{} camera", rig.arms[arm].name),
                frame: cameras.capture(&world, arm).expect("renders"),
                detections: Vec::new(),
            };
            view.detections.extend(true_stem_detection(&view));
            Arc::new(view)
        })
        .collect();
    let homes = rig.homes();
    let mut collision = CollisionWorld::new(&rig);
    let robot = |p: &_, within| collision.near_robot(&homes, p, within);
    let mut map = PlantMap::new(PlantOptions::default()).expect("default options");
    let first = integrate_views(&mut map, &views, 0.0, robot).expect("a good look");
    eprintln!("one look: {first:?}; {} cells", map.len());
    c.bench_function("plant/update_one_look_both_cameras", |b| {
        b.iter_batched(
            || map.clone(),
            |mut m| integrate_views(&mut m, &views, 1.0, robot).expect("a good look"),
            BatchSize::SmallInput,
        )
    });

    // The first pepper the gripper can reach, its own fruit and peduncle kept out of the map.
    let options = GraspOptions::default();
    let ik = IkOptions {
        time_budget: None,
        ..IkOptions::default()
    };
    let (pepper, goal) = scene
        .peppers
        .iter()
        .find_map(|p| {
            let points = p.peduncle_points();
            let top = *points.last()?;
            let mut e = PepperEstimate::exact(
                p.centre(),
                p.pose.rotation * nalgebra::Vector3::z_axis(),
                points.get(points.len() / 2).copied(),
            );
            e.peduncle_top = Some(top);
            let all = candidates(&e, ToolRole::Gripper, &options).ok()?;
            let chosen = choose(&rig, &collision, 0, &homes, &all, &options, &ik).ok()?;
            Some((e, chosen.pre_grasp))
        })
        .expect("a reachable pepper in the scene");
    let zones = keep_out(&pepper);
    c.bench_function("plant/obstacles_with_fitted_stems", |b| {
        b.iter(|| map.obstacles(&zones))
    });
    let shapes = map.obstacles(&zones);
    eprintln!("{} stem segments fitted", map.stems(&zones).len());
    eprintln!(
        "{} shapes holding {} cells",
        shapes.len(),
        shapes.iter().map(|s| s.cells).sum::<usize>()
    );
    for s in shapes {
        collision.add_obstacle("perceived plant", s.shape, s.pose);
    }
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let configs: Vec<Vec<Joints>> = (0..256)
        .map(|_| {
            homes
                .iter()
                .map(|h| h + Joints::from_fn(|_, _| rng.random_range(-0.5..0.5)))
                .collect()
        })
        .collect();
    let mut i = 0;
    c.bench_function("plant/dual_arm_is_free_scattered_with_plant", |b| {
        b.iter(|| {
            i = (i + 1) % configs.len();
            collision.is_free(&configs[i])
        })
    });
    let space = ArmSpace::new(&rig, &collision, 0, &homes, 0.005).expect("the gripper");
    let first_solution = PlannerOptions {
        budget: Budget {
            iterations: 5000,
            time: None,
            give_up: None,
            first_solution: true,
        },
        ..PlannerOptions::default()
    };
    c.bench_function("plant/home_to_pre_grasp_first_solution_with_plant", |b| {
        b.iter(|| plan(&space, &homes[0], &goal, &first_solution).expect("a path"))
    });
}

criterion_group!(benches, plant);
criterion_main!(benches);
