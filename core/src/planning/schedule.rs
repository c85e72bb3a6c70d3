//! Both arms moving at once: a schedule of timed trajectories, and a proof that it is collision
//! free with both arms in motion.
//!
//! The proof: any motion whose joint accelerations stay within `a` deviates from the straight
//! chord between its positions at `t` and `t + dt` by at most `a dt² / 8` per joint. The check
//! cuts the schedule into pieces short enough that this deviation cannot move any point of either
//! arm by more than `tolerance` (the collision world's displacement bound), then proves each
//! piece's straight dual-arm chord free with the clearance raised by both arms' deviation. A
//! trajectory that passes [`JointTrajectory::check_limits`] with acceleration limit `a` qualifies.

use thiserror::Error;

use crate::collision::{CollisionWorld, MotionCheck, Part};
use crate::robot::Joints;
use crate::trajectory::JointTrajectory;

/// One arm's trajectory, started at `start` s into the schedule.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Motion {
    /// The arm's index in the rig.
    pub arm: usize,
    /// When it starts, s from the schedule's start.
    pub start: f64,
    /// What it runs.
    pub trajectory: JointTrajectory,
}

/// Motions of the rig's arms over one time line (at most one per arm at a time).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Schedule {
    /// The motions, in any order.
    pub motions: Vec<Motion>,
}

/// Where a schedule brings two parts too close.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("at {time:.3} s, {a:?} and {b:?} come too close")]
pub struct Conflict {
    /// When, s (the start of the piece that failed).
    pub time: f64,
    /// One part.
    pub a: Part,
    /// The other part of the pair.
    pub b: Part,
}

impl Schedule {
    /// When the last motion ends, s.
    pub fn duration(&self) -> f64 {
        self.motions
            .iter()
            .map(|m| m.start + m.trajectory.duration())
            .fold(0.0, f64::max)
    }

    /// Every arm's configuration at `time`, the arms starting from `rest`: each arm follows
    /// its latest motion that has started (holding its end once done).
    pub fn at(&self, rest: &[Joints], time: f64) -> Vec<Joints> {
        let mut current: Vec<Option<&Motion>> = vec![None; rest.len()];
        for m in &self.motions {
            if m.start <= time && current[m.arm].is_none_or(|c| m.start > c.start) {
                current[m.arm] = Some(m);
            }
        }
        rest.iter()
            .zip(current)
            .map(|(q, m)| m.map_or(*q, |m| m.trajectory.sample(time - m.start).0))
            .collect()
    }

    /// Proves the schedule free of collisions with every arm moving as scheduled (see the module
    /// docs), keeping `clearance` m and allowing `tolerance` m of chord deviation per piece, for
    /// trajectories within `max_acceleration` rad/s².
    pub fn check(
        &self,
        world: &CollisionWorld,
        rest: &[Joints],
        max_acceleration: f64,
        clearance: f64,
        tolerance: f64,
    ) -> Result<(), Conflict> {
        // The joint deviation that moves no point of any arm by more than the tolerance in all
        // (the bound is linear in the deviation), and the piece length that keeps within it.
        let arms = rest.len();
        let unit = Joints::repeat(1.0);
        let per_radian: f64 = (0..arms).map(|a| world.displacement_bound(a, &unit)).sum();
        let deviation = tolerance / per_radian.max(1e-9);
        let dt = (8.0 * deviation / max_acceleration).sqrt();
        let duration = self.duration();
        let pieces = ((duration / dt).ceil() as usize).max(1);
        let mut from = self.at(rest, 0.0);
        for k in 1..=pieces {
            let time = duration * k as f64 / pieces as f64;
            let to = self.at(rest, time);
            if let MotionCheck::Collision { a, b, .. } =
                world.check_motion(&from, &to, clearance + tolerance)
            {
                return Err(Conflict {
                    time: duration * (k - 1) as f64 / pieces as f64,
                    a,
                    b,
                });
            }
            from = to;
        }
        Ok(())
    }
}
