//! Grasp and cut poses from a pepper estimate (platform frame), after the paper's parametric
//! circle: candidate approach directions lie in the plane orthogonal to the stem axis through the
//! fruit centre, spread around a base direction (from the fruit towards the robot) turned by an
//! offset per tool (by default +30° for the gripper, -30° for the cutter, so each comes from its
//! own side); the tool axis (z) always points at the centre. The gripper is rolled about its
//! axis so its lone finger sits under the fruit, and the cutter comes in from a little above
//! (pitched down towards the fruit) so its body rides over the gripper's palm (see
//! [`GraspOptions`]).
//!
//! Each candidate carries every waypoint of its tool's motion, derived from the estimate:
//! - *pre-grasp*: `pre_grasp_distance` out along the approach direction and lifted by
//!   `pre_grasp_lift`, still aimed at the fruit centre, so the palm camera sees fruit and peduncle;
//! - *approach start*: `approach` back along the tool axis, from where a straight line runs in;
//! - *target*: the gripper's tool centre point at the fruit centre (`grasp_depth` past it), or
//!   the cutter's at the cut point, the blades' closing plane (tool x-z) containing the
//!   horizontal across the stem;
//! - *retract*: `retract` straight back level (orthogonal to the stem), the cutter rising by
//!   `cutter_rise`.
//!
//! [`choose`] checks candidates by IK and collision and picks one by the configured rule;
//! [`storage_pose`] places the release over the rig's bin.

use std::f64::consts::PI;

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3,
};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::collision::CollisionWorld;
use crate::perception::pose::PepperEstimate;
use crate::planning::{ArmSpace, CartesianOptions, cartesian_path};
use crate::robot::{IkError, IkOptions, IkTarget, Joints, Rig};

/// How to pick among feasible candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Selection {
    /// The first candidate, in order of distance from the base angle, that is feasible (the
    /// VADER code's rule).
    FirstFeasible,
    /// The feasible candidate whose target configuration is nearest the arm's current one.
    ClosestToCurrent,
}

/// The geometry of grasp and cut candidates. Defaults are the paper's where it gives them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GraspOptions {
    /// Candidates per tool (any number; the VADER code used 5).
    pub candidates: usize,
    /// Angle between neighbouring candidates around the stem axis, rad.
    pub spacing: f64,
    /// The gripper's offset from the base direction around the stem axis, rad.
    pub gripper_offset: f64,
    /// The cutter's offset from the base direction, rad.
    pub cutter_offset: f64,
    /// The gripper's roll about its own axis at the fruit, rad. At 0 one finger sits on top
    /// (along the stem) and runs through the peduncle's base, where the cutter's jaws close; at
    /// π that finger is below the fruit and the pair above stays 12 mm or more under the jaws.
    /// The pre-grasp view is taken unrolled, so the palm camera sees the plant upright.
    pub gripper_roll: f64,
    /// The cutter's roll about its own axis at the cut, rad. At 0 its palm camera hangs below
    /// the jaws, level with the held fruit and the gripper; at π it rides above them. The blade
    /// plane stays orthogonal to the stem either way.
    pub cutter_roll: f64,
    /// How far the cutter's axis dips below the plane orthogonal to the stem, rad: coming in
    /// from above, its motor body rides over the gripper's palm, which holds the fruit just
    /// below. The blades still cross the peduncle at the tool centre point.
    pub cutter_pitch: f64,
    /// Radius of the candidate circle: the length of the final straight-line approach, m.
    pub approach: f64,
    /// The pre-grasp pose's distance from the fruit centre along the approach direction, m.
    pub pre_grasp_distance: f64,
    /// ... and its lift, m (platform z).
    pub pre_grasp_lift: f64,
    /// How far the gripper's tool centre point goes past the fruit centre, m.
    pub grasp_depth: f64,
    /// Straight-line retract after the grasp or cut, back level along the approach direction, m.
    pub retract: f64,
    /// The cutter's extra rise on its retract, m (0: the branch the peduncle hangs from is just
    /// above the cut).
    pub cutter_rise: f64,
    /// How far short of the fruit centre the gripper may stop when the centre itself is out of
    /// the arm's reach, m (its fingers are 75 mm long, centred on the tool centre point, so they
    /// still close around the fruit).
    pub gripper_reach_slack: f64,
    /// ... and the cutter short of the cut point, m: its blades reach 12 mm past the tool centre
    /// point, so 8 mm short still cuts a peduncle estimated within a few millimetres (measured:
    /// it trades about 1 % of peppers out of reach for a few cuts that miss).
    pub cutter_reach_slack: f64,
    /// How far down the peduncle, below the estimated cut point (its middle), the cutter may
    /// aim, m, in two steps after each angle's cut at the middle: the branch the peduncle hangs
    /// from runs just above it, and jaws 12 mm thick with a motor body behind them often touch
    /// that branch at the middle. Even the shortest peduncle leaves 5 mm of stalk above the
    /// fruit below the lowest cut.
    pub cutter_lowering: f64,
    /// How to pick among feasible candidates.
    pub selection: Selection,
    /// Height of the tool centre point above the bin's opening when the fruit is let go, m.
    pub storage_height: f64,
}

impl Default for GraspOptions {
    fn default() -> Self {
        GraspOptions {
            candidates: 5,
            spacing: PI / 6.0,
            // The paper's ±45° gives the tools' wrists and palms more of the neighbouring
            // plants to sweep through; ±30° harvested more in simulation campaigns.
            gripper_offset: PI / 6.0,
            cutter_offset: -PI / 6.0,
            gripper_roll: PI,
            cutter_roll: PI,
            cutter_pitch: PI / 12.0,
            approach: 0.10,
            pre_grasp_distance: 0.20,
            pre_grasp_lift: 0.10,
            grasp_depth: 0.0,
            retract: 0.15,
            cutter_rise: 0.0,
            gripper_reach_slack: 0.02,
            cutter_reach_slack: 0.008,
            cutter_lowering: 0.008,
            selection: Selection::FirstFeasible,
            storage_height: 0.15,
        }
    }
}

/// Which tool a candidate is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ToolRole {
    /// Holds the fruit.
    Gripper,
    /// Cuts the peduncle.
    Cutter,
}

/// One way for a tool to take a pepper: its tool-centre-point poses, platform frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Angle around the stem axis from the base direction, rad.
    pub angle: f64,
    /// How far below the estimated cut point the cutter aims (0 for the gripper), m.
    pub lowered: f64,
    /// Where the arm goes first, the camera on the fruit.
    pub pre_grasp: Isometry3<f64>,
    /// The start of the straight-line approach.
    pub approach_start: Isometry3<f64>,
    /// The grasp or cut pose.
    pub target: Isometry3<f64>,
    /// The end of the straight-line retract.
    pub retract: Isometry3<f64>,
}

impl Candidate {
    /// A short name for messages: the angle in degrees, and how far the cut is lowered.
    pub fn label(&self) -> String {
        let degrees = self.angle.to_degrees();
        if self.lowered > 0.0 {
            format!("{degrees:.0}° {:.0} mm low", self.lowered * 1000.0)
        } else {
            format!("{degrees:.0}°")
        }
    }
}

/// Why no candidate could be made or none is feasible.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum GraspError {
    /// The cutter needs a cut point, and the estimate has no peduncle.
    #[error("no peduncle was seen, so there is no cut point")]
    NoCutPoint,
    /// The estimate holds a value that is not a finite number.
    #[error("the pepper estimate is not finite")]
    NonFinite,
    /// The rig has no arm with that index.
    #[error("the rig has no arm {0}")]
    NoArm(usize),
    /// Every candidate failed; one refusal per candidate, in the order tried.
    #[error("none of the {} candidates is feasible: {}", .0.len(), .0.iter().map(ToString::to_string).collect::<Vec<_>>().join("; "))]
    Infeasible(Vec<Refused>),
}

/// One candidate refused, and why.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{candidate}: {why}")]
pub struct Refused {
    /// The candidate's label ([`Candidate::label`]).
    pub candidate: String,
    /// Why it has no feasible solution.
    #[source]
    pub why: CandidateRefusal,
}

/// Why one candidate has no feasible solution.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CandidateRefusal {
    /// No acceptable IK solution reaches a waypoint (`pre-grasp`, `approach start`, `target`,
    /// or `over the bin` for the storage pose).
    #[error("{waypoint}: {source}{}", blocked.as_ref().map(|b| format!("; most often {b}")).unwrap_or_default())]
    Unreachable {
        /// The waypoint.
        waypoint: &'static str,
        /// IK's reason.
        #[source]
        source: IkError,
        /// What most often made its solutions unusable, when any were found.
        blocked: Option<Blocked>,
    },
    /// A straight line (`approach`, `retract`) cannot be followed on one IK branch.
    #[error("{line} line: {:.0} % of it can be followed", fraction * 100.0)]
    Line {
        /// The line.
        line: &'static str,
        /// The share of it that can be followed, 0..1.
        fraction: f64,
    },
}

/// What most often made IK's solutions for a waypoint unusable.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("{by} ({times} of {of})")]
pub struct Blocked {
    /// The contact (`gripper/link5 against crate`) or the rule (`reaching past the wall`).
    pub by: String,
    /// How many solutions it refused.
    pub times: usize,
    /// How many solutions were refused in all.
    pub of: usize,
}

/// The unit direction from the fruit towards the robot in the plane orthogonal to `axis`: the
/// platform's -x made orthogonal to the axis (or -y when the axis runs along x).
fn base_direction(axis: &Unit<Vector3<f64>>) -> Unit<Vector3<f64>> {
    let a = axis.into_inner();
    [-Vector3::x(), -Vector3::y()]
        .into_iter()
        .find_map(|r| Unit::try_new(r - a * r.dot(&a), 0.3))
        .expect("-x and -y cannot both run along one axis")
}

/// Candidate angles around the base direction: the offset, then ±1, ±2, ... spacings.
fn angles(offset: f64, options: &GraspOptions) -> impl Iterator<Item = f64> + '_ {
    (0..options.candidates).map(move |k| {
        let step = k.div_ceil(2) as f64 * options.spacing;
        offset + if k % 2 == 1 { step } else { -step }
    })
}

/// A tool frame at `origin` with z along `z` and y as near `y_hint` as orthogonality allows.
fn tool_frame(origin: &Point3<f64>, z: &Vector3<f64>, y_hint: &Vector3<f64>) -> Isometry3<f64> {
    let z = z.normalize();
    let y = (y_hint - z * y_hint.dot(&z)).normalize();
    let x = y.cross(&z);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(origin.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// The candidates of one tool for a pepper, in the order [`Selection::FirstFeasible`] tries them.
pub fn candidates(
    estimate: &PepperEstimate,
    role: ToolRole,
    options: &GraspOptions,
) -> Result<Vec<Candidate>, GraspError> {
    let finite = estimate
        .centre
        .iter()
        .chain(estimate.axis.iter())
        .all(|v| v.is_finite());
    if !finite {
        return Err(GraspError::NonFinite);
    }
    let axis = estimate.axis;
    let centre = estimate.centre;
    // Per tool: its offset around the stem, where its tool centre point goes, how far past that
    // along its axis, how much its retract rises, its roll and pitch, and how far down the stem
    // its target may be lowered.
    let (offset, origin, depth, rise, roll, pitch, lowerings) = match role {
        ToolRole::Gripper => (
            options.gripper_offset,
            centre,
            options.grasp_depth,
            0.0,
            options.gripper_roll,
            0.0,
            vec![0.0],
        ),
        ToolRole::Cutter => {
            let cut = estimate.cut_point.ok_or(GraspError::NoCutPoint)?;
            if !cut.iter().all(|v| v.is_finite()) {
                return Err(GraspError::NonFinite);
            }
            (
                options.cutter_offset,
                cut,
                0.0,
                options.cutter_rise,
                options.cutter_roll,
                options.cutter_pitch,
                if options.cutter_lowering > 0.0 {
                    vec![0.0, options.cutter_lowering / 2.0, options.cutter_lowering]
                } else {
                    vec![0.0]
                },
            )
        }
    };
    let base = base_direction(&axis);
    // The gripper is round: its y follows the stem. The cutter's blade plane (tool x-z) must be
    // orthogonal to the peduncle, so its y runs along the stem too.
    let up = axis.into_inner();
    Ok(angles(offset, options)
        .flat_map(|angle| lowerings.iter().map(move |&lowered| (angle, lowered)))
        .map(|(angle, lowered)| {
            // Where the tool comes from, in the plane orthogonal to the stem axis.
            let out = UnitQuaternion::from_axis_angle(&axis, angle) * base.into_inner();
            // The tool's axis: inwards, dipped by the pitch towards the fruit (down the stem).
            let inward = -out * pitch.cos() - up * pitch.sin();
            let aim = origin + inward * depth - up * lowered;
            let target = tool_frame(&aim, &inward, &up)
                * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll);
            // The approach runs in along the tool's axis; the retract backs out level (a
            // pitched cutter backing out along its axis would rise into the branch the
            // peduncle hangs from).
            let along = |direction: Vector3<f64>, distance: f64, lift: f64| {
                Isometry3::from_parts(
                    Translation3::from(
                        target.translation.vector + direction * distance + Vector3::z() * lift,
                    ),
                    target.rotation,
                )
            };
            let eye =
                origin + out * options.pre_grasp_distance + Vector3::z() * options.pre_grasp_lift;
            let pre_grasp = tool_frame(&eye, &(centre - eye), &up);
            Candidate {
                angle,
                lowered,
                pre_grasp,
                approach_start: along(-inward, options.approach, 0.0),
                target,
                retract: along(out, options.retract, rise),
            }
        })
        .collect())
}

/// A feasible candidate and the arm's configuration at each of its waypoints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chosen {
    /// The candidate.
    pub candidate: Candidate,
    /// Configuration at the pre-grasp pose.
    pub pre_grasp: Joints,
    /// ... at the start of the approach.
    pub approach_start: Joints,
    /// ... at the grasp or cut.
    pub target: Joints,
    /// ... at the end of the retract.
    pub retract: Joints,
}

/// IK solutions compared for the pre-grasp.
const PRE_GRASP_SOLUTIONS: usize = 8;

/// Whether every link origin and the tool centre point of arm `arm` at `q` lie on the arm's own
/// side of the raised dividing wall's plane (always, with the wall down): a configuration
/// reaching past the wall's end into the other half could only be reached through the wall.
fn on_own_side(rig: &Rig, world: &CollisionWorld, arm: usize, q: &Joints) -> bool {
    let Some(wall) = world.wall() else {
        return true;
    };
    let a = &rig.arms[arm];
    let side = (a.mount.translation.y - wall.y).signum();
    a.link_poses(q)
        .iter()
        .chain(std::iter::once(&a.tcp_pose(q)))
        .all(|p| (p.translation.y - wall.y) * side > 0.0)
}

/// Why the IK solutions of one waypoint were rejected: each rejected configuration's contacts
/// (or its reach past the wall), counted over the solutions, so a refusal can say what blocked
/// the arm (a stem of the perceived plant, the other arm, the platform).
#[derive(Default)]
struct Blockers {
    counts: Vec<(String, usize)>,
    rejected: usize,
}

impl Blockers {
    /// Counts the contacts of a configuration the world does not call free.
    fn count_contacts(&mut self, world: &CollisionWorld, configuration: &[Joints]) {
        let contacts = world.contacts(configuration);
        let mut pairs: Vec<String> = contacts
            .iter()
            .map(|c| format!("{} against {}", c.a, c.b))
            .collect();
        pairs.dedup();
        self.rejected += 1;
        for pair in pairs {
            self.add(pair);
        }
    }

    /// Counts one rejection for `reason`.
    fn count(&mut self, reason: String) {
        self.rejected += 1;
        self.add(reason);
    }

    fn add(&mut self, reason: String) {
        match self.counts.iter_mut().find(|(r, _)| *r == reason) {
            Some((_, n)) => *n += 1,
            None => self.counts.push((reason, 1)),
        }
    }

    /// What refused the most solutions, or nothing when none was refused.
    fn most_often(&self) -> Option<Blocked> {
        self.counts
            .iter()
            .max_by_key(|(_, n)| *n)
            .map(|(reason, n)| Blocked {
                by: reason.clone(),
                times: *n,
                of: self.rejected,
            })
    }
}

/// Solves one candidate for arm `arm`, the other arms held at `current`: each waypoint by IK
/// seeded from the one before, each free of collision; the pre-grasp also on the arm's side of
/// the wall. A target out of reach is tried again up to `slack` m short along the tool axis (the
/// candidate keeps the target reached). The straight approach and retract must then be
/// followable on one IK branch: restarts can land the target on another branch than the
/// approach start, so a line that breaks off going in is walked back out from the target
/// instead, which moves the approach start onto the target's branch. The error names the
/// waypoint or line that failed.
fn solve(
    rig: &Rig,
    world: &CollisionWorld,
    arm: usize,
    current: &[Joints],
    candidate: &Candidate,
    ik: &IkOptions,
    slack: f64,
) -> Result<Chosen, CandidateRefusal> {
    let model = &rig.arms[arm];
    let mut configuration = current.to_vec();
    let mut seed = current[arm];
    // The pre-grasp is the one free move's goal: of several solutions, the one nearest where
    // the arm stands is the likeliest to be reachable from it.
    let nearest = IkOptions {
        solutions: ik.solutions.max(PRE_GRASP_SOLUTIONS),
        ..*ik
    };
    let mut reach = |waypoint: &'static str, pose: &Isometry3<f64>, sided: bool| {
        let options = if sided { &nearest } else { ik };
        let mut blockers = Blockers::default();
        let solution = model
            .solve_ik(&IkTarget::Pose(*pose), &seed, options, |q| {
                configuration[arm] = *q;
                if !world.is_free(&configuration) {
                    blockers.count_contacts(world, &configuration);
                    return false;
                }
                if sided && !on_own_side(rig, world, arm, q) {
                    blockers.count("reaching past the wall".to_string());
                    return false;
                }
                true
            })
            .map_err(|source| CandidateRefusal::Unreachable {
                waypoint,
                source,
                blocked: blockers.most_often(),
            })?;
        seed = solution.joints;
        Ok::<Joints, CandidateRefusal>(solution.joints)
    };
    let pre_grasp = reach("pre-grasp", &candidate.pre_grasp, true)?;
    let approach_start = reach("approach start", &candidate.approach_start, false)?;
    let mut reached = *candidate;
    let shortfalls = [0.0, slack / 2.0, slack];
    let tries = if slack > 0.0 { shortfalls.len() } else { 1 };
    let mut short_of = |short: f64| {
        let back = candidate.target.rotation * Vector3::z() * -short;
        reached.target = Isometry3::from_parts(
            Translation3::from(candidate.target.translation.vector + back),
            candidate.target.rotation,
        );
        reach("target", &reached.target, false)
    };
    let mut target = short_of(shortfalls[0]);
    for short in &shortfalls[1..tries] {
        if target.is_ok() {
            break;
        }
        target = short_of(*short);
    }
    let target = target?;
    let space = ArmSpace::new(rig, world, arm, &configuration, 0.0)
        .expect("the arm index and configuration were checked by the caller");
    let line = CartesianOptions::default();
    let walk = |from: &Joints, to: &Isometry3<f64>| {
        let path = cartesian_path(&space, from, to, &line);
        (path.fraction >= 1.0)
            .then(|| *path.path.last().expect("a path holds its start"))
            .ok_or(path.fraction)
    };
    let approach_start = match walk(&approach_start, &reached.target) {
        Ok(_) => approach_start,
        Err(_) => {
            walk(&target, &candidate.approach_start).map_err(|fraction| CandidateRefusal::Line {
                line: "approach",
                fraction,
            })?
        }
    };
    let retract = walk(&target, &candidate.retract).map_err(|fraction| CandidateRefusal::Line {
        line: "retract",
        fraction,
    })?;
    Ok(Chosen {
        candidate: reached,
        pre_grasp,
        approach_start,
        target,
        retract,
    })
}

/// Checks `candidates` for arm `arm` (the rig's index; every arm's current configuration in
/// `current`) and picks one by `options.selection`.
pub fn choose(
    rig: &Rig,
    world: &CollisionWorld,
    arm: usize,
    current: &[Joints],
    candidates: &[Candidate],
    options: &GraspOptions,
    ik: &IkOptions,
) -> Result<Chosen, GraspError> {
    if arm >= rig.arms.len() || current.len() != rig.arms.len() {
        return Err(GraspError::NoArm(arm));
    }
    let mut reasons = Vec::new();
    let mut feasible = Vec::new();
    let slack = if rig.arms[arm].model.tool() == "gripper" {
        options.gripper_reach_slack
    } else {
        options.cutter_reach_slack
    };
    for c in candidates {
        match solve(rig, world, arm, current, c, ik, slack) {
            Ok(chosen) => {
                if options.selection == Selection::FirstFeasible {
                    return Ok(chosen);
                }
                feasible.push(chosen);
            }
            Err(why) => reasons.push(Refused {
                candidate: c.label(),
                why,
            }),
        }
    }
    feasible
        .into_iter()
        .min_by(|a, b| {
            let d = |c: &Chosen| (c.target - current[arm]).norm();
            d(a).total_cmp(&d(b))
        })
        .ok_or(GraspError::Infeasible(reasons))
}

/// Where the gripper lets the fruit go: its tool centre point `storage_height` above the middle
/// of the bin's opening, the tool pointing down (platform frame, from the rig's bin).
pub fn storage_pose(rig: &Rig, options: &GraspOptions) -> Isometry3<f64> {
    let bin = &rig.config.bin;
    let top = bin.centre[2] + bin.size[2] / 2.0;
    let origin = Point3::new(bin.centre[0], bin.centre[1], top + options.storage_height);
    tool_frame(&origin, &-Vector3::z(), &Vector3::y())
}

/// A collision-free configuration of arm `arm` at the storage pose, seeded from the rig's
/// storage configuration when it has one (else from `current[arm]`).
pub fn storage_configuration(
    rig: &Rig,
    world: &CollisionWorld,
    arm: usize,
    current: &[Joints],
    options: &GraspOptions,
    ik: &IkOptions,
) -> Result<Joints, GraspError> {
    let model = rig.arms.get(arm).ok_or(GraspError::NoArm(arm))?;
    if current.len() != rig.arms.len() {
        return Err(GraspError::NoArm(arm));
    }
    let seed = model.storage.unwrap_or(current[arm]);
    let mut configuration = current.to_vec();
    model
        .solve_ik(
            &IkTarget::Pose(storage_pose(rig, options)),
            &seed,
            ik,
            |q| {
                configuration[arm] = *q;
                world.is_free(&configuration)
            },
        )
        .map(|s| s.joints)
        .map_err(|source| {
            GraspError::Infeasible(vec![Refused {
                candidate: "storage".into(),
                why: CandidateRefusal::Unreachable {
                    waypoint: "over the bin",
                    source,
                    blocked: None,
                },
            }])
        })
}
