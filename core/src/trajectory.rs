//! Timed joint trajectories: what a planner hands an arm to execute.
//!
//! A trajectory is a list of knots (time, positions, velocities); between knots each joint follows
//! the cubic Hermite curve through both ends. Positions and velocities are continuous; acceleration
//! is linear within a segment, so velocity and acceleration bounds can be checked exactly.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::robot::{DOF, Joints};

/// One knot of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Knot {
    /// Seconds from the start of the trajectory.
    pub time: f64,
    /// Joint positions, rad.
    pub positions: Joints,
    /// Joint velocities, rad/s.
    pub velocities: Joints,
}

/// The limits a trajectory must respect.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position per joint, rad.
    pub lower: Joints,
    /// Highest position per joint, rad.
    pub upper: Joints,
    /// Speed limit, rad/s (every joint).
    pub max_velocity: f64,
    /// Acceleration limit, rad/s² (every joint).
    pub max_acceleration: f64,
}

/// A trajectory that cannot be built or would break a limit.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrajectoryError {
    /// No knots, or only one at a non-zero time.
    #[error("a trajectory needs at least one knot starting at t = 0")]
    Empty,
    /// A value is NaN or infinite.
    #[error("knot {knot} holds a non-finite value")]
    NonFinite {
        /// Index of the knot.
        knot: usize,
    },
    /// Knot times must strictly increase.
    #[error("knot {knot} is at {time} s, not after the previous knot")]
    TimeOrder {
        /// Index of the knot.
        knot: usize,
        /// Its time, s.
        time: f64,
    },
    /// A knot lies outside the joint's range.
    #[error("knot {knot}: joint {} at {value:.4} rad is outside its limits", joint + 1)]
    Position {
        /// Index of the knot.
        knot: usize,
        /// Zero-based joint index.
        joint: usize,
        /// The offending position, rad.
        value: f64,
    },
    /// A segment moves a joint faster than allowed.
    #[error("segment {segment}: joint {} reaches {value:.3} rad/s (limit {limit:.3})", joint + 1)]
    Velocity {
        /// Index of the segment (knot i to i + 1).
        segment: usize,
        /// Zero-based joint index.
        joint: usize,
        /// Peak speed, rad/s.
        value: f64,
        /// The limit, rad/s.
        limit: f64,
    },
    /// A segment accelerates a joint harder than allowed.
    #[error("segment {segment}: joint {} reaches {value:.3} rad/s² (limit {limit:.3})", joint + 1)]
    Acceleration {
        /// Index of the segment (knot i to i + 1).
        segment: usize,
        /// Zero-based joint index.
        joint: usize,
        /// Peak acceleration, rad/s².
        value: f64,
        /// The limit, rad/s².
        limit: f64,
    },
}

/// A timed joint trajectory (knots joined by cubic Hermite segments).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointTrajectory {
    knots: Vec<Knot>,
}

/// Allowed slack on limit checks, relative, so a trajectory timed exactly at a limit passes.
const LIMIT_SLACK: f64 = 1e-9;
/// Timed trajectories stay this share inside the speed and acceleration limits, so rounding in
/// the knots of short phases cannot push a phase past them.
pub(crate) const LIMIT_MARGIN: f64 = 1e-4;
/// Waypoints closer than this (rad, largest joint) are one waypoint.
const MIN_SEGMENT: f64 = 1e-6;

impl JointTrajectory {
    /// Builds a trajectory from knots, checking order and finiteness (not limits: see
    /// [`JointTrajectory::check_limits`]).
    pub fn new(knots: Vec<Knot>) -> Result<Self, TrajectoryError> {
        let first = knots.first().ok_or(TrajectoryError::Empty)?;
        if first.time != 0.0 {
            return Err(TrajectoryError::Empty);
        }
        for (i, k) in knots.iter().enumerate() {
            let finite = k.time.is_finite()
                && k.positions
                    .iter()
                    .chain(k.velocities.iter())
                    .all(|v| v.is_finite());
            if !finite {
                return Err(TrajectoryError::NonFinite { knot: i });
            }
            if i > 0 && k.time <= knots[i - 1].time {
                return Err(TrajectoryError::TimeOrder {
                    knot: i,
                    time: k.time,
                });
            }
        }
        Ok(JointTrajectory { knots })
    }

    /// A trajectory that stops at every waypoint and runs each straight joint-space segment in
    /// the least time the limits allow: every joint on the segment's line, the leading joint on a
    /// trapezoidal speed profile (accelerate at the limit, cruise at the speed limit, brake), a
    /// triangle when the segment is too short to reach full speed. Each phase is a quadratic or a
    /// line, which the cubic Hermite knots represent exactly.
    pub fn through_waypoints(
        waypoints: &[Joints],
        max_velocity: f64,
        max_acceleration: f64,
    ) -> Result<Self, TrajectoryError> {
        let first = waypoints.first().ok_or(TrajectoryError::Empty)?;
        let mut knots = vec![Knot {
            time: 0.0,
            positions: *first,
            velocities: Joints::zeros(),
        }];
        let max_velocity = max_velocity * (1.0 - LIMIT_MARGIN);
        let max_acceleration = max_acceleration * (1.0 - LIMIT_MARGIN);
        let mut time = 0.0;
        let mut from = *first;
        for to in &waypoints[1..] {
            let delta = to - from;
            // Path length in the leading joint's radians; `unit` moves every joint in step.
            let length = delta.amax();
            // A waypoint under a microradian on is no motion: it merges with the next (timed,
            // its microsecond phases would lose the acceleration to rounding).
            if length < MIN_SEGMENT || !length.is_finite() {
                continue;
            }
            let pair = [from, *to];
            from = *to;
            let unit = delta / length;
            let ramp = max_velocity * max_velocity / max_acceleration;
            let (peak, ramp_time, cruise_time) = if length >= ramp {
                (
                    max_velocity,
                    max_velocity / max_acceleration,
                    (length - ramp) / max_velocity,
                )
            } else {
                let peak = (length * max_acceleration).sqrt();
                (peak, peak / max_acceleration, 0.0)
            };
            let ramp_length = peak * ramp_time / 2.0;
            let mut push = |dt: f64, positions: Joints, speed: f64| {
                time += dt;
                knots.push(Knot {
                    time,
                    positions,
                    velocities: unit * speed,
                });
            };
            push(ramp_time, pair[0] + unit * ramp_length, peak);
            if cruise_time > 0.0 {
                push(cruise_time, pair[1] - unit * ramp_length, peak);
            }
            push(ramp_time, pair[1], 0.0);
        }
        JointTrajectory::new(knots)
    }

    /// The knots.
    pub fn knots(&self) -> &[Knot] {
        &self.knots
    }

    /// Total duration, s.
    pub fn duration(&self) -> f64 {
        self.knots.last().map_or(0.0, |k| k.time)
    }

    /// Positions where the trajectory starts.
    pub fn start(&self) -> Joints {
        self.knots[0].positions
    }

    /// Positions where the trajectory ends.
    pub fn end(&self) -> Joints {
        self.knots[self.knots.len() - 1].positions
    }

    /// Positions and velocities at time `t` (clamped to the trajectory's span).
    pub fn sample(&self, t: f64) -> (Joints, Joints) {
        let t = t.clamp(0.0, self.duration());
        let i = self
            .knots
            .partition_point(|k| k.time <= t)
            .saturating_sub(1);
        if i + 1 >= self.knots.len() {
            let last = &self.knots[self.knots.len() - 1];
            return (last.positions, last.velocities);
        }
        Segment::new(&self.knots[i], &self.knots[i + 1]).at(t - self.knots[i].time)
    }

    /// Checks every knot against the position limits and every segment against the speed and
    /// acceleration limits, exactly (acceleration is linear within a segment).
    pub fn check_limits(&self, limits: &JointLimits) -> Result<(), TrajectoryError> {
        for (i, k) in self.knots.iter().enumerate() {
            for j in 0..DOF {
                let v = k.positions[j];
                if v < limits.lower[j] - LIMIT_SLACK || v > limits.upper[j] + LIMIT_SLACK {
                    return Err(TrajectoryError::Position {
                        knot: i,
                        joint: j,
                        value: v,
                    });
                }
            }
        }
        let v_limit = limits.max_velocity * (1.0 + LIMIT_SLACK);
        let a_limit = limits.max_acceleration * (1.0 + LIMIT_SLACK);
        for (s, pair) in self.knots.windows(2).enumerate() {
            let segment = Segment::new(&pair[0], &pair[1]);
            for j in 0..DOF {
                let (v, a) = segment.peaks(j);
                if v > v_limit {
                    return Err(TrajectoryError::Velocity {
                        segment: s,
                        joint: j,
                        value: v,
                        limit: limits.max_velocity,
                    });
                }
                if a > a_limit {
                    return Err(TrajectoryError::Acceleration {
                        segment: s,
                        joint: j,
                        value: a,
                        limit: limits.max_acceleration,
                    });
                }
            }
        }
        Ok(())
    }
}

/// One cubic segment per joint: q(s) = c0 + c1 s + c2 s² + c3 s³ for s in [0, T].
struct Segment {
    duration: f64,
    c: [Joints; 4],
}

impl Segment {
    fn new(from: &Knot, to: &Knot) -> Self {
        let t = to.time - from.time;
        let dq = to.positions - from.positions;
        let c2 = (3.0 * dq - (2.0 * from.velocities + to.velocities) * t) / (t * t);
        let c3 = (-2.0 * dq + (from.velocities + to.velocities) * t) / (t * t * t);
        Segment {
            duration: t,
            c: [from.positions, from.velocities, c2, c3],
        }
    }

    fn at(&self, s: f64) -> (Joints, Joints) {
        let [c0, c1, c2, c3] = &self.c;
        let q = c0 + s * (c1 + s * (c2 + s * c3));
        let v = c1 + s * (2.0 * c2 + 3.0 * s * c3);
        (q, v)
    }

    /// Peak |velocity| and |acceleration| of joint `j` over the segment.
    fn peaks(&self, j: usize) -> (f64, f64) {
        let (c1, c2, c3) = (self.c[1][j], self.c[2][j], self.c[3][j]);
        let t = self.duration;
        let velocity = |s: f64| c1 + 2.0 * c2 * s + 3.0 * c3 * s * s;
        let mut v = velocity(0.0).abs().max(velocity(t).abs());
        if c3 != 0.0 {
            let vertex = -c2 / (3.0 * c3);
            if (0.0..=t).contains(&vertex) {
                v = v.max(velocity(vertex).abs());
            }
        }
        let a = (2.0 * c2).abs().max((2.0 * c2 + 6.0 * c3 * t).abs());
        (v, a)
    }
}
