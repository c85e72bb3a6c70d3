//! The planning report: both arms from home to pre-grasp for seeded random peppers in the
//! harvest workspace, with the dividing wall raised at each pepper and its stem standing behind
//! it; optionally obstructed by a ball where each arm's straight joint-space move would take its
//! tool, so the tree search itself is measured. Reports time to first and final solution, path
//! lengths against the straight line, success, and what moving both arms at once saves.

use std::fmt;
use std::time::Duration;

use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use parry3d_f64::shape::SharedShape;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::rrt::{PlannerOptions, plan};
use super::shortcut::shortcut;
use super::{ArmSpace, plan_together};
use crate::collision::CollisionWorld;
use crate::grasp::{GraspOptions, ToolRole, candidates, choose};
use crate::perception::pose::PepperEstimate;
use crate::robot::{IkOptions, Joints, Rig, RigArm};

/// What the report runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReportOptions {
    /// Random peppers.
    pub peppers: usize,
    /// Seed of the peppers.
    pub seed: u64,
    /// Put a ball in each arm's straight-line way.
    pub obstructed: bool,
    /// The planner.
    pub planner: PlannerOptions,
}

/// One arm's figures over the peppers it could reach.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ArmFigures {
    /// The arm's name.
    pub name: String,
    /// Peppers with a feasible pre-grasp (IK and collision).
    pub reachable: usize,
    /// Of those, planned.
    pub planned: usize,
    /// Time to the first solution, per plan.
    pub first: Vec<Duration>,
    /// Time to the final (improved, shortcut) path, per plan.
    pub total: Vec<Duration>,
    /// Joint-space length of the final path, rad.
    pub joint_length: Vec<f64>,
    /// Tool travel of the final path over the straight tool distance, per plan.
    pub task_ratio: Vec<f64>,
}

/// The report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Report {
    /// The options it ran with.
    pub obstructed: bool,
    /// Tool-distance weight of the objective.
    pub lambda: f64,
    /// Per arm.
    pub arms: Vec<ArmFigures>,
    /// Peppers where both arms had a pre-grasp, so both were planned together.
    pub dual_attempts: usize,
    /// Execution time of the pre-grasp move with both arms at once, s, per pepper.
    pub together: Vec<f64>,
    /// ... one after the other, s.
    pub sequential: Vec<f64>,
}

/// An upright-ish pepper at a random spot of the workspace (up to 0.2 rad of tilt).
fn random_pepper(rig: &Rig, rng: &mut Pcg64Mcg) -> PepperEstimate {
    let ws = &rig.config.workspace;
    let centre = Point3::from(Vector3::from_fn(|i, _| {
        rng.random_range(ws.min[i]..=ws.max[i])
    }));
    let tilt = Vector3::new(
        rng.random_range(-0.2..0.2),
        rng.random_range(-0.2..0.2),
        1.0,
    );
    let axis = Unit::new_normalize(tilt);
    let cut = centre + axis.into_inner() * 0.06;
    PepperEstimate::exact(centre, axis, Some(cut))
}

/// The tool's travel along a joint-space path, sampled finely.
fn tool_travel(arm: &RigArm, path: &[Joints]) -> f64 {
    let mut travel = 0.0;
    let mut last = arm.tcp_pose(&path[0]).translation.vector;
    for w in path.windows(2) {
        for k in 1..=32 {
            let q = w[0] + (w[1] - w[0]) * (k as f64 / 32.0);
            let p = arm.tcp_pose(&q).translation.vector;
            travel += (p - last).norm();
            last = p;
        }
    }
    travel
}

/// Runs the report on `rig`.
pub fn run(rig: &Rig, options: &ReportOptions) -> Report {
    let mut rng = Pcg64Mcg::seed_from_u64(options.seed);
    let homes = rig.homes();
    let grasp = GraspOptions::default();
    let ik = IkOptions {
        time_budget: None,
        ..IkOptions::default()
    };
    let mut report = Report {
        obstructed: options.obstructed,
        lambda: options.planner.lambda,
        arms: rig
            .arms
            .iter()
            .map(|a| ArmFigures {
                name: a.name.clone(),
                ..ArmFigures::default()
            })
            .collect(),
        ..Report::default()
    };
    let roles = [ToolRole::Gripper, ToolRole::Cutter];
    for _ in 0..options.peppers {
        let pepper = random_pepper(rig, &mut rng);
        let mut world = CollisionWorld::new(rig);
        world.set_wall(Some(pepper.centre.y));
        // The plant's stem, 8 cm behind the fruit.
        world.add_obstacle(
            "stem",
            SharedShape::capsule_z(0.4, 0.01),
            Isometry3::from_parts(
                Translation3::new(pepper.centre.x + 0.08, pepper.centre.y, 0.5),
                UnitQuaternion::identity(),
            ),
        );
        let mut goals = Vec::new();
        for (arm, role) in roles.iter().enumerate().take(rig.arms.len()) {
            let Ok(all) = candidates(&pepper, *role, &grasp) else {
                continue;
            };
            if let Ok(chosen) = choose(rig, &world, arm, &homes, &all, &grasp, &ik) {
                goals.push((arm, chosen.pre_grasp));
            }
        }
        if options.obstructed {
            for (arm, goal) in &goals {
                let halfway = rig.arms[*arm].tcp_pose(&((homes[*arm] + goal) / 2.0));
                let ball = world.add_obstacle(
                    "ball",
                    SharedShape::ball(0.04),
                    Isometry3::from_parts(halfway.translation, UnitQuaternion::identity()),
                );
                let blocks_an_end = std::iter::once(homes.clone())
                    .chain(goals.iter().map(|(a, g)| {
                        let mut q = homes.clone();
                        q[*a] = *g;
                        q
                    }))
                    .any(|q| !world.is_free(&q));
                if blocks_an_end {
                    world.remove_obstacle(ball);
                }
            }
        }
        for (arm, goal) in &goals {
            let figures = &mut report.arms[*arm];
            figures.reachable += 1;
            let Ok(space) = ArmSpace::new(rig, &world, *arm, &homes, 0.0) else {
                continue;
            };
            let Ok(found) = plan(&space, &homes[*arm], goal, &options.planner) else {
                continue;
            };
            let path = shortcut(
                &space,
                &found.path,
                options.planner.lambda,
                100,
                options.seed,
            );
            let a = &rig.arms[*arm];
            let straight = (a.tcp_pose(goal).translation.vector
                - a.tcp_pose(&homes[*arm]).translation.vector)
                .norm();
            figures.planned += 1;
            figures.first.push(found.first_solution);
            figures.total.push(found.elapsed);
            figures
                .joint_length
                .push(path.windows(2).map(|w| (w[1] - w[0]).norm()).sum());
            figures
                .task_ratio
                .push(tool_travel(a, &path) / straight.max(1e-9));
        }
        if goals.len() == rig.arms.len() {
            report.dual_attempts += 1;
        }
        if goals.len() == rig.arms.len()
            && let Ok(dual) = plan_together(rig, &mut world, &homes, &goals, &options.planner, 0.0)
        {
            report.together.push(dual.schedule.duration());
            report.sequential.push(
                dual.schedule
                    .motions
                    .iter()
                    .map(|m| m.trajectory.duration())
                    .sum(),
            );
        }
    }
    report
}

fn median<T: Copy + PartialOrd>(values: &[T]) -> Option<T> {
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.partial_cmp(b).expect("no NaN in the report"));
    v.get(v.len() / 2).copied()
}

fn percentile_95<T: Copy + PartialOrd>(values: &[T]) -> Option<T> {
    let mut v = values.to_vec();
    v.sort_by(|a, b| a.partial_cmp(b).expect("no NaN in the report"));
    v.get(((v.len() as f64 - 1.0) * 0.95).round() as usize)
        .copied()
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ms = |d: Option<Duration>| {
            d.map_or("-".into(), |d| format!("{:.2} ms", d.as_secs_f64() * 1e3))
        };
        let num = |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.2}"));
        writeln!(
            f,
            "home -> pre-grasp, {}, lambda {}",
            if self.obstructed {
                "obstructed"
            } else {
                "open"
            },
            self.lambda
        )?;
        writeln!(f)?;
        writeln!(
            f,
            "| arm | planned / reachable | first solution median (p95) | final median | joint length median | tool travel / straight, median (p95) |"
        )?;
        writeln!(f, "| --- | --- | --- | --- | --- | --- |")?;
        for a in &self.arms {
            writeln!(
                f,
                "| {} | {} / {} | {} ({}) | {} | {} rad | {} ({}) |",
                a.name,
                a.planned,
                a.reachable,
                ms(median(&a.first)),
                ms(percentile_95(&a.first)),
                ms(median(&a.total)),
                num(median(&a.joint_length)),
                num(median(&a.task_ratio)),
                num(percentile_95(&a.task_ratio)),
            )?;
        }
        let (together, sequential) = (median(&self.together), median(&self.sequential));
        writeln!(f)?;
        writeln!(
            f,
            "both arms to pre-grasp: {} of {} planned; median execution: together {} s, one after the other {} s",
            self.together.len(),
            self.dual_attempts,
            num(together),
            num(sequential)
        )
    }
}
