//! The console's updates in Foxglove's scene schemas (`core::record::foxglove`), recorded beside
//! VADER's own channels so that a session opens in Foxglove's 3D panel: the frames of the
//! platform, the arms and the cameras; each look's point clouds; the fitted superellipsoids,
//! grasp and cut candidates, planned tool paths, the perceived plant (one box per cell) and the
//! branches assumed with it (each a line as thick as the rod).

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use vader_core::grasp::ToolRole;
use vader_core::harvest::{Event, PlantObstacle, View};
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE};
use vader_core::record::foxglove::{
    ArrowPrimitive, Color, CubePrimitive, FLOAT32, FrameTransform, FrameTransforms, LINE_STRIP,
    LinePrimitive, PackedElementField, PointCloud, Pose, SceneEntity, SceneUpdate,
    TriangleListPrimitive, UINT8, Vector3 as FoxVector,
};
use vader_core::record::messages::Timestamp;
use vader_core::robot::Rig;
use vader_drivers::sim::render::mesh::{Material, MeshBuilder};

use super::model::LiveSample;

/// The row's frame: the platform drives along its y axis.
pub const ROW: &str = "row";
/// The platform's frame, which everything else is given in.
pub const PLATFORM: &str = "platform";
/// Planned tool paths are sampled this often, s.
const PATH_STEP: f64 = 0.05;

const FITTED: Color = Color {
    r: 0.95,
    g: 0.55,
    b: 0.1,
    a: 0.6,
};

/// The perceived plant's cells: cyan, as in the console's 3D view.
const PERCEIVED_PLANT: Color = Color {
    r: 0.2,
    g: 0.85,
    b: 0.95,
    a: 0.5,
};

/// The branches assumed at peduncle tops: paler than the cells back into the row, deeper where
/// bridged to them, as in the console's 3D view.
const ASSUMED_BRANCH: Color = Color {
    r: 0.6,
    g: 0.95,
    b: 1.0,
    a: 0.6,
};
const BRIDGED_BRANCH: Color = Color {
    r: 0.1,
    g: 0.55,
    b: 0.9,
    a: 0.6,
};

/// A rod as a line of its diameter in metres (not scale invariant), so the 3D panel shows how
/// much room it takes.
fn rod_line(rod: &PlantObstacle, color: Color) -> LinePrimitive {
    LinePrimitive {
        kind: LINE_STRIP,
        pose: Pose::from(&Isometry3::identity()),
        thickness: rod.radius * 2.0,
        scale_invariant: false,
        points: vec![FoxVector::from(&rod.from), FoxVector::from(&rod.to)],
        color,
    }
}

/// The platform in the row, each arm's base and tool centre point, at `at` s.
pub fn transforms(rig: &Rig, sample: &LiveSample, at: f64) -> FrameTransforms {
    let platform = Isometry3::translation(0.0, sample.platform.position, 0.0);
    let mut transforms = vec![FrameTransform::new(at, ROW, PLATFORM, &platform)];
    for (arm, status) in rig.arms.iter().zip(&sample.arms) {
        let base = format!("{}/base", arm.name);
        transforms.push(FrameTransform::new(at, PLATFORM, &base, &arm.mount));
        let tcp = format!("{}/tcp", arm.name);
        let pose = arm.tcp_pose(&status.joints);
        transforms.push(FrameTransform::new(at, PLATFORM, &tcp, &pose));
    }
    FrameTransforms { transforms }
}

/// The camera of `view` where it took the frame, at `at` s.
pub fn camera_transform(view: &View, at: f64) -> FrameTransforms {
    FrameTransforms {
        transforms: vec![FrameTransform::new(
            at,
            PLATFORM,
            &view.camera,
            &view.frame.camera_pose,
        )],
    }
}

/// The fruit and peduncle pixels of `view` with depth in the platform frame (x, y, z float32,
/// class byte: 1 fruit, 2 peduncle), at `at` s; `None` when it has none.
pub fn point_cloud(view: &View, at: f64) -> Option<PointCloud> {
    let frame = &view.frame;
    let k = &frame.intrinsics;
    let mut data = Vec::new();
    for d in &view.detections {
        let class: u8 = match d.class {
            FRUIT => 1,
            PEDUNCLE => 2,
            _ => continue,
        };
        let r = &d.mask.region;
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                if !d.mask.contains(x, y) {
                    continue;
                }
                if let Some(depth) = frame.depth_at(x, y) {
                    let p =
                        frame.camera_pose * k.back_project(x as f64 + 0.5, y as f64 + 0.5, depth);
                    for c in [p.x, p.y, p.z] {
                        data.extend_from_slice(&(c as f32).to_le_bytes());
                    }
                    data.push(class);
                }
            }
        }
    }
    if data.is_empty() {
        return None;
    }
    let field = |name: &str, offset, kind| PackedElementField {
        name: name.into(),
        offset,
        kind,
    };
    Some(PointCloud {
        timestamp: Timestamp::of(at),
        frame_id: PLATFORM.into(),
        pose: Pose::from(&Isometry3::identity()),
        point_stride: 13,
        fields: vec![
            field("x", 0, FLOAT32),
            field("y", 4, FLOAT32),
            field("z", 8, FLOAT32),
            field("class", 12, UINT8),
        ],
        data,
    })
}

/// What `event` changes in the harvester's picture, at `at` s: a look's fitted
/// superellipsoids, a tool's candidates, a plan's tool paths; `None` for other events.
pub fn scene_update(rig: &Rig, event: &Event, at: f64) -> Option<SceneUpdate> {
    let entity = match event {
        Event::Perceived { estimates, .. } => {
            let mut entity = SceneEntity::new(at, PLATFORM, "estimates".into());
            entity.triangles = estimates
                .iter()
                .filter_map(|e| e.fitted.as_ref())
                .map(|(shape, pose)| {
                    let mut mesh = MeshBuilder::new();
                    let material = Material::new([1.0; 3], vader_core::hal::PixelClass::Pepper);
                    mesh.add_superellipsoid(&Isometry3::identity(), shape, &material);
                    TriangleListPrimitive {
                        pose: Pose::from(pose),
                        points: mesh
                            .vertices
                            .iter()
                            .map(|v| {
                                let [x, y, z] = v.position.map(f64::from);
                                FoxVector { x, y, z }
                            })
                            .collect(),
                        color: FITTED,
                        indices: mesh.indices,
                    }
                })
                .collect();
            entity
        }
        Event::Candidates {
            role,
            candidates,
            chosen,
            ..
        } => {
            let name = match role {
                ToolRole::Gripper => "gripper",
                ToolRole::Cutter => "cutter",
            };
            let mut entity = SceneEntity::new(at, PLATFORM, format!("candidates/{name}"));
            // Arrows point along x; a tool approaches along its target's z.
            let along_z =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2);
            entity.arrows = candidates
                .iter()
                .map(|c| &c.target)
                .enumerate()
                .map(|(i, target)| {
                    let picked = *chosen == Some(i);
                    ArrowPrimitive {
                        pose: Pose::from(
                            &(target * Isometry3::from_parts(Default::default(), along_z)),
                        ),
                        shaft_length: 0.04,
                        shaft_diameter: 0.003,
                        head_length: 0.012,
                        head_diameter: 0.008,
                        color: Color {
                            r: 0.3,
                            g: if picked { 1.0 } else { 0.6 },
                            b: 1.0,
                            a: if picked { 1.0 } else { 0.4 },
                        },
                    }
                })
                .collect();
            entity
        }
        Event::Planned { schedule, .. } => {
            let mut entity = SceneEntity::new(at, PLATFORM, "plan".into());
            entity.lines = schedule
                .motions
                .iter()
                .filter_map(|motion| {
                    let arm = rig.arms.get(motion.arm)?;
                    let duration = motion.trajectory.duration();
                    let steps = (duration / PATH_STEP).ceil() as usize;
                    let points = (0..=steps)
                        .map(|i| {
                            let t = (i as f64 * PATH_STEP).min(duration);
                            let p = arm.tcp_pose(&motion.trajectory.sample(t).0).translation;
                            FoxVector::from(&Point3::from(p.vector))
                        })
                        .collect();
                    Some(LinePrimitive {
                        kind: LINE_STRIP,
                        pose: Pose::from(&Isometry3::identity()),
                        thickness: 3.0,
                        scale_invariant: true,
                        points,
                        color: Color {
                            r: 0.4,
                            g: 0.8,
                            b: 1.0,
                            a: 1.0,
                        },
                    })
                })
                .collect();
            entity
        }
        Event::Plant { cell, centres, .. } => {
            let mut entity = SceneEntity::new(at, PLATFORM, "perceived plant".into());
            entity.cubes = centres
                .iter()
                .map(|c| CubePrimitive {
                    pose: Pose::from(&Isometry3::translation(
                        c[0].into(),
                        c[1].into(),
                        c[2].into(),
                    )),
                    size: FoxVector {
                        x: *cell,
                        y: *cell,
                        z: *cell,
                    },
                    color: PERCEIVED_PLANT,
                })
                .collect();
            entity
        }
        Event::Branches {
            assumed, bridged, ..
        } => {
            let mut entity = SceneEntity::new(at, PLATFORM, "assumed branches".into());
            entity.lines = assumed
                .iter()
                .map(|rod| rod_line(rod, ASSUMED_BRANCH))
                .chain(bridged.iter().map(|rod| rod_line(rod, BRIDGED_BRANCH)))
                .collect();
            entity
        }
        _ => return None,
    };
    Some(SceneUpdate {
        deletions: Vec::new(),
        entities: vec![entity],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_perceived_plant_is_one_entity_with_a_cube_per_cell() {
        let rig = Rig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/rig.toml")).unwrap();
        let event = Event::Plant {
            at: 2.0,
            cell: 0.01,
            centres: vec![[0.9, 0.2, 0.4], [0.9, 0.2, 0.41]],
            update: Ok(Default::default()),
        };
        let scene = scene_update(&rig, &event, 2.0).expect("the plant is drawn");
        let [entity] = &scene.entities[..] else {
            panic!("one entity: {scene:?}")
        };
        assert_eq!(entity.id, "perceived plant");
        assert_eq!(entity.cubes.len(), 2);
        let cube = &entity.cubes[1];
        assert_eq!((cube.size.x, cube.size.z), (0.01, 0.01));
        assert!((cube.pose.position.z - 0.41).abs() < 1e-6);
    }

    #[test]
    fn assumed_branches_are_one_entity_with_a_line_as_thick_as_each_rod() {
        let rig = Rig::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/rig.toml")).unwrap();
        let rod = |x: f64, radius: f64| PlantObstacle {
            from: Point3::new(x, 0.2, 0.5),
            to: Point3::new(x + 0.04, 0.2, 0.5),
            radius,
        };
        let event = Event::Branches {
            at: 3.0,
            assumed: vec![rod(0.9, 0.007)],
            bridged: vec![rod(1.0, 0.007), rod(1.1, 0.005)],
        };
        let scene = scene_update(&rig, &event, 3.0).expect("the branches are drawn");
        let [entity] = &scene.entities[..] else {
            panic!("one entity: {scene:?}")
        };
        assert_eq!(entity.id, "assumed branches");
        assert_eq!(entity.lines.len(), 3);
        let last = &entity.lines[2];
        assert!(!last.scale_invariant);
        assert!((last.thickness - 0.010).abs() < 1e-12);
        assert!((last.points[1].x - 1.14).abs() < 1e-12);
        // None assumed: the entity is still written, empty, so Foxglove clears the old rods.
        let cleared = Event::Branches {
            at: 4.0,
            assumed: Vec::new(),
            bridged: Vec::new(),
        };
        let scene = scene_update(&rig, &cleared, 4.0).expect("an empty update is written");
        assert!(scene.entities[0].lines.is_empty());
    }
}
