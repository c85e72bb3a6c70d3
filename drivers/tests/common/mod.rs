//! Shared helpers of the simulator tests.
#![allow(dead_code, unused_imports)]

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use vader_core::collision::CollisionWorld;
use vader_core::hal::ArmMotion;
use vader_core::robot::rig::WorkspaceConfig;
use vader_core::robot::{IkOptions, IkTarget, Joints, Rig};
use vader_core::scene::Pepper;
use vader_core::superellipsoid::Superellipsoid;
use vader_core::trajectory::JointTrajectory;
use vader_drivers::sim::{Lighting, Scene, SceneConfig, SimConfig, SimWorld, WorldEvent};

pub use vader_testkit::rig;

pub use vader_testkit::scenes::{bare_scene, bell, world};

/// A tool pose at `position` with the tool axis horizontal along `direction` (platform frame) and
/// the tool's x axis level, so the cutter's blade plane (TCP x-z) is horizontal; the tool's y axis
/// points up, or down with `y_down` (which puts the cutter's camera above its jaws).
pub fn level_tool_pose(
    position: Point3<f64>,
    direction: Vector3<f64>,
    y_down: bool,
) -> Isometry3<f64> {
    let z = direction.normalize();
    let y = if y_down { -Vector3::z() } else { Vector3::z() };
    let x = y.cross(&z);
    let rotation = UnitQuaternion::from_matrix(&nalgebra::Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(Translation3::from(position.coords), rotation)
}

/// Joints that put arm `arm`'s TCP at `target`, collision-free with the other arms where they stand.
pub fn solve(world: &SimWorld, arm: usize, target: &Isometry3<f64>) -> Joints {
    let rig = world.rig();
    let collision = CollisionWorld::new(rig);
    let current = world.joints();
    let options = IkOptions {
        time_budget: None,
        ..IkOptions::default()
    };
    rig.arms[arm]
        .solve_ik(&IkTarget::Pose(*target), &current[arm], &options, |q| {
            let mut all = current.clone();
            all[arm] = *q;
            collision.is_free(&all)
        })
        .unwrap_or_else(|e| panic!("no IK for arm {arm} at {target:?}: {e}"))
        .joints
}

/// A joint-space line from where arm `arm` stands to `goal`, timed at the rig's limits.
pub fn fastest_trajectory(world: &SimWorld, arm: usize, goal: &Joints) -> JointTrajectory {
    let motion = world.rig().config.motion;
    JointTrajectory::through_waypoints(
        &[world.joints()[arm], *goal],
        motion.max_joint_velocity,
        motion.max_joint_acceleration,
    )
    .unwrap()
}

/// Moves arm `arm` in a joint-space line to `goal` and waits until it stands there.
pub fn move_to(world: &mut SimWorld, arm: usize, goal: &Joints) {
    let trajectory = fastest_trajectory(world, arm, goal);
    world
        .execute(arm, &trajectory)
        .expect("the trajectory is accepted");
    world.advance(trajectory.duration() + 0.02);
    assert_eq!(
        world.arm_state(arm).motion,
        ArmMotion::Ready,
        "arm {arm} arrived: {:?}",
        world.events()
    );
}

/// Moves arm `arm`'s TCP to `target` the way a harvest does: to a pre-pose `standoff` metres back
/// along the tool axis, then straight in.
pub fn approach_to(world: &mut SimWorld, arm: usize, target: &Isometry3<f64>, standoff: f64) {
    let pre = solve(
        world,
        arm,
        &(target * Translation3::new(0.0, 0.0, -standoff)),
    );
    move_to(world, arm, &pre);
    let goal = solve(world, arm, target);
    move_to(world, arm, &goal);
}

/// Backs arm `arm`'s TCP `distance` metres out along its tool axis.
pub fn retreat(world: &mut SimWorld, arm: usize, distance: f64) {
    let back = world.tcp_pose(arm) * Translation3::new(0.0, 0.0, -distance);
    let q = solve(world, arm, &back);
    move_to(world, arm, &q);
}

/// Sets arm `arm`'s tool opening and waits until it settles.
pub fn actuate(world: &mut SimWorld, arm: usize, open_percent: f64) {
    world.command_tool(arm, open_percent).unwrap();
    world.advance(1.2);
    assert!(world.tool_state(arm).settled());
}

/// The harvest events so far, without collisions.
pub fn harvest_events(world: &SimWorld) -> Vec<vader_drivers::sim::HarvestEvent> {
    world
        .events()
        .iter()
        .filter_map(|(_, e)| match e {
            WorldEvent::Harvest(h) => Some(h.clone()),
            WorldEvent::Collision { .. } => None,
        })
        .collect()
}

/// The default scene configuration's region.
pub fn region() -> WorkspaceConfig {
    SceneConfig::default().region
}

/// The phase transitions among `events`: from, to and why, in order.
pub fn transitions(
    events: &[vader_core::harvest::Event],
) -> Vec<(
    vader_core::harvest::Phase,
    vader_core::harvest::Phase,
    String,
)> {
    events
        .iter()
        .filter_map(|e| match e {
            vader_core::harvest::Event::Transition {
                from, to, reason, ..
            } => Some((*from, *to, reason.clone())),
            _ => None,
        })
        .collect()
}
