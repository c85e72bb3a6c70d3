//! Timed joint trajectories: interpolation through the knots and exact limit checks.

use vader_core::robot::Joints;
use vader_core::trajectory::{JointLimits, JointTrajectory, Knot, TrajectoryError};

fn limits() -> JointLimits {
    JointLimits {
        lower: Joints::repeat(-3.0),
        upper: Joints::repeat(3.0),
        max_velocity: 2.0,
        max_acceleration: 10.0,
    }
}

fn waypoints() -> Vec<Joints> {
    vec![
        Joints::zeros(),
        Joints::from_fn(|i, _| 0.1 * i as f64),
        Joints::repeat(-0.5),
        Joints::repeat(-0.5),
    ]
}

#[test]
fn a_waypoint_trajectory_passes_through_its_waypoints_at_rest() {
    let t = JointTrajectory::through_waypoints(&waypoints(), 2.0, 10.0).unwrap();
    // The knots at rest are the waypoints, in order; the repeated last one adds no segment.
    let rests: Vec<Joints> = t
        .knots()
        .iter()
        .filter(|k| k.velocities.amax() < 1e-12)
        .map(|k| k.positions)
        .collect();
    assert_eq!(rests.len(), 3);
    for (q, w) in rests.iter().zip(waypoints()) {
        assert!((q - w).amax() < 1e-12);
    }
    // Between waypoints the arm stays on the straight joint-space segment.
    for k in 0..=200 {
        let (q, _) = t.sample(t.duration() * k as f64 / 200.0);
        let on_a_segment = waypoints().windows(2).any(|w| {
            let d = w[1] - w[0];
            let s = if d.norm() > 0.0 {
                (q - w[0]).dot(&d) / d.norm_squared()
            } else {
                0.0
            };
            (-1e-9..=1.0 + 1e-9).contains(&s) && (q - w[0] - d * s).amax() < 1e-9
        });
        assert!(on_a_segment, "{q:?} leaves the path");
    }
    assert_eq!(t.start(), Joints::zeros());
    assert_eq!(t.end(), Joints::repeat(-0.5));
    assert_eq!(t.sample(-1.0).0, t.start());
    assert_eq!(t.sample(t.duration() + 1.0).0, t.end());
}

#[test]
fn waypoint_timing_meets_a_limit_exactly_and_breaks_none() {
    let t = JointTrajectory::through_waypoints(&waypoints(), 2.0, 10.0).unwrap();
    t.check_limits(&limits()).unwrap();
    // Dense sampling agrees with the exact check: the peak speed is at a limit on some segment,
    // or the peak acceleration is.
    let n = 20_000;
    let mut peak_speed: f64 = 0.0;
    let mut peak_accel: f64 = 0.0;
    let dt = t.duration() / n as f64;
    let mut previous = t.sample(0.0).1;
    for k in 1..=n {
        let v = t.sample(k as f64 * dt).1;
        peak_speed = peak_speed.max(v.amax());
        peak_accel = peak_accel.max(((v - previous) / dt).amax());
        previous = v;
    }
    assert!(
        peak_speed <= 2.0 + 1e-9 && peak_accel <= 10.0 * 1.001,
        "{peak_speed} {peak_accel}"
    );
    assert!(
        peak_speed > 1.99 && peak_accel > 9.9,
        "the timing is not needlessly slow: {peak_speed} {peak_accel}"
    );
    // The minimum time of a rest-to-rest move of d = 0.6 rad at these limits is the trapezoid's
    // d / v + v / a = 0.5 s (the first segment's leading joint moves 0.6 rad); the timing keeps
    // 0.01 % inside the limits.
    let one = JointTrajectory::through_waypoints(&waypoints()[..2], 2.0, 10.0).unwrap();
    assert!(
        one.duration() >= 0.5 && one.duration() < 0.5 * 1.0002,
        "{}",
        one.duration()
    );
}

#[test]
fn limit_violations_name_the_segment_and_joint() {
    let fast = JointTrajectory::through_waypoints(&waypoints(), 4.0, 10.0).unwrap();
    assert!(matches!(
        fast.check_limits(&limits()),
        Err(TrajectoryError::Velocity { .. })
    ));
    let hard = JointTrajectory::through_waypoints(&waypoints(), 2.0, 40.0).unwrap();
    let err = hard.check_limits(&limits()).unwrap_err();
    assert!(
        matches!(
            err,
            TrajectoryError::Acceleration { segment: 0, .. } | TrajectoryError::Velocity { .. }
        ),
        "{err}"
    );
    let far =
        JointTrajectory::through_waypoints(&[Joints::zeros(), Joints::repeat(3.5)], 2.0, 10.0)
            .unwrap();
    let err = far.check_limits(&limits()).unwrap_err();
    // The first knot past the limit: the end of the acceleration ramp (0.2 rad in) is inside,
    // the start of braking (0.2 rad before the end) is not.
    assert!(
        matches!(err, TrajectoryError::Position { knot: 2, joint: 0, value } if (value - 3.3).abs() < 1e-4),
        "{err:?}"
    );
    // Joints are numbered from 1 in words, as the xArm's own tools number them.
    assert_eq!(
        err.to_string(),
        "knot 2: joint 1 at 3.3000 rad is outside its limits"
    );
}

#[test]
fn malformed_knots_are_rejected() {
    let knot = |time: f64, q: f64| Knot {
        time,
        positions: Joints::repeat(q),
        velocities: Joints::zeros(),
    };
    assert_eq!(JointTrajectory::new(vec![]), Err(TrajectoryError::Empty));
    assert_eq!(
        JointTrajectory::new(vec![knot(0.5, 0.0)]),
        Err(TrajectoryError::Empty)
    );
    assert_eq!(
        JointTrajectory::new(vec![knot(0.0, 0.0), knot(0.0, 1.0)]),
        Err(TrajectoryError::TimeOrder { knot: 1, time: 0.0 })
    );
    assert_eq!(
        JointTrajectory::new(vec![knot(0.0, 0.0), knot(1.0, f64::NAN)]),
        Err(TrajectoryError::NonFinite { knot: 1 })
    );
    assert!(JointTrajectory::through_waypoints(&[], 2.0, 10.0).is_err());
}
