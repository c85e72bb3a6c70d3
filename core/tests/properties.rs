//! Properties that must hold for every input, checked with proptest.

mod common;

use std::f64::consts::TAU;
use std::sync::LazyLock;

use proptest::prelude::*;
use vader_core::collision::CollisionWorld;
use vader_core::robot::{DOF, Joints, Rig};

static RIG: LazyLock<Rig> = LazyLock::new(common::rig);
static WORLD: LazyLock<CollisionWorld> = LazyLock::new(|| CollisionWorld::new(&RIG));

/// A configuration within the limits of arm `index`, from unit-interval fractions.
fn within_limits(index: usize, fractions: [f64; DOF]) -> Joints {
    let model = &RIG.arms[index].model;
    Joints::from_fn(|i, _| {
        let j = &model.joints()[i];
        j.lower + (j.upper - j.lower) * fractions[i]
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The three query paths agree: free exactly when there are no contacts, and then the
    /// clearance is positive; in contact, the clearance is zero.
    #[test]
    fn collision_queries_agree(a in prop::array::uniform7(0.0..1.0f64), b in prop::array::uniform7(0.0..1.0f64)) {
        let q = vec![within_limits(0, a), within_limits(1, b)];
        let free = WORLD.is_free(&q);
        let contacts = WORLD.contacts(&q);
        let clearance = WORLD.min_distance(&q).expect("pairs are checked").distance;
        prop_assert_eq!(free, contacts.is_empty());
        if free {
            prop_assert!(clearance > 0.0);
        } else {
            prop_assert_eq!(clearance, 0.0);
        }
    }

    /// Shifting by whole turns keeps the pose, stays within limits and never moves away from
    /// the seed.
    #[test]
    fn nearest_turn_is_the_same_pose_closer_to_the_seed(
        a in prop::array::uniform7(0.0..1.0f64),
        s in prop::array::uniform7(0.0..1.0f64),
    ) {
        let arm = &RIG.arms[0];
        let (q, seed) = (within_limits(0, a), within_limits(0, s));
        let shifted = arm.model.nearest_turn(&q, &seed);
        prop_assert!(arm.model.within_limits(&shifted));
        for i in 0..DOF {
            let turns = (shifted[i] - q[i]) / TAU;
            prop_assert!((turns - turns.round()).abs() < 1e-9);
            prop_assert!((shifted[i] - seed[i]).abs() <= (q[i] - seed[i]).abs() + 1e-12);
        }
        let before = arm.tcp_pose(&q);
        let after = arm.tcp_pose(&shifted);
        prop_assert!((before.translation.vector - after.translation.vector).norm() < 1e-9);
        prop_assert!(before.rotation.angle_to(&after.rotation) < 1e-9);
    }
}
