//! Shared helpers of the core integration tests.
#![allow(dead_code, unused_imports)]

pub mod fruit;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vader_core::camera::PixelBox;
use vader_core::perception::yolo::{Detection, Mask};
use vader_core::robot::{IkOptions, Joints, Rig, RigArm};

pub use vader_testkit::{assets, rig};

/// A seeded generator.
pub fn rng(seed: u64) -> Pcg64Mcg {
    Pcg64Mcg::seed_from_u64(seed)
}

/// A configuration drawn uniformly within the arm's joint limits.
pub fn random_joints(arm: &RigArm, rng: &mut Pcg64Mcg) -> Joints {
    Joints::from_fn(|i, _| {
        let j = &arm.model.joints()[i];
        rng.random_range(j.lower..=j.upper)
    })
}

/// A tool pose in the harvest workspace box pointing into the plant row: position uniform in
/// the box; tool z axis turned from +x by up to 30 degrees of yaw (around the stem, as on the
/// grasp circle) and up to 0.2 rad of pitch (the stem tilt of the paper's randomised peppers);
/// any roll about the tool axis.
pub fn harvest_pose(rig: &Rig, rng: &mut Pcg64Mcg) -> Isometry3<f64> {
    let ws = &rig.config.workspace;
    let p = Point3::from(Vector3::from_fn(|i, _| {
        rng.random_range(ws.min[i]..=ws.max[i])
    }));
    let yaw = rng.random_range(-30f64.to_radians()..=30f64.to_radians());
    let pitch: f64 = rng.random_range(-0.2..=0.2);
    let roll = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let axis = Vector3::new(
        pitch.cos() * yaw.cos(),
        pitch.cos() * yaw.sin(),
        pitch.sin(),
    );
    let point = UnitQuaternion::rotation_between(&Vector3::z(), &axis).expect("not antiparallel");
    Isometry3::from_parts(
        Translation3::from(p.coords),
        point * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll),
    )
}

/// Index of the arm that works the side of the dividing wall a target at `y` lies on: the arm
/// whose base is nearest in y.
pub fn arm_for(rig: &Rig, y: f64) -> usize {
    (0..rig.arms.len())
        .min_by(|&a, &b| {
            let da = (rig.arms[a].mount.translation.y - y).abs();
            let db = (rig.arms[b].mount.translation.y - y).abs();
            da.total_cmp(&db)
        })
        .expect("the rig has arms")
}

/// IK options bounded by attempts only, with no wall-clock budget: fully deterministic.
pub fn deterministic() -> IkOptions {
    IkOptions {
        time_budget: None,
        ..IkOptions::default()
    }
}

/// A detection of `class` at score 0.9 whose box covers `region` and whose mask holds `fill` at
/// every pixel of it (0: an empty mask).
pub fn detection(class: usize, region: PixelBox, fill: u8) -> Detection {
    let data = vec![fill; (region.width() * region.height()) as usize];
    Detection {
        class,
        score: 0.9,
        bbox: [
            region.x0 as f32,
            region.y0 as f32,
            region.x1 as f32,
            region.y1 as f32,
        ],
        mask: Mask { region, data },
    }
}
