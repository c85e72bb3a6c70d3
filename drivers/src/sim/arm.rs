//! One simulated xArm7's joint motion: trajectories followed exactly (they were checked against
//! the limits when accepted), servo targets tracked under the speed and acceleration limits, a
//! controller's servo stream followed as the xArm's servo mode follows it, and stops that brake
//! at the acceleration limit.

use vader_core::hal::{ArmFault, ArmMotion};
use vader_core::robot::{DOF, Joints};
use vader_core::trajectory::{JointLimits, JointTrajectory};

/// What the arm is currently told to do.
#[derive(Debug, Clone, PartialEq)]
pub enum ArmCommand {
    /// Hold still.
    Hold,
    /// Follow a trajectory that started at `start` (world time, s).
    Trajectory {
        /// The trajectory.
        trajectory: JointTrajectory,
        /// World time at which it started, s.
        start: f64,
    },
    /// Track the latest servo target.
    Servo(Joints),
    /// Follow a stream of servo targets as the xArm controller's servo mode does: straight from
    /// where the arm was when the latest target came to it, over one period of the stream, so
    /// the arm runs one period behind the stream and on its path (a per-joint tracker would lag
    /// each joint by its own speed, off the path the stream was checked along).
    Stream {
        /// Where the arm was when the target came.
        from: Joints,
        /// The latest target.
        to: Joints,
        /// When it came (world time, s).
        began: f64,
        /// How long the move to it takes, s: the stream's period, or longer where the move
        /// would exceed a joint's speed limit.
        period: f64,
    },
    /// Brake to a stop.
    Stop,
}

/// The period a servo stream is taken to have before its second target comes, s (100 Hz, as
/// VADER's xArm client streams).
const STREAM_PERIOD: f64 = 0.01;

/// Joint state and command of one simulated arm.
#[derive(Debug, Clone, PartialEq)]
pub struct SimArm {
    /// Arm name.
    pub name: String,
    /// Joint positions, rad.
    pub positions: Joints,
    /// Joint velocities, rad/s.
    pub velocities: Joints,
    /// Current command.
    pub command: ArmCommand,
    /// Active fault.
    pub fault: Option<ArmFault>,
    /// The limits the arm moves under.
    pub limits: JointLimits,
}

impl SimArm {
    /// An arm standing at `positions`.
    pub fn new(name: &str, positions: Joints, limits: JointLimits) -> Self {
        SimArm {
            name: name.to_string(),
            positions,
            velocities: Joints::zeros(),
            command: ArmCommand::Hold,
            fault: None,
            limits,
        }
    }

    /// What the arm is doing, as its state report says.
    pub fn motion(&self) -> ArmMotion {
        match (&self.command, &self.fault) {
            (_, Some(_)) => ArmMotion::Stopped,
            (ArmCommand::Hold, None) => ArmMotion::Ready,
            (ArmCommand::Trajectory { .. }, None) => ArmMotion::Executing,
            (ArmCommand::Servo(_) | ArmCommand::Stream { .. }, None) => ArmMotion::Servoing,
            (ArmCommand::Stop, None) => ArmMotion::Stopped,
        }
    }

    /// Advances the joints by `dt` to world time `now` (the end of the step).
    pub fn step(&mut self, now: f64, dt: f64) {
        match &self.command {
            ArmCommand::Hold => self.velocities = Joints::zeros(),
            ArmCommand::Trajectory { trajectory, start } => {
                let (q, v) = trajectory.sample(now - start);
                self.positions = q;
                self.velocities = v;
                if now - start >= trajectory.duration() {
                    self.velocities = Joints::zeros();
                    self.command = ArmCommand::Hold;
                }
            }
            ArmCommand::Servo(target) => {
                let target = *target;
                self.track(&target, dt);
            }
            ArmCommand::Stream {
                from,
                to,
                began,
                period,
            } => {
                let s = ((now - began) / period).clamp(0.0, 1.0);
                self.positions = from + (to - from) * s;
                self.velocities = match s < 1.0 {
                    true => (to - from) / *period,
                    false => Joints::zeros(),
                };
            }
            ArmCommand::Stop => {
                let dv = self.limits.max_acceleration * dt;
                for j in 0..DOF {
                    let v = self.velocities[j];
                    let braked = v.signum() * (v.abs() - dv).max(0.0);
                    self.positions[j] += 0.5 * (v + braked) * dt;
                    self.velocities[j] = braked;
                }
                if self.velocities.iter().all(|v| *v == 0.0) {
                    self.command = ArmCommand::Hold;
                }
            }
        }
    }

    /// Takes `target`, streamed at world time `now` (the previous target came at `last`), as the
    /// xArm's servo mode does ([`ArmCommand::Stream`]): the move to it lasts the time since the
    /// previous target (between one and fifty milliseconds), or as long as the joints' speed
    /// limit needs.
    pub fn stream(&mut self, target: &Joints, now: f64, last: Option<f64>) {
        let since = last.map_or(STREAM_PERIOD, |t| now - t);
        let slowest = (0..DOF)
            .map(|j| (target[j] - self.positions[j]).abs() / self.limits.max_velocity)
            .fold(0.0, f64::max);
        self.command = ArmCommand::Stream {
            from: self.positions,
            to: *target,
            began: now,
            period: since.clamp(0.001, 0.05).max(slowest),
        };
    }

    /// One step towards a fixed target: as fast as allowed, braking in time to land on it.
    fn track(&mut self, target: &Joints, dt: f64) {
        let (vmax, amax) = (self.limits.max_velocity, self.limits.max_acceleration);
        let dv = amax * dt;
        for j in 0..DOF {
            let error = target[j] - self.positions[j];
            let v = self.velocities[j];
            let desired = error.signum() * braking_speed(error.abs(), dv, dt).min(vmax);
            let next = desired.clamp(v - dv, v + dv);
            if (error - next * dt) * error <= 0.0 {
                // Reaches (or, by rounding, would just pass) the target: land on it.
                self.positions[j] = target[j];
                self.velocities[j] = error / dt;
            } else {
                self.positions[j] += next * dt;
                self.velocities[j] = next;
            }
        }
    }

    /// Stops dead after a collision: back to the last free configuration, zero speed, faulted.
    pub fn halt_with(&mut self, fault: ArmFault, last_free: Joints) {
        self.positions = last_free;
        self.velocities = Joints::zeros();
        self.command = ArmCommand::Hold;
        self.fault = Some(fault);
    }
}

/// The fastest speed from which braking by `dv` per step of `dt` stops exactly `distance` ahead.
/// Positions advance with each step's new velocity (semi-implicit Euler), so braking from
/// (m + f) dv, m whole and f in [0, 1), covers dv dt (m + 1)(m / 2 + f); solve for m, then f.
fn braking_speed(distance: f64, dv: f64, dt: f64) -> f64 {
    let d = distance / (dv * dt);
    let m = (((1.0 + 8.0 * d).sqrt() - 1.0) / 2.0).floor();
    let f = (d / (m + 1.0) - m / 2.0).clamp(0.0, 1.0);
    (m + f) * dv
}
