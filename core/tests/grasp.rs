//! Grasp and cut candidates: their geometry, and the choice among them by IK and collision.

mod common;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use vader_core::collision::CollisionWorld;
use vader_core::grasp::{
    Candidate, CandidateRefusal, GraspError, GraspOptions, Selection, ToolRole, candidates, choose,
};
use vader_core::perception::pose::PepperEstimate;
use vader_core::planning::{ArmSpace, CartesianOptions, cartesian_path};

/// An estimate of a pepper at `centre` with its stem along `axis`, the cut point 4 cm up it.
fn estimate(centre: Point3<f64>, axis: Vector3<f64>) -> PepperEstimate {
    let axis = Unit::new_normalize(axis);
    PepperEstimate::exact(centre, axis, Some(centre + axis.into_inner() * 0.06))
}

fn tool_axis(pose: &Isometry3<f64>, column: usize) -> Vector3<f64> {
    pose.rotation
        .to_rotation_matrix()
        .matrix()
        .column(column)
        .into_owned()
}

fn tilted() -> PepperEstimate {
    estimate(Point3::new(0.93, 0.25, 0.45), Vector3::new(0.2, -0.15, 1.0))
}

#[test]
fn gripper_candidates_aim_at_the_centre_from_a_circle_around_the_stem() {
    let options = GraspOptions::default();
    let e = tilted();
    let axis = e.axis.into_inner();
    let all = candidates(&e, ToolRole::Gripper, &options).unwrap();
    assert_eq!(all.len(), 5);
    for c in &all {
        let z = tool_axis(&c.target, 2);
        assert!((c.target.translation.vector - e.centre.coords).norm() < 1e-12);
        assert!(
            z.dot(&axis).abs() < 1e-9,
            "the approach is orthogonal to the stem"
        );
        // The approach start is on the circle, the tool already aimed at the centre.
        let start = Point3::from(c.approach_start.translation.vector);
        assert!(((start - e.centre).norm() - options.approach).abs() < 1e-9);
        assert!((start + z * options.approach - e.centre).norm() < 1e-9);
        assert!(c.approach_start.rotation.angle_to(&c.target.rotation) < 1e-9);
        // Pre-grasp: further out, lifted, the tool (and camera) looking at the fruit.
        let eye = Point3::from(c.pre_grasp.translation.vector);
        let look = tool_axis(&c.pre_grasp, 2);
        assert!((look - (e.centre - eye).normalize()).norm() < 1e-9);
        let out = eye - Vector3::z() * options.pre_grasp_lift - e.centre;
        assert!((out.norm() - options.pre_grasp_distance).abs() < 1e-9);
        // Retract: straight back along the tool axis.
        let back = c.retract.translation.vector - c.target.translation.vector;
        assert!((back + z * options.retract).norm() < 1e-9);
    }
    // The gripper (mounted at y = 0) comes from its own side: its first candidate from -y.
    let first = tool_axis(&all[0].target, 2);
    assert!(first.y > 0.3, "gripper approach direction {first:?}");
    assert!(first.x > 0.3, "towards the row");
}

#[test]
fn candidate_angles_spread_around_the_offset_for_any_count() {
    let e = tilted();
    let options = GraspOptions {
        candidates: 8,
        ..GraspOptions::default()
    };
    let all = candidates(&e, ToolRole::Gripper, &options).unwrap();
    let angles: Vec<f64> = all
        .iter()
        .map(|c| c.angle - options.gripper_offset)
        .collect();
    let s = options.spacing;
    let expected = [0.0, s, -s, 2.0 * s, -2.0 * s, 3.0 * s, -3.0 * s, 4.0 * s];
    for (a, b) in angles.iter().zip(expected) {
        assert!((a - b).abs() < 1e-12, "{angles:?}");
    }
    let one = GraspOptions {
        candidates: 1,
        ..GraspOptions::default()
    };
    // The cutter tries each angle at the cut point, then twice lower down the peduncle.
    let cuts = candidates(&e, ToolRole::Cutter, &one).unwrap();
    let lowered: Vec<f64> = cuts.iter().map(|c| c.lowered).collect();
    let l = one.cutter_lowering;
    assert_eq!(lowered, vec![0.0, l / 2.0, l]);
    assert!(cuts.iter().all(|c| c.angle == one.cutter_offset));
    assert_eq!(cuts[2].label(), "-30° 8 mm low");
    let level = GraspOptions {
        cutter_lowering: 0.0,
        ..one
    };
    assert_eq!(candidates(&e, ToolRole::Cutter, &level).unwrap().len(), 1);
}

#[test]
fn the_cutters_blades_close_across_the_peduncle_at_the_cut_point() {
    let options = GraspOptions::default();
    let e = tilted();
    let axis = e.axis.into_inner();
    let pitch = options.cutter_pitch;
    let all = candidates(&e, ToolRole::Cutter, &options).unwrap();
    assert_eq!(all.len(), 3 * options.candidates);
    for c in &all {
        // At the cut point, or as far lower down the stem as the candidate says.
        let aim = e.cut_point.unwrap().coords - axis * c.lowered;
        assert!((c.target.translation.vector - aim).norm() < 1e-12);
        // The blades shear in the tool's x-z plane: x runs across the stem, and the tool axis
        // dips down the stem by the pitch, so the plane's normal (y) is the stem tilted by it.
        assert!(tool_axis(&c.target, 0).dot(&axis).abs() < 1e-9);
        assert!((tool_axis(&c.target, 1).dot(&axis).abs() - pitch.cos()).abs() < 1e-9);
        assert!((tool_axis(&c.target, 2).dot(&axis) + pitch.sin()).abs() < 1e-9);
        // In along the tool's axis; back out level, across the stem.
        let approach = c.approach_start.translation.vector - c.target.translation.vector;
        assert!((approach + tool_axis(&c.target, 2) * options.approach).norm() < 1e-9);
        let back = c.retract.translation.vector
            - c.target.translation.vector
            - Vector3::z() * options.cutter_rise;
        assert!(back.dot(&axis).abs() < 1e-9);
        assert!((back.norm() - options.retract).abs() < 1e-9);
    }
    // The cutter comes from the other side (+y) of the gripper.
    let first = tool_axis(&all[0].target, 2);
    assert!(first.y < -0.3, "cutter approach direction {first:?}");
}

#[test]
fn bad_estimates_are_refused() {
    let options = GraspOptions::default();
    let mut e = tilted();
    e.cut_point = None;
    assert_eq!(
        candidates(&e, ToolRole::Cutter, &options),
        Err(GraspError::NoCutPoint)
    );
    assert!(candidates(&e, ToolRole::Gripper, &options).is_ok());
    e.centre.x = f64::NAN;
    assert_eq!(
        candidates(&e, ToolRole::Gripper, &options),
        Err(GraspError::NonFinite)
    );
}

/// Every waypoint's configuration puts the tool on its pose, within limits, free of collision,
/// and the straight approach and retract can be followed from it.
fn assert_reaches(arm: usize, chosen: &vader_core::grasp::Chosen, world: &CollisionWorld) {
    let rig = common::rig();
    let a = &rig.arms[arm];
    let c: Candidate = chosen.candidate;
    let homes = rig.homes();
    for (pose, q) in [
        (c.pre_grasp, chosen.pre_grasp),
        (c.approach_start, chosen.approach_start),
        (c.target, chosen.target),
        (c.retract, chosen.retract),
    ] {
        let reached = a.tcp_pose(&q);
        assert!((reached.translation.vector - pose.translation.vector).norm() < 1e-4);
        assert!(reached.rotation.angle_to(&pose.rotation) < 1e-3);
        assert!(a.model.within_limits(&q));
        let mut all = homes.clone();
        all[arm] = q;
        assert!(world.is_free(&all));
    }
    let space = ArmSpace::new(&rig, world, arm, &homes, 0.0).unwrap();
    let line = CartesianOptions::default();
    for (from, to) in [
        (chosen.approach_start, c.target),
        (chosen.target, c.retract),
    ] {
        assert_eq!(cartesian_path(&space, &from, &to, &line).fraction, 1.0);
    }
}

#[test]
fn both_arms_find_feasible_candidates_for_a_pepper_in_the_workspace() {
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    let homes = rig.homes();
    let ik = common::deterministic();
    let options = GraspOptions::default();
    let e = estimate(Point3::new(0.92, 0.26, 0.45), Vector3::new(0.1, 0.05, 1.0));
    for (arm, role) in [(0, ToolRole::Gripper), (1, ToolRole::Cutter)] {
        let all = candidates(&e, role, &options).unwrap();
        let first = choose(&rig, &world, arm, &homes, &all, &options, &ik).unwrap();
        assert_reaches(arm, &first, &world);
        let closest_options = GraspOptions {
            selection: Selection::ClosestToCurrent,
            ..options
        };
        let closest = choose(&rig, &world, arm, &homes, &all, &closest_options, &ik).unwrap();
        assert_reaches(arm, &closest, &world);
        let distance = |q: &vader_core::robot::Joints| (q - homes[arm]).norm();
        assert!(distance(&closest.target) <= distance(&first.target) + 1e-9);
    }
}

#[test]
fn an_unreachable_pepper_is_reported_per_candidate() {
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    let ik = common::deterministic();
    let options = GraspOptions::default();
    let far = estimate(Point3::new(1.9, 0.25, 0.45), Vector3::z());
    let all = candidates(&far, ToolRole::Gripper, &options).unwrap();
    match choose(&rig, &world, 0, &rig.homes(), &all, &options, &ik) {
        Err(GraspError::Infeasible(reasons)) => {
            assert_eq!(reasons.len(), 5);
            assert!(
                reasons.iter().all(|r| matches!(
                    r.why,
                    CandidateRefusal::Unreachable {
                        waypoint: "pre-grasp",
                        ..
                    }
                )),
                "{reasons:?}"
            );
        }
        other => panic!("expected infeasible, got {other:?}"),
    }
    assert_eq!(
        choose(&rig, &world, 5, &rig.homes(), &all, &options, &ik),
        Err(GraspError::NoArm(5))
    );
    // A pepper the arm could reach, boxed in by an obstacle, is refused on collision, and the
    // refusal names what blocked it.
    let mut boxed = CollisionWorld::new(&rig);
    let near = estimate(Point3::new(0.92, 0.2, 0.45), Vector3::z());
    boxed.add_obstacle(
        "crate",
        parry3d_f64::shape::SharedShape::cuboid(0.2, 0.3, 0.3),
        Isometry3::from_parts(
            Translation3::new(0.85, 0.2, 0.45),
            UnitQuaternion::identity(),
        ),
    );
    let all = candidates(&near, ToolRole::Gripper, &options).unwrap();
    match choose(&rig, &boxed, 0, &rig.homes(), &all, &options, &ik) {
        Err(GraspError::Infeasible(reasons)) => assert!(
            reasons.iter().any(|r| matches!(
                &r.why,
                CandidateRefusal::Unreachable {
                    blocked: Some(blocked),
                    ..
                } if blocked.by.ends_with("against crate") && blocked.times <= blocked.of
            )),
            "{reasons:?}"
        ),
        other => panic!("expected infeasible, got {other:?}"),
    }
}

/// At the chosen pre-grasp, the arm's palm camera sees the fruit centre and the cut point inside
/// its image and its depth range: what the lift is for.
#[test]
fn the_palm_camera_sees_fruit_and_peduncle_from_the_pre_grasp() {
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    let k = vader_core::camera::Intrinsics::from(&rig.config.camera);
    let (near, far) = (rig.config.camera.min_depth, rig.config.camera.max_depth);
    let options = GraspOptions::default();
    let ik = common::deterministic();
    let mut rng = common::rng(11);
    let mut seen = 0;
    for _ in 0..20 {
        use rand::RngExt;
        let ws = &rig.config.workspace;
        let centre = Point3::from(Vector3::from_fn(|i, _| {
            rng.random_range(ws.min[i]..=ws.max[i])
        }));
        let e = estimate(centre, Vector3::new(0.1, -0.1, 1.0));
        for (arm, role) in [(0, ToolRole::Gripper), (1, ToolRole::Cutter)] {
            let all = candidates(&e, role, &options).unwrap();
            let Ok(chosen) = choose(&rig, &world, arm, &rig.homes(), &all, &options, &ik) else {
                continue;
            };
            let camera = rig.arms[arm].camera_pose(&chosen.pre_grasp).unwrap();
            for p in [e.centre, e.cut_point.unwrap()] {
                let local = camera.inverse_transform_point(&p);
                let pixel = k.project(&local).expect("in front of the camera");
                assert!(
                    (0.0..k.width as f64).contains(&pixel.x)
                        && (0.0..k.height as f64).contains(&pixel.y),
                    "arm {arm}: {p:?} projects to {pixel:?}"
                );
                assert!((near..far).contains(&local.z), "depth {}", local.z);
            }
            seen += 1;
        }
    }
    assert!(seen >= 30, "{seen}");
}
