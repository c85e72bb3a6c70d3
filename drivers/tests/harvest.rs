//! The harvest physics, case by case, with the arms moved there by IK and trajectories.

mod common;

use common::*;
use nalgebra::{Point3, Vector3};
use vader_core::hal::ToolKind;
use vader_drivers::sim::{HarvestEvent, PepperState, SimWorld};

const FRUIT: [f64; 3] = [0.9, 0.26, 0.45];

fn fruit() -> Point3<f64> {
    Point3::from(FRUIT)
}

/// The gripper comes from its own side of the row at 45 degrees, the cutter from the other side,
/// as on the grasp circle.
fn approach(kind: ToolKind) -> Vector3<f64> {
    let s = std::f64::consts::FRAC_1_SQRT_2;
    match kind {
        ToolKind::Gripper => Vector3::new(s, s, 0.0),
        ToolKind::Cutter => Vector3::new(s, -s, 0.0),
    }
}

/// Gripper TCP at the fruit centre plus `offset` (TCP frame: x across, y up, z along the
/// approach), then closed.
fn grasp_at(world: &mut SimWorld, offset: Vector3<f64>) {
    let g = world.tool_arm(ToolKind::Gripper);
    let pose = level_tool_pose(fruit(), approach(ToolKind::Gripper), false);
    approach_to(
        world,
        g,
        &(pose * nalgebra::Translation3::from(offset)),
        0.12,
    );
    actuate(world, g, 20.0);
}

/// Cutter TCP on the middle of the peduncle plus `offset` (TCP frame: x across the blade, y down,
/// z along the approach), then closed and opened.
fn cut_at(world: &mut SimWorld, offset: Vector3<f64>) {
    let c = world.tool_arm(ToolKind::Cutter);
    let pose = level_tool_pose(peduncle_middle(world), approach(ToolKind::Cutter), true);
    approach_to(
        world,
        c,
        &(pose * nalgebra::Translation3::from(offset)),
        0.12,
    );
    actuate(world, c, 0.0);
    actuate(world, c, 100.0);
}

fn peduncle_middle(world: &SimWorld) -> Point3<f64> {
    let peduncle = world.peduncle(0);
    Point3::from((peduncle[2].coords + peduncle[5].coords) / 2.0)
}

fn new_world() -> SimWorld {
    world(bare_scene(&[FRUIT], bell()))
}

#[test]
fn clean_cut_while_held_then_stored_in_the_bin_is_a_harvest() {
    let mut world = new_world();
    grasp_at(&mut world, Vector3::zeros());
    assert!(matches!(
        world.pepper_states()[0],
        PepperState::HeldAttached { .. }
    ));
    cut_at(&mut world, Vector3::zeros());
    assert!(matches!(
        world.pepper_states()[0],
        PepperState::HeldFree { .. }
    ));

    // The fruit rides with the gripper to the storage pose, then drops into the bin.
    let g = world.tool_arm(ToolKind::Gripper);
    let c = world.tool_arm(ToolKind::Cutter);
    retreat(&mut world, c, 0.12);
    let home = world.rig().arms[c].home;
    move_to(&mut world, c, &home);
    retreat(&mut world, g, 0.12);
    let storage = world.rig().arms[g]
        .storage
        .expect("the gripper arm has a storage pose");
    move_to(&mut world, g, &storage);
    let carried = world.pepper_pose(0).translation.vector - world.tcp_pose(g).translation.vector;
    assert!(
        carried.norm() < 0.01,
        "the fruit stays in the grip: {carried:?}"
    );
    actuate(&mut world, g, 100.0);
    assert!(
        matches!(world.pepper_states()[0], PepperState::Harvested { .. }),
        "{:?}",
        world.pepper_states()
    );
    assert_eq!(
        harvest_events(&world),
        vec![
            HarvestEvent::Grasped { pepper: 0 },
            HarvestEvent::Cut {
                pepper: 0,
                held: true
            },
            HarvestEvent::Harvested { pepper: 0 },
        ]
    );
}

#[test]
fn a_cut_without_a_hold_drops_the_fruit() {
    let mut world = new_world();
    cut_at(&mut world, Vector3::zeros());
    let state = world.pepper_states()[0];
    let PepperState::Dropped { pose } = state else {
        panic!("expected a drop, got {state:?}")
    };
    let ground = world.rig().config.ground.z;
    assert!(
        pose.translation.z < ground + 0.06,
        "it fell to the ground: {pose:?}"
    );
    assert_eq!(
        harvest_events(&world),
        vec![
            HarvestEvent::Cut {
                pepper: 0,
                held: false
            },
            HarvestEvent::Dropped { pepper: 0 }
        ]
    );
}

#[test]
fn a_blade_offset_along_the_stem_misses_and_the_peduncle_stays() {
    // The paper's dominant real failure: the cutter closes a little below the peduncle, on the
    // fruit's shoulder.
    let mut world = new_world();
    let lower_end = world.peduncle(0)[0].z;
    let offset = Vector3::new(0.0, peduncle_middle(&world).z - (lower_end - 0.01), 0.0);
    cut_at(&mut world, offset);
    assert_eq!(world.pepper_states()[0], PepperState::Hanging);
    let events = harvest_events(&world);
    let Some(HarvestEvent::CutMissed {
        nearest: Some(0),
        offset,
    }) = events.last()
    else {
        panic!("{events:?}")
    };
    assert!(
        *offset > 0.009 && *offset < 0.05,
        "reported blade offset {offset}"
    );
}

#[test]
fn a_blade_offset_sideways_beyond_its_reach_misses() {
    let mut world = new_world();
    cut_at(&mut world, Vector3::new(0.03, 0.0, 0.0));
    assert_eq!(world.pepper_states()[0], PepperState::Hanging);
    assert!(matches!(
        harvest_events(&world).last(),
        Some(HarvestEvent::CutMissed { .. })
    ));
}

#[test]
fn an_off_centre_grasp_within_tolerance_holds() {
    let mut world = new_world();
    grasp_at(&mut world, Vector3::new(0.012, -0.008, 0.01));
    assert!(matches!(
        world.pepper_states()[0],
        PepperState::HeldAttached { .. }
    ));
}

#[test]
fn a_grasp_too_far_off_centre_holds_nothing() {
    let mut world = new_world();
    grasp_at(&mut world, Vector3::new(0.035, 0.0, 0.0));
    assert_eq!(world.pepper_states()[0], PepperState::Hanging);
    let events = harvest_events(&world);
    let Some(HarvestEvent::GraspMissed {
        nearest: Some(0),
        distance,
    }) = events.last()
    else {
        panic!("{events:?}")
    };
    assert!(
        (distance - 0.035).abs() < 1e-3,
        "reported miss distance {distance}"
    );
    // ... and a cut then drops it, since nothing holds it.
    cut_at(&mut world, Vector3::zeros());
    assert!(matches!(
        world.pepper_states()[0],
        PepperState::Dropped { .. }
    ));
}

#[test]
fn pulling_an_uncut_fruit_slips_it_out_of_the_grip() {
    let mut world = new_world();
    grasp_at(&mut world, Vector3::zeros());
    let g = world.tool_arm(ToolKind::Gripper);
    let back = level_tool_pose(fruit(), approach(ToolKind::Gripper), false)
        * nalgebra::Translation3::new(0.0, 0.0, -0.08);
    let q = solve(&world, g, &back);
    move_to(&mut world, g, &q);
    assert_eq!(world.pepper_states()[0], PepperState::Hanging);
    assert!(harvest_events(&world).contains(&HarvestEvent::Slipped { pepper: 0 }));
}

#[test]
fn releasing_a_free_fruit_away_from_the_bin_drops_it() {
    let mut world = new_world();
    grasp_at(&mut world, Vector3::zeros());
    cut_at(&mut world, Vector3::zeros());
    let g = world.tool_arm(ToolKind::Gripper);
    actuate(&mut world, g, 100.0);
    assert!(matches!(
        world.pepper_states()[0],
        PepperState::Dropped { .. }
    ));
    assert_eq!(
        harvest_events(&world).last(),
        Some(&HarvestEvent::Dropped { pepper: 0 })
    );
}

#[test]
fn the_same_commands_give_the_same_outcome_to_the_step() {
    let run = || {
        let mut world = new_world();
        grasp_at(&mut world, Vector3::new(0.0, 0.0, 0.005));
        cut_at(&mut world, Vector3::new(0.004, 0.0, 0.0));
        (
            world.events().to_vec(),
            world.pepper_states().to_vec(),
            world.joints(),
            world.time(),
        )
    };
    let (first, second) = (run(), run());
    assert!(!first.0.is_empty());
    assert_eq!(first, second);
}

/// The grasp module's candidates (from a perfect estimate) are grasps and cuts by the
/// simulator's rules, for every candidate of every pepper of generated scenes: the two agree on
/// where a gripper holds and where a blade shears.
#[test]
fn grasp_module_candidates_hold_and_cut_by_the_simulators_rules() {
    use vader_core::grasp::{GraspOptions, ToolRole, candidates};
    use vader_core::perception::pose::PepperEstimate;
    use vader_drivers::sim::harvest::{blade_crossing, grasp};
    use vader_drivers::sim::{HarvestConfig, Scene, SceneConfig};

    let rules = HarvestConfig::default();
    let options = GraspOptions::default();
    let mut checked = 0;
    for seed in 0..20 {
        let scene = Scene::generate(&SceneConfig::default(), seed).unwrap();
        for pepper in &scene.peppers {
            let centre = pepper.centre();
            let axis = nalgebra::Unit::new_normalize(pepper.pose.rotation * Vector3::z());
            let stalk = pepper.peduncle_points();
            // The cut point as the pose estimator places it: the stalk's middle, on the axis.
            let middle = stalk[stalk.len() / 2];
            let cut = centre + axis.into_inner() * (middle - centre).dot(&axis);
            let estimate = PepperEstimate::exact(centre, axis, Some(cut));
            for c in candidates(&estimate, ToolRole::Gripper, &options).unwrap() {
                assert!(
                    grasp(&c.target, &pepper.pose, &rules).is_some(),
                    "seed {seed}"
                );
                // Neither the approach start nor the retract holds it yet.
                assert!(grasp(&c.approach_start, &pepper.pose, &rules).is_none());
            }
            for c in candidates(&estimate, ToolRole::Cutter, &options).unwrap() {
                let crossing = blade_crossing(&c.target, &stalk, &rules);
                assert!(
                    crossing.is_ok(),
                    "seed {seed}: blade misses at {crossing:?}"
                );
                assert!(blade_crossing(&c.retract, &stalk, &rules).is_err());
            }
            checked += 1;
        }
    }
    assert!(checked >= 40);
}

/// The storage pose derived from the rig's bin is reachable by the gripper and lets a fruit fall
/// into the bin by the simulator's rule.
#[test]
fn the_derived_storage_pose_drops_the_fruit_in_the_bin() {
    use vader_core::collision::CollisionWorld;
    use vader_core::grasp::{GraspOptions, storage_configuration, storage_pose};
    use vader_drivers::sim::harvest::drop_fruit;

    let world = new_world();
    let rig = world.rig();
    let options = GraspOptions::default();
    let pose = storage_pose(rig, &options);
    let collision = CollisionWorld::new(rig);
    let ik = vader_core::robot::IkOptions {
        time_budget: None,
        ..Default::default()
    };
    let q = storage_configuration(rig, &collision, 0, &rig.homes(), &options, &ik).unwrap();
    let reached = rig.arms[0].tcp_pose(&q);
    assert!((reached.translation.vector - pose.translation.vector).norm() < 1e-4);
    let bin = &rig.config.bin;
    let pepper = &world.scene().peppers[0];
    let (_, in_bin) = drop_fruit(&pose, pepper, bin.centre, bin.size, rig.config.ground.z);
    assert!(in_bin);
}
