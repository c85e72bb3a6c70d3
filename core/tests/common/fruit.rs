//! A known bell pepper and clouds of it, for the fit's tests and benchmark.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use vader_core::superellipsoid::Superellipsoid;

pub fn truth() -> (Superellipsoid, Isometry3<f64>) {
    let shape = Superellipsoid {
        a: 0.042,
        b: 0.038,
        c: 0.047,
        e1: 0.5,
        e2: 0.8,
    };
    let pose = Isometry3::from_parts(
        Translation3::new(0.93, 0.21, 0.46),
        UnitQuaternion::from_euler_angles(0.25, -0.15, 0.8),
    );
    (shape, pose)
}

/// Surface points of the true fruit, with `noise` m of Gaussian noise; with `one_sided`, only the
/// half facing a camera on the robot's side (-x).
pub fn cloud(n: usize, noise: f64, one_sided: bool, seed: u64) -> Vec<Point3<f64>> {
    let (shape, pose) = truth();
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut points = Vec::new();
    while points.len() < n {
        let eta = (rng.random_range(-1.0..1.0f64)).asin();
        let omega = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let normal = pose.rotation * shape.surface_normal(eta, omega);
        if one_sided && normal.x > -0.1 {
            continue;
        }
        let p = pose * shape.surface_point(eta, omega);
        let e = Vector3::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal) * noise);
        points.push(p + e);
    }
    points
}

/// A start like the coarse estimate: centre 1 cm off, axis 0.15 rad off.
pub fn coarse_start() -> Isometry3<f64> {
    let (_, pose) = truth();
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + Vector3::new(-0.008, 0.005, 0.004)),
        pose.rotation * UnitQuaternion::from_euler_angles(0.1, 0.1, 0.0),
    )
}

/// One palm-camera view of a random fruit, part of it hidden by a leaf, with its truth and the
/// start the pipeline would give the fit.
pub struct PartialView {
    /// The visible points, platform frame, m.
    pub points: Vec<Point3<f64>>,
    /// The fruit's shape and pose.
    pub shape: Superellipsoid,
    pub pose: Isometry3<f64>,
    /// Where the cameras were.
    pub eyes: Vec<Point3<f64>>,
    /// Where the fit starts: the visible points' centroid pushed back along the view by half
    /// the start radius (2 cm), axes from a fruit axis 0.15 rad off, as `perception::pose` does.
    pub start: Isometry3<f64>,
}

/// `count` partial views drawn from `seed`: fruit of the simulator's sizes (6-10 cm wide and
/// tall, exponents 0.35-0.7 and 0.6-1.0), tilted up to 0.5 rad; a camera 18-35 cm away on the
/// robot's side, up to 45° off the row's normal; only the surface facing it, and a leaf's
/// straight edge across the view hiding everything beyond it. The edge lies `edges` (a range,
/// in fruit half-widths) from the fruit's centre: 0 hides half the visible fruit, 0.6 a
/// seventh, -0.4 three quarters. 2,000-3,500 points with the D405's noise (1 mm along the ray
/// at 25 cm, growing with the square of the range, and 0.3 mm across).
pub fn partial_views(count: usize, seed: u64, edges: [f64; 2]) -> Vec<PartialView> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let half_width = rng.random_range(0.03..0.05);
            let shape = Superellipsoid {
                a: half_width * rng.random_range(0.95..1.05),
                b: half_width * rng.random_range(0.95..1.05),
                c: rng.random_range(0.03..0.05),
                e1: rng.random_range(0.35..0.7),
                e2: rng.random_range(0.6..1.0),
            };
            partial_view(&mut rng, shape, half_width, edges, None)
        })
        .collect()
}

/// As [`partial_views`], of fruit whose cross-section is not round: one half width 3-5 cm, the
/// other shorter by a ratio drawn from 1..`max_ratio` (either of the two), as lobed and
/// flattened bell peppers are; with `second_look`, each seen by two cameras that angle apart
/// (rad) about the vertical.
pub fn oval_views(
    count: usize,
    seed: u64,
    edges: [f64; 2],
    max_ratio: f64,
    second_look: Option<f64>,
) -> Vec<PartialView> {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let long = rng.random_range(0.03..0.05);
            let short = long / rng.random_range(1.0..max_ratio);
            let (a, b) = match rng.random_bool(0.5) {
                true => (long, short),
                false => (short, long),
            };
            let shape = Superellipsoid {
                a,
                b,
                c: rng.random_range(0.03..0.05),
                e1: rng.random_range(0.35..0.7),
                e2: rng.random_range(0.6..1.0),
            };
            partial_view(&mut rng, shape, (a + b) / 2.0, edges, second_look)
        })
        .collect()
}

/// A view of a fruit of `shape` drawn from `rng` (its pose, the camera, the leaf), as
/// [`partial_views`] says; the leaf's edge is placed in units of `half_width`, m. With
/// `second_look`, a second camera as far away, turned by that angle (rad, either way) about the
/// vertical through the fruit, adds what it sees past a leaf of its own: the two palm cameras
/// of the pre-grasp views.
fn partial_view(
    rng: &mut Pcg64Mcg,
    shape: Superellipsoid,
    half_width: f64,
    edges: [f64; 2],
    second_look: Option<f64>,
) -> PartialView {
    let tilt_axis = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        0.0,
    );
    let tilt = UnitQuaternion::from_scaled_axis(tilt_axis.normalize() * rng.random_range(0.0..0.5));
    let yaw = UnitQuaternion::from_euler_angles(
        0.0,
        0.0,
        rng.random_range(-std::f64::consts::PI..std::f64::consts::PI),
    );
    let centre = Vector3::new(
        rng.random_range(0.85..1.0),
        rng.random_range(0.05..0.45),
        rng.random_range(0.3..0.6),
    );
    let pose = Isometry3::from_parts(Translation3::from(centre), tilt * yaw);
    // The camera: on the robot's side (-x), turned about z and tipped up or down.
    let turn = UnitQuaternion::from_euler_angles(
        0.0,
        rng.random_range(-0.5..0.5),
        rng.random_range(-0.8..0.8),
    );
    let look: Vector3<f64> = turn * -Vector3::x();
    let eye = Point3::from(centre) + look * rng.random_range(0.18..0.35);
    let mut eyes = vec![eye];
    let mut points = seen_past_a_leaf(rng, &shape, &pose, &eye, half_width, edges);
    if let Some(angle) = second_look {
        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let about = UnitQuaternion::from_euler_angles(0.0, 0.0, sign * angle);
        let other = Point3::from(centre) + about * (eye - Point3::from(centre));
        points.extend(seen_past_a_leaf(
            rng, &shape, &pose, &other, half_width, edges,
        ));
        eyes.push(other);
    }
    let centroid = points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len() as f64;
    // As `perception::pose` starts the fit: back along the cameras' summed view.
    let back: Vector3<f64> = eyes
        .iter()
        .map(|e| (Point3::from(centroid) - e).normalize())
        .sum::<Vector3<f64>>()
        .normalize();
    let off_axis = UnitQuaternion::from_scaled_axis(
        Vector3::new(
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            0.0,
        )
        .normalize()
            * 0.15,
    );
    let start = Isometry3::from_parts(
        Translation3::from(centroid + back * 0.02),
        pose.rotation * off_axis,
    );
    PartialView {
        points,
        shape,
        pose,
        eyes,
        start,
    }
}

/// What a camera at `eye` sees of the fruit (`shape` at `pose`) past a leaf whose straight
/// edge crosses the view `edges` (a range, in `half_width`s) from the fruit's centre, with the
/// D405's noise: 2,000-3,500 points.
fn seen_past_a_leaf(
    rng: &mut Pcg64Mcg,
    shape: &Superellipsoid,
    pose: &Isometry3<f64>,
    eye: &Point3<f64>,
    half_width: f64,
    edges: [f64; 2],
) -> Vec<Point3<f64>> {
    let centre = Point3::from(pose.translation.vector);
    // The leaf's edge: a line across the view; beyond it (along `across`) everything is hidden.
    let view: Vector3<f64> = (centre - eye).normalize();
    let helper = if view.z.abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let u = view.cross(&helper).normalize();
    let v = view.cross(&u);
    let angle = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let across = u * angle.cos() + v * angle.sin();
    let edge = rng.random_range(edges[0]..edges[1]) * half_width;
    let wanted = rng.random_range(2000..3500);
    let mut points = Vec::with_capacity(wanted);
    while points.len() < wanted {
        let eta = (rng.random_range(-1.0..1.0f64)).asin();
        let omega = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        let p = pose * shape.surface_point(eta, omega);
        let normal = pose.rotation * shape.surface_normal(eta, omega);
        let to_eye = eye - p;
        if normal.dot(&to_eye) <= 0.0 {
            continue;
        }
        // Hidden by the leaf: its projection lies beyond the edge (in the plane through the
        // centre across the view).
        let ray = (p - eye).normalize();
        let at_centre_depth = eye + ray * ((centre - eye).dot(&view) / ray.dot(&view));
        if (at_centre_depth - centre).dot(&across) > edge {
            continue;
        }
        let range = to_eye.norm();
        let along = rng.sample::<f64, _>(StandardNormal) * 0.001 * (range / 0.25).powi(2);
        let lateral = Vector3::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal) * 0.0003);
        points.push(p + ray * along + lateral);
    }
    points
}
