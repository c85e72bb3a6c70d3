//! Smoothing: a trajectory along a path that does not stop at its corners. Each straight segment
//! is run at a constant joint velocity (its leading joint at up to the speed limit), and at each
//! waypoint the velocity changes from one segment's to the next at the acceleration limit, a
//! parabolic blend centred on the waypoint (linear segments with parabolic blends; from and to
//! rest at the ends). A segment too short for its two half-blends is slowed until they fit. Every
//! phase is a line or a parabola, which the cubic Hermite knots represent exactly.
//!
//! The blends cut the corners (by |ΔV| τ / 8 at most), so the trajectory is proven free with the
//! dual-arm schedule's chord-deviation proof; it is kept only when proven and faster than
//! stopping at every waypoint, which is the fallback.

use super::schedule::{Motion, Schedule};
use crate::collision::CollisionWorld;
use crate::robot::Joints;
use crate::trajectory::{JointLimits, JointTrajectory, Knot, LIMIT_MARGIN};

/// Slow-down factor for a segment whose blends overlap, and the passes allowed.
const SLOW_DOWN: f64 = 0.9;
const PASSES: usize = 200;

/// Linear segments with parabolic blends through `path` (at least three waypoints), or `None`
/// when the blends cannot be made to fit.
fn blended(path: &[Joints], limits: &JointLimits) -> Option<JointTrajectory> {
    let segments = path.len() - 1;
    let lengths: Vec<f64> = path.windows(2).map(|w| (w[1] - w[0]).amax()).collect();
    if lengths.iter().any(|l| *l <= 0.0) {
        return None;
    }
    let directions: Vec<Joints> = path
        .windows(2)
        .zip(&lengths)
        .map(|(w, l)| (w[1] - w[0]) / *l)
        .collect();
    // A hair inside the limits, so rounding in the knots cannot push a phase past them.
    let mut speeds = vec![limits.max_velocity * (1.0 - LIMIT_MARGIN); segments];
    let a = limits.max_acceleration * (1.0 - LIMIT_MARGIN);
    for _ in 0..PASSES {
        // The velocities into and out of waypoint w: at rest before the first and after the last.
        let velocity = |i: usize| directions[i] * speeds[i];
        let around = |w: usize| {
            let before = if w == 0 {
                Joints::zeros()
            } else {
                velocity(w - 1)
            };
            let after = if w == segments {
                Joints::zeros()
            } else {
                velocity(w)
            };
            (before, after)
        };
        // Blend durations at each waypoint.
        let blends: Vec<f64> = (0..=segments)
            .map(|w| {
                let (before, after) = around(w);
                (after - before).amax() / a
            })
            .collect();
        let crowded: Vec<usize> = (0..segments)
            .filter(|&i| lengths[i] / speeds[i] < (blends[i] + blends[i + 1]) / 2.0 - 1e-12)
            .collect();
        if crowded.is_empty() {
            let mut knots = vec![Knot {
                time: 0.0,
                positions: path[0],
                velocities: Joints::zeros(),
            }];
            // The linear part of segment i passes waypoint i at `at` (the first blend ends
            // where it would have passed the start had it not started from rest).
            let mut at = blends[0] / 2.0;
            for w in 0..=segments {
                let (before, after) = around(w);
                let half = blends[w] / 2.0;
                if w > 0 {
                    knots.push(Knot {
                        time: at - half,
                        positions: path[w] - before * half,
                        velocities: before,
                    });
                }
                knots.push(Knot {
                    time: at + half,
                    positions: path[w] + after * half,
                    velocities: after,
                });
                if w < segments {
                    at += lengths[w] / speeds[w];
                }
            }
            // Knots closer than the blends' rounding are the same instant: merge them.
            knots.dedup_by(|b, a| b.time - a.time < 1e-12);
            return JointTrajectory::new(knots).ok();
        }
        for i in crowded {
            speeds[i] *= SLOW_DOWN;
        }
    }
    None
}

/// The faster of the blended and the rest-to-rest trajectory of arm `arm` through `path`, the
/// arms otherwise at `rest`; the blended one only when within `limits` and proven free with
/// `tolerance` m of chord deviation.
pub fn smooth_trajectory(
    world: &CollisionWorld,
    rest: &[Joints],
    arm: usize,
    path: &[Joints],
    limits: &JointLimits,
    tolerance: f64,
) -> JointTrajectory {
    let stops =
        JointTrajectory::through_waypoints(path, limits.max_velocity, limits.max_acceleration)
            .expect("planned waypoints are finite");
    if path.len() <= 2 {
        return stops;
    }
    let Some(candidate) = blended(path, limits) else {
        return stops;
    };
    let proven = || {
        Schedule {
            motions: vec![Motion {
                arm,
                start: 0.0,
                trajectory: candidate.clone(),
            }],
        }
        .check(world, rest, limits.max_acceleration, 0.0, tolerance)
        .is_ok()
    };
    if candidate.duration() < stops.duration() && candidate.check_limits(limits).is_ok() && proven()
    {
        candidate
    } else {
        stops
    }
}
