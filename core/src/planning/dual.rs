//! Both arms to their goals at once (the pre-grasp move): each arm is planned in its own space
//! with the other standing still (the dividing wall, raised by the caller, keeps them to their
//! halves near the platform), the paths are shortcut, smoothed and timed at the rig's limits, and both
//! start together once the schedule is proven free with both moving. Planning takes milliseconds
//! here, so both plans come first and the execution overlaps completely, rather than the paper's
//! plan-one-then-plan-the-other-while-it-moves. When the simultaneous schedule conflicts, the
//! second arm is replanned around the first at its goal and starts when the first is done.

use std::time::{Duration, Instant};

use super::rrt::{Plan, PlannerOptions, plan};
use super::schedule::{Motion, Schedule};
use super::shortcut::shortcut;
use super::smooth::smooth_trajectory;
use super::{ArmSpace, PlanningError};
use crate::collision::CollisionWorld;
use crate::robot::{Joints, Rig};
use crate::trajectory::JointTrajectory;

/// Shortcut attempts per path.
const SHORTCUTS: usize = 100;
/// Chord deviation allowed when proving a simultaneous schedule, m.
const SCHEDULE_TOLERANCE: f64 = 0.002;

/// A proven dual-arm schedule and how it was made.
#[derive(Debug, Clone, PartialEq)]
pub struct DualPlan {
    /// The motions (one per arm that moves).
    pub schedule: Schedule,
    /// Whether the arms move at the same time (else one after the other).
    pub simultaneous: bool,
    /// Each arm's planner result, in the order the arms were planned.
    pub plans: Vec<Plan>,
    /// Wall-clock time of all planning, shortcutting, timing and proof.
    pub planning_time: Duration,
}

/// One arm's path from `start` to `goal`, the other arms at `others`, shortcut and timed.
fn timed_path(
    rig: &Rig,
    world: &CollisionWorld,
    arm: usize,
    others: &[Joints],
    goal: &Joints,
    options: &PlannerOptions,
    clearance: f64,
) -> Result<(Plan, JointTrajectory), PlanningError> {
    let space = ArmSpace::new(rig, world, arm, others, clearance)?;
    let found = plan(&space, &others[arm], goal, options)?;
    let path = shortcut(&space, &found.path, options.lambda, SHORTCUTS, options.seed);
    let limits = rig.arms[arm].joint_limits(&rig.config.motion);
    let trajectory = smooth_trajectory(world, others, arm, &path, &limits, SCHEDULE_TOLERANCE);
    Ok((found, trajectory))
}

/// Plans every `(arm, goal)` from the arms' configuration `rest` and schedules them, all at once
/// when that is proven free, else one after another in the order given (or, failing that, the
/// reverse order). The world is left as it was given (the wall is lowered only while an arm
/// plans alone).
pub fn plan_together(
    rig: &Rig,
    world: &mut CollisionWorld,
    rest: &[Joints],
    goals: &[(usize, Joints)],
    options: &PlannerOptions,
    clearance: f64,
) -> Result<DualPlan, PlanningError> {
    let began = Instant::now();
    let acceleration = rig.config.motion.max_joint_acceleration;
    // Planned with the proof's tolerance as extra clearance, so a path that hugs an obstacle
    // does not fail the proof for that reason alone; any failure falls back to one at a time.
    let world_ref: &CollisionWorld = world;
    let together = || -> Option<(Vec<Plan>, Schedule)> {
        let mut plans = Vec::new();
        let mut motions = Vec::new();
        for (arm, goal) in goals {
            let margin = clearance + SCHEDULE_TOLERANCE;
            let (found, trajectory) =
                timed_path(rig, world_ref, *arm, rest, goal, options, margin).ok()?;
            plans.push(found);
            motions.push(Motion {
                arm: *arm,
                start: 0.0,
                trajectory,
            });
        }
        let schedule = Schedule { motions };
        schedule
            .check(world_ref, rest, acceleration, clearance, SCHEDULE_TOLERANCE)
            .ok()?;
        Some((plans, schedule))
    };
    if let Some((plans, schedule)) = together() {
        return Ok(DualPlan {
            schedule,
            simultaneous: true,
            plans,
            planning_time: began.elapsed(),
        });
    }
    // One after another: each arm planned around the others where they have ended up, in the
    // order given, else in the reverse order (the way back from where the arms went one by one).
    let forward = one_after_another(rig, world, rest, goals, options, clearance);
    let (plans, schedule) = match forward {
        Ok(done) => done,
        Err(e) if goals.len() > 1 => {
            let reversed: Vec<(usize, Joints)> = goals.iter().rev().copied().collect();
            one_after_another(rig, world, rest, &reversed, options, clearance).map_err(|_| e)?
        }
        Err(e) => return Err(e),
    };
    Ok(DualPlan {
        schedule,
        simultaneous: false,
        plans,
        planning_time: began.elapsed(),
    })
}

/// Each `(arm, goal)` in turn, planned around the others where they have ended up. With only
/// one arm moving the wall has nothing to keep apart, so an arm it shuts out of its goal is
/// planned without it.
fn one_after_another(
    rig: &Rig,
    world: &mut CollisionWorld,
    rest: &[Joints],
    goals: &[(usize, Joints)],
    options: &PlannerOptions,
    clearance: f64,
) -> Result<(Vec<Plan>, Schedule), PlanningError> {
    let mut plans = Vec::new();
    let mut schedule = Schedule::default();
    let mut now = rest.to_vec();
    for (arm, goal) in goals {
        let walled = timed_path(rig, world, *arm, &now, goal, options, clearance);
        let (found, trajectory) = match (walled, world.wall()) {
            (Ok(done), _) => done,
            (Err(e), None) => return Err(e),
            (Err(_), Some(wall)) => {
                world.set_wall(None);
                let open = timed_path(rig, world, *arm, &now, goal, options, clearance);
                world.set_wall(Some(wall.y));
                open?
            }
        };
        plans.push(found);
        schedule.motions.push(Motion {
            arm: *arm,
            start: schedule.duration(),
            trajectory,
        });
        now[*arm] = *goal;
    }
    Ok((plans, schedule))
}
