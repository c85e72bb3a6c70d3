//! The harvester's motions, planned from wherever the arms stand (so a paused motion is simply
//! planned again): free moves of one or both arms to configurations, and straight tool lines.

use nalgebra::Isometry3;

use super::options::HarvestOptions;
use crate::collision::CollisionWorld;
use crate::planning::{
    ArmSpace, Motion, PlanningError, Schedule, cartesian_path, plan_together, smooth_trajectory,
};
use crate::robot::{Joints, Rig};
use crate::trajectory::JointLimits;

/// Chord deviation allowed when timing and proving line motions, m.
const LINE_TOLERANCE: f64 = 0.002;
/// An arm this close to its goal (largest joint, rad) does not move.
const AT_GOAL: f64 = 1e-4;

/// A straight move of one tool centre point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// The arm.
    pub arm: usize,
    /// Where its tool centre point goes, platform frame.
    pub target: Isometry3<f64>,
    /// The least share of the line that counts as done (0 takes whatever is possible).
    pub min_fraction: f64,
}

/// A motion the harvester runs.
#[derive(Debug, Clone, PartialEq)]
pub enum Move {
    /// Arms to configurations, planned together (see [`plan_together`]), the dividing wall
    /// raised at `wall` (a target's y) while they plan.
    Free {
        /// `(arm, configuration)` pairs.
        goals: Vec<(usize, Joints)>,
        /// Where to raise the wall.
        wall: Option<f64>,
    },
    /// Straight tool lines at the rig's Cartesian speed scaling, together when that is proven
    /// free, else one after another.
    Lines(Vec<Line>),
}

/// Why a move could not be planned from where the arms stand.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MoveError {
    /// The planner found no path (or refused the start or goal).
    #[error(transparent)]
    Planning(#[from] PlanningError),
    /// A straight line ends short of its target: the arm `reached` this share of it, `needed`
    /// that share (both 0..1).
    #[error("the {arm} reaches {:.0} % of its straight line ({:.0} % needed)", reached * 100.0, needed * 100.0)]
    ShortLine {
        /// The arm's name.
        arm: String,
        /// The share of the line it reaches.
        reached: f64,
        /// The share the move needs.
        needed: f64,
    },
}

/// The limits of Cartesian moves: the rig's, scaled as the VADER team scaled them.
fn line_limits(rig: &Rig, arm: usize) -> JointLimits {
    let motion = &rig.config.motion;
    let mut limits = rig.arms[arm].joint_limits(motion);
    limits.max_velocity *= motion.velocity_scaling;
    limits.max_acceleration *= motion.acceleration_scaling;
    limits
}

/// Plans `motion` from `current` (every arm's configuration): free moves keep the options'
/// clearance where they can, lines only avoid contact. The world's wall is left down.
pub fn plan_move(
    rig: &Rig,
    world: &mut CollisionWorld,
    current: &[Joints],
    motion: &Move,
    options: &HarvestOptions,
) -> Result<Schedule, MoveError> {
    match motion {
        Move::Free { goals, wall } => {
            let moving: Vec<(usize, Joints)> = goals
                .iter()
                .filter(|(arm, goal)| (goal - current[*arm]).amax() > AT_GOAL)
                .copied()
                .collect();
            if moving.is_empty() {
                return Ok(Schedule::default());
            }
            world.set_wall(*wall);
            // With the clearance, else (an arm starting closer than that to something, as
            // after a straight line into the plant) merely free of contact.
            let planned = plan_together(
                rig,
                world,
                current,
                &moving,
                &options.planner,
                options.clearance,
            )
            .or_else(|e| {
                plan_together(rig, world, current, &moving, &options.planner, 0.0).map_err(|_| e)
            });
            world.set_wall(None);
            Ok(planned?.schedule)
        }
        Move::Lines(lines) => plan_lines(rig, world, current, lines, options),
    }
}

/// Each line planned with the arms before it at their ends; run together when proven free,
/// else one after another (which is free by construction).
fn plan_lines(
    rig: &Rig,
    world: &CollisionWorld,
    current: &[Joints],
    lines: &[Line],
    options: &HarvestOptions,
) -> Result<Schedule, MoveError> {
    let mut now = current.to_vec();
    let mut motions = Vec::new();
    for line in lines {
        let name = &rig.arms[line.arm].name;
        // Straight lines run slowly into the plant: they only need to be free of contact
        // (the proof keeps the chord tolerance), not the free moves' clearance.
        let space = ArmSpace::new(rig, world, line.arm, &now, 0.0)?;
        let path = cartesian_path(&space, &now[line.arm], &line.target, &options.cartesian);
        if path.fraction < line.min_fraction {
            return Err(MoveError::ShortLine {
                arm: name.clone(),
                reached: path.fraction,
                needed: line.min_fraction,
            });
        }
        let Some(end) = path.path.last().copied() else {
            continue;
        };
        if path.path.len() < 2 {
            continue;
        }
        let limits = line_limits(rig, line.arm);
        let trajectory =
            smooth_trajectory(world, &now, line.arm, &path.path, &limits, LINE_TOLERANCE);
        motions.push(Motion {
            arm: line.arm,
            start: 0.0,
            trajectory,
        });
        now[line.arm] = end;
    }
    let together = Schedule {
        motions: motions.clone(),
    };
    let acceleration = rig.config.motion.max_joint_acceleration;
    if motions.len() < 2
        || together
            .check(world, current, acceleration, 0.0, LINE_TOLERANCE)
            .is_ok()
    {
        return Ok(together);
    }
    let mut start = 0.0;
    for m in &mut motions {
        m.start = start;
        start += m.trajectory.duration();
    }
    Ok(Schedule { motions })
}
