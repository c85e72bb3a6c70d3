//! Motion planning: RRT* paths, shortcuts and Cartesian lines, each checked by an independent
//! dense sampling of the collision world (not the planner's own segment check).

mod common;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::shape::SharedShape;
use vader_core::collision::CollisionWorld;
use vader_core::grasp::{GraspOptions, ToolRole, candidates, choose};
use vader_core::perception::pose::PepperEstimate;
use vader_core::planning::{
    ArmSpace, Budget, CartesianOptions, Endpoint, Motion, PlannerOptions, PlanningError, Schedule,
    cartesian_path, path_cost, plan, plan_together, shortcut, smooth_trajectory,
};
use vader_core::robot::{Joints, Rig};

const GRIPPER: usize = 0;

/// Every configuration on every segment, 2 mrad apart at most, is within limits and free.
fn densely_free(rig: &Rig, world: &CollisionWorld, arm: usize, path: &[Joints]) -> bool {
    let homes = rig.homes();
    path.windows(2).all(|w| {
        let n = (((w[1] - w[0]).amax() / 0.002).ceil() as usize).max(1);
        (0..=n).all(|k| {
            let q = w[0] + (w[1] - w[0]) * (k as f64 / n as f64);
            let mut all = homes.clone();
            all[arm] = q;
            rig.arms[arm].model.within_limits(&q) && world.is_free(&all)
        })
    })
}

fn pepper(centre: Point3<f64>) -> PepperEstimate {
    let axis = Vector3::z_axis();
    PepperEstimate::exact(centre, axis, Some(centre + Vector3::z() * 0.06))
}

/// The gripper's pre-grasp configuration for a pepper at `centre`.
fn pre_grasp(rig: &Rig, world: &CollisionWorld, centre: Point3<f64>) -> Joints {
    let options = GraspOptions::default();
    let all = candidates(&pepper(centre), ToolRole::Gripper, &options).unwrap();
    let ik = common::deterministic();
    choose(rig, world, GRIPPER, &rig.homes(), &all, &options, &ik)
        .unwrap()
        .pre_grasp
}

fn deterministic() -> PlannerOptions {
    PlannerOptions {
        budget: Budget {
            iterations: 1500,
            time: None,
            give_up: None,
            first_solution: false,
        },
        ..PlannerOptions::default()
    }
}

/// The gripper's home and pre-grasp for a low pepper at (0.95, 0.35, 0.3), and a world with a
/// ball floating where the straight joint-space move between them takes the tool.
fn blocked(rig: &Rig) -> (Joints, Joints, CollisionWorld, Point3<f64>) {
    let mut world = CollisionWorld::new(rig);
    let home = rig.homes()[GRIPPER];
    let goal = pre_grasp(rig, &world, Point3::new(0.95, 0.35, 0.3));
    let halfway = rig.arms[GRIPPER]
        .tcp_pose(&((home + goal) / 2.0))
        .translation
        .vector;
    world.add_obstacle(
        "ball",
        SharedShape::ball(0.04),
        Isometry3::from_parts(Translation3::from(halfway), UnitQuaternion::identity()),
    );
    (home, goal, world, Point3::from(halfway))
}

#[test]
fn a_free_straight_segment_is_the_plan() {
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    let goal = pre_grasp(&rig, &world, Point3::new(0.9, 0.2, 0.45));
    let space = ArmSpace::new(&rig, &world, GRIPPER, &rig.homes(), 0.0).unwrap();
    let home = rig.homes()[GRIPPER];
    let p = plan(&space, &home, &goal, &deterministic()).unwrap();
    assert_eq!(p.path, vec![home, goal]);
    assert!(densely_free(&rig, &world, GRIPPER, &p.path));
}

#[test]
fn rrt_star_goes_around_an_obstacle_and_improves_its_first_solution() {
    let rig = common::rig();
    let (home, goal, world, _) = blocked(&rig);
    let space = ArmSpace::new(&rig, &world, GRIPPER, &rig.homes(), 0.0).unwrap();
    assert!(
        !space.segment_free(&home, &goal),
        "the post blocks the straight move"
    );
    let p = plan(&space, &home, &goal, &deterministic()).unwrap();
    assert_eq!(p.path.first(), Some(&home));
    assert_eq!(p.path.last(), Some(&goal));
    assert!(p.path.len() > 2);
    assert!(densely_free(&rig, &world, GRIPPER, &p.path));
    assert!(p.cost <= p.first_cost + 1e-12);
    assert!((path_cost(&space, &p.path, 1.0) - p.cost).abs() < 1e-9);
    // Shortcutting keeps it valid and never makes it worse.
    let short = shortcut(&space, &p.path, 1.0, 200, 1);
    assert!(densely_free(&rig, &world, GRIPPER, &short));
    assert!(path_cost(&space, &short, 1.0) <= p.cost + 1e-9);
    assert_eq!((short.first(), short.last()), (Some(&home), Some(&goal)));
}

#[test]
fn the_same_seed_gives_the_same_path() {
    let rig = common::rig();
    let (home, goal, world, _) = blocked(&rig);
    let space = ArmSpace::new(&rig, &world, GRIPPER, &rig.homes(), 0.0).unwrap();
    let a = plan(&space, &home, &goal, &deterministic()).unwrap();
    let b = plan(&space, &home, &goal, &deterministic()).unwrap();
    assert_eq!(a.path, b.path);
    let other = PlannerOptions {
        seed: 99,
        ..deterministic()
    };
    assert_ne!(plan(&space, &home, &goal, &other).unwrap().path, a.path);
}

#[test]
fn bad_ends_are_reported_not_searched() {
    let rig = common::rig();
    let (home, _, world, post) = blocked(&rig);
    let space = ArmSpace::new(&rig, &world, GRIPPER, &rig.homes(), 0.0).unwrap();
    let mut nan = home;
    nan[2] = f64::NAN;
    assert_eq!(
        plan(&space, &home, &nan, &deterministic()),
        Err(PlanningError::NonFinite(Endpoint::Goal))
    );
    let mut beyond = home;
    beyond[1] = 10.0;
    assert_eq!(
        plan(&space, &beyond, &home, &deterministic()),
        Err(PlanningError::OutOfLimits(Endpoint::Start))
    );
    // A goal inside the post.
    let inside = rig.arms[GRIPPER]
        .solve_ik(
            &vader_core::robot::IkTarget::Position(post),
            &home,
            &common::deterministic(),
            |_| true,
        )
        .unwrap()
        .joints;
    assert_eq!(
        plan(&space, &home, &inside, &deterministic()),
        Err(PlanningError::InCollision(Endpoint::Goal))
    );
    assert!(ArmSpace::new(&rig, &world, 7, &rig.homes(), 0.0).is_err());
    for bad in [
        PlannerOptions {
            lambda: f64::NAN,
            ..deterministic()
        },
        PlannerOptions {
            step: 0.0,
            ..deterministic()
        },
        PlannerOptions {
            goal_bias: 1.5,
            ..deterministic()
        },
    ] {
        assert!(matches!(
            plan(&space, &home, &home, &bad),
            Err(PlanningError::Options(_))
        ));
    }
}

#[test]
fn a_cartesian_line_is_followed_and_stops_where_an_obstacle_cuts_it() {
    let rig = common::rig();
    let open = CollisionWorld::new(&rig);
    let options = GraspOptions::default();
    let e = pepper(Point3::new(0.9, 0.2, 0.45));
    let all = candidates(&e, ToolRole::Gripper, &options).unwrap();
    let chosen = choose(
        &rig,
        &open,
        GRIPPER,
        &rig.homes(),
        &all,
        &options,
        &common::deterministic(),
    )
    .unwrap();
    let target = chosen.candidate.target;
    let space = ArmSpace::new(&rig, &open, GRIPPER, &rig.homes(), 0.0).unwrap();
    let line = cartesian_path(
        &space,
        &chosen.approach_start,
        &target,
        &CartesianOptions::default(),
    );
    assert_eq!(line.fraction, 1.0);
    assert!(densely_free(&rig, &open, GRIPPER, &line.path));
    // Every step's tool centre point is on the line, no joint jumps.
    let a = chosen.candidate.approach_start.translation.vector;
    let b = target.translation.vector;
    for w in line.path.windows(2) {
        assert!((w[1] - w[0]).amax() <= 0.25);
    }
    for q in &line.path {
        let p = rig.arms[GRIPPER].tcp_pose(q).translation.vector;
        let t = ((p - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
        assert!((p - (a + (b - a) * t)).norm() < 1e-4);
    }
    let end = rig.arms[GRIPPER].tcp_pose(line.path.last().unwrap());
    assert!((end.translation.vector - b).norm() < 1e-4);

    // A plate across the line 6 cm in (of 10 cm): the path stops before it.
    let mut cut = CollisionWorld::new(&rig);
    let across = a + (b - a) * 0.6;
    let normal = (b - a).normalize();
    cut.add_obstacle(
        "plate",
        SharedShape::cuboid(0.1, 0.1, 0.002),
        Isometry3::from_parts(
            Translation3::from(across),
            UnitQuaternion::rotation_between(&Vector3::z(), &normal).unwrap(),
        ),
    );
    let space = ArmSpace::new(&rig, &cut, GRIPPER, &rig.homes(), 0.0).unwrap();
    let line = cartesian_path(
        &space,
        &chosen.approach_start,
        &target,
        &CartesianOptions::default(),
    );
    assert!(
        line.fraction > 0.0 && line.fraction < 0.6,
        "fraction {}",
        line.fraction
    );
    assert!(densely_free(&rig, &cut, GRIPPER, &line.path));
    let reached = rig.arms[GRIPPER]
        .tcp_pose(line.path.last().unwrap())
        .translation
        .vector;
    assert!((reached - a).norm() < (across - a).norm());
}

#[test]
fn with_the_wall_raised_each_arm_plans_in_its_own_half() {
    let rig = common::rig();
    let mut world = CollisionWorld::new(&rig);
    let centre = Point3::new(0.92, 0.25, 0.45);
    let wall = world.set_wall(Some(centre.y)).unwrap();
    let homes = rig.homes();
    let options = GraspOptions::default();
    let ik = common::deterministic();
    for (arm, role) in [(0, ToolRole::Gripper), (1, ToolRole::Cutter)] {
        let all = candidates(&pepper(centre), role, &options).unwrap();
        let chosen = choose(&rig, &world, arm, &homes, &all, &options, &ik).unwrap();
        let space = ArmSpace::new(&rig, &world, arm, &homes, 0.0).unwrap();
        let p = plan(&space, &homes[arm], &chosen.pre_grasp, &deterministic()).unwrap();
        // Dense check against the wall (and everything else), and the tool stays on its side.
        assert!(densely_free(&rig, &world, arm, &p.path));
        let side = (rig.arms[arm].mount.translation.y - wall.y).signum();
        for w in p.path.windows(2) {
            for k in 0..=20 {
                let q = w[0] + (w[1] - w[0]) * (k as f64 / 20.0);
                let tool = rig.arms[arm].tcp_pose(&q).translation.vector;
                if tool.x < 0.55 {
                    assert!((tool.y - wall.y) * side > 0.0, "arm {arm} crosses the wall");
                }
            }
        }
    }
}

/// Every arm's configuration every millisecond of the schedule is free (independent of the
/// schedule's own proof).
fn schedule_densely_free(world: &CollisionWorld, rest: &[Joints], schedule: &Schedule) -> bool {
    let n = (schedule.duration() / 0.001).ceil() as usize;
    (0..=n).all(|k| world.is_free(&schedule.at(rest, k as f64 * 0.001)))
}

#[test]
fn both_arms_go_to_pre_grasp_together_under_a_proven_schedule() {
    let rig = common::rig();
    let mut world = CollisionWorld::new(&rig);
    let centre = Point3::new(0.92, 0.25, 0.45);
    world.set_wall(Some(centre.y));
    let homes = rig.homes();
    let options = GraspOptions::default();
    let ik = common::deterministic();
    let goals: Vec<(usize, Joints)> = [(0, ToolRole::Gripper), (1, ToolRole::Cutter)]
        .into_iter()
        .map(|(arm, role)| {
            let all = candidates(&pepper(centre), role, &options).unwrap();
            (
                arm,
                choose(&rig, &world, arm, &homes, &all, &options, &ik)
                    .unwrap()
                    .pre_grasp,
            )
        })
        .collect();
    let dual = plan_together(&rig, &mut world, &homes, &goals, &deterministic(), 0.0).unwrap();
    assert!(dual.simultaneous);
    let s = &dual.schedule;
    assert!(
        s.check(
            &world,
            &homes,
            rig.config.motion.max_joint_acceleration,
            0.0,
            0.002
        )
        .is_ok()
    );
    assert!(schedule_densely_free(&world, &homes, s));
    // Both move from the start, and the schedule ends with both at their goals.
    assert!(s.motions.iter().all(|m| m.start == 0.0));
    let end = s.at(&homes, s.duration());
    for (arm, goal) in &goals {
        assert!((end[*arm] - goal).amax() < 1e-9);
    }
    for m in &s.motions {
        let limits = rig.arms[m.arm].joint_limits(&rig.config.motion);
        m.trajectory.check_limits(&limits).unwrap();
    }
    // Together takes as long as the slower arm, not the sum.
    let sum: f64 = s.motions.iter().map(|m| m.trajectory.duration()).sum();
    assert!(s.duration() < sum);
}

#[test]
fn a_schedule_that_brings_the_arms_together_is_caught() {
    let rig = common::rig();
    let mut world = CollisionWorld::new(&rig);
    let homes = rig.homes();
    // Both tools to the same point in front of the platform: each fine alone, not together.
    let meet = Point3::new(0.7, 0.26, 0.5);
    let goals: Vec<(usize, Joints)> = (0..2)
        .map(|arm| {
            let q = rig.arms[arm]
                .solve_ik(
                    &vader_core::robot::IkTarget::Position(meet),
                    &homes[arm],
                    &common::deterministic(),
                    |q| {
                        let mut all = homes.clone();
                        all[arm] = *q;
                        world.is_free(&all)
                    },
                )
                .unwrap()
                .joints;
            (arm, q)
        })
        .collect();
    let motion = rig.config.motion;
    let together = Schedule {
        motions: goals
            .iter()
            .map(|(arm, goal)| Motion {
                arm: *arm,
                start: 0.0,
                trajectory: vader_core::trajectory::JointTrajectory::through_waypoints(
                    &[homes[*arm], *goal],
                    motion.max_joint_velocity,
                    motion.max_joint_acceleration,
                )
                .unwrap(),
            })
            .collect(),
    };
    assert!(!schedule_densely_free(&world, &homes, &together));
    let conflict = together
        .check(&world, &homes, motion.max_joint_acceleration, 0.0, 0.002)
        .unwrap_err();
    assert!(conflict.time <= together.duration());
    // Planned together, the second goal is unreachable with the first arm there: reported.
    assert_eq!(
        plan_together(&rig, &mut world, &homes, &goals, &deterministic(), 0.0),
        Err(PlanningError::InCollision(Endpoint::Goal))
    );
}

#[test]
fn smoothing_keeps_moving_round_the_corners_within_limits_and_free() {
    let rig = common::rig();
    let (home, goal, world, _) = blocked(&rig);
    let homes = rig.homes();
    let space = ArmSpace::new(&rig, &world, GRIPPER, &homes, 0.002).unwrap();
    let found = plan(&space, &home, &goal, &deterministic()).unwrap();
    let path = shortcut(&space, &found.path, 1.0, 100, 1);
    assert!(path.len() > 2, "the ball forces a corner");
    let limits = rig.arms[GRIPPER].joint_limits(&rig.config.motion);
    let stops = vader_core::trajectory::JointTrajectory::through_waypoints(
        &path,
        limits.max_velocity,
        limits.max_acceleration,
    )
    .unwrap();
    let smooth = smooth_trajectory(&world, &homes, GRIPPER, &path, &limits, 0.002);
    smooth.check_limits(&limits).unwrap();
    assert!(
        smooth.duration() < stops.duration(),
        "{} vs {}",
        smooth.duration(),
        stops.duration()
    );
    // From rest at the start to rest at the goal, never stopping in between.
    assert_eq!(smooth.start(), home);
    assert!((smooth.end() - goal).amax() < 1e-9);
    let d = smooth.duration();
    for k in 1..100 {
        let (_, v) = smooth.sample(d * k as f64 / 100.0);
        assert!(v.amax() > 1e-3, "stopped at {}", d * k as f64 / 100.0);
    }
    let schedule = Schedule {
        motions: vec![Motion {
            arm: GRIPPER,
            start: 0.0,
            trajectory: smooth,
        }],
    };
    assert!(schedule_densely_free(&world, &homes, &schedule));
}
