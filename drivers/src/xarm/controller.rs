//! A simulated xArm controller at the protocol level: it answers command frames as the real
//! controller does (enable, state, mode, errors, joint moves, servo targets, reads) and moves a
//! simulated arm under its limits, for the driver's tests and for users without an arm. The TCP
//! server around it serves this over the network.
//!
//! The state machine, as the xArm SDK describes the controller: motion needs the arm enabled, the
//! state set to motion (0) and no error. A stop (state 4), an error or a mode change leaves the
//! arm stopped until the state is set to motion again. Joint and straight-line moves run in
//! position mode (0), servo targets in servo mode (1). States read back as 1 (moving), 2 (ready, standing still),
//! 3 (paused) or 4 (stopped).

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use vader_core::hal::ArmMotion;
use vader_core::robot::{ArmModel, IkOptions, IkTarget, Joints};
use vader_core::trajectory::{JointLimits, JointTrajectory, Knot};

use super::protocol::{Register, Reply, Report, Request, Status, floats, read_floats};
use crate::sim::arm::{ArmCommand, SimArm};

/// Controller states as `GetState` reports them.
pub mod state {
    /// Moving: executing queued motion commands.
    pub const MOVING: u8 = 1;
    /// Ready: enabled, in the motion state, standing still.
    pub const READY: u8 = 2;
    /// Paused: motion held where it is, resumed by setting the state again.
    pub const PAUSED: u8 = 3;
    /// Stopped: needs the motion state set again.
    pub const STOPPED: u8 = 4;
}

/// The firmware the simulated controller answers as. UFactory's SDK reads it on connect: from
/// 1.8.6 it switches to the 0x0003 protocol identifier (the same frames), from 2.0.102 it waits
/// for motion-feedback frames, which this simulator does not send, so it answers as a 1.x.
pub const FIRMWARE: &str = "v1.13.0";
/// The simulated robot's serial number (digits 2..6 at 1300 and above: the SDK's 1300 series).
pub const ROBOT_SN: &str = "XI1300V0001";
/// The simulated control box's serial number.
pub const CONTROL_BOX_SN: &str = "AC1300V0001";
/// The arm type the version text names (UFactory's code for the xArm7 whose joint limits
/// the shipped URDF has).
const ARM_TYPE: u8 = 7;
/// Bytes of the version and serial-number registers' text.
const IDENTITY_BYTES: usize = 40;

/// `text` NUL-padded (or cut) to the identity registers' 40 bytes.
fn identity(text: &str) -> Vec<u8> {
    let mut bytes = text.as_bytes().to_vec();
    bytes.resize(IDENTITY_BYTES, 0);
    bytes
}

/// Error code of a command in a mode that does not take it (a VADER convention; the real
/// controller reports its own codes).
pub const ERROR_WRONG_MODE: u8 = 1;

/// The warning a command with no solution raises (the controller's code 14).
pub const WARNING_NO_SOLUTION: u8 = 14;

/// The warning a register the controller does not have raises (code 13, "user command control
/// code does not exist").
pub const WARNING_UNKNOWN_COMMAND: u8 = 13;

/// The error a collision raises (code 31, "collision caused abnormal current").
pub const ERROR_COLLISION: u8 = 31;

/// The error a self-collision raises (code 22, "self-collision error").
pub const ERROR_SELF_COLLISION: u8 = 22;

/// The error a servo target beyond a joint's limits raises (code 23, "joints angle exceed
/// limit"): the arm stops until the error is cleaned and motion enabled again.
pub const ERROR_JOINT_LIMIT: u8 = 23;

/// Straight-line moves: the IK step along the line, m, and the largest joint change allowed
/// between steps, rad.
const LINE_STEP: f64 = 0.002;
const LINE_JUMP: f64 = 0.2;

/// A pose from the protocol's x, y, z mm and roll, pitch, yaw rad.
fn pose_from(v: &[f32; 6]) -> Isometry3<f64> {
    let [x, y, z, roll, pitch, yaw] = v.map(f64::from);
    Isometry3::from_parts(
        Translation3::new(x / 1000.0, y / 1000.0, z / 1000.0),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// A straight-line move's nine floats (x, y, z mm, roll, pitch, yaw rad, speed mm/s,
/// acceleration mm/s², time) and the reply's data, from either form the register takes: the
/// nine floats alone (VADER's client, the SDK before firmware 1.11.100), or the SDK's common
/// form (firmware 1.10.0 and later): ten floats (the tenth a blend radius, mm, -1 for none) then
/// the coordinate frame (0 base, 1 tool), whether the orientation is an axis-angle, the
/// only-check flag and, optionally, the motion type, answered with three bytes. Only moves in
/// the base frame in roll-pitch-yaw that are carried out are simulated; a blend radius is
/// taken as none (each line stops at its end).
fn line_payload(p: &[u8]) -> Option<([f32; 9], Vec<u8>)> {
    match p.len() {
        36 => Some((read_floats::<9>(p, "move line").ok()?, Vec::new())),
        43 | 44 => {
            let (coord, axis_angle, only_check) = (p[40], p[41], p[42]);
            if coord != 0 || axis_angle != 0 || only_check != 0 {
                return None;
            }
            let v = read_floats::<10>(&p[..40], "move line").ok()?;
            Some((std::array::from_fn(|i| v[i]), vec![0; 3]))
        }
        _ => None,
    }
}

/// The simulated controller of one arm.
pub struct Controller {
    model: ArmModel,
    arm: SimArm,
    enabled: bool,
    stopped: bool,
    paused: bool,
    mode: u8,
    error: u8,
    warning: u8,
    tcp_offset: [f32; 6],
    time: f64,
    /// When the latest servo target came (controller time, s): the stream's period.
    last_servo: Option<f64>,
    handled: usize,
}

impl Controller {
    /// A controller of an arm with `model`, standing at `positions`, moving under `limits`;
    /// it starts disabled and stopped, as a controller does at power-on.
    pub fn new(model: ArmModel, positions: Joints, limits: JointLimits) -> Controller {
        Controller {
            model,
            arm: SimArm::new("xarm", positions, limits),
            enabled: false,
            stopped: true,
            paused: false,
            mode: 0,
            error: 0,
            warning: 0,
            tcp_offset: [0.0; 6],
            time: 0.0,
            last_servo: None,
            handled: 0,
        }
    }

    /// Puts the stopped arm at `positions`: the xArm's collision rebound, backing off the
    /// contact it stopped at (the HIL rig's world says where it was last free), so that once
    /// its error is cleaned it can be moved away without touching again.
    pub fn rebound(&mut self, positions: &Joints) {
        self.arm.positions = *positions;
        self.arm.velocities = Joints::zeros();
        self.arm.command = ArmCommand::Hold;
    }

    /// Injects a controller error (as a collision or overload would raise): the arm stops.
    pub fn raise_error(&mut self, code: u8) {
        self.error = code;
        self.halt();
    }

    fn halt(&mut self) {
        self.stopped = true;
        self.arm.command = ArmCommand::Stop;
    }

    fn moving(&self) -> bool {
        match self.arm.command {
            ArmCommand::Hold => false,
            ArmCommand::Stop => self.arm.velocities.amax() > 0.0,
            ArmCommand::Trajectory { .. } | ArmCommand::Servo(_) | ArmCommand::Stream { .. } => {
                true
            }
        }
    }

    /// The state `GetState` reports.
    pub fn state(&self) -> u8 {
        if self.stopped || self.error != 0 || !self.enabled {
            state::STOPPED
        } else if self.paused {
            state::PAUSED
        } else if self.moving() {
            state::MOVING
        } else {
            state::READY
        }
    }

    /// Advances the arm by `dt` seconds.
    pub fn step(&mut self, dt: f64) {
        if self.paused {
            return;
        }
        self.time += dt;
        self.arm.step(self.time, dt);
    }

    /// The error code standing (0: none).
    pub fn error(&self) -> u8 {
        self.error
    }

    /// Joint positions now.
    pub fn joints(&self) -> Joints {
        self.arm.positions
    }

    /// The real-time report now.
    pub fn report(&self) -> Report {
        Report {
            state: self.state(),
            mode: self.mode,
            commands: matches!(self.arm.command, ArmCommand::Trajectory { .. }) as u16,
            joints: self.joints_f32(),
            pose: self.tcp_pose(),
            torques: [0.0; 7],
        }
    }

    fn joints_f32(&self) -> [f32; 7] {
        std::array::from_fn(|i| self.arm.positions[i] as f32)
    }

    /// The flange (link7) pose at `q`, base frame.
    fn flange(&self, q: &Joints) -> Isometry3<f64> {
        let frames = self.model.joint_frames(q);
        self.model.link_index("link7").map_or_else(
            || self.model.tcp_pose(q),
            |l| self.model.link_pose_from(&frames, l),
        )
    }

    /// The TCP offset from the flange.
    fn offset(&self) -> Isometry3<f64> {
        pose_from(&self.tcp_offset)
    }

    /// Tool pose in the base frame, as a controller reports it: the flange moved by the TCP
    /// offset; x, y, z mm, roll, pitch, yaw rad.
    fn tcp_pose(&self) -> [f32; 6] {
        let pose = self.flange(&self.arm.positions) * self.offset();
        let t = pose.translation.vector * 1000.0;
        let (roll, pitch, yaw) = pose.rotation.euler_angles();
        [t.x, t.y, t.z, roll, pitch, yaw].map(|v| v as f32)
    }

    /// A straight line of the reported tool pose to `target` (base frame) at `speed` m/s and
    /// `acceleration` m/s² along it: IK every 2 mm seeded from the step before, a trapezoidal
    /// profile along the line, stretched in time until the joints keep their limits. `None`
    /// when the line leaves the arm's reach or would jump between IK branches.
    fn line(
        &self,
        target: &Isometry3<f64>,
        speed: f64,
        acceleration: f64,
    ) -> Option<JointTrajectory> {
        let q0 = self.arm.positions;
        // The model solves for its own tool frame, fixed relative to the flange.
        let tool = self.flange(&q0).inverse() * self.model.tcp_pose(&q0);
        let to_model = self.offset().inverse() * tool;
        let from = self.flange(&q0) * self.offset();
        let length = (target.translation.vector - from.translation.vector).norm();
        let turn = from.rotation.angle_to(&target.rotation);
        let steps = ((length.max(turn * 0.1) / LINE_STEP).ceil() as usize).max(1);
        let ik = IkOptions {
            max_attempts: 1,
            time_budget: None,
            ..IkOptions::default()
        };
        let mut path = vec![q0];
        for k in 1..=steps {
            let pose = from.lerp_slerp(target, k as f64 / steps as f64) * to_model;
            let last = *path.last()?;
            let q = self
                .model
                .solve_ik(&IkTarget::Pose(pose), &last, &ik, |_| true)
                .ok()?
                .joints;
            if (q - last).amax() > LINE_JUMP {
                return None;
            }
            path.push(q);
        }
        // Arc length at each waypoint, then when a trapezoidal profile reaches it.
        let total = length.max(1e-9);
        let profile = JointTrajectory::through_waypoints(
            &[Joints::zeros(), Joints::repeat(total)],
            speed,
            acceleration,
        )
        .ok()?;
        let time_at = |s: f64| {
            if s <= 0.0 {
                return 0.0;
            }
            // The profile is monotonic: bisect for the time it reaches arc length s.
            let (mut lo, mut hi) = (0.0, profile.duration());
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if profile.sample(mid).0[0] < s {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            hi
        };
        let limits = self.arm.limits;
        let mut stretch = 1.0;
        for _ in 0..40 {
            let times: Vec<f64> = (0..=steps)
                .map(|k| time_at(total * k as f64 / steps as f64) * stretch)
                .collect();
            let knots: Vec<Knot> = (0..=steps)
                .map(|k| {
                    let velocities = if k == 0 || k == steps {
                        Joints::zeros()
                    } else {
                        (path[k + 1] - path[k - 1]) / (times[k + 1] - times[k - 1])
                    };
                    Knot {
                        time: times[k],
                        positions: path[k],
                        velocities,
                    }
                })
                .collect();
            let trajectory = JointTrajectory::new(knots).ok()?;
            if trajectory.check_limits(&limits).is_ok() {
                return Some(trajectory);
            }
            stretch *= 1.25;
        }
        None
    }

    fn ready_for(&self, mode: u8) -> Result<(), Status> {
        if self.error != 0 {
            return Err(Status(Status::ERROR));
        }
        if !self.enabled || self.stopped {
            return Err(Status(Status::NOT_READY));
        }
        if self.mode != mode {
            return Err(Status(Status::INVALID));
        }
        Ok(())
    }

    /// Command frames answered so far.
    pub fn handled(&self) -> usize {
        self.handled
    }

    /// Answers one command frame.
    pub fn handle(&mut self, request: &Request) -> Reply {
        self.handled += 1;
        let (status, data) = match self.apply(request) {
            Ok(data) => (Status(0), data),
            Err(status) => (status, Vec::new()),
        };
        // Error and warning are reported on every reply while they stand.
        let mut flags = status.0;
        if self.error != 0 {
            flags |= Status::ERROR;
        }
        if self.warning != 0 {
            flags |= Status::WARNING;
        }
        Reply {
            transaction: request.transaction,
            protocol: request.protocol,
            register: request.register,
            status: Status(flags),
            data,
        }
    }

    fn apply(&mut self, request: &Request) -> Result<Vec<u8>, Status> {
        let p = &request.payload;
        let invalid = Status(Status::INVALID);
        let byte = |i: usize| p.get(i).copied().ok_or(invalid);
        // A register VADER does not simulate is refused as a controller refuses a command it
        // does not have; the link stays up.
        let Some(register) = request.known() else {
            self.warning = WARNING_UNKNOWN_COMMAND;
            return Err(invalid);
        };
        match register {
            Register::MotionEnable => {
                let (_axis, enable) = (byte(0)?, byte(1)?);
                self.enabled = enable != 0;
                if !self.enabled {
                    self.halt();
                }
                Ok(vec![])
            }
            Register::SetState => {
                match byte(0)? {
                    0 => {
                        if self.error != 0 {
                            return Err(Status(Status::ERROR));
                        }
                        self.stopped = false;
                        self.paused = false;
                    }
                    3 => self.paused = true,
                    4 => self.halt(),
                    _ => return Err(invalid),
                }
                Ok(vec![])
            }
            Register::GetVersion => Ok(identity(&format!(
                "7,{ARM_TYPE},{ROBOT_SN},{CONTROL_BOX_SN},{FIRMWARE}"
            ))),
            Register::GetRobotSn => Ok(identity(&format!("{ROBOT_SN}\0{CONTROL_BOX_SN}"))),
            Register::GetCmdNum => Ok(self.report().commands.to_be_bytes().to_vec()),
            Register::GetState => Ok(vec![self.state()]),
            Register::GetError => Ok(vec![self.error, self.warning]),
            Register::CleanError => {
                self.error = 0;
                Ok(vec![])
            }
            Register::CleanWarning => {
                self.warning = 0;
                Ok(vec![])
            }
            Register::SetMode => {
                let mode = byte(0)?;
                if ![0, 1, 4, 5].contains(&mode) {
                    return Err(invalid);
                }
                self.mode = mode;
                self.halt();
                Ok(vec![])
            }
            Register::MoveJoint => {
                self.ready_for(0)?;
                let values = read_floats::<10>(p, "move joint").map_err(|_| invalid)?;
                let goal = Joints::from_fn(|i, _| values[i] as f64);
                let (speed, acceleration) = (values[7] as f64, values[8] as f64);
                if !(speed > 0.0 && acceleration > 0.0 && self.model.within_limits(&goal)) {
                    return Err(invalid);
                }
                let limits = self.arm.limits;
                let trajectory = JointTrajectory::through_waypoints(
                    &[self.arm.positions, goal],
                    speed.min(limits.max_velocity),
                    acceleration.min(limits.max_acceleration),
                )
                .map_err(|_| invalid)?;
                self.arm.command = ArmCommand::Trajectory {
                    trajectory,
                    start: self.time,
                };
                Ok(vec![])
            }
            Register::ServoJoint => {
                if self.mode != 1 {
                    self.warning = ERROR_WRONG_MODE;
                }
                self.ready_for(1)?;
                let values = read_floats::<10>(p, "servo joint").map_err(|_| invalid)?;
                let target = Joints::from_fn(|i, _| values[i] as f64);
                if !self.model.within_limits(&target) {
                    self.raise_error(ERROR_JOINT_LIMIT);
                    return Err(Status(Status::ERROR));
                }
                // Servo mode runs each target as it comes, one stream period behind.
                let last = self
                    .last_servo
                    .filter(|_| self.arm.motion() == ArmMotion::Servoing);
                self.arm.stream(&target, self.time, last);
                self.last_servo = Some(self.time);
                Ok(vec![])
            }
            Register::SetTcpOffset => {
                self.tcp_offset = read_floats::<6>(p, "tcp offset").map_err(|_| invalid)?;
                Ok(vec![])
            }
            Register::GetJoints => Ok(floats(&self.joints_f32())),
            Register::GetTcpPose => Ok(floats(&self.tcp_pose())),
            Register::MoveLine => {
                self.ready_for(0)?;
                let (v, answer) = line_payload(p).ok_or(invalid)?;
                let target = pose_from(&[v[0], v[1], v[2], v[3], v[4], v[5]]);
                let (speed, acceleration) = (v[6] as f64 / 1000.0, v[7] as f64 / 1000.0);
                if !(speed > 0.0 && acceleration > 0.0) {
                    return Err(invalid);
                }
                let Some(trajectory) = self.line(&target, speed, acceleration) else {
                    self.warning = WARNING_NO_SOLUTION;
                    return Err(invalid);
                };
                self.arm.command = ArmCommand::Trajectory {
                    trajectory,
                    start: self.time,
                };
                Ok(answer)
            }
            // The DH table is not simulated.
            Register::GetDh => Err(invalid),
        }
    }
}

/// Fixtures the xArm modules' tests share: the shipped rig's gripper behind a simulated
/// controller.
#[cfg(test)]
pub(crate) mod fixture {
    use std::net::SocketAddr;

    use vader_core::robot::{Joints, Rig};
    use vader_core::trajectory::JointLimits;

    use super::Controller;
    use crate::xarm::server::ControllerServer;

    /// The shipped rig.
    pub use vader_testkit::rig;

    /// The gripper arm's limits at these speed and acceleration limits.
    pub fn limits(rig: &Rig, max_velocity: f64, max_acceleration: f64) -> JointLimits {
        JointLimits {
            max_velocity,
            max_acceleration,
            ..rig.arms[0].joint_limits(&rig.config.motion)
        }
    }

    /// A controller of the gripper at home under those limits, and the home.
    pub fn gripper(max_velocity: f64, max_acceleration: f64) -> (Controller, Joints) {
        let rig = rig();
        let arm = &rig.arms[0];
        let limits = limits(&rig, max_velocity, max_acceleration);
        (
            Controller::new(arm.model.clone(), arm.home, limits),
            arm.home,
        )
    }

    /// That controller served on free loopback ports.
    pub fn served(max_velocity: f64, max_acceleration: f64) -> (ControllerServer, Joints) {
        let (controller, home) = gripper(max_velocity, max_acceleration);
        let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
        (ControllerServer::start(controller, any, any).unwrap(), home)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn controller() -> Controller {
        super::fixture::gripper(3.0, 20.0).0
    }

    fn send(c: &mut Controller, register: Register, payload: Vec<u8>) -> Reply {
        c.handle(&Request::new(1, register, payload))
    }

    fn start(c: &mut Controller, mode: u8) {
        assert_eq!(
            send(c, Register::MotionEnable, vec![8, 1]).status,
            Status(0)
        );
        assert_eq!(send(c, Register::SetMode, vec![mode]).status, Status(0));
        assert_eq!(send(c, Register::SetState, vec![0]).status, Status(0));
    }

    fn move_to(goal: &Joints) -> Vec<u8> {
        let mut v: Vec<f32> = goal.iter().map(|x| *x as f32).collect();
        v.extend([1.0, 10.0, 0.0]);
        floats(&v)
    }

    #[test]
    fn a_joint_move_needs_enable_and_motion_state_then_runs_to_its_goal() {
        let mut c = controller();
        let goal = c.joints() + Joints::repeat(0.2);
        let refused = send(&mut c, Register::MoveJoint, move_to(&goal));
        assert!(refused.status.not_ready());
        start(&mut c, 0);
        assert_eq!(
            send(&mut c, Register::GetState, vec![]).data,
            vec![state::READY]
        );
        assert_eq!(
            send(&mut c, Register::MoveJoint, move_to(&goal)).status,
            Status(0)
        );
        c.step(0.01);
        assert_eq!(c.report().state, state::MOVING);
        for _ in 0..200 {
            c.step(0.01);
        }
        assert!((c.joints() - goal).amax() < 1e-6);
        assert_eq!(c.state(), state::READY);
        let read = send(&mut c, Register::GetJoints, vec![]);
        let joints = read_floats::<7>(&read.data, "joints").unwrap();
        assert!((joints[0] as f64 - goal[0]).abs() < 1e-6);
    }

    #[test]
    fn servo_targets_need_servo_mode() {
        let mut c = controller();
        start(&mut c, 0);
        let target = c.joints() + Joints::repeat(0.01);
        let wrong = send(&mut c, Register::ServoJoint, move_to(&target));
        assert!(wrong.status.invalid() && wrong.status.warning());
        assert_eq!(
            send(&mut c, Register::CleanWarning, vec![]).status,
            Status(0)
        );
        start(&mut c, 1);
        assert_eq!(
            send(&mut c, Register::ServoJoint, move_to(&target)).status,
            Status(0)
        );
        for _ in 0..20 {
            c.step(0.01);
        }
        assert!((c.joints() - target).amax() < 1e-6);
    }

    #[test]
    fn a_servo_stream_is_followed_on_its_path_one_period_behind() {
        // Vmax 3 rad/s: joints streamed at different speeds, as a path through joint space.
        let mut c = controller();
        start(&mut c, 1);
        let start_q = c.joints();
        let rates = Joints::from_column_slice(&[2.5, 1.0, 0.4, 2.0, 0.0, -2.8, 1.2]);
        let on_path = |q: &Joints| {
            // The stream runs along start + rates * t: how far `q` lies off that line.
            let t = (q - start_q).dot(&rates) / rates.norm_squared();
            (q - (start_q + rates * t)).amax()
        };
        let (mut off, mut behind) = (0.0f64, 0.0f64);
        for tick in 1..=30 {
            let target = start_q + rates * (tick as f64 * 0.01);
            assert_eq!(
                send(&mut c, Register::ServoJoint, move_to(&target)).status,
                Status(0)
            );
            // The controller steps every 4 ms, as its server does, between targets 10 ms apart.
            for _ in 0..5 {
                c.step(0.002);
                off = off.max(on_path(&c.joints()));
            }
            behind = behind.max((target - c.joints()).amax());
        }
        // (The controller keeps joints as f32.)
        assert!(off < 1e-5, "{off} rad off the streamed path");
        assert!(
            behind <= 2.8 * 0.01 + 1e-5,
            "{behind} rad behind: more than one period"
        );
        assert_eq!(c.arm.motion(), ArmMotion::Servoing);
    }

    #[test]
    fn an_error_stops_the_arm_until_cleared_and_restarted() {
        let mut c = controller();
        start(&mut c, 0);
        let goal = c.joints() + Joints::repeat(0.5);
        send(&mut c, Register::MoveJoint, move_to(&goal));
        c.step(0.05);
        c.raise_error(31);
        let reply = send(&mut c, Register::GetError, vec![]);
        assert!(reply.status.error());
        assert_eq!(reply.data, vec![31, 0]);
        for _ in 0..100 {
            c.step(0.01);
        }
        assert!((c.joints() - goal).amax() > 0.1, "the move did not go on");
        assert!(
            send(&mut c, Register::MoveJoint, move_to(&goal))
                .status
                .error()
        );
        assert!(send(&mut c, Register::SetState, vec![0]).status.error());
        send(&mut c, Register::CleanError, vec![]);
        assert_eq!(c.state(), state::STOPPED);
        send(&mut c, Register::SetState, vec![0]);
        assert_eq!(
            send(&mut c, Register::MoveJoint, move_to(&goal)).status,
            Status(0)
        );
    }

    #[test]
    fn the_reported_pose_is_the_flange_moved_by_the_tcp_offset() {
        let mut c = controller();
        let read = |c: &mut Controller| {
            read_floats::<6>(&send(c, Register::GetTcpPose, vec![]).data, "pose").unwrap()
        };
        let flange = read(&mut c);
        // The gripper's tool centre point is 126 mm along the flange axis.
        let offset = floats(&[0.0, 0.0, 126.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            send(&mut c, Register::SetTcpOffset, offset).status,
            Status(0)
        );
        let tcp = read(&mut c);
        let model = c.model.tcp_pose(&c.joints()).translation.vector * 1000.0;
        for i in 0..3 {
            assert!(
                (tcp[i] as f64 - model[i]).abs() < 0.01,
                "{tcp:?} vs {model:?}"
            );
        }
        let moved: f32 = (0..3)
            .map(|i| (tcp[i] - flange[i]).powi(2))
            .sum::<f32>()
            .sqrt();
        assert!((moved - 126.0).abs() < 0.01);
    }

    #[test]
    fn a_straight_line_move_keeps_the_tool_on_the_line() {
        let mut c = controller();
        start(&mut c, 0);
        let from = c.tcp_pose();
        let mut to = from;
        to[0] += 30.0;
        to[2] -= 20.0;
        let mut payload = to.to_vec();
        payload.extend([50.0, 500.0, 0.0]);
        assert_eq!(
            send(&mut c, Register::MoveLine, floats(&payload)).status,
            Status(0)
        );
        let (a, b) = (
            nalgebra::Vector3::new(from[0], from[1], from[2]).cast::<f64>(),
            nalgebra::Vector3::new(to[0], to[1], to[2]).cast::<f64>(),
        );
        for _ in 0..300 {
            c.step(0.005);
            let now = c.tcp_pose();
            let p = nalgebra::Vector3::new(now[0], now[1], now[2]).cast::<f64>();
            let t = ((p - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
            assert!(
                (p - (a + (b - a) * t)).norm() < 0.5,
                "{p:?} leaves the line"
            );
        }
        let end = c.tcp_pose();
        for i in 0..3 {
            assert!((end[i] - to[i]).abs() < 0.1, "{end:?} vs {to:?}");
        }
        // Out of reach: refused with the no-solution warning, and nothing moves.
        let mut far = end.to_vec();
        far[0] += 2000.0;
        far.extend([50.0, 500.0, 0.0]);
        let refused = send(&mut c, Register::MoveLine, floats(&far));
        assert!(refused.status.invalid() && refused.status.warning());
        assert_eq!(
            send(&mut c, Register::GetError, vec![]).data,
            vec![0, WARNING_NO_SOLUTION]
        );
    }

    #[test]
    fn bad_payloads_are_invalid_not_panics() {
        let mut c = controller();
        start(&mut c, 0);
        for (register, payload) in [
            (Register::MoveJoint, vec![1, 2, 3]),
            (Register::SetState, vec![]),
            (Register::SetState, vec![9]),
            (Register::SetMode, vec![7]),
            (Register::MoveJoint, move_to(&Joints::repeat(9.0))),
            (Register::MoveLine, vec![]),
        ] {
            assert!(
                send(&mut c, register, payload).status.invalid(),
                "{register:?}"
            );
        }
    }
}
