//! Inverse kinematics for the 7-joint arm: damped least squares on the full pose (or on position
//! alone), with the arm's redundancy spent on staying close to the seed configuration.
//!
//! Each attempt iterates `dq = J^T (J J^T + λ²I)^-1 e + N k (q_seed - q)`, where `e` stacks the
//! position error and the rotation-vector orientation error, `N` projects onto the Jacobian's null
//! space (the elbow's self-motion for a 7-joint arm), and joints are clamped into their limits
//! after every step. The first attempt starts at the seed; later ones restart from random
//! configurations drawn from a seeded generator, so a call is deterministic for a given
//! [`IkOptions::rng_seed`] unless the time budget cuts it short. Joints with more than a full turn
//! of travel are shifted by whole turns to land nearest the seed.

use std::f64::consts::{PI, TAU};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point3, SMatrix, SVector};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use thiserror::Error;

use super::model::ArmModel;
use super::{DOF, Joints};

/// What the tool centre point must reach, in the arm's base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkTarget {
    /// Full position and orientation of the tool centre point.
    Pose(Isometry3<f64>),
    /// Position only; the tool may point anywhere (quick reachability tests).
    Position(Point3<f64>),
}

/// Budget and tolerances of one IK call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Attempts including the one from the seed.
    pub max_attempts: usize,
    /// Iterations allowed per attempt.
    pub max_iterations: usize,
    /// Wall-clock budget for the whole call, checked between attempts; `None` for
    /// attempts-only (fully deterministic).
    pub time_budget: Option<Duration>,
    /// Accepted solutions to collect before returning the one closest to the seed; 1 returns
    /// the first. When attempts or time run out, the closest found so far is returned.
    pub solutions: usize,
    /// Accepted position error, m.
    pub position_tolerance: f64,
    /// Accepted orientation error, rad.
    pub orientation_tolerance: f64,
    /// Seed of the restart generator.
    pub rng_seed: u64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            max_attempts: 64,
            max_iterations: 80,
            time_budget: Some(Duration::from_millis(5)),
            solutions: 1,
            position_tolerance: 1e-5,
            orientation_tolerance: 1e-4,
            rng_seed: 0x5eed,
        }
    }
}

/// A configuration that reaches the target within tolerance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// The joint angles, within limits.
    pub joints: Joints,
    /// Remaining position error, m.
    pub position_error: f64,
    /// Remaining orientation error, rad (0 for position-only targets).
    pub orientation_error: f64,
    /// Attempts made by the call.
    pub attempts: usize,
}

/// Why IK found no acceptable configuration.
#[derive(Debug, Error, Clone, Copy, PartialEq)]
pub enum IkError {
    /// All attempts ran without an acceptable solution: the target is out of reach, blocked by
    /// joint limits, or every solution was rejected by the caller's validity check.
    #[error(
        "no IK solution after {attempts} attempts ({rejected} converged but were rejected); closest: {best_position_error:.4} m, {best_orientation_error:.4} rad"
    )]
    NotFound {
        /// Attempts made.
        attempts: usize,
        /// Converged solutions the validity check rejected.
        rejected: usize,
        /// Smallest position error seen, m.
        best_position_error: f64,
        /// Orientation error at that point, rad.
        best_orientation_error: f64,
    },
    /// The target or the seed holds a value that is not a finite number.
    #[error("IK needs a finite target and seed")]
    NonFinite,
    /// The time budget ran out first.
    #[error("IK time budget of {budget:?} ran out after {attempts} attempts")]
    TimedOut {
        /// The budget that was exceeded.
        budget: Duration,
        /// Attempts made.
        attempts: usize,
    },
}

/// Step limits that keep the linearisation honest far from the target.
const MAX_POSITION_STEP: f64 = 0.1;
const MAX_ROTATION_STEP: f64 = 0.5;
/// Damping of the least-squares step: λ² = DAMPING + ERROR_DAMPING |e|² (Levenberg-Marquardt
/// style: heavy while far from the target or near a singularity, vanishing at convergence).
const DAMPING: f64 = 1e-6;
const ERROR_DAMPING: f64 = 1.0;
/// Largest single-joint motion of one step, rad.
const MAX_JOINT_STEP: f64 = 0.5;
/// Gain of the null-space pull towards the seed while converging.
const SEED_PULL: f64 = 0.1;
/// Gain of the null-space pull, iteration budget and end criterion (rad) of the polish.
const POLISH_PULL: f64 = 0.8;
const POLISH_ITERATIONS: usize = 30;
const POLISH_DONE: f64 = 1e-3;
/// An attempt that has not cut its error by `STALL_PROGRESS` within `STALL_WINDOW` iterations
/// is abandoned for a restart.
const STALL_PROGRESS: f64 = 0.01;
const STALL_WINDOW: usize = 10;
/// Largest joint motion the null-space pull may ask for in one step, rad.
const MAX_PULL_STEP: f64 = 0.1;

impl ArmModel {
    /// Solves IK for `target`, starting from `seed`, among solutions that `accept` approves
    /// (e.g. a collision check). With the default options this is the solution the seed
    /// converges to when there is one, so consecutive calls move the arm continuously; with
    /// [`IkOptions::solutions`] above 1, the closest to the seed of that many.
    pub fn solve_ik(
        &self,
        target: &IkTarget,
        seed: &Joints,
        options: &IkOptions,
        mut accept: impl FnMut(&Joints) -> bool,
    ) -> Result<IkSolution, IkError> {
        let finite_target = match target {
            IkTarget::Pose(p) => {
                p.translation.vector.iter().all(|v| v.is_finite())
                    && p.rotation.coords.iter().all(|v| v.is_finite())
            }
            IkTarget::Position(p) => p.iter().all(|v| v.is_finite()),
        };
        if !finite_target || !seed.iter().all(|v| v.is_finite()) {
            return Err(IkError::NonFinite);
        }
        let started = Instant::now();
        let mut rng = Pcg64Mcg::seed_from_u64(options.rng_seed);
        let seed = self.clamp(seed);
        let wanted = options.solutions.max(1);
        let mut found = 0;
        let mut closest: Option<IkSolution> = None;
        let mut rejected = 0;
        let mut best = (f64::INFINITY, f64::INFINITY);
        let mut attempts = 0;
        while attempts < options.max_attempts && found < wanted {
            if let Some(budget) = options.time_budget
                && attempts > 0
                && started.elapsed() > budget
            {
                return closest.ok_or(IkError::TimedOut { budget, attempts });
            }
            let start = if attempts == 0 {
                seed
            } else {
                self.random_near(&seed, &mut rng)
            };
            // The attempt from the seed is worth every iteration; restarts give up on a stall.
            let descent = self.descend(target, &seed, start, options, attempts == 0);
            attempts += 1;
            match descent {
                Descent::Converged(q, pe, oe) => {
                    let q = self.nearest_turn(&q, &seed);
                    if !accept(&q) {
                        rejected += 1;
                        continue;
                    }
                    found += 1;
                    let nearer = closest
                        .as_ref()
                        .is_none_or(|c| (q - seed).norm() < (c.joints - seed).norm());
                    if nearer {
                        closest = Some(IkSolution {
                            joints: q,
                            position_error: pe,
                            orientation_error: oe,
                            attempts,
                        });
                    }
                }
                Descent::Stalled(pe, oe) => {
                    if pe < best.0 {
                        best = (pe, oe);
                    }
                }
            }
        }
        closest
            .map(|c| IkSolution { attempts, ..c })
            .ok_or(IkError::NotFound {
                attempts,
                rejected,
                best_position_error: best.0,
                best_orientation_error: best.1,
            })
    }

    /// One damped-least-squares descent from `q`, then a polish that spends the null space on
    /// moving towards the seed while holding the target.
    fn descend(
        &self,
        target: &IkTarget,
        seed: &Joints,
        mut q: Joints,
        o: &IkOptions,
        patient: bool,
    ) -> Descent {
        let mut errors = (f64::INFINITY, f64::INFINITY);
        let (mut best, mut best_at) = (f64::INFINITY, 0);
        for iteration in 0..o.max_iterations {
            let step = self.step(target, seed, &q, SEED_PULL, o);
            errors = step.errors;
            if step.converged {
                let (q, (pe, oe)) = self.polish(target, seed, (q, errors), o);
                return Descent::Converged(q, pe, oe);
            }
            // Metres plus rotation at 0.1 m per radian: roughly a tool length's arc.
            let combined = errors.0 + 0.1 * errors.1;
            if combined < best * (1.0 - STALL_PROGRESS) {
                (best, best_at) = (combined, iteration);
            } else if !patient && iteration - best_at >= STALL_WINDOW {
                break; // a local minimum or a limit: a restart does better
            }
            match step.next {
                Some(next) => q = next,
                None => break,
            }
        }
        Descent::Stalled(errors.0, errors.1)
    }

    /// Null-space steps towards the seed from a converged `q` (each step also corrects the task
    /// error it caused), then plain steps back into tolerance; the polished configuration and its
    /// errors are kept only if it reaches the target again.
    fn polish(
        &self,
        target: &IkTarget,
        seed: &Joints,
        converged: (Joints, (f64, f64)),
        o: &IkOptions,
    ) -> (Joints, (f64, f64)) {
        let mut q = converged.0;
        for _ in 0..POLISH_ITERATIONS {
            let Some(next) = self.step(target, seed, &q, POLISH_PULL, o).next else {
                return converged;
            };
            let moved = (next - q).amax();
            q = next;
            if moved < POLISH_DONE {
                break;
            }
        }
        for _ in 0..o.max_iterations {
            let step = self.step(target, seed, &q, 0.0, o);
            if step.converged {
                return (q, step.errors);
            }
            match step.next {
                Some(next) => q = next,
                None => break,
            }
        }
        converged
    }

    /// The task error at `q` and one clamped damped-least-squares step from it, with a
    /// null-space pull of gain `pull` towards the seed. Joints that the step would drive past a
    /// limit are locked at the limit and the step is recomputed without them, so the others take
    /// up the motion instead of stalling.
    fn step(&self, target: &IkTarget, seed: &Joints, q: &Joints, pull: f64, o: &IkOptions) -> Step {
        let frames = self.joint_frames(q);
        let tcp = self.link_pose_from(&frames, self.tcp_link());
        let ep = match target {
            IkTarget::Pose(goal) => goal.translation.vector - tcp.translation.vector,
            IkTarget::Position(goal) => goal.coords - tcp.translation.vector,
        };
        let eo = match target {
            IkTarget::Pose(goal) => (goal.rotation * tcp.rotation.inverse()).scaled_axis(),
            IkTarget::Position(_) => nalgebra::Vector3::zeros(),
        };
        let errors = (ep.norm(), eo.norm());
        let converged = errors.0 <= o.position_tolerance && errors.1 <= o.orientation_tolerance;
        let ep = clamp_norm(ep, MAX_POSITION_STEP);
        let eo = clamp_norm(eo, MAX_ROTATION_STEP);
        let mut jac = self.jacobian_from(&frames, &Point3::from(tcp.translation.vector));
        let mut pull = (seed - q) * pull;
        let largest = pull.amax();
        if largest > MAX_PULL_STEP {
            pull *= MAX_PULL_STEP / largest;
        }
        let (lower, upper) = (self.lower_limits(), self.upper_limits());
        let mut next = None;
        for _ in 0..DOF {
            let dq = match target {
                IkTarget::Pose(_) => {
                    let e = SVector::<f64, 6>::new(ep.x, ep.y, ep.z, eo.x, eo.y, eo.z);
                    dls_step(&jac, &e, &pull)
                }
                IkTarget::Position(_) => dls_step(&jac.fixed_rows::<3>(0).into_owned(), &ep, &pull),
            };
            let Some(dq) = dq else {
                return Step {
                    errors,
                    converged,
                    next: None,
                };
            };
            let moved = q + dq;
            let mut locked_any = false;
            for i in 0..DOF {
                let past =
                    (moved[i] < lower[i] && dq[i] < 0.0) || (moved[i] > upper[i] && dq[i] > 0.0);
                if past && jac.column(i).iter().any(|v| *v != 0.0) {
                    jac.column_mut(i).fill(0.0);
                    pull[i] = 0.0;
                    locked_any = true;
                }
            }
            // With every joint locked the last step stands, clamped.
            next = Some(self.clamp(&moved));
            if !locked_any {
                break;
            }
        }
        Step {
            errors,
            converged,
            next,
        }
    }

    /// A random restart: joints with a full turn or more of travel stay within half a turn of the
    /// seed (wider offsets are the same posture); the others span their whole range.
    fn random_near(&self, seed: &Joints, rng: &mut Pcg64Mcg) -> Joints {
        Joints::from_fn(|i, _| {
            let j = &self.joints()[i];
            let (lo, hi) = if j.upper - j.lower >= TAU {
                ((seed[i] - PI).max(j.lower), (seed[i] + PI).min(j.upper))
            } else {
                (j.lower, j.upper)
            };
            rng.random_range(lo..=hi)
        })
    }

    /// `q` with each joint moved by whole turns to lie as close to `seed` as its limits allow.
    pub fn nearest_turn(&self, q: &Joints, seed: &Joints) -> Joints {
        Joints::from_fn(|i, _| {
            let j = &self.joints()[i];
            let shifted = q[i] + ((seed[i] - q[i]) / TAU).round() * TAU;
            [shifted, shifted - TAU, shifted + TAU, q[i]]
                .into_iter()
                .filter(|v| *v >= j.lower && *v <= j.upper)
                .min_by(|a, b| (a - seed[i]).abs().total_cmp(&(b - seed[i]).abs()))
                .unwrap_or(q[i])
        })
    }
}

fn clamp_norm(v: nalgebra::Vector3<f64>, max: f64) -> nalgebra::Vector3<f64> {
    let n = v.norm();
    if n > max { v * (max / n) } else { v }
}

/// What one iteration saw and where it goes next (`None` on non-finite input).
struct Step {
    errors: (f64, f64),
    converged: bool,
    next: Option<Joints>,
}

enum Descent {
    Converged(Joints, f64, f64),
    Stalled(f64, f64),
}

/// Damped least-squares step for an `R`-row task plus the null-space projection of `pull`.
/// `None` when the damped normal matrix is not positive definite (non-finite input).
fn dls_step<const R: usize>(
    jac: &SMatrix<f64, R, DOF>,
    error: &SVector<f64, R>,
    pull: &Joints,
) -> Option<Joints> {
    let damping = DAMPING + ERROR_DAMPING * error.norm_squared();
    let normal = jac * jac.transpose() + SMatrix::<f64, R, R>::identity() * damping;
    let chol = normal.cholesky()?;
    let task = jac.transpose() * chol.solve(error);
    let null = pull - jac.transpose() * chol.solve(&(jac * pull));
    let dq = task + null;
    let largest = dq.amax();
    Some(if largest > MAX_JOINT_STEP {
        dq * (MAX_JOINT_STEP / largest)
    } else {
        dq
    })
}
