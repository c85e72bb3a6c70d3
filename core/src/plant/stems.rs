//! The map's cells fitted as stem segments: straight runs of cells become capsules about the
//! stem's own axis and as thick as the stem, instead of 1 cm boxes about its near surface.
//!
//! Why: a box per cell puts the obstacle up to a cell beyond a stem's surface on every side
//! (the cell's centre is up to half a cell off the surface, and its box reaches half a cell
//! further), before the margin. Measured on three-pepper plants with the true stem masks, the
//! boxes still shut out a third of the candidates the true plant leaves free. A capsule fitted
//! to the stem points themselves (not the cells' centres) keeps only the margin beyond the stem.
//!
//! Each cell keeps the raw moments of the stem points that fell in it over all its looks
//! ([`Points`]), so a segment's fit pools every point of its cells exactly: the axis is the
//! principal direction of their scatter, the radius follows from their spread across the axis
//! (pixels sample a cylinder's visible face uniformly across it, so the spread is `r / sqrt 3`),
//! and the axis lies `pi r / 4` behind the points' mean, away from the cameras that saw them (the
//! mean depth of a cylinder's visible face). Looks from opposite sides cancel that shift, as they
//! should: their points surround the axis.
//!
//! The runs are found by sequential RANSAC on the cells' centres (the grid's, so a map whose
//! points moved by a hair fits the same runs), with a fixed seed so a map always fits the same
//! way: the line through two cells with the most cells near it, refined by the principal axis
//! of those cells, split where its cells leave a gap, and every run long enough taken out;
//! cells no run takes (a leaf's spill, a stem seen in one cell) stay boxes, as before.
//! Hand-written: the crates of the field fit one model to one point set (`linfa`, `arrsac`
//! work on points, not on weighted moments with view directions), and the loop is short.

use std::f64::consts::FRAC_PI_4;

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Cells whose mean point lies this close to a candidate line are on it, m: a stem's near surface
/// lies within its radius (12 mm at most) of the line through its points, plus the cells' scatter.
const INLIER: f64 = 0.015;
/// A run of cells along a line ends at a gap wider than this, m (a leaf hiding the stem for a
/// few centimetres makes two segments; it does not join two stems in line).
const MAX_GAP: f64 = 0.025;
/// Fewest cells that make a segment.
const MIN_CELLS: usize = 4;
/// Candidate lines drawn for each segment.
const SAMPLES: usize = 96;
/// The two cells drawing a candidate line lie at least this far apart, m (closer, their line's
/// direction is mostly their cells' noise).
const MIN_PAIR: f64 = 0.02;
/// The radius a segment is given is kept within these, m: side shoots are 6 mm thick and more,
/// stems at most 2.4 cm.
const MIN_RADIUS: f64 = 0.004;
const MAX_RADIUS: f64 = 0.012;
/// A mean view direction shorter than this across the axis says the cells were seen from all
/// round it: the spread across is then taken in every direction and the axis not shifted.
const ONE_SIDED: f64 = 0.3;
/// The fixed seed of the sampling (a map always fits to the same segments).
const SEED: u64 = 0x5eed_57e5;

/// The stem points one cell has gathered, platform frame: their count, sum and sum of outer
/// products (raw moments, so cells pool exactly), and the sum of the unit directions from the
/// camera to each point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Points {
    count: f64,
    sum: Vector3<f64>,
    outer: Matrix3<f64>,
    seen_along: Vector3<f64>,
}

impl Points {
    /// Adds point `p` seen from a camera at `eye`.
    pub(super) fn add(&mut self, p: &Point3<f64>, eye: &Point3<f64>) {
        let v = p.coords;
        self.count += 1.0;
        self.sum += v;
        self.outer += v * v.transpose();
        self.seen_along += (p - eye).try_normalize(1e-9).unwrap_or_else(Vector3::zeros);
    }

    /// Adds every point of `other`.
    pub(super) fn merge(&mut self, other: &Points) {
        self.count += other.count;
        self.sum += other.sum;
        self.outer += other.outer;
        self.seen_along += other.seen_along;
    }

    /// How many points it holds.
    pub(super) fn count(&self) -> usize {
        self.count as usize
    }

    /// The points' mean; `None` without points.
    fn mean(&self) -> Option<Point3<f64>> {
        (self.count > 0.0).then(|| Point3::from(self.sum / self.count))
    }

    /// The points' mean and covariance; `None` without points.
    fn scatter(&self) -> Option<(Point3<f64>, Matrix3<f64>)> {
        let mean = self.mean()?;
        Some((
            mean,
            self.outer / self.count - mean.coords * mean.coords.transpose(),
        ))
    }
}

/// A straight piece of stem or branch fitted to the map's cells, platform frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StemSegment {
    /// One end of its axis, m.
    pub from: Point3<f64>,
    /// The other end, m.
    pub to: Point3<f64>,
    /// Its radius as the points' spread gives it, m (the planner adds the margin).
    pub radius: f64,
    /// Cells it was fitted to.
    pub cells: usize,
}

impl StemSegment {
    /// Points along its axis from `from` to `to`, at most `step` m apart (both ends included).
    pub fn points(&self, step: f64) -> impl Iterator<Item = Point3<f64>> + '_ {
        let n = ((self.to - self.from).norm() / step).ceil().max(1.0) as usize;
        (0..=n).map(move |i| self.from + (self.to - self.from) * (i as f64 / n as f64))
    }
}

/// Fits segments to `cells` (each cell's centre on the map's grid and its points, the cells
/// `cell` m on a side). Returns the segments and the indices of the cells none took.
///
/// Which cells make a segment is decided on the grid's centres alone, its shape on the points:
/// a map whose points moved by a hair (joint states read through a device's 32-bit floats)
/// then fits the same segments a hair apart, where deciding on the points' means let a cell
/// cross the line's reach and move a segment's end by a cell.
pub(super) fn fit(cells: &[(Point3<f64>, Points)], cell: f64) -> (Vec<StemSegment>, Vec<usize>) {
    let mut left: Vec<usize> = (0..cells.len()).collect();
    let mut segments = Vec::new();
    let mut rng = Pcg64Mcg::seed_from_u64(SEED);
    let at = |i: usize| cells[i].0;
    let points: Vec<Points> = cells.iter().map(|(_, p)| *p).collect();
    while left.len() >= MIN_CELLS {
        let Some((origin, direction)) = best_line(&left, &at, &mut rng) else {
            break;
        };
        // Refined by the principal axis of the centres near it, then its runs.
        let near = |o: &Point3<f64>, d: &Vector3<f64>| -> Vec<usize> {
            left.iter()
                .copied()
                .filter(|&i| off_line(&at(i), o, d) <= INLIER)
                .collect()
        };
        let first = near(&origin, &direction);
        let (origin, direction) = centres_line(&first, &at).unwrap_or((origin, direction));
        let runs = runs_along(near(&origin, &direction), &origin, &direction, &at);
        let mut taken = Vec::new();
        for run in runs.into_iter().filter(|r| r.len() >= MIN_CELLS) {
            if let Some(segment) = segment_of(&run, &points, cell) {
                segments.push(segment);
                taken.extend(run);
            }
        }
        if taken.is_empty() {
            break;
        }
        left.retain(|i| !taken.contains(i));
    }
    left.sort_unstable();
    (segments, left)
}

/// The principal axis of the centres of `run`: through their mean.
fn centres_line(
    run: &[usize],
    at: &impl Fn(usize) -> Point3<f64>,
) -> Option<(Point3<f64>, Vector3<f64>)> {
    let mut all = Points::default();
    for &i in run {
        let c = at(i);
        all.add(&c, &c);
    }
    let (mean, covariance) = all.scatter()?;
    Some((mean, principal(&covariance).0))
}

/// The candidate line with the most of `left`'s cells near it: through a point and along a unit
/// direction. `None` when no two cells lie far enough apart.
fn best_line(
    left: &[usize],
    at: &impl Fn(usize) -> Point3<f64>,
    rng: &mut Pcg64Mcg,
) -> Option<(Point3<f64>, Vector3<f64>)> {
    let mut best: Option<(usize, Point3<f64>, Vector3<f64>)> = None;
    for _ in 0..SAMPLES {
        let (a, b) = (
            at(left[rng.random_range(0..left.len())]),
            at(left[rng.random_range(0..left.len())]),
        );
        let d = b - a;
        if d.norm() < MIN_PAIR {
            continue;
        }
        let d = d.normalize();
        let count = left
            .iter()
            .filter(|&&i| off_line(&at(i), &a, &d) <= INLIER)
            .count();
        if best.is_none_or(|(n, ..)| count > n) {
            best = Some((count, a, d));
        }
    }
    best.map(|(_, a, d)| (a, d))
}

/// How far `p` lies from the line through `origin` along unit `direction`, m.
fn off_line(p: &Point3<f64>, origin: &Point3<f64>, direction: &Vector3<f64>) -> f64 {
    let v = p - origin;
    (v - direction * v.dot(direction)).norm()
}

/// The pooled points of `run`: their mean, covariance and mean view direction.
fn pooled(run: &[usize], cells: &[Points]) -> Option<(Point3<f64>, Matrix3<f64>, Vector3<f64>)> {
    let mut all = Points::default();
    for &i in run {
        all.merge(&cells[i]);
    }
    let (mean, covariance) = all.scatter()?;
    Some((mean, covariance, all.seen_along / all.count))
}

/// The unit eigenvector of the largest eigenvalue of a covariance, and that eigenvalue.
fn principal(covariance: &Matrix3<f64>) -> (Vector3<f64>, f64) {
    let eigen = SymmetricEigen::new(*covariance);
    let i = eigen.eigenvalues.imax();
    (
        eigen.eigenvectors.column(i).into_owned(),
        eigen.eigenvalues[i],
    )
}

/// `members` split into runs along the line, in order, wherever two neighbours lie more than
/// [`MAX_GAP`] apart along it.
fn runs_along(
    mut members: Vec<usize>,
    origin: &Point3<f64>,
    direction: &Vector3<f64>,
    at: &impl Fn(usize) -> Point3<f64>,
) -> Vec<Vec<usize>> {
    let t = |i: usize| (at(i) - origin).dot(direction);
    members.sort_by(|&a, &b| t(a).total_cmp(&t(b)));
    let mut runs: Vec<Vec<usize>> = Vec::new();
    let mut last = f64::NEG_INFINITY;
    for i in members {
        let ti = t(i);
        match runs.last_mut() {
            Some(run) if ti - last <= MAX_GAP => run.push(i),
            _ => runs.push(vec![i]),
        }
        last = ti;
    }
    runs
}

/// The segment `run`'s pooled points give: the axis behind their mean (see the module doc),
/// spanning the run's cells' mean points, with the radius their spread across it gives.
fn segment_of(run: &[usize], cells: &[Points], cell: f64) -> Option<StemSegment> {
    let (mean, covariance, seen_along) = pooled(run, cells)?;
    let (direction, largest) = principal(&covariance);
    let across_view = seen_along - direction * seen_along.dot(&direction);
    let spread = if across_view.norm() >= ONE_SIDED {
        let lateral = direction.cross(&across_view).normalize();
        (lateral.transpose() * covariance * lateral)[(0, 0)]
    } else {
        (covariance.trace() - largest) / 2.0
    };
    let radius = (3.0 * spread.max(0.0)).sqrt().clamp(MIN_RADIUS, MAX_RADIUS);
    let axis = mean + across_view * (FRAC_PI_4 * radius);
    let t: Vec<f64> = run
        .iter()
        .filter_map(|&i| cells[i].mean())
        .map(|p| (p - mean).dot(&direction))
        .collect();
    let lo = t.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = t.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    // A cell's mean point lies up to half a cell inside the run's true end.
    let (lo, hi) = (lo - cell / 2.0, hi + cell / 2.0);
    Some(StemSegment {
        from: axis + direction * lo,
        to: axis + direction * hi,
        radius,
        cells: run.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cell's points: a patch of `n` points spread `spread` m about `centre` across x and y,
    /// seen from a camera far along -x.
    fn cell_at(centre: Point3<f64>) -> (Point3<f64>, Points) {
        let mut p = Points::default();
        let eye = centre - Vector3::x() * 0.4;
        for dy in [-0.003, 0.0, 0.003] {
            for dz in [-0.003, 0.0, 0.003] {
                p.add(&(centre + Vector3::new(0.0, dy, dz)), &eye);
            }
        }
        (centre, p)
    }

    #[test]
    fn two_stems_and_a_stray_cell_give_two_segments_and_one_box() {
        let mut cells: Vec<(Point3<f64>, Points)> = (0..20)
            .map(|k| cell_at(Point3::new(0.5, 0.0, k as f64 * 0.01)))
            .collect();
        cells.extend((0..10).map(|k| cell_at(Point3::new(0.5, 0.2, 0.1 + k as f64 * 0.01))));
        cells.push(cell_at(Point3::new(0.3, 0.1, 0.5)));
        let (segments, left) = fit(&cells, 0.01);
        assert_eq!(segments.len(), 2, "{segments:?}");
        assert_eq!(left, vec![30]);
        let long = segments.iter().find(|s| s.cells == 20).unwrap();
        assert!((long.to.z - long.from.z).abs() > 0.19, "{long:?}");
        assert!((long.from.y).abs() < 0.002 && (long.to.y).abs() < 0.002);
    }

    #[test]
    fn a_gap_splits_a_line_into_two_segments() {
        let cells: Vec<(Point3<f64>, Points)> = (0..10)
            .chain(15..25)
            .map(|k| cell_at(Point3::new(0.5, 0.0, k as f64 * 0.01)))
            .collect();
        let (segments, left) = fit(&cells, 0.01);
        assert_eq!(segments.len(), 2, "{segments:?}");
        assert!(left.is_empty());
    }

    #[test]
    fn the_fit_is_the_same_every_time() {
        let cells: Vec<(Point3<f64>, Points)> = (0..30)
            .map(|k| {
                cell_at(Point3::new(
                    0.5 + (k % 3) as f64 * 0.004,
                    0.0,
                    k as f64 * 0.01,
                ))
            })
            .collect();
        assert_eq!(fit(&cells, 0.01), fit(&cells, 0.01));
    }
}
