//! The console's updates in Foxglove's well-known schemas (the SDK's `foxglove::messages`),
//! recorded beside VADER's own channels so that a session opens in Foxglove's 3D panel: every
//! frame of the platform, the arms' links and the cameras on `/tf`; the arms themselves as
//! primitives locked to their link frames; each arm's joints; each look's point clouds; and
//! what the harvester thinks (fitted superellipsoids, grasp and cut candidates, planned tool
//! paths, the perceived plant, the branches assumed with it, the dividing wall), one entity per
//! kind with a stable id, replaced as it changes and deleted when its cycle ends.

use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive, FrameTransform, FrameTransforms,
    JointState, JointStates, KeyValuePair, LinePrimitive, PackedElementField, Point3 as FoxPoint,
    PointCloud, Pose, Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, SpherePrimitive,
    TriangleListPrimitive, Vector3 as FoxVector, line_primitive, packed_element_field,
    scene_entity_deletion,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use vader_core::grasp::ToolRole;
use vader_core::harvest::{Event, PlantObstacle, View};
use vader_core::mesh::world::link_material;
use vader_core::mesh::{Material, MeshBuilder};
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE};
use vader_core::record::messages::timestamp;
use vader_core::robot::{Rig, Shape};

use vader_ui::flow::LiveSample;

/// The row's frame: the platform drives along its y axis.
pub const ROW: &str = "row";
/// The platform's frame, which everything else is given in.
pub const PLATFORM: &str = "platform";
/// Planned tool paths are sampled this often, s.
const PATH_STEP: f64 = 0.05;

/// The scene entities of a harvest cycle, deleted when it ends.
const CYCLE_ENTITIES: [&str; 4] = ["candidates/gripper", "candidates/cutter", "plan", "wall"];

const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

const FITTED: Color = rgba(0.95, 0.55, 0.1, 0.6);
/// The perceived plant's cells: cyan, as in the console's 3D view.
const PERCEIVED_PLANT: Color = rgba(0.2, 0.85, 0.95, 0.5);
/// The branches assumed at peduncle tops: paler than the cells back into the row, deeper where
/// bridged to them, as in the console's 3D view.
const ASSUMED_BRANCH: Color = rgba(0.6, 0.95, 1.0, 0.6);
const BRIDGED_BRANCH: Color = rgba(0.1, 0.55, 0.9, 0.6);
const PLANNED_PATH: Color = rgba(0.4, 0.8, 1.0, 1.0);
/// The dividing wall: translucent, so both arms show through it.
const WALL: Color = rgba(0.85, 0.85, 0.9, 0.25);

/// A point or position, m.
fn point(p: &Point3<f64>) -> FoxPoint {
    FoxPoint {
        x: p.x,
        y: p.y,
        z: p.z,
    }
}

/// Foxglove's pose of `iso`.
fn pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    Pose {
        position: Some(FoxVector {
            x: t.x,
            y: t.y,
            z: t.z,
        }),
        orientation: Some(quaternion(&iso.rotation)),
    }
}

fn quaternion(q: &UnitQuaternion<f64>) -> Quaternion {
    Quaternion {
        x: q.i,
        y: q.j,
        z: q.k,
        w: q.w,
    }
}

fn size(x: f64, y: f64, z: f64) -> Option<FoxVector> {
    Some(FoxVector { x, y, z })
}

fn frame(at: f64, parent: &str, child: &str, iso: &Isometry3<f64>) -> FrameTransform {
    let t = iso.translation.vector;
    FrameTransform {
        timestamp: Some(timestamp(at)),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: size(t.x, t.y, t.z),
        rotation: Some(quaternion(&iso.rotation)),
    }
}

fn metadata(pairs: &[(&str, String)]) -> Vec<KeyValuePair> {
    pairs
        .iter()
        .map(|(key, value)| KeyValuePair {
            key: (*key).into(),
            value: value.clone(),
        })
        .collect()
}

/// An empty entity `id` in `frame_id` at `at` s, shown until replaced or deleted.
fn entity(at: f64, frame_id: &str, id: &str, kind: &str) -> SceneEntity {
    SceneEntity {
        timestamp: Some(timestamp(at)),
        frame_id: frame_id.into(),
        id: id.into(),
        metadata: metadata(&[("kind", kind.into())]),
        ..SceneEntity::default()
    }
}

/// The frame of link `link` of arm `arm` on `/tf`.
pub fn link_frame(arm: &str, link: &str) -> String {
    format!("{arm}/{link}")
}

/// The platform in the row, each arm's base, every link and tool centre point, at `at` s.
pub fn transforms(rig: &Rig, sample: &LiveSample, at: f64) -> FrameTransforms {
    let platform = Isometry3::translation(0.0, sample.platform.position, 0.0);
    let mut transforms = vec![frame(at, ROW, PLATFORM, &platform)];
    for (arm, status) in rig.arms.iter().zip(&sample.arms) {
        transforms.push(frame(
            at,
            PLATFORM,
            &format!("{}/base", arm.name),
            &arm.mount,
        ));
        for (link, pose) in arm.model.links().iter().zip(arm.link_poses(&status.joints)) {
            transforms.push(frame(
                at,
                PLATFORM,
                &link_frame(&arm.name, &link.name),
                &pose,
            ));
        }
        let tcp = arm.tcp_pose(&status.joints);
        transforms.push(frame(at, PLATFORM, &format!("{}/tcp", arm.name), &tcp));
    }
    FrameTransforms { transforms }
}

/// Each arm's joints (`joint1`..`joint7`, rad) at `at` s, with the arm's name.
pub fn joint_states<'a>(
    rig: &'a Rig,
    sample: &'a LiveSample,
    at: f64,
) -> impl Iterator<Item = (&'a str, JointStates)> + 'a {
    rig.arms.iter().zip(&sample.arms).map(move |(arm, status)| {
        let joints = status
            .joints
            .iter()
            .enumerate()
            .map(|(i, q)| JointState {
                name: format!("joint{}", i + 1),
                position: Some(*q),
                ..JointState::default()
            })
            .collect();
        let states = JointStates {
            timestamp: Some(timestamp(at)),
            joints,
        };
        (arm.name.as_str(), states)
    })
}

/// Both arms at `at` s: one entity per link (id and frame `<arm>/<link>`), its visual shapes
/// as primitives locked to the link's frame, coloured as in the console.
pub fn robot(rig: &Rig, at: f64) -> SceneUpdate {
    let mut entities = Vec::new();
    for (a, arm) in rig.arms.iter().enumerate() {
        for link in arm.model.links().iter().filter(|l| !l.visual.is_empty()) {
            let id = link_frame(&arm.name, &link.name);
            let [r, g, b] = link_material(rig, a, &link.name).colour.map(f64::from);
            let colour = Some(rgba(r, g, b, 1.0));
            let mut e = entity(at, &id, &id, "link");
            e.frame_locked = true;
            e.metadata.extend(metadata(&[
                ("arm", arm.name.clone()),
                ("link", link.name.clone()),
            ]));
            for visual in &link.visual {
                add_shape(&mut e, &visual.origin, &visual.shape, colour);
            }
            entities.push(e);
        }
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// `shape` at `origin` as Foxglove primitives: a capsule is a cylinder with a sphere at each
/// end (Foxglove has no capsule).
fn add_shape(e: &mut SceneEntity, origin: &Isometry3<f64>, shape: &Shape, color: Option<Color>) {
    let sphere = |at: &Isometry3<f64>, radius: f64| SpherePrimitive {
        pose: Some(pose(at)),
        size: size(2.0 * radius, 2.0 * radius, 2.0 * radius),
        color,
    };
    match *shape {
        Shape::Capsule {
            radius,
            half_length,
        } => {
            e.cylinders
                .push(cylinder(origin, radius, half_length, color));
            for end in [-half_length, half_length] {
                e.spheres
                    .push(sphere(&(origin * Translation3::new(0.0, 0.0, end)), radius));
            }
        }
        Shape::Cylinder {
            radius,
            half_length,
        } => e
            .cylinders
            .push(cylinder(origin, radius, half_length, color)),
        Shape::Cuboid { half_extents: h } => e.cubes.push(CubePrimitive {
            pose: Some(pose(origin)),
            size: size(2.0 * h.x, 2.0 * h.y, 2.0 * h.z),
            color,
        }),
        Shape::Sphere { radius } => e.spheres.push(sphere(origin, radius)),
    }
}

/// A cylinder on `at`'s z axis.
fn cylinder(
    at: &Isometry3<f64>,
    radius: f64,
    half_length: f64,
    color: Option<Color>,
) -> CylinderPrimitive {
    CylinderPrimitive {
        pose: Some(pose(at)),
        size: size(2.0 * radius, 2.0 * radius, 2.0 * half_length),
        bottom_scale: 1.0,
        top_scale: 1.0,
        color,
    }
}

/// A rod as a line of its diameter in metres (not scale invariant), so the 3D panel shows how
/// much room it takes.
fn rod_line(rod: &PlantObstacle, color: Color) -> LinePrimitive {
    LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        pose: Some(pose(&Isometry3::identity())),
        thickness: rod.radius * 2.0,
        scale_invariant: false,
        points: vec![point(&rod.from), point(&rod.to)],
        color: Some(color),
        ..LinePrimitive::default()
    }
}

/// The camera of `view` where it took the frame, at `at` s.
pub fn camera_transform(view: &View, at: f64) -> FrameTransforms {
    FrameTransforms {
        transforms: vec![frame(at, PLATFORM, &view.camera, &view.frame.camera_pose)],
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
    use packed_element_field::NumericType;
    let field = |name: &str, offset, kind: NumericType| PackedElementField {
        name: name.into(),
        offset,
        r#type: kind as i32,
    };
    Some(PointCloud {
        timestamp: Some(timestamp(at)),
        frame_id: PLATFORM.into(),
        pose: Some(pose(&Isometry3::identity())),
        point_stride: 13,
        fields: vec![
            field("x", 0, NumericType::Float32),
            field("y", 4, NumericType::Float32),
            field("z", 8, NumericType::Float32),
            field("class", 12, NumericType::Uint8),
        ],
        data: data.into(),
    })
}

/// What `event` changes in the harvester's picture, at `at` s: a look's fitted
/// superellipsoids, a tool's candidates (with the wall where it stood), a plan's tool paths,
/// the perceived plant, the assumed branches; a cycle's end deletes its candidates, plan and
/// wall. `None` for other events.
pub fn scene_update(rig: &Rig, event: &Event, at: f64) -> Option<SceneUpdate> {
    let delete = |id: &str| SceneEntityDeletion {
        timestamp: Some(timestamp(at)),
        r#type: scene_entity_deletion::Type::MatchingId as i32,
        id: id.into(),
    };
    let mut entities = Vec::new();
    let mut deletions = Vec::new();
    match event {
        Event::Perceived { estimates, .. } => {
            let mut e = entity(at, PLATFORM, "estimates", "fitted superellipsoids");
            e.metadata
                .extend(metadata(&[("peppers", estimates.len().to_string())]));
            e.triangles = estimates
                .iter()
                .filter_map(|e| e.fitted.as_ref())
                .map(|(shape, fitted)| {
                    let mut mesh = MeshBuilder::new();
                    let material = Material::new([1.0; 3], vader_core::hal::PixelClass::Pepper);
                    mesh.add_superellipsoid(&Isometry3::identity(), shape, &material);
                    TriangleListPrimitive {
                        pose: Some(pose(fitted)),
                        points: mesh
                            .vertices
                            .iter()
                            .map(|v| {
                                let [x, y, z] = v.position.map(f64::from);
                                FoxPoint { x, y, z }
                            })
                            .collect(),
                        color: Some(FITTED),
                        indices: mesh.indices,
                        ..TriangleListPrimitive::default()
                    }
                })
                .collect();
            entities.push(e);
        }
        Event::Candidates {
            role,
            candidates,
            chosen,
            wall,
            ..
        } => {
            let name = match role {
                ToolRole::Gripper => "gripper",
                ToolRole::Cutter => "cutter",
            };
            let mut e = entity(at, PLATFORM, &format!("candidates/{name}"), "candidates");
            e.metadata.extend(metadata(&[
                ("tool", name.into()),
                ("candidates", candidates.len().to_string()),
                ("chosen", chosen.map_or("none".into(), |c| c.to_string())),
            ]));
            // Arrows point along x; a tool approaches along its target's z.
            let along_z =
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2);
            e.arrows = candidates
                .iter()
                .map(|c| &c.target)
                .enumerate()
                .map(|(i, target)| {
                    let picked = *chosen == Some(i);
                    ArrowPrimitive {
                        pose: Some(pose(
                            &(target * Isometry3::from_parts(Default::default(), along_z)),
                        )),
                        shaft_length: 0.04,
                        shaft_diameter: 0.003,
                        head_length: 0.012,
                        head_diameter: 0.008,
                        color: Some(rgba(
                            0.3,
                            if picked { 1.0 } else { 0.6 },
                            1.0,
                            if picked { 1.0 } else { 0.4 },
                        )),
                    }
                })
                .collect();
            entities.push(e);
            match wall {
                Some(y) => {
                    let w = &rig.config.wall;
                    let mut e = entity(at, PLATFORM, "wall", "dividing wall");
                    e.cubes.push(CubePrimitive {
                        pose: Some(pose(&Isometry3::from(w.centre(*y).coords))),
                        size: size(w.size[0], w.size[1], w.size[2]),
                        color: Some(WALL),
                    });
                    entities.push(e);
                }
                None => deletions.push(delete("wall")),
            }
        }
        Event::Planned { schedule, what, .. } => {
            let mut e = entity(at, PLATFORM, "plan", "planned tool paths");
            e.metadata.extend(metadata(&[("what", what.clone())]));
            e.lines = schedule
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
                            point(&Point3::from(p.vector))
                        })
                        .collect();
                    Some(LinePrimitive {
                        r#type: line_primitive::Type::LineStrip as i32,
                        pose: Some(pose(&Isometry3::identity())),
                        thickness: 3.0,
                        scale_invariant: true,
                        points,
                        color: Some(PLANNED_PATH),
                        ..LinePrimitive::default()
                    })
                })
                .collect();
            entities.push(e);
        }
        Event::Plant {
            cell,
            centres,
            stems,
            ..
        } => {
            let mut e = entity(at, PLATFORM, "perceived plant", "perceived plant");
            e.metadata.extend(metadata(&[
                ("cells", centres.len().to_string()),
                ("cell_m", cell.to_string()),
            ]));
            e.cubes = centres
                .iter()
                .map(|c| CubePrimitive {
                    pose: Some(pose(&Isometry3::translation(
                        c[0].into(),
                        c[1].into(),
                        c[2].into(),
                    ))),
                    size: size(*cell, *cell, *cell),
                    color: Some(PERCEIVED_PLANT),
                })
                .collect();
            e.lines = stems.iter().map(|s| rod_line(s, PERCEIVED_PLANT)).collect();
            entities.push(e);
        }
        Event::Branches {
            assumed, bridged, ..
        } => {
            let mut e = entity(at, PLATFORM, "assumed branches", "assumed branches");
            e.lines = assumed
                .iter()
                .map(|rod| rod_line(rod, ASSUMED_BRANCH))
                .chain(bridged.iter().map(|rod| rod_line(rod, BRIDGED_BRANCH)))
                .collect();
            entities.push(e);
        }
        Event::Cycle(_) => deletions.extend(CYCLE_ENTITIES.map(delete)),
        _ => return None,
    }
    Some(SceneUpdate {
        deletions,
        entities,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_perceived_plant_is_one_entity_with_a_cube_per_cell() {
        let rig = vader_testkit::rig();
        let event = Event::Plant {
            at: 2.0,
            cell: 0.01,
            centres: vec![[0.9, 0.2, 0.4], [0.9, 0.2, 0.41]],
            stems: Vec::new(),
            update: Ok(Default::default()),
        };
        let scene = scene_update(&rig, &event, 2.0).expect("the plant is drawn");
        let [entity] = &scene.entities[..] else {
            panic!("one entity: {scene:?}")
        };
        assert_eq!(entity.id, "perceived plant");
        assert_eq!(entity.cubes.len(), 2);
        let cube = &entity.cubes[1];
        let size = cube.size.unwrap();
        assert_eq!((size.x, size.z), (0.01, 0.01));
        assert!((cube.pose.unwrap().position.unwrap().z - 0.41).abs() < 1e-6);
    }

    #[test]
    fn assumed_branches_are_one_entity_with_a_line_as_thick_as_each_rod() {
        let rig = vader_testkit::rig();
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
