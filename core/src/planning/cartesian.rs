//! Straight-line moves of the tool centre point (approach and retract): the line from the
//! current tool pose to a target pose (position linear, orientation slerped) in small steps, IK at
//! each step seeded by the last solution, with no joint jump between steps and every joint-space
//! step proven free. It reports how much of the line it achieved, as MoveIt's
//! `computeCartesianPath` does (the VADER code required 90 %).

use nalgebra::Isometry3;

use super::ArmSpace;
use crate::robot::{IkOptions, IkTarget, Joints};

/// Cartesian path settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianOptions {
    /// Longest step along the line, m (the VADER code: 0.01).
    pub step: f64,
    /// Largest joint motion between two steps, rad; more is a jump (a branch switch).
    pub max_joint_jump: f64,
    /// IK settings of each step (one attempt from the last solution keeps the branch).
    pub ik: IkOptions,
}

impl Default for CartesianOptions {
    fn default() -> Self {
        CartesianOptions {
            step: 0.01,
            max_joint_jump: 0.25,
            ik: IkOptions {
                max_attempts: 1,
                time_budget: None,
                ..IkOptions::default()
            },
        }
    }
}

/// A straight-line path as far as it went.
#[derive(Debug, Clone, PartialEq)]
pub struct CartesianPath {
    /// Configurations from the start along the line; each segment between them is proven free.
    pub path: Vec<Joints>,
    /// The share of the line achieved, 0..1.
    pub fraction: f64,
}

/// The straight line from the tool pose at `start` to `target` (platform frame), as far as it
/// can be followed.
pub fn cartesian_path(
    space: &ArmSpace,
    start: &Joints,
    target: &Isometry3<f64>,
    options: &CartesianOptions,
) -> CartesianPath {
    let arm = space.arm();
    let from = arm.tcp_pose(start);
    let length = (target.translation.vector - from.translation.vector).norm();
    let turn = from.rotation.angle_to(&target.rotation);
    // Steps short in both distance and turn (a radian of turn counts as 10 cm of travel).
    let steps = ((length.max(turn * 0.1) / options.step).ceil() as usize).max(1);
    let mut path = vec![*start];
    let mut achieved = 0;
    if space.is_free(start) {
        for k in 1..=steps {
            let t = k as f64 / steps as f64;
            let pose = from.lerp_slerp(target, t);
            let last = *path.last().expect("the path starts at `start`");
            let Ok(solution) = arm.solve_ik(&IkTarget::Pose(pose), &last, &options.ik, |q| {
                space.is_free(q)
            }) else {
                break;
            };
            let q = solution.joints;
            if (q - last).amax() > options.max_joint_jump || !space.segment_free(&last, &q) {
                break;
            }
            path.push(q);
            achieved = k;
        }
    }
    CartesianPath {
        path,
        fraction: achieved as f64 / steps as f64,
    }
}
