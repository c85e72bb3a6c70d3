//! Pepper pose from segmented RGB-D frames: each fruit's and peduncle's masked depth becomes a
//! platform-frame cloud, peduncles are matched to their fruit, both cameras' clouds of one pepper
//! are fused, then the paper's coarse pose (fruit centroid c_f, stem axis v = c_p - c_f) seeds the
//! superellipsoid fit, and the final pose is rebuilt from the fitted centre and the peduncle.

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3,
};
use serde::{Deserialize, Serialize};

use super::cloud::{CloudOptions, centroid, mask_cloud};
use super::fit::{Fit, FitOptions, fit};
use super::yolo::Detection;
use crate::hal::RgbdFrame;
use crate::superellipsoid::Superellipsoid;

/// Settings of the pose estimator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseOptions {
    /// Cloud filtering.
    pub cloud: CloudOptions,
    /// The superellipsoid fit.
    pub fit: FitOptions,
    /// Fewest fruit points for an estimate.
    pub min_fruit_points: usize,
    /// A peduncle belongs to the fruit its cloud comes nearest, when that gap is at most this, m
    /// (a stalk grows from its fruit's top, so its cloud all but touches the fruit's).
    pub peduncle_gap: f64,
    /// ... and when it rises from that fruit's centroid within this angle of straight up, rad
    /// (peppers hang from their stalks).
    pub peduncle_rise: f64,
    /// Fruit clouds of two cameras whose centroids are within this distance are the same fruit,
    /// m (one to one, nearest first).
    pub fusion_distance: f64,
    /// The fit is rejected (the coarse pose kept) when it moves the centre further, m.
    pub max_fit_shift: f64,
    /// ... or when a fitted semi-axis lies outside this range, m: no bell pepper is narrower
    /// than 3 cm or wider or taller than 14 cm, and a fit that grew or shrank past them was
    /// fitting a hidden part (on one-sided views, such fits land centimetres off).
    pub plausible_axes: [f64; 2],
    /// ... or when its squareness along the fruit axis (e1) exceeds this: a pepper's shoulders
    /// are boxy (0.35-0.7 in the simulator), and fits that reached the bound (1, an ellipse)
    /// had stretched into the hidden part.
    pub max_e1: f64,
    /// ... or when the points lie further from the fitted surface than this (rms), m: the
    /// D405's noise is about 1 mm at the close look's range.
    pub max_fit_rms: f64,
}

impl Default for PoseOptions {
    fn default() -> Self {
        PoseOptions {
            cloud: CloudOptions::default(),
            fit: FitOptions::default(),
            min_fruit_points: 30,
            peduncle_gap: 0.025,
            peduncle_rise: 75f64.to_radians(),
            fusion_distance: 0.05,
            max_fit_shift: 0.05,
            plausible_axes: [0.015, 0.07],
            max_e1: 0.95,
            max_fit_rms: 0.005,
        }
    }
}

/// Where an estimate came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum EstimateSource {
    /// The superellipsoid fit.
    Fine,
    /// The coarse pose: the fit failed.
    Coarse,
    /// The coarse pose: the fit moved the centre by `shift` m, more than allowed, or put it in
    /// front of the visible surface. (Coarse estimates put the centre behind the surface
    /// centroid by half the start radius along the view, where a convex fruit's centre lies.)
    CoarseFallback {
        /// How far the fit moved the centre, m.
        shift: f64,
    },
    /// The coarse pose: the fit's shape is no pepper's, or it fits its points badly
    /// ([`PoseOptions::plausible_axes`], [`PoseOptions::max_e1`], [`PoseOptions::max_fit_rms`]).
    Implausible(ImplausibleFit),
}

/// What made a fit implausible.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ImplausibleFit {
    /// A semi-axis outside the plausible range, m.
    Axis(f64),
    /// The squareness along the fruit axis, e1, above the plausible.
    Exponent(f64),
    /// The points' rms distance to the surface, m.
    Residual(f64),
}

/// What makes `fit` no pepper's, if anything.
fn implausible(fit: &Fit, options: &PoseOptions) -> Option<ImplausibleFit> {
    let [low, high] = options.plausible_axes;
    let s = &fit.shape;
    if let Some(axis) = [s.a, s.b, s.c]
        .into_iter()
        .find(|v| !(low..=high).contains(v))
    {
        return Some(ImplausibleFit::Axis(axis));
    }
    if s.e1 > options.max_e1 {
        return Some(ImplausibleFit::Exponent(s.e1));
    }
    (fit.rms_distance > options.max_fit_rms).then_some(ImplausibleFit::Residual(fit.rms_distance))
}

/// One pepper's estimate, platform frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PepperEstimate {
    /// Fruit centre, m.
    pub centre: Point3<f64>,
    /// Unit fruit axis, pointing from the fruit to the peduncle.
    pub axis: Unit<Vector3<f64>>,
    /// Fruit frame: origin at the centre, z along `axis`.
    pub pose: Isometry3<f64>,
    /// The fitted superellipsoid and its own frame (z along the fruit; x and y where the fit put
    /// them), when the fit was kept.
    pub fitted: Option<(Superellipsoid, Isometry3<f64>)>,
    /// Centroid of the peduncle's points, if a peduncle was seen.
    pub peduncle: Option<Point3<f64>>,
    /// Where to cut: on the fruit axis at the peduncle, the blade plane orthogonal to `axis`.
    pub cut_point: Option<Point3<f64>>,
    /// Where the peduncle seen joins its branch: the top of its stalk's cloud up the fruit axis.
    pub peduncle_top: Option<Point3<f64>>,
    /// How the estimate was made.
    pub source: EstimateSource,
    /// Confidence in 0..1: fit residual, point count and whether the peduncle was seen.
    pub quality: f64,
    /// Fruit points used.
    pub points: usize,
}

impl PepperEstimate {
    /// Takes the peduncle `other` (another look's estimate of the same pepper) saw, when this
    /// estimate has none: its cut point, centroid and top, placed where they lie relative to
    /// `other`'s centre (a look's error moves a fruit and its stalk together, so the offset is
    /// truer than the points). Whether it took them.
    pub fn borrow_peduncle(&mut self, other: &PepperEstimate) -> bool {
        let (None, Some(cut)) = (self.cut_point, other.cut_point) else {
            return false;
        };
        let shift = self.centre - other.centre;
        self.cut_point = Some(cut + shift);
        self.peduncle = other.peduncle.map(|p| p + shift);
        self.peduncle_top = other.peduncle_top.map(|p| p + shift);
        true
    }

    /// An estimate that is exactly this pepper: its centre, stem axis and cut point known (for
    /// planning from a known pose: the planning report, demos, tests). The peduncle is taken to
    /// be at the cut point; no fitted shape; full quality.
    pub fn exact(
        centre: Point3<f64>,
        axis: Unit<Vector3<f64>>,
        cut_point: Option<Point3<f64>>,
    ) -> PepperEstimate {
        PepperEstimate {
            centre,
            axis,
            pose: coarse_frame(&centre, &axis),
            fitted: None,
            peduncle: cut_point,
            cut_point,
            peduncle_top: None,
            source: EstimateSource::Fine,
            quality: 1.0,
            points: 0,
        }
    }
}

/// One camera's frame and the detections on it.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// The colour and depth frame the detections were made on.
    pub frame: &'a RgbdFrame,
    /// Detections on it.
    pub detections: &'a [Detection],
    /// The class index of fruit.
    pub fruit_class: usize,
    /// The class index of peduncles.
    pub peduncle_class: usize,
}

/// A pepper's gathered evidence before the fit.
#[derive(Debug, Clone, Default)]
struct Evidence {
    fruit: Vec<Point3<f64>>,
    peduncle: Vec<Point3<f64>>,
    /// Optical centres of the cameras that saw the fruit.
    eyes: Vec<Point3<f64>>,
    /// The observations (by index) that saw it.
    views: Vec<usize>,
}

/// The coarse frame: origin `c_f`, z along `v`, x the platform's +x (towards the row) made
/// orthogonal to `v` (or +y when `v` runs along x).
pub fn coarse_frame(c_f: &Point3<f64>, v: &Unit<Vector3<f64>>) -> Isometry3<f64> {
    let z = v.into_inner();
    let reference = if z.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let x = (reference - z * reference.dot(&z)).normalize();
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(
        Translation3::from(c_f.coords),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// Gathers fruit and peduncle clouds from every observation, fusing the same pepper across
/// cameras.
fn gather(observations: &[Observation], options: &PoseOptions) -> Vec<Evidence> {
    let mut peppers: Vec<Evidence> = Vec::new();
    for (view, o) in observations.iter().enumerate() {
        let mut fruits: Vec<Evidence> = Vec::new();
        let mut peduncles = Vec::new();
        let eye = Point3::from(o.frame.camera_pose.translation.vector);
        for d in o.detections {
            let cloud = mask_cloud(o.frame, &d.mask, &options.cloud);
            if d.class == o.fruit_class && cloud.len() >= options.min_fruit_points {
                fruits.push(Evidence {
                    fruit: cloud,
                    peduncle: Vec::new(),
                    eyes: vec![eye],
                    views: vec![view],
                });
            } else if d.class == o.peduncle_class && !cloud.is_empty() {
                peduncles.push(cloud);
            }
        }
        attach_peduncles(&mut fruits, peduncles, options);
        fuse(&mut peppers, fruits, view, options);
    }
    peppers
}

/// The smallest distance between two clouds.
fn gap(a: &[Point3<f64>], b: &[Point3<f64>]) -> f64 {
    a.iter()
        .flat_map(|p| b.iter().map(move |q| (p - q).norm_squared()))
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

/// Gives each peduncle cloud to the fruit of the same frame it comes nearest, if it all but
/// touches that fruit and rises from it; a fruit may take several pieces of a stalk a leaf split.
fn attach_peduncles(
    fruits: &mut [Evidence],
    peduncles: Vec<Vec<Point3<f64>>>,
    options: &PoseOptions,
) {
    let centres: Vec<Point3<f64>> = fruits.iter().filter_map(|f| centroid(&f.fruit)).collect();
    for cloud in peduncles {
        let Some(c_p) = centroid(&cloud) else {
            continue;
        };
        let rises = |c_f: &Point3<f64>| (c_p - c_f).angle(&Vector3::z()) <= options.peduncle_rise;
        let best = fruits
            .iter()
            .zip(&centres)
            .enumerate()
            .filter(|(_, (_, c_f))| rises(c_f))
            .map(|(i, (f, _))| (i, gap(&f.fruit, &cloud)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((i, g)) = best
            && g <= options.peduncle_gap
        {
            fruits[i].peduncle.extend(cloud);
        }
    }
}

/// Merges one frame's fruit into the peppers other frames found: nearest centroids first, one
/// to one, never two fruit of one frame into one pepper.
fn fuse(peppers: &mut Vec<Evidence>, fruits: Vec<Evidence>, view: usize, options: &PoseOptions) {
    let known: Vec<Option<Point3<f64>>> = peppers.iter().map(|p| centroid(&p.fruit)).collect();
    let mut pairs: Vec<(usize, usize, f64)> = Vec::new();
    for (i, f) in fruits.iter().enumerate() {
        let c = centroid(&f.fruit).expect("fruit clouds are not empty");
        for (k, q) in known.iter().enumerate() {
            if let Some(q) = q
                && !peppers[k].views.contains(&view)
            {
                let d = (q - c).norm();
                if d <= options.fusion_distance {
                    pairs.push((i, k, d));
                }
            }
        }
    }
    pairs.sort_by(|a, b| a.2.total_cmp(&b.2));
    let mut into: Vec<Option<usize>> = vec![None; fruits.len()];
    let mut taken = vec![false; peppers.len()];
    for (i, k, _) in pairs {
        if into[i].is_none() && !taken[k] {
            into[i] = Some(k);
            taken[k] = true;
        }
    }
    for (f, target) in fruits.into_iter().zip(into) {
        match target {
            Some(k) => {
                let p = &mut peppers[k];
                p.fruit.extend(f.fruit);
                p.peduncle.extend(f.peduncle);
                p.eyes.extend(f.eyes);
                p.views.extend(f.views);
            }
            None => peppers.push(f),
        }
    }
}

/// Estimates every visible pepper's pose from one or more cameras.
pub fn estimate(observations: &[Observation], options: &PoseOptions) -> Vec<PepperEstimate> {
    gather(observations, options)
        .into_iter()
        .filter_map(|e| estimate_one(&e, options))
        .collect()
}

/// Whether a fitted centre lies behind the visible surface's centroid as every camera that saw
/// it looks: the cameras see a fruit's near side, so a centre in front of it is a fit turned
/// inside out (the points on its far side).
fn behind_surface(centre: &Point3<f64>, c_f: &Point3<f64>, eyes: &[Point3<f64>]) -> bool {
    eyes.iter().all(|eye| {
        let Some(view) = (c_f - eye).try_normalize(1e-9) else {
            return true;
        };
        (centre - c_f).dot(&view) > 0.0
    })
}

/// Peduncle points more than this apart along the fruit axis belong to different things, m:
/// a stalk's cloud is continuous, and what lies beyond a gap (a branch or a neighbour's stalk
/// the mask ran into, flying pixels off its edge) is not this peduncle.
const TOP_GAP: f64 = 0.01;
/// The top is the mean of the peduncle points this close below the highest one, m (one point
/// alone is as noisy as the depth).
const TOP_BAND: f64 = 0.005;

/// Peduncle points farther than this from the line up the fruit axis through the peduncle's
/// centroid are not the stalk, m: the branch it hangs from leaves its top sideways, and the mask
/// runs a little way onto it.
const TOP_LATERAL: f64 = 0.012;

/// Where the peduncle joins its branch: the top of its cloud along the fruit `axis` (points
/// within [`TOP_LATERAL`] of the axis through `middle`, the cloud's centroid), from the
/// cloud's middle up to the first gap of [`TOP_GAP`], averaged over the top [`TOP_BAND`]. The
/// farthest point alone strayed onto the branch: in campaigns of three-pepper plants the cutter
/// then hit the branch where it joins the stalk, the keep-out and the assumed branch both
/// placed centimetres off it.
fn peduncle_top(
    points: &[Point3<f64>],
    middle: &Point3<f64>,
    axis: &Unit<Vector3<f64>>,
) -> Option<Point3<f64>> {
    let mut along: Vec<(f64, Point3<f64>)> = points
        .iter()
        .map(|p| ((p - middle).dot(axis), *p))
        .filter(|(h, p)| (p - middle - axis.into_inner() * *h).norm() <= TOP_LATERAL)
        .collect();
    along.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut end = along.len().checked_sub(1)? / 2;
    while end + 1 < along.len() && along[end + 1].0 - along[end].0 <= TOP_GAP {
        end += 1;
    }
    let highest = along[end].0;
    let band: Vec<Point3<f64>> = along[..=end]
        .iter()
        .rev()
        .take_while(|(h, _)| highest - h <= TOP_BAND)
        .map(|(_, p)| *p)
        .collect();
    centroid(&band)
}

fn estimate_one(evidence: &Evidence, options: &PoseOptions) -> Option<PepperEstimate> {
    let c_f = centroid(&evidence.fruit)?;
    let c_p = centroid(&evidence.peduncle);
    let v = c_p
        .and_then(|p| Unit::try_new(p - c_f, 1e-6))
        .unwrap_or(Vector3::z_axis());
    let coarse = coarse_frame(&c_f, &v);
    // The visible surface's centroid sits in front of the centre (about half a radius for a
    // hemisphere seen from one side): start the fit that far back along the cameras' view.
    let back: Vector3<f64> = evidence
        .eyes
        .iter()
        .filter_map(|e| (c_f - e).try_normalize(1e-9))
        .sum();
    let radius = options.fit.start_axes[0].max(options.fit.start_axes[1]);
    let start = match back.try_normalize(1e-9) {
        Some(d) => Isometry3::from_parts(
            Translation3::from(c_f.coords + d * radius / 2.0),
            coarse.rotation,
        ),
        None => coarse,
    };
    let fitted = fit(
        &evidence.fruit,
        &start,
        &options.fit.for_views(&c_f, &evidence.eyes),
    );
    // Without the fit, the best centre is the start: the surface centroid moved back behind the
    // visible surface.
    let fallback = Point3::from(start.translation.vector);
    let (centre, shape, source, rms) = match fitted {
        Some(f) => {
            let shift = (f.pose.translation.vector - c_f.coords).norm();
            let centre = Point3::from(f.pose.translation.vector);
            if let Some(why) = implausible(&f, options) {
                (fallback, None, EstimateSource::Implausible(why), None)
            } else if shift > options.max_fit_shift
                || !behind_surface(&centre, &c_f, &evidence.eyes)
            {
                (
                    fallback,
                    None,
                    EstimateSource::CoarseFallback { shift },
                    None,
                )
            } else {
                (
                    centre,
                    Some((f.shape, f.pose)),
                    EstimateSource::Fine,
                    Some(f.rms_distance),
                )
            }
        }
        None => (fallback, None, EstimateSource::Coarse, None),
    };
    // The final axis: the fitted fruit axis turned towards the peduncle, when the fit has one
    // that agrees with the peduncle within 30 degrees; else towards the peduncle from the
    // refined centre; without a peduncle, the fitted axis turned upwards (or straight up).
    let towards_peduncle = c_p.and_then(|p| Unit::try_new(p - centre, 1e-6));
    let fitted_axis = shape.as_ref().map(|(_, pose)| pose.rotation * Vector3::z());
    let axis = match (towards_peduncle, fitted_axis) {
        (Some(t), Some(z)) => {
            let z = if z.dot(&t) < 0.0 { -z } else { z };
            if z.angle(&t) <= 30f64.to_radians() {
                Unit::new_normalize(z)
            } else {
                t
            }
        }
        (Some(t), None) => t,
        (None, Some(z)) => Unit::new_normalize(if z.z < 0.0 { -z } else { z }),
        (None, None) => v,
    };
    let pose = coarse_frame(&centre, &axis);
    let cut_point = c_p.map(|p| centre + axis.into_inner() * (p - centre).dot(&axis));
    let peduncle_top = c_p.and_then(|middle| peduncle_top(&evidence.peduncle, &middle, &axis));
    let points = evidence.fruit.len();
    let fit_quality = rms.map_or(0.5, |r| (-r / 0.004).exp());
    let quality =
        fit_quality * (points as f64 / 150.0).min(1.0) * if c_p.is_some() { 1.0 } else { 0.7 };
    Some(PepperEstimate {
        centre,
        axis,
        pose,
        fitted: shape,
        peduncle: c_p,
        cut_point,
        peduncle_top,
        source,
        quality,
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_no_pepper_could_have_are_told_apart_by_what_is_wrong() {
        let options = PoseOptions::default();
        let pepper = Fit {
            shape: Superellipsoid {
                a: 0.04,
                b: 0.038,
                c: 0.045,
                e1: 0.5,
                e2: 0.8,
            },
            pose: Isometry3::translation(0.9, 0.2, 0.45),
            rms_distance: 0.0012,
            iterations: 12,
        };
        assert_eq!(implausible(&pepper, &options), None);
        let with = |f: &dyn Fn(&mut Fit)| {
            let mut fit = pepper;
            f(&mut fit);
            implausible(&fit, &options)
        };
        // Grown into the hidden part (half axes of 6-10 cm were seen on one-sided views).
        assert_eq!(
            with(&|f| f.shape.c = 0.085),
            Some(ImplausibleFit::Axis(0.085))
        );
        assert_eq!(
            with(&|f| f.shape.a = 0.01),
            Some(ImplausibleFit::Axis(0.01))
        );
        assert_eq!(
            with(&|f| f.shape.e1 = 1.0),
            Some(ImplausibleFit::Exponent(1.0))
        );
        assert_eq!(
            with(&|f| f.rms_distance = 0.008),
            Some(ImplausibleFit::Residual(0.008))
        );
    }

    #[test]
    fn a_borrowed_peduncle_keeps_its_place_on_the_fruit() {
        let axis = Vector3::z_axis();
        let seen = PepperEstimate::exact(
            Point3::new(0.90, 0.25, 0.45),
            axis,
            Some(Point3::new(0.91, 0.25, 0.51)),
        );
        let mut unseen = PepperEstimate::exact(Point3::new(0.92, 0.24, 0.45), axis, None);
        assert!(unseen.borrow_peduncle(&seen));
        let cut = unseen.cut_point.unwrap();
        assert!(
            (cut - Point3::new(0.93, 0.24, 0.51)).norm() < 1e-12,
            "{cut:?}"
        );
        // An estimate with a peduncle of its own keeps it; nothing is borrowed from none.
        let mut own = seen.clone();
        assert!(!own.borrow_peduncle(&unseen));
        assert_eq!(own.cut_point, seen.cut_point);
        let mut bare = PepperEstimate::exact(Point3::new(0.9, 0.2, 0.4), axis, None);
        let nothing = bare.clone();
        assert!(!bare.borrow_peduncle(&nothing));
        assert_eq!(bare.cut_point, None);
    }
}
