//! The 3D view: the rig at its live joint positions, the plant row, the fused point clouds,
//! every fitted superellipsoid with its frame, the target, both arms' planned tool paths with
//! time ticks, the dividing wall and the workspace box. Orbit (drag), pan (right or middle
//! drag, or shift-drag), zoom (scroll), reset and preset views.

use std::sync::Arc;

use nalgebra::{Isometry3, Matrix4, Perspective3, Point3, Vector3};
use vader_core::hal::PixelClass;
use vader_core::harvest::{Approval, PlantObstacle};
use vader_core::mesh::world::{link_material, pepper_mesh, static_mesh};
use vader_core::mesh::{Material, MeshBuilder};
use vader_core::perception::pose::PepperEstimate;
use vader_core::perception::segmentation::{FRUIT, PEDUNCLE};
use vader_core::robot::{Joints, Rig};
use vader_core::teleop::Engagement;

use crate::model::ConsoleModel;
use crate::render::{ColourVertex, Frame, Instance, Meshes, Overlay, SceneCallback};

/// A preset view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// From behind the platform, as an operator standing there sees it.
    Operator,
    /// From above.
    Top,
    /// Along the row.
    Side,
}

impl Preset {
    /// Every preset, in the toolbar's order.
    pub const ALL: [Preset; 3] = [Preset::Operator, Preset::Top, Preset::Side];

    /// The button's label.
    pub fn label(&self) -> &'static str {
        match self {
            Preset::Operator => "Operator",
            Preset::Top => "Top",
            Preset::Side => "Side",
        }
    }
}

/// An orbiting camera around a target point, platform frame (z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCamera {
    /// The point looked at, m.
    pub target: Point3<f64>,
    /// Azimuth about z from +x, rad.
    pub yaw: f64,
    /// Elevation above the xy plane, rad.
    pub pitch: f64,
    /// Distance from the target, m.
    pub distance: f64,
}

const FOV_Y: f64 = 0.8;

impl OrbitCamera {
    /// The camera of `preset` for `rig`: looking at the workspace's centre.
    pub fn preset(rig: &Rig, preset: Preset) -> Self {
        let w = &rig.config.workspace;
        let centre = Point3::from((Vector3::from(w.min) + Vector3::from(w.max)) / 2.0);
        // Between the arms' bases and the row, so both arms and the plants fill the view.
        let target = Point3::new(centre.x * 0.75, centre.y, centre.z);
        let (yaw, pitch, distance) = match preset {
            // Over the operator's shoulder, standing on the platform's far corner.
            Preset::Operator => (std::f64::consts::PI + 0.58, 0.64, 1.95),
            Preset::Top => (std::f64::consts::PI, 1.5, 2.3),
            Preset::Side => (-std::f64::consts::FRAC_PI_2, 0.2, 2.2),
        };
        OrbitCamera {
            target,
            yaw,
            pitch,
            distance,
        }
    }

    /// The eye position, m.
    pub fn eye(&self) -> Point3<f64> {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + Vector3::new(cp * cy, cp * sy, sp) * self.distance
    }

    /// Platform frame to clip space for a view of `aspect` (width over height).
    pub fn view_projection(&self, aspect: f64) -> Matrix4<f64> {
        let view = Isometry3::look_at_rh(&self.eye(), &self.target, &Vector3::z());
        // wgpu's clip depth is 0..1; nalgebra's perspective gives -1..1.
        let gl = Perspective3::new(aspect.max(1e-3), FOV_Y, 0.02, 50.0).to_homogeneous();
        let depth = Matrix4::new(
            1.0, 0.0, 0.0, 0.0, //
            0.0, 1.0, 0.0, 0.0, //
            0.0, 0.0, 0.5, 0.5, //
            0.0, 0.0, 0.0, 1.0,
        );
        depth * gl * view.to_homogeneous()
    }

    /// Orbits by a drag of `dx`, `dy` points.
    pub fn orbit(&mut self, dx: f64, dy: f64) {
        self.yaw -= dx * 0.008;
        self.pitch = (self.pitch + dy * 0.008).clamp(-1.5, 1.55);
    }

    /// Pans the target by a drag of `dx`, `dy` points.
    pub fn pan(&mut self, dx: f64, dy: f64) {
        let forward = (self.target - self.eye()).normalize();
        let right = forward.cross(&Vector3::z()).normalize();
        let up = right.cross(&forward);
        let scale = self.distance * 0.0015;
        self.target += (-right * dx + up * dy) * scale;
    }

    /// Zooms by a scroll of `delta` points.
    pub fn zoom(&mut self, delta: f64) {
        self.distance = (self.distance * (-delta * 0.002).exp()).clamp(0.2, 20.0);
    }
}

/// What the view draws besides the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Layers {
    /// The plant row and the simulated peppers.
    pub plants: bool,
    /// Point clouds of the latest look.
    pub clouds: bool,
    /// Fitted superellipsoids and estimate frames.
    pub estimates: bool,
    /// Planned tool paths.
    pub plans: bool,
    /// The wall and the workspace box.
    pub bounds: bool,
    /// The perceived plant's cells and the branches assumed with them (what the planner
    /// avoids).
    pub perceived: bool,
}

impl Default for Layers {
    fn default() -> Self {
        Layers {
            plants: true,
            clouds: true,
            estimates: true,
            plans: true,
            bounds: true,
            perceived: true,
        }
    }
}

/// A ghost arm: its links' poses and its tint.
type Ghost = (Vec<Isometry3<f64>>, [f32; 4]);

/// The tint of a ghost arm where a pending plan ends.
const PLAN_GHOST: [f32; 4] = [0.6, 0.85, 1.0, 0.3];
/// The tint of a ghost arm where its GELLO leader is, while the arm is not following it yet.
const LEADER_GHOST: [f32; 4] = [1.0, 0.75, 0.3, 0.35];

/// Where arm `arm`'s leader is (the follower's joints plus the mismatch), while the arm is
/// taken over and not yet following it.
fn leader_pose(model: &ConsoleModel, arm: usize, joints: &Joints) -> Option<Joints> {
    let teleop = model.teleop.as_ref().filter(|t| t.enabled)?;
    let standing = teleop.arms.get(arm)?;
    match standing.engagement {
        Engagement::Misaligned { .. } | Engagement::Converging | Engagement::Blocked(_) => {
            Some(joints + Joints::from_column_slice(&standing.mismatch))
        }
        _ => None,
    }
}

/// What an object's pose follows.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mover {
    Fixed,
    Link {
        arm: usize,
        link: usize,
    },
    /// The arm's link where the shown plan ends.
    Ghost {
        arm: usize,
        link: usize,
    },
    Pepper(usize),
    Fitted(Isometry3<f64>),
}

/// The view's state kept between frames: the camera, the layers, and the geometry built for
/// the model's latest revision.
pub struct SceneView {
    /// The 3D view's orbit camera.
    pub camera: OrbitCamera,
    /// What is drawn.
    pub layers: Layers,
    meshes: Arc<Meshes>,
    movers: Vec<Mover>,
    overlay: Arc<Overlay>,
    built: Option<(u64, Layers)>,
}

const PLAN_COLOURS: [[f32; 3]; 2] = [[0.1, 0.6, 1.0], [1.0, 0.45, 0.1]];
/// The gripper's and the cutter's candidates (the chosen one white, with its frame).
const CANDIDATE_COLOURS: [[f32; 3]; 2] = [[0.35, 0.55, 0.8], [0.8, 0.5, 0.3]];
const FITTED: [f32; 3] = [0.95, 0.8, 0.2];
const TARGET: [f32; 3] = [1.0, 0.1, 0.9];
/// The perceived plant's cells: cyan, apart from the true plant's greens and browns.
const PERCEIVED_PLANT: [f32; 3] = [0.2, 0.85, 0.95];
/// The branches assumed at peduncle tops: pale cyan for those back into the row, deeper for
/// those bridged to the map, both of the perceived plant's family.
const ASSUMED_BRANCH: [f32; 3] = [0.6, 0.95, 1.0];
const BRIDGED_BRANCH: [f32; 3] = [0.1, 0.55, 0.9];
/// The stems fitted to the perceived plant's cells.
const FITTED_STEM: [f32; 3] = [1.0, 0.75, 0.2];

impl SceneView {
    /// The view of `rig` from the operator's preset.
    pub fn new(rig: &Rig) -> Self {
        SceneView {
            camera: OrbitCamera::preset(rig, Preset::Operator),
            layers: Layers::default(),
            meshes: Arc::new(Meshes::default()),
            movers: Vec::new(),
            overlay: Arc::new(Overlay::default()),
            built: None,
        }
    }

    /// Rebuilds the geometry when the model or the layers changed since the last build.
    fn rebuild(&mut self, model: &ConsoleModel) {
        let key = (model.revision, self.layers);
        if self.built == Some(key) {
            return;
        }
        let revision = self.built.map_or(0, |(r, _)| r) + 1;
        let (meshes, movers) = build_meshes(model, self.layers, revision);
        self.meshes = Arc::new(meshes);
        self.movers = movers;
        self.overlay = Arc::new(build_overlay(model, self.layers, revision));
        self.built = Some(key);
    }

    /// Draws the view into `ui`'s remaining space and handles the camera controls.
    pub fn show(&mut self, ui: &mut egui::Ui, model: &ConsoleModel) {
        // Wrapped: on a narrow view the layer toggles go on a second line rather than off screen.
        ui.horizontal_wrapped(|ui| {
            for preset in Preset::ALL {
                if ui.button(preset.label()).clicked() {
                    self.camera = OrbitCamera::preset(&model.rig, preset);
                }
            }
            if ui
                .button("Reset")
                .on_hover_text("back to the operator's view")
                .clicked()
            {
                self.camera = OrbitCamera::preset(&model.rig, Preset::Operator);
            }
            ui.separator();
            ui.checkbox(&mut self.layers.plants, "Plants");
            ui.checkbox(&mut self.layers.clouds, "Clouds");
            ui.checkbox(&mut self.layers.estimates, "Estimates");
            ui.checkbox(&mut self.layers.plans, "Plans");
            ui.checkbox(&mut self.layers.bounds, "Wall and workspace");
            ui.checkbox(&mut self.layers.perceived, "Perceived plant");
        });
        let (rect, response) =
            ui.allocate_exact_size(ui.available_size(), egui::Sense::click_and_drag());
        let drag = response.drag_delta();
        let pan = response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
            || (response.dragged_by(egui::PointerButton::Primary)
                && ui.input(|i| i.modifiers.shift));
        if pan {
            self.camera.pan(drag.x as f64, drag.y as f64);
        } else if response.dragged_by(egui::PointerButton::Primary) {
            self.camera.orbit(drag.x as f64, drag.y as f64);
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.zoom(scroll as f64);
            }
        }
        self.rebuild(model);
        let aspect = (rect.width() / rect.height().max(1.0)) as f64;
        let eye = self.camera.eye();
        let frame = Frame {
            view_projection: self.camera.view_projection(aspect).cast::<f32>(),
            eye: eye.cast::<f32>(),
            point_size: 3.0,
            meshes: self.meshes.clone(),
            instances: self.instances(model),
            overlay: self.overlay.clone(),
            background: [0.045, 0.05, 0.06],
            rect_points: [rect.width(), rect.height()],
        };
        ui.painter().add(egui_wgpu::Callback::new_paint_callback(
            rect,
            SceneCallback::new(frame),
        ));
        self.label_ticks(ui, rect, model, aspect);
    }

    /// Every object's pose and tint now.
    fn instances(&self, model: &ConsoleModel) -> Vec<Instance> {
        let live = model.live.as_ref();
        let joints: Vec<_> = match live {
            Some(l) => l.arms.iter().map(|a| a.joints).collect(),
            None => model.rig.homes(),
        };
        let links: Vec<Vec<Isometry3<f64>>> = model
            .rig
            .arms
            .iter()
            .zip(&joints)
            .map(|(arm, q)| arm.link_poses(q))
            .collect();
        let solid = [1.0, 1.0, 1.0, 1.0];
        // Where each arm's shown plan ends (hidden for arms the plan does not move); while a
        // leader is not yet followed, where the leader is instead.
        let ghosts: Vec<Option<Ghost>> = (0..model.rig.arms.len())
            .map(|arm| {
                if let Some(leader) = leader_pose(model, arm, &joints[arm]) {
                    return Some((model.rig.arms[arm].link_poses(&leader), LEADER_GHOST));
                }
                let plan = model.plan.as_ref()?;
                let pending = model.awaiting == Some(Approval::Plan)
                    || model.now() < plan.at + plan.schedule.duration();
                if !pending {
                    return None;
                }
                let last = plan
                    .schedule
                    .motions
                    .iter()
                    .filter(|m| m.arm == arm)
                    .max_by(|a, b| a.start.total_cmp(&b.start))?;
                let poses = model.rig.arms[arm].link_poses(&last.trajectory.end());
                Some((poses, PLAN_GHOST))
            })
            .collect();
        self.movers
            .iter()
            .map(|m| match *m {
                Mover::Fixed => Instance::new(&Isometry3::identity(), solid),
                Mover::Link { arm, link } => Instance::new(&links[arm][link], solid),
                Mover::Ghost { arm, link } => match &ghosts[arm] {
                    Some((poses, tint)) => Instance::new(&poses[link], *tint),
                    None => Instance::new(&Isometry3::identity(), [0.0; 4]),
                },
                Mover::Pepper(i) => {
                    let pose = live
                        .and_then(|l| l.peppers.get(i).copied())
                        .or_else(|| model.scene.as_ref().map(|s| s.peppers[i].pose))
                        .unwrap_or_else(Isometry3::identity);
                    Instance::new(&pose, solid)
                }
                Mover::Fitted(pose) => Instance::new(&pose, [1.0, 1.0, 1.0, 0.45]),
            })
            .collect()
    }

    /// Time labels at each full second of the shown plan's tool paths.
    fn label_ticks(&self, ui: &egui::Ui, rect: egui::Rect, model: &ConsoleModel, aspect: f64) {
        let (Some(plan), true) = (&model.plan, self.layers.plans) else {
            return;
        };
        let vp = self.camera.view_projection(aspect);
        let painter = ui.painter_at(rect);
        for motion in &plan.schedule.motions {
            let arm = &model.rig.arms[motion.arm];
            let duration = motion.trajectory.duration();
            let mut t = 1.0;
            while t < duration {
                let p = arm
                    .tcp_pose(&motion.trajectory.sample(t).0)
                    .translation
                    .vector;
                let clip = vp * p.push(1.0);
                if clip.w > 0.0 {
                    let ndc = clip.xy() / clip.w;
                    let pos = egui::pos2(
                        rect.left() + (ndc.x as f32 + 1.0) * 0.5 * rect.width(),
                        rect.top() + (1.0 - ndc.y as f32) * 0.5 * rect.height(),
                    );
                    painter.text(
                        pos + egui::vec2(4.0, -4.0),
                        egui::Align2::LEFT_BOTTOM,
                        format!("{:.0} s", motion.start + t),
                        egui::FontId::proportional(11.0),
                        egui::Color32::from_gray(200),
                    );
                }
                t += 1.0;
            }
        }
    }
}

fn build_meshes(model: &ConsoleModel, layers: Layers, revision: u64) -> (Meshes, Vec<Mover>) {
    let rig = &model.rig;
    let mut meshes = Meshes {
        revision,
        ..Meshes::default()
    };
    let mut movers = Vec::new();
    let mut add = |mesh: &MeshBuilder, mover: Mover, meshes: &mut Meshes| {
        meshes.add(mesh);
        movers.push(mover);
    };
    match (&model.scene, layers.plants) {
        (Some(scene), true) => {
            add(&static_mesh(rig, scene), Mover::Fixed, &mut meshes);
            for i in 0..scene.peppers.len() {
                add(&pepper_mesh(scene, i), Mover::Pepper(i), &mut meshes);
            }
        }
        _ => add(&static_mesh(rig, &empty_scene()), Mover::Fixed, &mut meshes),
    }
    for (a, arm) in rig.arms.iter().enumerate() {
        for (l, link) in arm.model.links().iter().enumerate() {
            if link.visual.is_empty() {
                continue;
            }
            let material = link_material(rig, a, &link.name);
            let mut mesh = MeshBuilder::new();
            for v in &link.visual {
                mesh.add_shape(&v.origin, &v.shape, &material);
            }
            add(&mesh, Mover::Link { arm: a, link: l }, &mut meshes);
            if layers.plans {
                add(&mesh, Mover::Ghost { arm: a, link: l }, &mut meshes);
            }
        }
    }
    if layers.estimates {
        let material = Material::new(FITTED, PixelClass::Pepper);
        for e in estimates(model) {
            if let Some((shape, pose)) = &e.fitted {
                let mut mesh = MeshBuilder::new();
                mesh.add_superellipsoid(&Isometry3::identity(), shape, &material);
                add(&mesh, Mover::Fitted(*pose), &mut meshes);
            }
        }
    }
    (meshes, movers)
}

/// A scene with nothing in it, for drawing the rig alone.
fn empty_scene() -> vader_core::scene::Scene {
    vader_core::scene::Scene {
        seed: 0,
        config: Default::default(),
        stems: Vec::new(),
        branches: Vec::new(),
        leaves: Vec::new(),
        peppers: Vec::new(),
    }
}

/// The latest look's estimates and the target's.
fn estimates(model: &ConsoleModel) -> impl Iterator<Item = &PepperEstimate> {
    model
        .look
        .iter()
        .flat_map(|l| l.estimates.iter())
        .chain(model.target.iter())
}

fn line(lines: &mut Vec<ColourVertex>, a: Point3<f64>, b: Point3<f64>, colour: [f32; 3]) {
    lines.push(ColourVertex::new(&a, colour));
    lines.push(ColourVertex::new(&b, colour));
}

fn box_edges(lines: &mut Vec<ColourVertex>, min: [f64; 3], max: [f64; 3], colour: [f32; 3]) {
    let corner = |i: usize| {
        Point3::new(
            if i & 1 == 0 { min[0] } else { max[0] },
            if i & 2 == 0 { min[1] } else { max[1] },
            if i & 4 == 0 { min[2] } else { max[2] },
        )
    };
    for i in 0..8 {
        for bit in [1, 2, 4] {
            if i & bit == 0 {
                line(lines, corner(i), corner(i | bit), colour);
            }
        }
    }
}

/// A capsule as wire: four lines along its side and a ring round each end of its axis.
fn capsule_outline(lines: &mut Vec<ColourVertex>, rod: &PlantObstacle, colour: [f32; 3]) {
    let Some(axis) = (rod.to - rod.from).try_normalize(1e-9) else {
        return;
    };
    let (u, v) = across(&axis);
    let at = |centre: Point3<f64>, a: f64| centre + (u * a.cos() + v * a.sin()) * rod.radius;
    let quarter = std::f64::consts::FRAC_PI_2;
    for k in 0..4 {
        let a = k as f64 * quarter;
        line(lines, at(rod.from, a), at(rod.to, a), colour);
    }
    for end in [rod.from, rod.to] {
        for k in 0..16 {
            let a = k as f64 / 16.0 * std::f64::consts::TAU;
            let b = (k + 1) as f64 / 16.0 * std::f64::consts::TAU;
            line(lines, at(end, a), at(end, b), colour);
        }
    }
}

/// A frame's axes: x red, y green, z blue.
fn triad(lines: &mut Vec<ColourVertex>, pose: &Isometry3<f64>, length: f64) {
    let o = Point3::from(pose.translation.vector);
    for (axis, colour) in [
        (Vector3::x(), [1.0, 0.2, 0.2]),
        (Vector3::y(), [0.2, 1.0, 0.2]),
        (Vector3::z(), [0.3, 0.5, 1.0]),
    ] {
        line(lines, o, o + pose.rotation * axis * length, colour);
    }
}

fn build_overlay(model: &ConsoleModel, layers: Layers, revision: u64) -> Overlay {
    let rig = &model.rig;
    let mut lines = Vec::new();
    let mut points = Vec::new();
    if layers.bounds {
        let w = &rig.config.workspace;
        box_edges(&mut lines, w.min, w.max, [0.9, 0.9, 0.3]);
        let wall = &rig.config.wall;
        let y = model
            .target
            .as_ref()
            .map_or((wall.y_min + wall.y_max) / 2.0, |t| t.centre.y);
        let c = wall.centre(y);
        let h = Vector3::from(wall.size) / 2.0;
        box_edges(
            &mut lines,
            [c.x - h.x, c.y - h.y, c.z - h.z],
            [c.x + h.x, c.y + h.y, c.z + h.z],
            [0.9, 0.3, 0.3],
        );
    }
    if layers.estimates {
        for e in estimates(model) {
            triad(&mut lines, &e.pose, 0.04);
            if let Some(cut) = e.cut_point {
                let s = 0.01;
                line(
                    &mut lines,
                    cut - Vector3::x() * s,
                    cut + Vector3::x() * s,
                    [0.2, 1.0, 0.4],
                );
                line(
                    &mut lines,
                    cut - Vector3::y() * s,
                    cut + Vector3::y() * s,
                    [0.2, 1.0, 0.4],
                );
            }
        }
        for (set, colour) in model.candidates.iter().zip(CANDIDATE_COLOURS) {
            let Some(set) = set else { continue };
            for (k, pose) in set.targets.iter().enumerate() {
                let tip = Point3::from(pose.translation.vector);
                let back = pose.rotation * Vector3::z() * -0.05;
                if set.chosen == Some(k) {
                    line(&mut lines, tip + back * 2.0, tip, [1.0, 1.0, 1.0]);
                    triad(&mut lines, pose, 0.03);
                } else {
                    line(&mut lines, tip + back, tip, colour);
                }
            }
        }
        if let Some(t) = &model.target {
            // A ring round the target, in the plane across its axis.
            let r = 0.06;
            let (u, v) = across(&t.axis);
            let ring: Vec<Point3<f64>> = (0..=32)
                .map(|k| {
                    let a = k as f64 / 32.0 * std::f64::consts::TAU;
                    t.centre + (u * a.cos() + v * a.sin()) * r
                })
                .collect();
            for pair in ring.windows(2) {
                line(&mut lines, pair[0], pair[1], TARGET);
            }
        }
    }
    if layers.plans
        && let Some(plan) = &model.plan
    {
        for motion in &plan.schedule.motions {
            let arm = &rig.arms[motion.arm];
            let colour = PLAN_COLOURS[motion.arm % PLAN_COLOURS.len()];
            let duration = motion.trajectory.duration();
            let steps = ((duration / 0.05).ceil() as usize).clamp(2, 2000);
            let path: Vec<Point3<f64>> = (0..=steps)
                .map(|k| {
                    let q = motion
                        .trajectory
                        .sample(duration * k as f64 / steps as f64)
                        .0;
                    Point3::from(arm.tcp_pose(&q).translation.vector)
                })
                .collect();
            for pair in path.windows(2) {
                line(&mut lines, pair[0], pair[1], colour);
            }
            // A tick across the path every half second.
            let mut t = 0.5;
            while t < duration {
                let pose = arm.tcp_pose(&motion.trajectory.sample(t).0);
                let p = Point3::from(pose.translation.vector);
                let side = pose.rotation * Vector3::x() * 0.012;
                line(&mut lines, p - side, p + side, [0.95, 0.95, 0.95]);
                t += 0.5;
            }
        }
    }
    if layers.perceived
        && let Some(plant) = &model.plant
    {
        let h = plant.cell / 2.0;
        for c in &plant.centres {
            let c = [c[0] as f64, c[1] as f64, c[2] as f64];
            box_edges(
                &mut lines,
                [c[0] - h, c[1] - h, c[2] - h],
                [c[0] + h, c[1] + h, c[2] + h],
                PERCEIVED_PLANT,
            );
        }
        for stem in &plant.stems {
            capsule_outline(&mut lines, stem, FITTED_STEM);
        }
    }
    if layers.perceived {
        let branches = &model.branches;
        let kinds = [
            (&branches.assumed, ASSUMED_BRANCH),
            (&branches.bridged, BRIDGED_BRANCH),
        ];
        for (rods, colour) in kinds {
            for rod in rods {
                capsule_outline(&mut lines, rod, colour);
            }
        }
    }
    if layers.clouds
        && let Some(look) = &model.look
    {
        for view in &look.views {
            cloud(&mut points, view);
        }
    }
    Overlay {
        revision,
        lines,
        points,
    }
}

/// Two unit vectors across `axis`.
fn across(axis: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if axis.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let u = axis.cross(&helper).normalize();
    (u, axis.cross(&u))
}

/// The fruit and peduncle pixels of `view` with depth, back-projected into the platform frame
/// (every second pixel each way).
fn cloud(points: &mut Vec<ColourVertex>, view: &vader_core::harvest::View) {
    let frame = &view.frame;
    let k = &frame.intrinsics;
    for d in &view.detections {
        let colour = match d.class {
            FRUIT => [0.95, 0.25, 0.15],
            PEDUNCLE => [0.2, 0.95, 0.35],
            _ => continue,
        };
        let r = &d.mask.region;
        for y in (r.y0..r.y1).step_by(2) {
            for x in (r.x0..r.x1).step_by(2) {
                if !d.mask.contains(x, y) {
                    continue;
                }
                if let Some(depth) = frame.depth_at(x, y) {
                    let p = k.back_project(x as f64 + 0.5, y as f64 + 0.5, depth);
                    points.push(ColourVertex::new(&(frame.camera_pose * p), colour));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use vader_core::harvest::{Event, Gates, TargetRule};

    use super::*;
    use crate::flow::Update;
    use crate::model::Settings;

    /// A console model of the test rig, and the layers with only the perceived plant on.
    fn perceived_only() -> (ConsoleModel, Layers) {
        let settings = Settings {
            gates: Gates::None,
            rule: TargetRule::Centre,
            speed_percent: 100,
        };
        let model = ConsoleModel::new(Arc::new(vader_testkit::rig()), settings, 0.03);
        let layers = Layers {
            plants: false,
            clouds: false,
            estimates: false,
            plans: false,
            bounds: false,
            perceived: true,
        };
        (model, layers)
    }

    #[test]
    fn the_perceived_layer_draws_each_assumed_and_bridged_rod_in_its_colour() {
        let (mut model, layers) = perceived_only();
        let rod = |y: f64| PlantObstacle {
            from: Point3::new(0.95, y, 0.45),
            to: Point3::new(0.99, y, 0.45),
            radius: 0.007,
        };
        let bare = build_overlay(&model, layers, 1).lines.len();
        model.apply(Update::Harvest(Event::Branches {
            at: 1.0,
            assumed: vec![rod(0.2)],
            bridged: vec![rod(0.3), rod(0.4)],
        }));
        let overlay = build_overlay(&model, layers, 2);
        // Four side lines and two 16-segment rings a rod, two vertices a line.
        let per_rod = (4 + 2 * 16) * 2;
        assert_eq!(overlay.lines.len(), bare + 3 * per_rod);
        let coloured = |colour: [f32; 3]| {
            let code = ColourVertex::new(&Point3::origin(), colour).colour;
            overlay.lines.iter().filter(|v| v.colour == code).count()
        };
        assert_eq!(coloured(ASSUMED_BRANCH), per_rod);
        assert_eq!(coloured(BRIDGED_BRANCH), 2 * per_rod);
        // Every vertex lies on a rod's surface, 7 mm from its axis.
        assert!(overlay.lines[bare..].iter().all(|v| {
            let [_, y, z] = v.position.map(f64::from);
            let off_axis = [0.2, 0.3, 0.4]
                .iter()
                .map(|rod_y| (y - rod_y).hypot(z - 0.45))
                .fold(f64::INFINITY, f64::min);
            (off_axis - 0.007).abs() < 1e-5
        }));
        // The layer off draws none of them.
        let hidden = Layers {
            perceived: false,
            ..layers
        };
        assert_eq!(build_overlay(&model, hidden, 3).lines.len(), 0);
        // A cycle's end clears them.
        model.apply(Update::Harvest(Event::Branches {
            at: 2.0,
            assumed: Vec::new(),
            bridged: Vec::new(),
        }));
        assert_eq!(build_overlay(&model, layers, 4).lines.len(), bare);
    }

    #[test]
    fn the_perceived_layer_draws_the_cells_and_the_stems_fitted_to_them() {
        let (mut model, layers) = perceived_only();
        let bare = build_overlay(&model, layers, 1).lines.len();
        let stem = PlantObstacle {
            from: Point3::new(1.0, 0.2, 0.3),
            to: Point3::new(1.0, 0.2, 0.6),
            radius: 0.009,
        };
        model.apply(Update::Harvest(Event::Plant {
            at: 1.0,
            cell: 0.01,
            centres: vec![[0.99, 0.2, 0.35], [0.5, 0.5, 0.5]],
            stems: vec![stem],
            update: Ok(Default::default()),
        }));
        let overlay = build_overlay(&model, layers, 2);
        let coloured = |colour: [f32; 3]| {
            let code = ColourVertex::new(&Point3::origin(), colour).colour;
            overlay.lines.iter().filter(|v| v.colour == code).count()
        };
        // Twelve edges a cell; four side lines and two 16-segment rings the stem.
        assert_eq!(coloured(PERCEIVED_PLANT), 2 * 12 * 2);
        assert_eq!(coloured(FITTED_STEM), (4 + 2 * 16) * 2);
        assert_eq!(overlay.lines.len(), bare + 2 * 12 * 2 + (4 + 2 * 16) * 2);
    }
}
