//! The scan's viewpoints. The palm cameras at home look along the row, and the D405 sees no
//! further than half a metre, so home alone misses about a quarter of the workspace (its far
//! end on the cutter's side, its lowest and nearest corners). The scan therefore also looks from
//! survey views: each camera in front of its arm's half of the workspace, level, looking into
//! the row, at several heights, both arms moving together.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::camera::look_at;
use crate::collision::{CollisionWorld, MotionCheck};
use crate::robot::{IkOptions, IkTarget, Joints, Rig};

/// Each survey view: every arm's `(index, configuration)` there, in visiting order (shared, as
/// one rig's views serve every run on it).
pub type SurveyViews = std::sync::Arc<Vec<Vec<(usize, Joints)>>>;

/// Extra clearance of the straight moves, m: the dual-arm planner adds its proof's tolerance
/// (2 mm) to the clearance it plans with, so the views keep more.
const PLANNER_MARGIN: f64 = 0.005;

/// IK solutions compared for each view.
const NEAREST_OF: usize = 8;

/// Where the survey views are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScanOptions {
    /// The cameras' distance in front of the workspace's near face, m.
    pub standoff: f64,
    /// Survey views per arm, spread evenly over the workspace's height (0: home only).
    pub heights: usize,
}

impl Default for ScanOptions {
    fn default() -> Self {
        // From 26 cm the D405's 59 degree vertical field spans 30 cm at the near face, so two
        // heights cover the 50 cm tall workspace; its far face is 49 cm away, in range.
        ScanOptions {
            standoff: 0.26,
            heights: 2,
        }
    }
}

/// Whether arm `arm` moves in a straight joint line from where it is in `from` to `q`, the other
/// arms standing as in `from`, keeping `clearance` m from everything.
fn straight(
    world: &CollisionWorld,
    from: &[Joints],
    arm: usize,
    q: &Joints,
    clearance: f64,
) -> bool {
    let mut to = from.to_vec();
    to[arm] = *q;
    let margin = clearance + PLANNER_MARGIN;
    world.is_free(&to)
        && matches!(
            world.check_motion(from, &to, margin),
            MotionCheck::Free { .. }
        )
}

/// Every arm's configuration for each survey view, in the order the scan visits them (views no
/// arm can reach are left out; an arm that cannot reach its part of a view stays where it is).
/// Each arm reaches its part of a view from where it stood before (`rest` for the first view)
/// by a straight joint move keeping `clearance` m from everything, whether the other arms are
/// still where they were or already at the view: so the planner finds every move of the scan,
/// there and back, at once.
pub fn survey(
    rig: &Rig,
    world: &CollisionWorld,
    rest: &[Joints],
    options: &ScanOptions,
    ik: &IkOptions,
    clearance: f64,
) -> SurveyViews {
    let ws = &rig.config.workspace;
    let y_mid = (ws.min[1] + ws.max[1]) / 2.0;
    let x = ws.min[0] - options.standoff;
    // Of several solutions, the one nearest where the arm stands: the move there stays simple.
    let nearest = IkOptions {
        solutions: ik.solutions.max(NEAREST_OF),
        ..*ik
    };
    let mut views = Vec::new();
    let mut before = rest.to_vec();
    // Top down: home looks from above the workspace, so the high views are the short moves.
    for k in (0..options.heights).rev() {
        let z = ws.min[2] + (ws.max[2] - ws.min[2]) * (k as f64 + 0.5) / options.heights as f64;
        let mut configuration = before.clone();
        let mut view = Vec::new();
        for (index, arm) in rig.arms.iter().enumerate() {
            let own_half = if arm.mount.translation.y < y_mid {
                (ws.min[1] + y_mid) / 2.0
            } else {
                (y_mid + ws.max[1]) / 2.0
            };
            let eye = Point3::new(x, own_half, z);
            let (Some(camera), Some(camera_now)) = (
                look_at(&eye, &(eye + Vector3::x()), &Vector3::z()),
                arm.camera_pose(&rest[index]),
            ) else {
                continue;
            };
            let tcp_in_camera = camera_now.inverse() * arm.tcp_pose(&rest[index]);
            let target = IkTarget::Pose(camera * tcp_in_camera);
            let solved = arm.solve_ik(&target, &before[index], &nearest, |q| {
                straight(world, &before, index, q, clearance)
                    && straight(world, &configuration, index, q, clearance)
            });
            if let Ok(s) = solved {
                configuration[index] = s.joints;
                view.push((index, s.joints));
            }
        }
        // The arms solved first must also move with the later ones already at the view.
        view.retain(|(index, q)| {
            let mut others = configuration.clone();
            others[*index] = before[*index];
            straight(world, &others, *index, q, clearance)
        });
        if !view.is_empty() {
            configuration = before.clone();
            for (index, q) in &view {
                configuration[*index] = *q;
            }
            before = configuration;
            views.push(view);
        }
    }
    std::sync::Arc::new(views)
}
