//! The simulated D405: depth is right where the geometry is, masks agree with the geometry, the
//! noise model behaves like the sensor, and frames are deterministic. Renders on whatever adapter
//! wgpu finds (lavapipe on a machine without a GPU).

mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use vader_core::camera::look_at;
use vader_core::hal::{PixelClass, RgbdFrame};
use vader_core::superellipsoid::Superellipsoid;
use vader_drivers::sim::{CameraRig, Lighting, SimWorld};

const RADIUS: f64 = 0.04;
const CENTRE: [f64; 3] = [0.95, 0.25, 0.45];

fn sphere() -> Superellipsoid {
    Superellipsoid {
        a: RADIUS,
        b: RADIUS,
        c: RADIUS,
        e1: 1.0,
        e2: 1.0,
    }
}

fn sphere_world() -> SimWorld {
    world(bare_scene(&[CENTRE], sphere()))
}

/// A frame of `world` from a camera at `eye` looking at `target`.
fn frame(
    cameras: &mut CameraRig,
    world: &SimWorld,
    eye: Point3<f64>,
    target: Point3<f64>,
    up: Vector3<f64>,
    seed: u64,
) -> RgbdFrame {
    let pose = look_at(&eye, &target, &up).unwrap();
    let raw = cameras.render_from(world, &pose, seed).unwrap();
    cameras.sensor_frame(world, raw, pose, seed)
}

fn sphere_frame(cameras: &mut CameraRig, world: &SimWorld, distance: f64) -> RgbdFrame {
    let c = Point3::from(CENTRE);
    frame(
        cameras,
        world,
        c - Vector3::new(distance, 0.02, -0.03),
        c,
        Vector3::z(),
        5,
    )
}

/// Platform-frame point of pixel (u, v) at camera depth `z`.
fn world_point(f: &RgbdFrame, u: usize, v: usize, z: f64) -> Point3<f64> {
    f.camera_pose * f.intrinsics.back_project(u as f64, v as f64, z)
}

fn pixels(f: &RgbdFrame) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
    let w = f.intrinsics.width as usize;
    (0..f.intrinsics.pixel_count()).map(move |i| (i, i % w, i / w))
}

#[test]
fn back_projected_sphere_depth_lies_on_the_sphere_within_noise() {
    let world = sphere_world();
    let mut cameras = CameraRig::new(&world).unwrap();
    let f = sphere_frame(&mut cameras, &world, 0.25);
    let truth = f.truth.as_ref().unwrap();
    let centre = Point3::from(CENTRE);
    let mut measured = Vec::new();
    let mut exact = Vec::new();
    for (i, u, v) in pixels(&f) {
        if truth.instance[i] != 1 || truth.class[i] != PixelClass::Pepper as u8 {
            continue;
        }
        exact.push(((world_point(&f, u, v, truth.depth[i] as f64) - centre).norm() - RADIUS).abs());
        if let Some(z) = f.depth_at(u as u32, v as u32) {
            measured.push(((world_point(&f, u, v, z) - centre).norm() - RADIUS).abs());
        }
    }
    assert!(
        exact.len() > 5000,
        "the sphere fills part of the frame ({} px)",
        exact.len()
    );
    let worst_exact = exact.iter().cloned().fold(0.0, f64::max);
    assert!(
        worst_exact < 5e-4,
        "true depth is on the tessellated sphere (worst {worst_exact} m)"
    );
    measured.sort_by(f64::total_cmp);
    let mean = measured.iter().sum::<f64>() / measured.len() as f64;
    let p99 = measured[measured.len() * 99 / 100];
    // sigma at ~0.23 m is about 1.1 mm, plus 0.3 mm of quantisation.
    assert!(
        mean < 1.5e-3 && p99 < 5e-3,
        "measured depth within noise: mean {mean}, p99 {p99}"
    );
}

/// Depth of a ground patch seen straight down from `height` above it.
fn ground_depths(cameras: &mut CameraRig, world: &SimWorld, height: f64) -> (Vec<f64>, RgbdFrame) {
    let ground = world.rig().config.ground.z;
    let spot = Point3::new(1.6, 1.4, ground);
    let f = frame(
        cameras,
        world,
        spot + Vector3::z() * height,
        spot,
        Vector3::x(),
        9,
    );
    let truth = f.truth.as_ref().unwrap();
    let depths = pixels(&f)
        .filter(|(i, _, _)| truth.class[*i] == PixelClass::Ground as u8)
        .filter_map(|(_, u, v)| f.depth_at(u as u32, v as u32))
        .collect();
    (depths, f)
}

fn mean_std(values: &[f64]) -> (f64, f64) {
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / values.len() as f64;
    (mean, var.sqrt())
}

#[test]
fn a_plane_reads_at_its_distance_with_noise_growing_as_the_square_of_distance() {
    let world = sphere_world();
    let mut cameras = CameraRig::new(&world).unwrap();
    let (near, f) = ground_depths(&mut cameras, &world, 0.2);
    let (far, _) = ground_depths(&mut cameras, &world, 0.45);
    assert!(
        near.len() > 300_000 && far.len() > 300_000,
        "the ground fills the frame"
    );
    let (near_mean, near_std) = mean_std(&near);
    let (far_mean, far_std) = mean_std(&far);
    assert!(
        (near_mean - 0.2).abs() < 3e-4 && (far_mean - 0.45).abs() < 5e-4,
        "means {near_mean} {far_mean}"
    );
    // Back-projected, the plane is level at the ground height.
    let ground = world.rig().config.ground.z;
    let truth = f.truth.as_ref().unwrap();
    let (i, u, v) = pixels(&f)
        .find(|(i, _, _)| truth.class[*i] == PixelClass::Ground as u8)
        .unwrap();
    assert!((world_point(&f, u, v, truth.depth[i] as f64).z - ground).abs() < 1e-4);
    // sigma = 0.02 z^2: 0.8 mm at 0.2 m (plus quantisation), 4 mm at 0.45 m.
    assert!(
        near_std > 0.6e-3 && near_std < 1.2e-3,
        "noise at 0.2 m: {near_std}"
    );
    assert!(
        far_std > 3.4e-3 && far_std < 4.8e-3,
        "noise at 0.45 m: {far_std}"
    );
    assert!(
        far_std / near_std > 3.5,
        "noise grows with distance squared"
    );
}

#[test]
fn nothing_reads_nearer_than_7_cm_or_beyond_the_range() {
    let world = sphere_world();
    let mut cameras = CameraRig::new(&world).unwrap();
    let (too_near, f) = ground_depths(&mut cameras, &world, 0.05);
    assert!(too_near.is_empty(), "{} readings at 5 cm", too_near.len());
    let truth = f.truth.as_ref().unwrap();
    assert!(
        truth.depth.iter().all(|d| (*d - 0.05).abs() < 1e-3),
        "the truth still has the surface"
    );
    let (too_far, _) = ground_depths(&mut cameras, &world, 0.6);
    assert!(
        too_far.is_empty(),
        "{} readings beyond the 0.5 m range",
        too_far.len()
    );
}

#[test]
fn depth_drops_out_at_silhouette_edges_only() {
    let world = sphere_world();
    let mut cameras = CameraRig::new(&world).unwrap();
    let f = sphere_frame(&mut cameras, &world, 0.25);
    let truth = f.truth.as_ref().unwrap();
    let w = f.intrinsics.width as usize;
    let on_sphere = |i: usize| truth.instance[i] == 1 && truth.class[i] == PixelClass::Pepper as u8;
    let (mut edge, mut edge_dropped, mut inner, mut inner_dropped) = (0, 0, 0, 0);
    for (i, u, v) in pixels(&f) {
        if !on_sphere(i) || u == 0 || v == 0 || u + 1 == w || v + 1 == f.intrinsics.height as usize
        {
            continue;
        }
        let border = [i - 1, i + 1, i - w, i + w].iter().any(|&n| !on_sphere(n));
        let dropped = f.depth[i] == 0;
        if border {
            edge += 1;
            edge_dropped += dropped as usize;
        } else if truth.depth[i] < 0.5 {
            inner += 1;
            inner_dropped += dropped as usize;
        }
    }
    let rate = edge_dropped as f64 / edge as f64;
    assert!(
        edge > 200 && rate > 0.4 && rate < 0.8,
        "edge dropout {rate} over {edge} px"
    );
    assert_eq!(
        inner_dropped, 0,
        "no dropouts inside the silhouette ({inner} px)"
    );
}

#[test]
fn the_mask_matches_ray_casts_against_the_sphere() {
    let world = sphere_world();
    let mut cameras = CameraRig::new(&world).unwrap();
    let f = sphere_frame(&mut cameras, &world, 0.3);
    let truth = f.truth.as_ref().unwrap();
    let centre = f.camera_pose.inverse_transform_point(&Point3::from(CENTRE));
    let (mut hits, mut disagree) = (0, 0);
    for (i, u, v) in pixels(&f) {
        // Ray through the pixel centre against the exact sphere.
        let d = f
            .intrinsics
            .back_project(u as f64, v as f64, 1.0)
            .coords
            .normalize();
        let along = d.dot(&centre.coords);
        let hit = along > 0.0 && (centre.coords - d * along).norm() < RADIUS;
        let labelled = truth.instance[i] == 1 && truth.class[i] == PixelClass::Pepper as u8;
        hits += hit as usize;
        disagree += (hit != labelled) as usize;
    }
    assert!(hits > 5000);
    let fraction = disagree as f64 / hits as f64;
    assert!(
        fraction < 0.02,
        "{disagree} of {hits} sphere pixels disagree with the ray cast"
    );
    // The projected centre is labelled as the fruit.
    let p = f.intrinsics.project(&centre).unwrap();
    let i = p.y.round() as usize * f.intrinsics.width as usize + p.x.round() as usize;
    assert_eq!(truth.instance[i], 1);
}

#[test]
fn peduncle_pixels_lie_on_the_peduncle() {
    let world = sphere_world();
    let mut cameras = CameraRig::new(&world).unwrap();
    let peduncle = world.peduncle(0);
    let mid = peduncle[4];
    let f = frame(
        &mut cameras,
        &world,
        mid - Vector3::new(0.15, 0.0, 0.0),
        mid,
        Vector3::z(),
        3,
    );
    let truth = f.truth.as_ref().unwrap();
    let (bottom, top) = (peduncle[0], peduncle[7]);
    let radius = world.scene().peppers[0].peduncle_radius;
    let mut count = 0;
    for (i, u, v) in pixels(&f) {
        if truth.class[i] != PixelClass::Peduncle as u8 {
            continue;
        }
        assert_eq!(truth.instance[i], 1, "the peduncle belongs to pepper 1");
        let p = world_point(&f, u, v, truth.depth[i] as f64);
        let axis = (top - bottom).normalize();
        let off_axis = ((p - bottom) - axis * (p - bottom).dot(&axis)).norm();
        assert!(
            off_axis < radius + 5e-4,
            "peduncle pixel {off_axis} m off the axis"
        );
        count += 1;
    }
    assert!(count > 500, "the peduncle is visible ({count} px)");
}

#[test]
fn the_palm_camera_renders_from_the_arm_and_frames_are_deterministic() {
    let scene =
        vader_drivers::sim::Scene::generate(&vader_drivers::sim::SceneConfig::default(), 21)
            .unwrap();
    let a = world(scene.clone());
    let b = world(scene);
    let mut cameras_a = CameraRig::new(&a).unwrap();
    let mut cameras_b = CameraRig::new(&b).unwrap();
    let first_a = cameras_a.capture(&a, 0).unwrap();
    let first_b = cameras_b.capture(&b, 0).unwrap();
    assert_eq!(first_a, first_b, "same seed, same world: identical frames");
    assert_eq!(first_a.camera_pose, a.camera_pose(0).unwrap());
    let second = cameras_a.capture(&a, 0).unwrap();
    assert_ne!(second.depth, first_a.depth, "each frame draws fresh noise");
    assert_eq!(second.truth, first_a.truth, "of the same unmoving world");
    let valid = first_a.depth.iter().filter(|d| **d != 0).count();
    assert!(
        valid > 1000,
        "the palm camera sees something within range ({valid} px)"
    );
}

#[test]
fn lighting_conditions_change_the_image() {
    let brightness = |lighting: Lighting| {
        let mut scene = bare_scene(&[CENTRE], sphere());
        scene.config.lighting = lighting;
        let world = world(scene);
        let mut cameras = CameraRig::new(&world).unwrap();
        let f = sphere_frame(&mut cameras, &world, 0.25);
        f.colour.iter().map(|c| *c as f64).sum::<f64>() / f.colour.len() as f64
    };
    let (sunny, evening) = (brightness(Lighting::Sunny), brightness(Lighting::Evening));
    assert!(sunny > evening + 30.0, "sunny {sunny} vs evening {evening}");
}
