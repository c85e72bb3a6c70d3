//! The collision world of the shipped rig: known collisions and known free configurations,
//! the dividing wall, distances, and continuous segment checks against an independent dense one.

mod common;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::shape::SharedShape;
use rand::RngExt;
use vader_core::collision::{CollisionWorld, Contact, MotionCheck, Part};
use vader_core::robot::{IkTarget, Joints, Rig, joints_from_degrees};

fn link(arm: &str, link: &str) -> Part {
    Part::Link {
        arm: arm.into(),
        link: link.into(),
    }
}

fn involves(contacts: &[Contact], a: &Part, b: &Part) -> bool {
    contacts
        .iter()
        .any(|c| (&c.a == a && &c.b == b) || (&c.a == b && &c.b == a))
}

/// Configuration of arm `index` with its TCP at `p` (orientation free), others at home.
fn reaching(rig: &Rig, index: usize, p: Point3<f64>) -> Vec<Joints> {
    let options = common::deterministic();
    let arm = &rig.arms[index];
    let mut q = rig.homes();
    q[index] = arm
        .solve_ik(&IkTarget::Position(p), &arm.home, &options, |_| true)
        .expect("reachable point")
        .joints;
    q
}

#[test]
fn homes_storage_and_zero_are_free() {
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    assert!(
        world.is_free(&rig.homes()),
        "{:?}",
        world.contacts(&rig.homes())
    );
    let mut storage = rig.homes();
    storage[0] = rig.arms[0].storage.expect("the gripper arm stores fruit");
    assert!(world.is_free(&storage), "{:?}", world.contacts(&storage));
    let zero = vec![Joints::zeros(); 2];
    assert!(world.is_free(&zero), "{:?}", world.contacts(&zero));
}

#[test]
fn an_arm_folded_into_itself_collides() {
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    // Elbow at its 225 deg limit folds the forearm onto the upper arm.
    let mut q = rig.homes();
    q[0] = joints_from_degrees([0.0, 0.0, 0.0, 225.0, 0.0, 0.0, 0.0]);
    let contacts = world.contacts(&q);
    assert!(
        involves(
            &contacts,
            &link("gripper", "link2"),
            &link("gripper", "link4")
        ),
        "{contacts:?}"
    );
    assert!(!world.is_free(&q));
    // Wrist folded back: the gripper swings into the forearm.
    q[0] = joints_from_degrees([0.0, 0.0, 0.0, 90.0, 0.0, 180.0, 0.0]);
    let contacts = world.contacts(&q);
    assert!(
        involves(
            &contacts,
            &link("gripper", "link4"),
            &link("gripper", "gripper_mount")
        ),
        "{contacts:?}"
    );
}

#[test]
fn an_arm_reaching_into_the_platform_or_ground_collides() {
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    let into_platform = reaching(&rig, 0, Point3::new(-0.15, 0.0, 0.5));
    let contacts = world.contacts(&into_platform);
    assert!(
        involves(
            &contacts,
            &link("gripper", "gripper_mount"),
            &Part::Obstacle("platform".into())
        ),
        "{contacts:?}"
    );
    let into_ground = reaching(&rig, 0, Point3::new(0.45, 0.0, 0.05));
    let contacts = world.contacts(&into_ground);
    assert!(
        involves(
            &contacts,
            &link("gripper", "gripper_mount"),
            &Part::Obstacle("ground".into())
        ),
        "{contacts:?}"
    );
}

#[test]
fn the_two_arms_reaching_one_point_collide() {
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    let p = Point3::new(0.6, 0.26, 0.5);
    let gripper = reaching(&rig, 0, p);
    let cutter = reaching(&rig, 1, p);
    assert!(
        world.is_free(&gripper) && world.is_free(&cutter),
        "each alone is free"
    );
    let both = vec![gripper[0], cutter[1]];
    let contacts = world.contacts(&both);
    assert!(
        involves(
            &contacts,
            &link("gripper", "gripper_mount"),
            &link("cutter", "cutter_mount")
        ),
        "{contacts:?}"
    );
}

#[test]
fn the_wall_splits_the_workspace() {
    let rig = common::rig();
    let mut world = CollisionWorld::new(&rig);
    let wall = Part::Obstacle("wall".into());
    let gripper_across = reaching(&rig, 0, Point3::new(0.45, 0.4, 0.5));
    let gripper_own = reaching(&rig, 0, Point3::new(0.45, 0.1, 0.5));
    let cutter_across = reaching(&rig, 1, Point3::new(0.45, 0.1, 0.5));
    let cutter_own = reaching(&rig, 1, Point3::new(0.45, 0.4, 0.5));
    for q in [&gripper_across, &gripper_own, &cutter_across, &cutter_own] {
        assert!(
            world.is_free(q),
            "free without the wall: {:?}",
            world.contacts(q)
        );
    }
    let centre = world.set_wall(Some(0.25)).expect("raised");
    assert_eq!(centre, Point3::new(0.275, 0.25, 0.5));
    let hits_wall =
        |w: &CollisionWorld, q: &[Joints]| w.contacts(q).iter().any(|c| c.b == wall || c.a == wall);
    assert!(hits_wall(&world, &gripper_across));
    assert!(hits_wall(&world, &cutter_across));
    assert!(world.is_free(&gripper_own) && world.is_free(&cutter_own));
    assert!(world.is_free(&rig.homes()), "homes stay clear of the wall");
    // The wall's y is clamped into the rig's band and it can be lowered again.
    assert_eq!(world.set_wall(Some(0.0)).unwrap().y, 0.1);
    assert_eq!(world.set_wall(Some(0.9)).unwrap().y, 0.4);
    assert_eq!(world.obstacle_names().filter(|n| *n == "wall").count(), 1);
    assert!(world.set_wall(None).is_none());
    assert!(world.is_free(&gripper_across));
}

#[test]
fn minimum_distance_to_a_probe_is_exact() {
    let rig = common::rig();
    let mut world = CollisionWorld::new(&rig);
    let q = rig.homes();
    let arm = &rig.arms[0];
    let mount = arm.link_poses(&q[0])[arm.model.link_index("gripper_mount").unwrap()];
    // A 20 mm ball on the tool axis, 170 mm from the flange: nearest are the three finger tips,
    // 45 mm off the axis and 10 mm short of the ball centre, each a 10 mm capsule cap.
    let centre = mount * Point3::new(0.0, 0.0, 0.17);
    let probe = world.add_obstacle(
        "probe",
        SharedShape::ball(0.02),
        Isometry3::translation(centre.x, centre.y, centre.z),
    );
    let expected = 0.045f64.hypot(0.01) - 0.01 - 0.02;
    let c = world.min_distance(&q).unwrap();
    assert!((c.distance - expected).abs() < 1e-8, "{c:?}");
    assert_eq!(c.a, link("gripper", "gripper_mount"));
    assert_eq!(c.b, Part::Obstacle("probe".into()));
    assert!(world.remove_obstacle(probe));
    assert!(!world.remove_obstacle(probe));
    assert!(world.min_distance(&q).unwrap().distance > expected);
}

#[test]
fn a_thin_plate_across_the_sweep_is_not_skipped() {
    let rig = common::rig();
    let mut world = CollisionWorld::new(&rig);
    let arm = &rig.arms[0];
    let home = rig.homes();
    let mut from = home.clone();
    let mut to = home.clone();
    from[0][0] -= 40f64.to_radians();
    to[0][0] += 40f64.to_radians();
    // A 1 mm plate through the tool centre point at home, facing the direction it sweeps.
    let tcp = arm.tcp_pose(&home[0]);
    let mut ahead = home[0];
    ahead[0] += 1e-4;
    let tangent = (arm.tcp_pose(&ahead).translation.vector - tcp.translation.vector).normalize();
    let facing = UnitQuaternion::rotation_between(&Vector3::z(), &tangent).unwrap();
    world.add_obstacle(
        "plate",
        SharedShape::cuboid(0.02, 0.02, 0.0005),
        Isometry3::from_parts(Translation3::from(tcp.translation.vector), facing),
    );
    assert!(
        world.is_free(&from) && world.is_free(&to),
        "both ends are clear of the plate: {:?} {:?}",
        world.contacts(&from),
        world.contacts(&to)
    );
    match world.check_motion(&from, &to, 0.0) {
        MotionCheck::Collision { fraction, a, b } => {
            assert!(fraction > 0.0 && fraction < 1.0);
            assert!(matches!(a, Part::Link { .. }));
            assert_eq!(b, Part::Obstacle("plate".into()));
        }
        other => panic!("the sweep through the plate was judged {other:?}"),
    }
    // The same sweep without the plate is free; a reversed one too.
    let clear = CollisionWorld::new(&rig);
    assert!(clear.check_motion(&from, &to, 0.0).is_free());
    assert!(clear.check_motion(&to, &from, 0.0).is_free());
}

#[test]
fn segment_checks_agree_with_a_dense_independent_check() {
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    let mut rng = common::rng(4242);
    let clearance = 0.01;
    let (mut free, mut blocked) = (0, 0);
    for _ in 0..300 {
        let mut from = rig.homes();
        let mut to = rig.homes();
        for arm in 0..2 {
            for j in 0..7 {
                from[arm][j] += rng.random_range(-0.6..0.6);
                to[arm][j] = from[arm][j] + rng.random_range(-0.8..0.8);
            }
            from[arm] = rig.arms[arm].model.clamp(&from[arm]);
            to[arm] = rig.arms[arm].model.clamp(&to[arm]);
        }
        let samples = 400;
        let dense_clear = (0..=samples).all(|k| {
            let t = k as f64 / samples as f64;
            let q: Vec<Joints> = from.iter().zip(&to).map(|(a, b)| a + (b - a) * t).collect();
            world
                .min_distance(&q)
                .is_none_or(|c| c.distance >= clearance)
        });
        match world.check_motion(&from, &to, clearance) {
            MotionCheck::Free { .. } => {
                assert!(
                    dense_clear,
                    "judged free, but a dense check comes within {clearance} m"
                );
                free += 1;
            }
            MotionCheck::Collision { .. } => blocked += 1,
        }
        if !dense_clear {
            assert!(!world.check_motion(&from, &to, clearance).is_free());
        }
    }
    // The sample must exercise both answers for the agreement to mean anything.
    assert!(free > 30 && blocked > 30, "free {free}, blocked {blocked}");
}

#[test]
fn plants_and_fruit_added_at_run_time_are_checked() {
    let rig = common::rig();
    let mut world = CollisionWorld::new(&rig);
    let q = rig.homes();
    let arm = &rig.arms[0];
    let tcp = arm.tcp_pose(&q[0]);
    let ahead = |d: f64| tcp * Point3::new(0.0, 0.0, d);
    // A convex fruit between the fingers, and a leaf (two triangles) across the fingertips.
    let fruit_points: Vec<Point3<f64>> = (0..64)
        .map(|k| {
            let (a, b) = (k as f64 * 0.7, k as f64 * 1.3);
            Point3::new(
                0.03 * a.cos() * b.sin(),
                0.03 * a.sin() * b.sin(),
                0.04 * b.cos(),
            )
        })
        .collect();
    let fruit = world.add_obstacle(
        "fruit",
        SharedShape::convex_hull(&fruit_points).expect("a hull"),
        Isometry3::from_parts(Translation3::from(ahead(0.03).coords), tcp.rotation),
    );
    let c = ahead(0.04);
    let leaf = world.add_obstacle(
        "leaf",
        SharedShape::trimesh(
            vec![
                Point3::new(-0.05, -0.05, 0.0),
                Point3::new(0.05, -0.05, 0.0),
                Point3::new(0.05, 0.05, 0.0),
                Point3::new(-0.05, 0.05, 0.0),
            ],
            vec![[0, 1, 2], [0, 2, 3]],
        )
        .expect("a mesh"),
        Isometry3::from_parts(Translation3::from(c.coords), tcp.rotation),
    );
    let contacts = world.contacts(&q);
    assert!(
        involves(
            &contacts,
            &link("gripper", "gripper_mount"),
            &Part::Obstacle("leaf".into())
        ),
        "{contacts:?}"
    );
    // The fruit sits inside the finger cage, clear of palm and fingers: a grasp pose, not a crash.
    assert!(
        !contacts
            .iter()
            .any(|c| c.b == Part::Obstacle("fruit".into())),
        "{contacts:?}"
    );
    assert!(world.remove_obstacle(leaf));
    let clearance = world.min_distance(&q).unwrap();
    assert_eq!(clearance.b, Part::Obstacle("fruit".into()), "{clearance:?}");
    assert!(clearance.distance > 0.0);
    assert!(world.remove_obstacle(fruit));
    assert!(world.is_free(&q));
}

#[test]
fn non_finite_joints_are_never_free() {
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    let mut q = rig.homes();
    q[1][3] = f64::NAN;
    let invalid = Part::InvalidJoint {
        arm: "cutter".into(),
        joint: "joint4".into(),
    };
    assert!(!world.is_free(&q));
    assert_eq!(
        world.contacts(&q),
        vec![Contact {
            a: invalid.clone(),
            b: invalid.clone()
        }]
    );
    assert_eq!(world.min_distance(&q).unwrap().distance, 0.0);
    q[1][3] = f64::INFINITY;
    match world.check_motion(&rig.homes(), &q, 0.0) {
        MotionCheck::Collision { a, .. } => assert_eq!(a, invalid),
        other => panic!("{other:?}"),
    }
}
