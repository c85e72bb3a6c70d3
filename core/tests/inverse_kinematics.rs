//! Inverse kinematics of the shipped rig: round trips over the harvest workspace, seed
//! preference, position-only mode and unreachable targets.

mod common;

use nalgebra::Point3;
use vader_core::collision::CollisionWorld;
use vader_core::robot::{IkError, IkOptions, IkTarget, Joints};

#[test]
fn round_trip_over_the_harvest_workspace() {
    let rig = common::rig();
    let world = CollisionWorld::new(&rig);
    let mut rng = common::rng(2026);
    let trials = 1000;
    let mut solved = 0;
    let mut failures = Vec::new();
    for _ in 0..trials {
        let target = common::harvest_pose(&rig, &mut rng);
        assert!(
            rig.config
                .workspace
                .contains(&Point3::from(target.translation.vector))
        );
        let index = common::arm_for(&rig, target.translation.y);
        let arm = &rig.arms[index];
        let mut others = rig.homes();
        let result = arm.solve_ik(
            &IkTarget::Pose(target),
            &arm.home,
            &common::deterministic(),
            |q| {
                others[index] = *q;
                world.is_free(&others)
            },
        );
        let Ok(solution) = result else {
            failures.push((target.translation.vector, result.unwrap_err()));
            continue;
        };
        solved += 1;
        let q = solution.joints;
        // Judge the solution independently of what the solver reports.
        let reached = arm.tcp_pose(&q);
        let position_error = (reached.translation.vector - target.translation.vector).norm();
        let orientation_error = reached.rotation.angle_to(&target.rotation);
        assert!(position_error <= 1e-4, "position error {position_error} m");
        assert!(
            orientation_error.to_degrees() <= 0.1,
            "orientation error {} deg",
            orientation_error.to_degrees()
        );
        assert!(arm.model.within_limits(&q), "outside limits: {q:?}");
        let mut all = rig.homes();
        all[index] = q;
        assert!(
            world.contacts(&all).is_empty(),
            "solution collides: {:?}",
            world.contacts(&all)
        );
    }
    let rate = solved as f64 / trials as f64;
    assert!(
        rate >= 0.995,
        "solved {solved}/{trials}; failures: {:?}",
        &failures[..failures.len().min(10)]
    );
}

#[test]
fn the_seed_picks_the_solution() {
    let rig = common::rig();
    let arm = &rig.arms[0];
    let mut rng = common::rng(17);
    for _ in 0..200 {
        let q = common::random_joints(arm, &mut rng);
        let target = IkTarget::Pose(arm.tcp_pose(&q));
        // From the exact answer, IK returns it: the redundancy is not spent elsewhere.
        let exact = arm
            .solve_ik(&target, &q, &common::deterministic(), |_| true)
            .unwrap();
        assert!(
            (exact.joints - q).amax() < 1e-6,
            "moved away from an exact seed"
        );
        assert_eq!(exact.attempts, 1);
        // From a nearby seed, the nearby solution, not one of the other postures.
        let seed = q + Joints::from_fn(|i, _| 0.05 * ((i as f64) - 3.0).signum());
        let seed = arm.model.clamp(&seed);
        let near = arm
            .solve_ik(&target, &seed, &common::deterministic(), |_| true)
            .unwrap();
        assert!(
            (near.joints - q).amax() < 0.25,
            "seed {seed:?} led to {:?}, far from {q:?}",
            near.joints
        );
    }
}

/// Unit vector spanning the Jacobian's null space at `q`: the arm's self-motion direction.
fn self_motion(arm: &vader_core::robot::RigArm, q: &Joints) -> Joints {
    let j = arm.model.jacobian(q);
    let eig = (j.transpose() * j).symmetric_eigen();
    let k = eig.eigenvalues.iamin();
    Joints::from_iterator(eig.eigenvectors.column(k).iter().copied())
}

#[test]
fn redundancy_follows_the_seed_along_the_self_motion() {
    let rig = common::rig();
    let arm = &rig.arms[0];
    let goal = arm.tcp_pose(&arm.home);
    let n = self_motion(arm, &arm.home);
    // Same tool pose, seeds on either side of home along the self-motion: each solution keeps
    // its own seed's posture.
    let seeds = [arm.home + n * 0.5, arm.home - n * 0.5];
    let solutions: Vec<Joints> = seeds
        .iter()
        .map(|seed| {
            arm.solve_ik(
                &IkTarget::Pose(goal),
                seed,
                &common::deterministic(),
                |_| true,
            )
            .unwrap()
            .joints
        })
        .collect();
    assert!(
        (solutions[0] - solutions[1]).norm() > 0.5,
        "both seeds gave one posture: {solutions:?}"
    );
    for (i, q) in solutions.iter().enumerate() {
        let reached = arm.tcp_pose(q);
        assert!((reached.translation.vector - goal.translation.vector).norm() < 1e-4);
        assert!(reached.rotation.angle_to(&goal.rotation) < 1e-3);
        let own = (q - seeds[i]).norm();
        let other = (q - seeds[1 - i]).norm();
        assert!(
            own < other,
            "solution {i} is nearer the other seed ({own} vs {other})"
        );
    }
}

#[test]
fn position_only_mode_reaches_points_with_any_orientation() {
    let rig = common::rig();
    let mut rng = common::rng(99);
    for arm in &rig.arms {
        for _ in 0..200 {
            let q = common::random_joints(arm, &mut rng);
            let p = Point3::from(arm.tcp_pose(&q).translation.vector);
            let sol = arm
                .solve_ik(
                    &IkTarget::Position(p),
                    &arm.home,
                    &common::deterministic(),
                    |_| true,
                )
                .unwrap();
            let reached = arm.tcp_pose(&sol.joints).translation.vector;
            assert!((reached - p.coords).norm() <= 1e-4);
            assert_eq!(sol.orientation_error, 0.0);
        }
    }
}

#[test]
fn unreachable_targets_are_reported_with_the_closest_miss() {
    let rig = common::rig();
    let arm = &rig.arms[0];
    let far = Point3::new(2.0, 0.0, 0.5); // 2 m from a 0.9 m arm
    let err = arm
        .solve_ik(
            &IkTarget::Position(far),
            &arm.home,
            &common::deterministic(),
            |_| true,
        )
        .unwrap_err();
    match err {
        IkError::NotFound {
            attempts,
            best_position_error,
            ..
        } => {
            assert_eq!(attempts, common::deterministic().max_attempts);
            assert!(
                best_position_error > 0.8,
                "closest miss {best_position_error}"
            );
        }
        other => panic!("expected NotFound, got {other:?}"),
    }
}

#[test]
fn a_rejecting_validity_check_is_reported_as_such() {
    let rig = common::rig();
    let arm = &rig.arms[0];
    let target = IkTarget::Pose(arm.tcp_pose(&arm.home));
    let options = IkOptions {
        max_attempts: 5,
        ..common::deterministic()
    };
    match arm.solve_ik(&target, &arm.home, &options, |_| false) {
        Err(IkError::NotFound { rejected, .. }) => assert!(rejected >= 1),
        other => panic!("expected rejections, got {other:?}"),
    }
}

#[test]
fn wide_joints_land_on_the_turn_nearest_the_seed() {
    let rig = common::rig();
    let model = &rig.arms[0].model;
    let mut q = Joints::zeros();
    q[6] = 3.0;
    let mut seed = Joints::zeros();
    seed[6] = -3.0;
    let shifted = model.nearest_turn(&q, &seed);
    assert!((shifted[6] - (3.0 - std::f64::consts::TAU)).abs() < 1e-12);
    // Joint 2 has less than a turn of travel: never shifted.
    let mut q = Joints::zeros();
    q[1] = 1.0;
    let mut seed = Joints::zeros();
    seed[1] = -2.0;
    assert_eq!(model.nearest_turn(&q, &seed)[1], 1.0);
}

#[test]
fn asking_for_more_solutions_returns_the_closest_to_the_seed() {
    let rig = common::rig();
    let arm = &rig.arms[1];
    let mut rng = common::rng(31);
    let mut improved = 0;
    for _ in 0..50 {
        let target = IkTarget::Pose(common::harvest_pose(&rig, &mut rng));
        // A seed far from home, so restarts find postures of varied distance.
        let seed = common::random_joints(arm, &mut rng);
        let first = arm.solve_ik(&target, &seed, &common::deterministic(), |_| true);
        let many = IkOptions {
            solutions: 6,
            ..common::deterministic()
        };
        let best = arm.solve_ik(&target, &seed, &many, |_| true);
        let (Ok(first), Ok(best)) = (first, best) else {
            continue;
        };
        let d_first = (first.joints - seed).norm();
        let d_best = (best.joints - seed).norm();
        assert!(d_best <= d_first + 1e-9, "{d_best} > {d_first}");
        improved += usize::from(d_best < d_first - 1e-6);
        assert!(best.attempts >= first.attempts);
    }
    assert!(
        improved > 0,
        "collecting several solutions never found a closer one"
    );
}

#[test]
fn non_finite_targets_and_seeds_are_rejected() {
    let rig = common::rig();
    let arm = &rig.arms[0];
    let nan_target = IkTarget::Position(Point3::new(f64::NAN, 0.0, 0.5));
    assert_eq!(
        arm.solve_ik(&nan_target, &arm.home, &common::deterministic(), |_| true),
        Err(IkError::NonFinite)
    );
    let mut seed = arm.home;
    seed[2] = f64::INFINITY;
    let target = IkTarget::Pose(arm.tcp_pose(&arm.home));
    assert_eq!(
        arm.solve_ik(&target, &seed, &common::deterministic(), |_| true),
        Err(IkError::NonFinite)
    );
}
