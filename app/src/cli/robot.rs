//! The robot's commands: `vader rig`, `demo`, `fk`, `ik`, `check` and `plan-report`, with the
//! text reports of the rig and of kinematics, collision and planning queries they print.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use vader_core::collision::CollisionWorld;
use vader_core::robot::{DOF, IkOptions, IkTarget, Joints, Rig, RigArm, joints_from_degrees};

use super::exit;

/// Joint angles as a comma-separated list in degrees.
pub fn degrees(q: &Joints) -> String {
    q.iter()
        .map(|v| format!("{:.2}", tidy(v.to_degrees(), 2)))
        .collect::<Vec<_>>()
        .join(",")
}

/// `v` with values that print as zero made positive, so reports never show `-0.0000`.
fn tidy(v: f64, decimals: i32) -> f64 {
    if v.abs() < 0.5 * 10f64.powi(-decimals) {
        0.0
    } else {
        v
    }
}

fn pose_text(p: &Isometry3<f64>) -> String {
    let t = p.translation.vector.map(|v| tidy(v, 4));
    let (r, pi, y) = p.rotation.euler_angles();
    let [r, pi, y] = [r, pi, y].map(|a| tidy(a.to_degrees(), 1));
    format!(
        "xyz ({:.4}, {:.4}, {:.4}) m, rpy ({:.1}, {:.1}, {:.1}) deg",
        t.x, t.y, t.z, r, pi, y
    )
}

/// Prints the rig: arms, tools, mounts, homes, obstacles, workspace and camera.
pub fn print_rig(rig: &Rig, path: &Path, out: &mut dyn Write) -> Result<()> {
    let c = &rig.config;
    writeln!(out, "VADER rig ({})", path.display())?;
    for arm in &rig.arms {
        writeln!(out, "  arm {} with tool {}", arm.name, arm.model.tool())?;
        writeln!(out, "    mount      {}", pose_text(&arm.mount))?;
        writeln!(out, "    home       {} deg", degrees(&arm.home))?;
        writeln!(
            out,
            "    home TCP   {}",
            pose_text(&arm.tcp_pose(&arm.home))
        )?;
        if let Some(storage) = &arm.storage {
            writeln!(out, "    storage    {} deg", degrees(storage))?;
        }
    }
    let b = |name: &str, v: &vader_core::robot::rig::BoxConfig| {
        format!("  {name:<9} box centre {:?} size {:?} m", v.centre, v.size)
    };
    writeln!(out, "{}", b("platform", &c.platform))?;
    writeln!(out, "{}", b("bin", &c.bin))?;
    writeln!(out, "  ground    z = {} m", c.ground.z)?;
    writeln!(
        out,
        "  workspace x {:.2}..{:.2}, y {:.2}..{:.2}, z {:.2}..{:.2} m",
        c.workspace.min[0],
        c.workspace.max[0],
        c.workspace.min[1],
        c.workspace.max[1],
        c.workspace.min[2],
        c.workspace.max[2]
    )?;
    writeln!(
        out,
        "  cameras   {}x{} @ {} fps, fx {} fy {} cx {} cy {}",
        c.camera.width,
        c.camera.height,
        c.camera.fps,
        c.camera.fx,
        c.camera.fy,
        c.camera.cx,
        c.camera.cy
    )?;
    Ok(())
}

/// Prints forward kinematics of one arm.
pub fn print_fk(arm: &RigArm, q: &Joints, out: &mut dyn Write) -> Result<()> {
    writeln!(out, "{} at {} deg", arm.name, degrees(q))?;
    writeln!(out, "  TCP     {}", pose_text(&arm.tcp_pose(q)))?;
    if let Some(cam) = arm.model.camera_link() {
        let poses = arm.link_poses(q);
        writeln!(out, "  camera  {}", pose_text(&poses[cam]))?;
    }
    Ok(())
}

/// Prints contacts and clearance of a configuration; returns whether it is free.
pub fn print_check(
    rig: &Rig,
    world: &CollisionWorld,
    q: &[Joints],
    out: &mut dyn Write,
) -> Result<bool> {
    for (arm, q) in rig.arms.iter().zip(q) {
        writeln!(out, "{} at {} deg", arm.name, degrees(q))?;
    }
    let contacts = world.contacts(q);
    if contacts.is_empty() {
        let clearance = world.min_distance(q);
        match clearance {
            Some(c) => writeln!(
                out,
                "collision free; closest pair {} - {} at {:.1} mm",
                c.a,
                c.b,
                c.distance * 1e3
            )?,
            None => writeln!(out, "collision free")?,
        }
    } else {
        for c in &contacts {
            writeln!(out, "collision: {} - {}", c.a, c.b)?;
        }
    }
    Ok(contacts.is_empty())
}

/// Solves IK for a few harvest-workspace targets per arm and checks a motion, printing timings.
pub fn kinematics_demo(rig: &Rig, out: &mut dyn Write) -> Result<()> {
    let world = CollisionWorld::new(rig);
    writeln!(out, "\nKinematics demo")?;
    print_check(rig, &world, &rig.homes(), out)?;
    let ws = &rig.config.workspace;
    let into_row = UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0);
    for (index, arm) in rig.arms.iter().enumerate() {
        // Each arm works the half of the workspace on its own side of the dividing wall.
        let y_mid = (ws.min[1] + ws.max[1]) / 2.0;
        let y = if arm.mount.translation.y < y_mid {
            (ws.min[1] + y_mid) / 2.0
        } else {
            (y_mid + ws.max[1]) / 2.0
        };
        writeln!(
            out,
            "  {} IK, tool into the row, at y = {y:.2} m:",
            arm.name
        )?;
        for x in [ws.min[0] + 0.03, (ws.min[0] + ws.max[0]) / 2.0] {
            for z in [
                ws.min[2] + 0.1,
                (ws.min[2] + ws.max[2]) / 2.0,
                ws.max[2] - 0.1,
            ] {
                let target =
                    IkTarget::Pose(Isometry3::from_parts(Translation3::new(x, y, z), into_row));
                let mut q = rig.homes();
                let started = Instant::now();
                let result = arm.solve_ik(&target, &arm.home, &IkOptions::default(), |s| {
                    q[index] = *s;
                    world.is_free(&q)
                });
                let us = started.elapsed().as_secs_f64() * 1e6;
                match result {
                    Ok(s) => writeln!(
                        out,
                        "    ({x:.2}, {y:.2}, {z:.2}): {us:7.1} us, error {:.4} mm  -> {} deg",
                        s.position_error * 1e3,
                        degrees(&s.joints)
                    )?,
                    Err(e) => writeln!(out, "    ({x:.2}, {y:.2}, {z:.2}): {us:7.1} us, {e}")?,
                }
            }
        }
    }
    if let Some((index, arm)) = rig
        .arms
        .iter()
        .enumerate()
        .find(|(_, a)| a.storage.is_some())
    {
        let from = rig.homes();
        let mut to = from.clone();
        to[index] = arm.storage.unwrap_or(arm.home);
        let started = Instant::now();
        let check = world.check_motion(&from, &to, 0.0);
        writeln!(
            out,
            "  {} home -> storage: {:?} ({:.1} us)",
            arm.name,
            check,
            started.elapsed().as_secs_f64() * 1e6
        )?;
    }
    Ok(())
}

/// Grasp, cut and both arms' pre-grasp plan for a pepper in the middle of the workspace, with
/// timings: what the harvest will do before it touches the fruit.
pub fn planning_demo(rig: &Rig, out: &mut dyn Write) -> Result<()> {
    use nalgebra::{Point3, Vector3};
    use vader_core::grasp::{GraspOptions, ToolRole, candidates, choose};
    use vader_core::perception::pose::PepperEstimate;
    use vader_core::planning::{
        ArmSpace, CartesianOptions, PlannerOptions, cartesian_path, plan_together,
    };

    let ws = &rig.config.workspace;
    let centre = Point3::from(Vector3::from_fn(|i, _| (ws.min[i] + ws.max[i]) / 2.0));
    let axis = nalgebra::Unit::new_normalize(Vector3::new(0.1, 0.0, 1.0));
    let cut = centre + axis.into_inner() * 0.06;
    let pepper = PepperEstimate::exact(centre, axis, Some(cut));
    writeln!(
        out,
        "planning, a pepper at ({:.3}, {:.3}, {:.3}) tilted 0.1 rad:",
        centre.x, centre.y, centre.z
    )?;
    let mut world = CollisionWorld::new(rig);
    world.set_wall(Some(centre.y));
    let homes = rig.homes();
    let options = GraspOptions::default();
    let ik = IkOptions::default();
    let mut goals = Vec::new();
    let mut chosen_all = Vec::new();
    for (index, role) in [(0, ToolRole::Gripper), (1, ToolRole::Cutter)] {
        let Some(arm) = rig.arms.get(index) else {
            continue;
        };
        let started = Instant::now();
        let all = candidates(&pepper, role, &options)?;
        match choose(rig, &world, index, &homes, &all, &options, &ik) {
            Ok(chosen) => {
                writeln!(
                    out,
                    "  {} candidate at {:.0} deg: IK for its 4 waypoints in {:.2} ms",
                    arm.name,
                    chosen.candidate.angle.to_degrees(),
                    started.elapsed().as_secs_f64() * 1e3
                )?;
                goals.push((index, chosen.pre_grasp));
                chosen_all.push((index, chosen));
            }
            Err(e) => writeln!(out, "  {}: {e}", arm.name)?,
        }
    }
    match plan_together(
        rig,
        &mut world,
        &homes,
        &goals,
        &PlannerOptions::default(),
        0.0,
    ) {
        Ok(dual) => writeln!(
            out,
            "  both arms home -> pre-grasp: planned and proven in {:.1} ms; {} in {:.2} s",
            dual.planning_time.as_secs_f64() * 1e3,
            if dual.simultaneous {
                "moving together"
            } else {
                "one after the other"
            },
            dual.schedule.duration()
        )?,
        Err(e) => writeln!(out, "  both arms to pre-grasp: {e}")?,
    }
    // The final approach runs with the wall lowered.
    world.set_wall(None);
    for (index, chosen) in &chosen_all {
        let space = ArmSpace::new(rig, &world, *index, &homes, 0.0)?;
        let started = Instant::now();
        let line = cartesian_path(
            &space,
            &chosen.approach_start,
            &chosen.candidate.target,
            &CartesianOptions::default(),
        );
        writeln!(
            out,
            "  {} straight approach: {:.0} % of the line in {} steps ({:.2} ms)",
            rig.arms[*index].name,
            line.fraction * 100.0,
            line.path.len() - 1,
            started.elapsed().as_secs_f64() * 1e3
        )?;
    }
    Ok(())
}

/// `vader fk`: the tool centre point and camera pose of arm `arm` at `joints_deg`.
pub fn fk(rig: &Rig, arm: &str, joints_deg: &[f64], out: &mut dyn Write) -> Result<i32> {
    let arm = find_arm(rig, arm)?;
    let q = joints_arg("--joints-deg", joints_deg)?;
    if !arm.model.within_limits(&q) {
        bail!(
            "--joints-deg is outside the joint limits of arm `{}`",
            arm.name
        );
    }
    print_fk(arm, &q, out)?;
    Ok(exit::OK)
}

/// `vader ik`: a collision-free joint solution of arm `arm` for the tool at `xyz` (m, platform
/// frame) with roll, pitch and yaw `rpy_deg` (default: pointing along +x), or at the position
/// only. Exit code [`exit::NEGATIVE`] when there is none.
pub fn ik(
    rig: &Rig,
    arm: &str,
    xyz: &[f64],
    rpy_deg: Option<&[f64]>,
    position_only: bool,
    out: &mut dyn Write,
) -> Result<i32> {
    let index = arm_index(rig, arm)?;
    let [x, y, z] = triple("--xyz", xyz)?;
    let target = if position_only {
        IkTarget::Position(nalgebra::Point3::new(x, y, z))
    } else {
        let [r, p, w] = match rpy_deg {
            Some(v) => triple("--rpy-deg", v)?,
            None => [0.0, 90.0, 0.0],
        }
        .map(f64::to_radians);
        IkTarget::Pose(Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r, p, w),
        ))
    };
    let world = CollisionWorld::new(rig);
    let arm = &rig.arms[index];
    let mut others = rig.homes();
    let started = Instant::now();
    let result = arm.solve_ik(&target, &arm.home, &IkOptions::default(), |q| {
        others[index] = *q;
        world.is_free(&others)
    });
    let elapsed = started.elapsed();
    match result {
        Ok(sol) => {
            writeln!(
                out,
                "{}: solved in {:.1} us ({} attempt(s)); position error {:.3} mm, orientation error {:.4} deg",
                arm.name,
                elapsed.as_secs_f64() * 1e6,
                sol.attempts,
                sol.position_error * 1e3,
                sol.orientation_error.to_degrees()
            )?;
            writeln!(out, "joints_deg = {}", degrees(&sol.joints))?;
            Ok(exit::OK)
        }
        Err(e) => {
            writeln!(out, "{}: unreachable: {e}", arm.name)?;
            Ok(exit::NEGATIVE)
        }
    }
}

/// `vader check`: whether the arms at the given `NAME=J1,...,J7` joint angles (degrees; the
/// others at home) are within limits and clear of each other and the obstacles.
pub fn check(rig: &Rig, arms: &[String], out: &mut dyn Write) -> Result<i32> {
    let mut q = rig.homes();
    for spec in arms {
        let (name, values) = spec
            .split_once('=')
            .with_context(|| format!("--arm `{spec}`: expected NAME=J1,...,J7 (degrees)"))?;
        let index = arm_index(rig, name)?;
        let values: Vec<f64> = values
            .split(',')
            .map(|v| v.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .with_context(|| format!("--arm {name}: joint values must be numbers"))?;
        q[index] = joints_arg(&format!("--arm {name}"), &values)?;
    }
    let world = CollisionWorld::new(rig);
    Ok(if print_check(rig, &world, &q, out)? {
        exit::OK
    } else {
        exit::NEGATIVE
    })
}

/// `vader plan-report`: the planner on `peppers` random harvest queries (obstructed by plants
/// when asked), with the cost weight `lambda`.
pub fn plan_report(
    rig: &Rig,
    peppers: usize,
    seed: u64,
    obstructed: bool,
    lambda: f64,
    out: &mut dyn Write,
) -> Result<i32> {
    use vader_core::planning::{PlannerOptions, report};
    let options = report::ReportOptions {
        peppers,
        seed,
        obstructed,
        planner: PlannerOptions {
            lambda,
            seed,
            ..PlannerOptions::default()
        },
    };
    options.planner.check()?;
    write!(out, "{}", report::run(rig, &options))?;
    Ok(exit::OK)
}

fn unknown_arm(rig: &Rig, name: &str) -> String {
    let names: Vec<&str> = rig.arms.iter().map(|a| a.name.as_str()).collect();
    format!("no arm `{name}` in the rig; arms: {}", names.join(", "))
}

fn arm_index(rig: &Rig, name: &str) -> Result<usize> {
    rig.arm_index(name).with_context(|| unknown_arm(rig, name))
}

fn find_arm<'a>(rig: &'a Rig, name: &str) -> Result<&'a vader_core::robot::RigArm> {
    Ok(&rig.arms[arm_index(rig, name)?])
}

fn joints_arg(flag: &str, deg: &[f64]) -> Result<Joints> {
    let deg: [f64; DOF] = deg
        .try_into()
        .map_err(|_| anyhow::anyhow!("{flag} needs {DOF} joint angles, got {}", deg.len()))?;
    if deg.iter().any(|v| !v.is_finite()) {
        bail!("{flag}: joint angles must be finite");
    }
    Ok(joints_from_degrees(deg))
}

fn triple(flag: &str, v: &[f64]) -> Result<[f64; 3]> {
    let t: [f64; 3] = v
        .try_into()
        .map_err(|_| anyhow::anyhow!("{flag} needs 3 comma-separated values, got {}", v.len()))?;
    if t.iter().any(|x| !x.is_finite()) {
        bail!("{flag}: values must be finite");
    }
    Ok(t)
}
