//! Superellipsoid fitting to a fruit's point cloud: the paper's regularised least squares with
//! 11 parameters (semi-axes a, b, c; exponents e1, e2; centre; rotation), box bounds on the shape,
//! priors on the centre, the rotation and the isotropy of the axes, solved by a projected
//! Levenberg-Marquardt method with analytic Jacobians. Two data costs:
//!
//! - [`Cost::Solina`]: sqrt(abc) (F^(e1/2) - 1), the paper's, known to shrink shapes seen from
//!   one side;
//! - [`Cost::Radial`]: |q| (1 - F^(-e1/2)), the distance along the ray from the centre to the
//!   surface, a close approximation of the Euclidean distance that does not favour small shapes.
//!
//! The solver runs coarse to fine: it converges on an even subsample of about 500 points (its data
//! term scaled up to the whole cloud), then polishes on every point, usually in one or two steps,
//! and stops when the next step would move nothing by more than 0.1 mm (or 1e-4 in exponents and
//! radians). Per-point work is mostly the ten logarithms and exponentials of the inside-outside
//! function, so evaluating most iterations on a sixth of the points is what makes it fast.
//!
//! No solver crate of the field offers bounded LM with this problem's structure cheaply (the
//! normal equations are 11 x 11 and accumulated point by point), so the solver is written here.

use nalgebra::{
    Isometry3, Matrix3, Point3, Rotation3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3,
};
use serde::{Deserialize, Serialize};

use crate::superellipsoid::Superellipsoid;

/// The number of parameters.
const P: usize = 11;
type Params = SVector<f64, P>;

/// Which data term to minimise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Cost {
    /// The paper's Solina-Bajcsy residual.
    Solina,
    /// Radial distance to the surface.
    Radial,
}

/// Fit settings. Defaults follow the paper (axis bounds, start shape, centre and rotation
/// priors) except where partial views asked otherwise: on one-sided clouds with a leaf hiding up
/// to half of the fruit (`core/tests/superellipsoid_fit.rs`), exponents up to 1 (a pepper is
/// convex; the paper allows 1.9, and pinched shapes fitted hidden parts), a round cross-section
/// prior instead of most of the isotropy prior (the height is the axis a partial view most
/// often cuts short, and pulling it to the width moved centres sideways), and three starts
/// along the view. Together they took the centre error on 200 such views from p90 10.9 mm,
/// worst 43.1 mm, to p90 4.4 mm, worst 12.7 mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitOptions {
    /// Data term.
    pub cost: Cost,
    /// Semi-axis bounds, m.
    pub axis_bounds: [f64; 2],
    /// Exponent bounds.
    pub exponent_bounds: [f64; 2],
    /// Starting semi-axes a, b, c, m.
    pub start_axes: [f64; 3],
    /// Starting exponents e1, e2.
    pub start_exponents: [f64; 2],
    /// Weight of the prior pulling the centre to its start.
    pub centre_prior: f64,
    /// Weight of the prior pulling the rotation to its start.
    pub rotation_prior: f64,
    /// Weight of the prior pulling the semi-axes together.
    pub isotropy_prior: f64,
    /// Weight of the prior pulling the two semi-axes across the fruit (a, b) together, on top
    /// of the isotropy prior: a bell pepper's cross-section is round, its height is its own.
    pub round_prior: f64,
    /// The round prior for a cloud seen from directions at least [`WIDE_VIEWS`] apart
    /// ([`FitOptions::for_views`]). One view leaves the depth of the fruit to the priors (its
    /// hidden half fits any depth with a matching exponent), so the strong round prior is right
    /// there; two views see that depth, and the strong prior then only pulls a fruit whose
    /// cross-section is not round (up to 1.4 : 1) towards a circle.
    pub wide_round_prior: f64,
    /// Most iterations.
    pub max_iterations: usize,
    /// Starts tried on the coarse subsample, the lowest cost kept: the given one, then moved
    /// along the line from the cloud's centroid to it (the way the view looks) by each of
    /// [`DEPTH_STARTS`] in turn.
    pub starts: usize,
}

/// How far extra starts move the centre along the view, m: deeper and shallower than the given
/// start, for a cloud whose depth the visible patch leaves open.
pub const DEPTH_STARTS: [f64; 4] = [0.015, -0.01, 0.03, -0.02];

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            cost: Cost::Radial,
            axis_bounds: [0.01, 0.15],
            exponent_bounds: [0.1, 1.0],
            start_axes: [0.04, 0.04, 0.05],
            start_exponents: [0.5, 0.5],
            centre_prior: 0.01,
            rotation_prior: 0.01,
            isotropy_prior: 0.2,
            round_prior: 1.8,
            wide_round_prior: 0.6,
            max_iterations: 60,
            starts: 3,
        }
    }
}

/// Views of a cloud at least this far apart, rad, as seen from the fruit, see its depth
/// (`core/tests/superellipsoid_fit.rs`: two views 0.4 rad apart).
pub const WIDE_VIEWS: f64 = 0.35;

impl FitOptions {
    /// These options for a cloud around `centre` seen by cameras at `eyes`: with two of the
    /// views at least [`WIDE_VIEWS`] apart, the round prior is [`FitOptions::wide_round_prior`].
    pub fn for_views(&self, centre: &Point3<f64>, eyes: &[Point3<f64>]) -> FitOptions {
        let views: Vec<Vector3<f64>> = eyes
            .iter()
            .filter_map(|e| (e - centre).try_normalize(1e-9))
            .collect();
        let wide = views
            .iter()
            .enumerate()
            .any(|(i, u)| views[i + 1..].iter().any(|v| u.angle(v) >= WIDE_VIEWS));
        FitOptions {
            round_prior: if wide {
                self.wide_round_prior
            } else {
                self.round_prior
            },
            ..*self
        }
    }
}

/// A fitted superellipsoid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// The shape.
    pub shape: Superellipsoid,
    /// Its pose: centre and axes (z along the fruit) in the cloud's frame.
    pub pose: Isometry3<f64>,
    /// Root-mean-square radial distance of the points to the fitted surface, m.
    pub rms_distance: f64,
    /// Iterations taken.
    pub iterations: usize,
}

/// The inside-outside value F at a local point and its gradient with respect to the local point
/// and the five shape parameters (a, b, c, e1, e2).
struct Local {
    f: f64,
    dq: Vector3<f64>,
    dshape: [f64; 5],
}

/// Keeps logs and divisions finite at points on a symmetry plane.
const TINY: f64 = 1e-12;

/// What every point's residual shares at one state: the shape's reciprocals and ratios (so the
/// per-point work is multiplications, not divisions) and the pose.
struct Terms {
    cost: Cost,
    shape: Superellipsoid,
    inverse_axes: Vector3<f64>,
    inv_e1: f64,
    inv_e2: f64,
    e2_over_e1: f64,
    half_e1: f64,
    rotation: Matrix3<f64>,
    centre: Vector3<f64>,
}

impl Terms {
    fn new(
        cost: Cost,
        shape: &Superellipsoid,
        rotation: &Rotation3<f64>,
        centre: &Vector3<f64>,
    ) -> Terms {
        Terms {
            cost,
            shape: *shape,
            inverse_axes: Vector3::new(1.0 / shape.a, 1.0 / shape.b, 1.0 / shape.c),
            inv_e1: 1.0 / shape.e1,
            inv_e2: 1.0 / shape.e2,
            e2_over_e1: shape.e2 / shape.e1,
            half_e1: shape.e1 / 2.0,
            rotation: *rotation.matrix(),
            centre: *centre,
        }
    }

    /// The inside-outside value F at a local point and its gradient with respect to the local
    /// point and the five shape parameters (a, b, c, e1, e2).
    fn inside_outside(&self, q: &Vector3<f64>) -> Local {
        let scaled = q.component_mul(&self.inverse_axes);
        let x = (scaled.x * scaled.x).max(TINY);
        let y = (scaled.y * scaled.y).max(TINY);
        let z = (scaled.z * scaled.z).max(TINY);
        // Powers through shared logarithms: the logs are needed for the exponent derivatives.
        let (lx, ly, lz) = (x.ln(), y.ln(), z.ln());
        let (xe, ye, ze) = (
            (lx * self.inv_e2).exp(),
            (ly * self.inv_e2).exp(),
            (lz * self.inv_e1).exp(),
        );
        let g = xe + ye;
        let inv_g = 1.0 / g;
        let lg = g.ln();
        let ge = (lg * self.e2_over_e1).exp();
        let f = ge + ze;
        // dF/dX = (1/e1) G^(e2/e1 - 1) X^(1/e2) / X, and dX/dq_x = 2 q_x / a^2 = 2 X / q_x.
        let common = ge * inv_g * self.inv_e1;
        let dx = common * xe * 2.0; // times 1 / q_x
        let dy = common * ye * 2.0;
        let dz = ze * 2.0 * self.inv_e1;
        let safe = |v: f64| {
            if v.abs() < 1e-9 {
                1e-9_f64.copysign(v)
            } else {
                v
            }
        };
        let dq = Vector3::new(dx / safe(q.x), dy / safe(q.y), dz / safe(q.z));
        // Scaling an axis scales the coordinate inversely: dF/da = -(q_x / a) dF/dq_x.
        let da = -dx * self.inverse_axes.x;
        let db = -dy * self.inverse_axes.y;
        let dc = -dz * self.inverse_axes.z;
        let de1 = -(self.e2_over_e1 * lg * ge + ze * lz * self.inv_e1) * self.inv_e1;
        let dg_de2 = -(xe * lx + ye * ly) * self.inv_e2 * self.inv_e2;
        let de2 = ge * (lg * self.inv_e1 + self.e2_over_e1 * dg_de2 * inv_g);
        Local {
            f,
            dq,
            dshape: [da, db, dc, de1, de2],
        }
    }

    /// One point's residual and its gradient with respect to the parameters (shape; centre; a
    /// rotation increment applied on the right of the current rotation).
    fn residual(&self, p: &Point3<f64>) -> (f64, Params) {
        let q = self.rotation.tr_mul(&(p.coords - self.centre));
        let local = self.inside_outside(&q);
        let power = self.half_e1;
        let lf = local.f.ln();
        let inv_f = 1.0 / local.f;
        // r as a function of F (dr_df) plus any direct dependence on shape parameters or q.
        let (r, dr_df, direct_shape, direct_q) = match self.cost {
            Cost::Solina => {
                let s = &self.shape;
                let scale = (s.a * s.b * s.c).sqrt();
                let fp = (lf * power).exp();
                let r = scale * (fp - 1.0);
                let dr_df = scale * power * fp * inv_f;
                // sqrt(abc) scales the residual; F^(e1/2) also depends on e1 through the power.
                let de1_power = scale * fp * lf / 2.0;
                let half_r = r / 2.0;
                let direct = [
                    half_r * self.inverse_axes.x,
                    half_r * self.inverse_axes.y,
                    half_r * self.inverse_axes.z,
                    de1_power,
                    0.0,
                ];
                (r, dr_df, direct, Vector3::zeros())
            }
            Cost::Radial => {
                let norm = q.norm().max(TINY);
                let inv = (-lf * power).exp();
                let r = norm * (1.0 - inv);
                let dr_df = norm * power * inv * inv_f;
                let de1_power = norm * inv * lf / 2.0;
                (
                    r,
                    dr_df,
                    [0.0, 0.0, 0.0, de1_power, 0.0],
                    q * ((1.0 - inv) / norm),
                )
            }
        };
        let mut grad = Params::zeros();
        for k in 0..5 {
            grad[k] = dr_df * local.dshape[k] + direct_shape[k];
        }
        let dr_dq = local.dq * dr_df + direct_q;
        // q = R^T (p - t): dq/dt = -R^T; a right increment exp([w]) gives dq/dw = [q]x.
        let dt = -(self.rotation * dr_dq);
        let dw = dr_dq.cross(&q);
        for k in 0..3 {
            grad[5 + k] = dt[k];
            grad[8 + k] = dw[k];
        }
        (r, grad)
    }
}

/// The fitting state between iterations.
#[derive(Clone, Copy)]
struct State {
    shape: Superellipsoid,
    centre: Vector3<f64>,
    rotation: Rotation3<f64>,
}

/// The points the data term runs over: every `stride`-th point of the cloud.
struct Data<'a> {
    points: &'a [Point3<f64>],
    stride: usize,
}

/// The problem linearised at one state.
struct Evaluation {
    /// Data term plus priors.
    cost: f64,
    /// The data term alone, scaled to the whole cloud.
    data_cost: f64,
    jtj: SMatrix<f64, P, P>,
    jtr: Params,
}

/// Normal equations and cost of the data term and the priors at `state`.
fn normal_equations(data: &Data, state: &State, start: &State, options: &FitOptions) -> Evaluation {
    let mut jtj = SMatrix::<f64, P, P>::zeros();
    let mut jtr = Params::zeros();
    let mut cost = 0.0;
    let terms = Terms::new(options.cost, &state.shape, &state.rotation, &state.centre);
    for p in data.points.iter().step_by(data.stride) {
        let (r, g) = terms.residual(p);
        if !r.is_finite() || g.iter().any(|v| !v.is_finite()) {
            continue;
        }
        jtj.syger(1.0, &g, &g, 1.0);
        jtr += g * r;
        cost += r * r;
    }
    // A subsample stands for the whole cloud: its data term is scaled up to the full count.
    let weight = data.stride as f64;
    jtj *= weight;
    jtr *= weight;
    cost *= weight;
    let data_cost = cost;
    // Priors, as the paper adds them: one residual w * (value - target) each.
    let mut prior = |row: Params, r: f64| {
        jtj.syger(1.0, &row, &row, 1.0);
        jtr += row * r;
        cost += r * r;
    };
    for k in 0..3 {
        let w = options.centre_prior;
        let mut row = Params::zeros();
        row[5 + k] = w;
        prior(row, w * (state.centre[k] - start.centre[k]));
    }
    let turned = (start.rotation.inverse() * state.rotation).scaled_axis();
    for k in 0..3 {
        let w = options.rotation_prior;
        let mut row = Params::zeros();
        row[8 + k] = w;
        prior(row, w * turned[k]);
    }
    let axes = [state.shape.a, state.shape.b, state.shape.c];
    for (i, j) in [(0, 1), (1, 2), (0, 2)] {
        let round = if (i, j) == (0, 1) {
            options.round_prior
        } else {
            0.0
        };
        let w = options.isotropy_prior + round;
        let mut row = Params::zeros();
        row[i] = w;
        row[j] = -w;
        prior(row, w * (axes[i] - axes[j]));
    }
    Evaluation {
        cost,
        data_cost,
        jtj,
        jtr,
    }
}

fn apply(state: &State, step: &Params, options: &FitOptions) -> State {
    let [lo, hi] = options.axis_bounds;
    let [elo, ehi] = options.exponent_bounds;
    let s = &state.shape;
    State {
        shape: Superellipsoid {
            a: (s.a + step[0]).clamp(lo, hi),
            b: (s.b + step[1]).clamp(lo, hi),
            c: (s.c + step[2]).clamp(lo, hi),
            e1: (s.e1 + step[3]).clamp(elo, ehi),
            e2: (s.e2 + step[4]).clamp(elo, ehi),
        },
        centre: state.centre + Vector3::new(step[5], step[6], step[7]),
        rotation: state.rotation * Rotation3::new(Vector3::new(step[8], step[9], step[10])),
    }
}

/// A cloud's subsample size for the fit's coarse stage.
const COARSE_POINTS: usize = 500;
/// ... and for screening several starts, with the iterations each start gets there.
const SCREEN_POINTS: usize = 100;
const SCREEN_ITERATIONS: usize = 10;

/// Converged when the next step would move no parameter by more than this: 0.1 mm for lengths,
/// 1e-4 for exponents and radians.
const STEP_TOLERANCE: f64 = 1e-4;

/// Projected Levenberg-Marquardt from `state` for at most `max_iterations` iterations; the
/// priors pull towards `start`. Returns the final state, its evaluation and the iterations taken.
fn levenberg_marquardt(
    data: &Data,
    mut state: State,
    start: &State,
    options: &FitOptions,
    max_iterations: usize,
) -> (State, Evaluation, usize) {
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut current = normal_equations(data, &state, start, options);
    while iterations < max_iterations {
        iterations += 1;
        let mut damped = current.jtj;
        for k in 0..P {
            damped[(k, k)] += lambda * current.jtj[(k, k)].max(1e-12);
        }
        let Some(step) = damped.cholesky().map(|c| c.solve(&(-current.jtr))) else {
            lambda *= 10.0;
            continue;
        };
        if step.amax() < STEP_TOLERANCE {
            break;
        }
        // Most steps are accepted, so the trial is evaluated with its derivatives at once.
        let candidate = apply(&state, &step, options);
        let trial = normal_equations(data, &candidate, start, options);
        if trial.cost < current.cost {
            let improvement = (current.cost - trial.cost) / current.cost.max(1e-300);
            (state, current) = (candidate, trial);
            lambda = (lambda * 0.3).max(1e-9);
            if improvement < 1e-6 {
                break;
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e9 {
                break;
            }
        }
    }
    (state, current, iterations)
}

/// Fits a superellipsoid to `points` starting from `start` (centre and axes, z along the fruit;
/// the coarse estimate). `None` with fewer than 12 finite points.
pub fn fit(points: &[Point3<f64>], start: &Isometry3<f64>, options: &FitOptions) -> Option<Fit> {
    let points: Vec<Point3<f64>> = points
        .iter()
        .filter(|p| p.coords.iter().all(|v| v.is_finite()))
        .copied()
        .collect();
    if points.len() < 12 {
        return None;
    }
    let initial = State {
        shape: Superellipsoid {
            a: options.start_axes[0],
            b: options.start_axes[1],
            c: options.start_axes[2],
            e1: options.start_exponents[0],
            e2: options.start_exponents[1],
        },
        centre: start.translation.vector,
        rotation: start.rotation.to_rotation_matrix(),
    };
    // Coarse to fine: converge on a subsample of about `COARSE_POINTS`, then polish on all points
    // (usually one step).
    let stride = points.len().div_ceil(COARSE_POINTS);
    let coarse = Data {
        points: &points,
        stride,
    };
    let centroid = points.iter().map(|p| p.coords).sum::<Vector3<f64>>() / points.len() as f64;
    let towards = (initial.centre - centroid)
        .try_normalize(1e-9)
        .unwrap_or_else(Vector3::zeros);
    let extra = options.starts.saturating_sub(1).min(DEPTH_STARTS.len());
    let starts = std::iter::once(initial).chain(DEPTH_STARTS[..extra].iter().map(|d| State {
        centre: initial.centre + towards * *d,
        ..initial
    }));
    let (mut state, mut last, mut iterations) = if extra == 0 {
        levenberg_marquardt(&coarse, initial, &initial, options, options.max_iterations)
    } else {
        // Each start runs a few iterations on a small subsample; the best goes on.
        let screen = Data {
            points: &points,
            stride: points.len().div_ceil(SCREEN_POINTS),
        };
        let (best, _, screened) = starts
            .map(|from| levenberg_marquardt(&screen, from, &initial, options, SCREEN_ITERATIONS))
            .min_by(|a, b| a.1.cost.total_cmp(&b.1.cost))
            .expect("one start at least");
        let (state, last, more) =
            levenberg_marquardt(&coarse, best, &initial, options, options.max_iterations);
        (state, last, screened + more)
    };
    if stride > 1 {
        let all = Data {
            points: &points,
            stride: 1,
        };
        let more;
        (state, last, more) = levenberg_marquardt(
            &all,
            state,
            &initial,
            options,
            options.max_iterations.saturating_sub(iterations).max(1),
        );
        iterations += more;
    }
    let shape = state.shape;
    let rotation = UnitQuaternion::from_rotation_matrix(&state.rotation);
    let pose = Isometry3::from_parts(Translation3::from(state.centre), rotation);
    // The last evaluation ran over every point; with the radial cost its data term already is
    // the sum of squared distances.
    let squared_distances = match options.cost {
        Cost::Radial => last.data_cost,
        Cost::Solina => {
            let radial = Terms::new(Cost::Radial, &shape, &state.rotation, &state.centre);
            points.iter().map(|p| radial.residual(p).0.powi(2)).sum()
        }
    };
    let rms_distance = (squared_distances / points.len() as f64).sqrt();
    Some(Fit {
        shape,
        pose,
        rms_distance,
        iterations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The analytic gradient matches central differences for both costs.
    #[test]
    fn residual_gradients_match_finite_differences() {
        let s = Superellipsoid {
            a: 0.045,
            b: 0.04,
            c: 0.05,
            e1: 0.6,
            e2: 0.9,
        };
        let rotation = Rotation3::from_euler_angles(0.2, -0.3, 0.7);
        let centre = Vector3::new(0.9, 0.2, 0.45);
        let p = Point3::new(0.93, 0.17, 0.49);
        for cost in [Cost::Solina, Cost::Radial] {
            let (_, analytic) = Terms::new(cost, &s, &rotation, &centre).residual(&p);
            let state = State {
                shape: s,
                centre,
                rotation,
            };
            let wide = FitOptions {
                axis_bounds: [0.0, 1.0],
                exponent_bounds: [0.0, 2.0],
                ..FitOptions::default()
            };
            for k in 0..P {
                let h = 1e-6;
                let mut step = Params::zeros();
                step[k] = h;
                let plus = apply(&state, &step, &wide);
                step[k] = -h;
                let minus = apply(&state, &step, &wide);
                let r = |st: &State| {
                    Terms::new(cost, &st.shape, &st.rotation, &st.centre)
                        .residual(&p)
                        .0
                };
                let numeric = (r(&plus) - r(&minus)) / (2.0 * h);
                let scale = numeric.abs().max(analytic[k].abs()).max(1e-6);
                assert!(
                    (numeric - analytic[k]).abs() / scale < 1e-4,
                    "{cost:?} parameter {k}: analytic {} numeric {numeric}",
                    analytic[k]
                );
            }
        }
    }
}
