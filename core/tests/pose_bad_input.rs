//! The pose estimator on degenerate input: empty masks, frames without depth, broken camera poses.
//! Nothing panics and nothing is invented.

mod common;

use common::detection;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use vader_core::camera::{Intrinsics, PixelBox};
use vader_core::hal::RgbdFrame;
use vader_core::perception::pose::{Observation, PoseOptions, estimate};
use vader_core::perception::yolo::Detection;

fn frame(depth_mm: u16, pose: Isometry3<f64>) -> RgbdFrame {
    let intrinsics = Intrinsics {
        width: 64,
        height: 48,
        fx: 60.0,
        fy: 60.0,
        cx: 32.0,
        cy: 24.0,
    };
    RgbdFrame {
        stamp: 0.0,
        intrinsics,
        colour: vec![0; 64 * 48 * 3],
        depth: vec![depth_mm; 64 * 48],
        depth_scale: 0.001,
        camera_pose: pose,
        truth: None,
    }
}

fn run(frame: &RgbdFrame, detections: &[Detection]) -> usize {
    let observations = [Observation {
        frame,
        detections,
        fruit_class: 0,
        peduncle_class: 1,
    }];
    estimate(&observations, &PoseOptions::default()).len()
}

#[test]
fn degenerate_input_gives_no_estimate_and_no_panic() {
    let region = PixelBox {
        x0: 10,
        y0: 10,
        x1: 40,
        y1: 40,
    };
    let good = frame(250, Isometry3::identity());
    assert_eq!(run(&good, &[]), 0, "no detections");
    assert_eq!(run(&good, &[detection(0, region, 0)]), 0, "an empty mask");
    assert_eq!(
        run(&frame(0, Isometry3::identity()), &[detection(0, region, 1)]),
        0,
        "depth all zero"
    );
    let broken = Isometry3::from_parts(
        Translation3::new(f64::NAN, 0.0, 0.0),
        UnitQuaternion::identity(),
    );
    assert_eq!(
        run(&frame(250, broken), &[detection(0, region, 1)]),
        0,
        "a NaN camera pose"
    );
    // A mask reaching past the frame only uses the pixels inside it.
    let overhanging = detection(
        0,
        PixelBox {
            x0: 40,
            y0: 30,
            x1: 90,
            y1: 80,
        },
        1,
    );
    assert!(run(&good, &[overhanging]) <= 1);
    // A peduncle with no fruit is ignored.
    assert_eq!(run(&good, &[detection(1, region, 1)]), 0);
}

#[test]
fn a_flat_wall_still_yields_a_bounded_estimate() {
    // A planar patch is no fruit, but the estimate stays finite and inside the fit's bounds.
    let region = PixelBox {
        x0: 10,
        y0: 10,
        x1: 40,
        y1: 40,
    };
    let f = frame(250, Isometry3::identity());
    let observations = [Observation {
        frame: &f,
        detections: &[detection(0, region, 1)],
        fruit_class: 0,
        peduncle_class: 1,
    }];
    for e in estimate(&observations, &PoseOptions::default()) {
        assert!(e.centre.coords.iter().all(|v| v.is_finite()));
        assert!((0.0..=1.0).contains(&e.quality));
        assert!(e.peduncle.is_none() && e.cut_point.is_none());
    }
}
