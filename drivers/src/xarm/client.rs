//! The xArm client behind `vader_core::hal::Arm`: command frames on one connection (each reply
//! matched to its transaction id, with a timeout), the real-time reports read on another by a
//! background thread, and trajectories streamed as servo targets at 100 Hz (servo mode), the
//! controller only ever running the latest target.
//!
//! A lost connection, a reply that cannot be decoded or a timeout marks the link lost: from then
//! on every command fails with `Disconnected` and nothing more is sent, until `clear_fault`
//! reconnects. A controller error stops the arm and is reported as a fault until cleared.

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use nalgebra::Isometry3;
use vader_core::hal::{Arm, ArmFault, ArmMotion, ArmState, Cause, CommandRefusal, HalError};
use vader_core::robot::Joints;
use vader_core::trajectory::{JointLimits, JointTrajectory};

use super::controller::state;
use super::protocol::{ProtocolError, Register, Reply, Report, Request, floats};

/// Servo streaming period (the protocol's recommended 100 Hz at most).
const SERVO_PERIOD: Duration = Duration::from_millis(10);
/// How far a trajectory may start from where the arm stands, rad.
const START_TOLERANCE: f64 = 0.01;
/// A streamed trajectory is done once the arm reports being this close to its end, rad: servo
/// mode tracks the stream with a lag, and the next motion must start where the arm stands
/// (well inside [`START_TOLERANCE`]).
const SETTLE_TOLERANCE: f64 = 0.002;
/// The longest a streamed trajectory's end is held for the arm to settle on it.
const SETTLE_TIMEOUT: Duration = Duration::from_secs(1);

/// Where an arm's controller listens, and how long to wait for it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct XArmAddress {
    /// The command port (502 on an arm).
    pub command: SocketAddr,
    /// The real-time report port (30003 on an arm).
    pub report: SocketAddr,
    /// Connect and reply timeout.
    pub timeout: Duration,
}

/// Why a command got no answer; the link is lost after any of these.
#[derive(Debug, Clone, thiserror::Error)]
enum CallError {
    /// The link was never made.
    #[error("not connected")]
    NotConnected,
    /// The link was lost before, for this reason.
    #[error("{0}")]
    Lost(Arc<CallError>),
    /// The request cannot be put in a frame.
    #[error("{0}")]
    Encode(ProtocolError),
    /// The connection failed (a timeout included).
    #[error("{0}")]
    Io(Arc<io::Error>),
    /// A reply that is not a frame of the protocol.
    #[error("bad reply: {0}")]
    Reply(ProtocolError),
    /// The controller hung up.
    #[error("the controller closed the connection")]
    Closed,
}

impl From<io::Error> for CallError {
    fn from(e: io::Error) -> CallError {
        CallError::Io(Arc::new(e))
    }
}

/// The command connection.
struct Link {
    stream: TcpStream,
    next: u16,
    buffer: Vec<u8>,
}

impl Link {
    fn open(address: &XArmAddress) -> io::Result<Link> {
        let stream = TcpStream::connect_timeout(&address.command, address.timeout)?;
        stream.set_read_timeout(Some(address.timeout))?;
        stream.set_write_timeout(Some(address.timeout))?;
        stream.set_nodelay(true)?;
        Ok(Link {
            stream,
            next: 1,
            buffer: Vec::new(),
        })
    }

    /// Sends one command and waits for its reply (replies to older transactions are skipped).
    fn call(&mut self, register: Register, payload: Vec<u8>) -> Result<Reply, CallError> {
        let transaction = self.next;
        self.next = self.next.wrapping_add(1);
        let request = Request::new(transaction, register, payload);
        let bytes = request.encode().map_err(CallError::Encode)?;
        self.stream.write_all(&bytes)?;
        let mut chunk = [0u8; 512];
        loop {
            match Reply::decode(&self.buffer).map_err(CallError::Reply)? {
                Some((reply, used)) => {
                    self.buffer.drain(..used);
                    if reply.transaction == transaction {
                        return Ok(reply);
                    }
                }
                None => {
                    let n = self.stream.read(&mut chunk)?;
                    if n == 0 {
                        return Err(CallError::Closed);
                    }
                    self.buffer.extend_from_slice(&chunk[..n]);
                }
            }
        }
    }
}

/// Why the real-time report stream ended.
#[derive(Debug, thiserror::Error)]
enum ReportsLost {
    /// The controller closed it.
    #[error("reports: the controller closed the stream")]
    Closed,
    /// Reading it failed (a timeout included).
    #[error("reports: {0}")]
    Io(#[source] io::Error),
    /// A report that does not decode.
    #[error("reports: bad report: {0}")]
    Bad(#[source] ProtocolError),
}

/// The latest reports.
#[derive(Default)]
struct Reports {
    latest: Option<(Instant, Report)>,
    previous: Option<(Instant, Report)>,
    lost: Option<Cause>,
}

struct Shared {
    link: Mutex<Option<Link>>,
    reports: Mutex<Reports>,
    /// Why the link was lost, if it was.
    lost: Mutex<Option<Arc<CallError>>>,
    /// The controller's error code, once seen.
    error: Mutex<Option<u8>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Shared {
    /// One command over the link; a transport failure loses the link, an error flag records the
    /// controller's error.
    fn call(&self, register: Register, payload: Vec<u8>) -> Result<Reply, CallError> {
        let mut link = lock(&self.link);
        let Some(l) = link.as_mut() else {
            return Err(lock(&self.lost)
                .clone()
                .map_or(CallError::NotConnected, CallError::Lost));
        };
        let answer = l.call(register, payload).and_then(|reply| {
            if reply.status.error() && register != Register::GetError {
                let code = l.call(Register::GetError, vec![])?.data.first().copied();
                *lock(&self.error) = Some(code.unwrap_or(0));
            }
            Ok(reply)
        });
        match answer {
            Ok(reply) => Ok(reply),
            Err(e) => {
                *link = None;
                *lock(&self.lost) = Some(Arc::new(e.clone()));
                Err(e)
            }
        }
    }
}

/// A streaming trajectory.
struct Streamer {
    cancel: Arc<AtomicBool>,
    thread: JoinHandle<()>,
}

/// One xArm over the network.
pub struct XArm {
    name: String,
    /// Stamps count from here.
    epoch: Instant,
    address: XArmAddress,
    limits: JointLimits,
    shared: Arc<Shared>,
    reader: Option<(Arc<AtomicBool>, JoinHandle<()>)>,
    streamer: Option<Streamer>,
    servo_mode: bool,
}

impl XArm {
    /// Connects to the controller at `address`, enables the arm and puts it in position mode.
    pub fn connect(
        name: &str,
        address: XArmAddress,
        limits: JointLimits,
    ) -> Result<XArm, HalError> {
        let mut arm = XArm {
            name: name.to_string(),
            epoch: Instant::now(),
            address,
            limits,
            shared: Arc::new(Shared {
                link: Mutex::new(None),
                reports: Mutex::new(Reports::default()),
                lost: Mutex::new(None),
                error: Mutex::new(None),
            }),
            reader: None,
            streamer: None,
            servo_mode: false,
        };
        arm.open()?;
        Ok(arm)
    }

    fn disconnected(&self, cause: impl std::error::Error + Send + Sync + 'static) -> HalError {
        HalError::Disconnected {
            device: self.name.clone(),
            cause: Cause::of(cause),
        }
    }

    fn refused(&self, reason: CommandRefusal) -> HalError {
        HalError::Refused {
            device: self.name.clone(),
            reason,
        }
    }

    /// (Re)opens both connections and readies the arm.
    fn open(&mut self) -> Result<(), HalError> {
        self.close_reader();
        let link = Link::open(&self.address).map_err(|e| self.disconnected(e))?;
        *lock(&self.shared.link) = Some(link);
        *lock(&self.shared.lost) = None;
        let reports = TcpStream::connect_timeout(&self.address.report, self.address.timeout)
            .map_err(|e| self.disconnected(e))?;
        reports
            .set_read_timeout(Some(self.address.timeout))
            .map_err(|e| self.disconnected(e))?;
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (stop, shared) = (stop.clone(), self.shared.clone());
            thread::spawn(move || read_reports(reports, &shared, &stop))
        };
        self.reader = Some((stop, thread));
        self.command(Register::MotionEnable, vec![8, 1])?;
        self.command(Register::SetMode, vec![0])?;
        self.command(Register::SetState, vec![0])?;
        self.servo_mode = false;
        self.first_report()
    }

    /// Waits (at most the link's timeout) for the report stream's first report, so that an arm
    /// just connected, or reconnected by a reset, has a state to give at once.
    fn first_report(&self) -> Result<(), HalError> {
        let began = Instant::now();
        loop {
            {
                let reports = lock(&self.shared.reports);
                if let Some(cause) = reports.lost.clone() {
                    return Err(HalError::Disconnected {
                        device: self.name.clone(),
                        cause,
                    });
                }
                if reports.latest.is_some() {
                    return Ok(());
                }
            }
            if began.elapsed() > self.address.timeout {
                return Err(HalError::Disconnected {
                    device: self.name.clone(),
                    cause: Cause::said(format!(
                        "no report in {} ms",
                        self.address.timeout.as_millis()
                    )),
                });
            }
            thread::sleep(Duration::from_millis(2));
        }
    }

    fn close_reader(&mut self) {
        if let Some((stop, thread)) = self.reader.take() {
            stop.store(true, Ordering::Relaxed);
            let _ = thread.join();
        }
    }

    /// One command that must succeed: transport failures are `Disconnected`, a refusal by the
    /// controller `Refused`, a controller error `Faulted`.
    fn command(&self, register: Register, payload: Vec<u8>) -> Result<Reply, HalError> {
        let reply = self
            .shared
            .call(register, payload)
            .map_err(|e| self.disconnected(e))?;
        if let Some(code) = *lock(&self.shared.error) {
            return Err(HalError::Faulted {
                device: self.name.clone(),
                fault: ArmFault::Controller { code },
            });
        }
        if reply.status.invalid() || reply.status.not_ready() {
            return Err(self.refused(CommandRefusal::Register {
                register: format!("{register:?}"),
                status: reply.status.0,
            }));
        }
        Ok(reply)
    }

    /// Sets the controller's tool centre point offset from the flange (so its pose reads are
    /// the tool's); sent in mm and roll-pitch-yaw.
    pub fn set_tcp_offset(&mut self, offset: &Isometry3<f64>) -> Result<(), HalError> {
        let t = offset.translation.vector * 1000.0;
        let (roll, pitch, yaw) = offset.rotation.euler_angles();
        let values = [t.x, t.y, t.z, roll, pitch, yaw].map(|v| v as f32);
        self.command(Register::SetTcpOffset, floats(&values))?;
        Ok(())
    }

    fn cancel_stream(&mut self) {
        if let Some(s) = self.streamer.take() {
            s.cancel.store(true, Ordering::Relaxed);
            let _ = s.thread.join();
        }
    }

    fn enter_servo_mode(&mut self) -> Result<(), HalError> {
        if !self.servo_mode {
            self.command(Register::SetMode, vec![1])?;
            self.command(Register::SetState, vec![0])?;
            self.servo_mode = true;
        }
        Ok(())
    }

    fn positions(&self) -> Result<Joints, HalError> {
        let state = self.state_now()?;
        Ok(state.positions)
    }

    fn state_now(&self) -> Result<ArmState, HalError> {
        if let Some(why) = lock(&self.shared.lost).clone() {
            return Err(self.disconnected(why));
        }
        let reports = lock(&self.shared.reports);
        if let Some(cause) = reports.lost.clone() {
            return Err(HalError::Disconnected {
                device: self.name.clone(),
                cause,
            });
        }
        let Some((at, report)) = reports.latest else {
            return Err(HalError::Disconnected {
                device: self.name.clone(),
                cause: Cause::said("no report yet"),
            });
        };
        let positions = Joints::from_fn(|i, _| report.joints[i] as f64);
        let velocities = match reports.previous {
            Some((before, old)) if at > before => {
                let dt = (at - before).as_secs_f64();
                Joints::from_fn(|i, _| (report.joints[i] - old.joints[i]) as f64 / dt)
            }
            _ => Joints::zeros(),
        };
        let fault = lock(&self.shared.error).map(|code| ArmFault::Controller { code });
        let motion = match (&fault, report.state) {
            (Some(_), _) | (None, state::STOPPED) | (None, state::PAUSED) => ArmMotion::Stopped,
            _ if self
                .streamer
                .as_ref()
                .is_some_and(|s| !s.thread.is_finished()) =>
            {
                ArmMotion::Executing
            }
            _ if self.servo_mode && report.state == state::MOVING => ArmMotion::Servoing,
            (None, state::MOVING) => ArmMotion::Executing,
            _ => ArmMotion::Ready,
        };
        Ok(ArmState {
            stamp: at.saturating_duration_since(self.epoch).as_secs_f64(),
            positions,
            velocities,
            motion,
            fault,
        })
    }
}

/// Waits until the latest report puts every joint within [`SETTLE_TOLERANCE`] of `end`, at most
/// [`SETTLE_TIMEOUT`] (or until cancelled, or the controller errs).
fn settle(shared: &Shared, end: &Joints, cancel: &AtomicBool) {
    let began = Instant::now();
    while began.elapsed() < SETTLE_TIMEOUT
        && !cancel.load(Ordering::Relaxed)
        && lock(&shared.error).is_none()
    {
        let there = lock(&shared.reports).latest.is_some_and(|(_, report)| {
            (0..end.len()).all(|i| (f64::from(report.joints[i]) - end[i]).abs() < SETTLE_TOLERANCE)
        });
        if there {
            return;
        }
        thread::sleep(SERVO_PERIOD);
    }
}

/// Reads reports until told to stop or the stream fails.
fn read_reports(mut stream: TcpStream, shared: &Shared, stop: &AtomicBool) {
    let mut buffer = Vec::new();
    let mut chunk = [0u8; 1024];
    while !stop.load(Ordering::Relaxed) {
        let n = match stream.read(&mut chunk) {
            Ok(0) => {
                lock(&shared.reports).lost = Some(Cause::of(ReportsLost::Closed));
                return;
            }
            Ok(n) => n,
            Err(e) => {
                lock(&shared.reports).lost = Some(Cause::of(ReportsLost::Io(e)));
                return;
            }
        };
        buffer.extend_from_slice(&chunk[..n]);
        loop {
            match Report::decode(&buffer) {
                Ok(Some((report, used))) => {
                    buffer.drain(..used);
                    let mut r = lock(&shared.reports);
                    r.previous = r.latest.take();
                    r.latest = Some((Instant::now(), report));
                }
                Ok(None) => break,
                Err(e) => {
                    lock(&shared.reports).lost = Some(Cause::of(ReportsLost::Bad(e)));
                    return;
                }
            }
        }
    }
}

fn servo_payload(q: &Joints) -> Vec<u8> {
    let mut values: Vec<f32> = q.iter().map(|v| *v as f32).collect();
    values.extend([0.0, 0.0, 0.0]);
    floats(&values)
}

impl Arm for XArm {
    fn name(&self) -> &str {
        &self.name
    }

    fn state(&mut self) -> Result<ArmState, HalError> {
        self.state_now()
    }

    fn execute(&mut self, trajectory: &JointTrajectory) -> Result<(), HalError> {
        trajectory
            .check_limits(&self.limits)
            .map_err(|error| HalError::Trajectory {
                device: self.name.clone(),
                error,
            })?;
        let here = self.positions()?;
        let gap = (trajectory.start() - here).amax();
        if gap > START_TOLERANCE {
            return Err(self.refused(CommandRefusal::StartsAway {
                gap,
                tolerance: START_TOLERANCE,
            }));
        }
        self.cancel_stream();
        self.enter_servo_mode()?;
        let cancel = Arc::new(AtomicBool::new(false));
        let thread = {
            let (cancel, shared, trajectory) =
                (cancel.clone(), self.shared.clone(), trajectory.clone());
            thread::spawn(move || {
                let started = Instant::now();
                loop {
                    if cancel.load(Ordering::Relaxed) || lock(&shared.error).is_some() {
                        return;
                    }
                    let t = started.elapsed().as_secs_f64();
                    let (q, _) = trajectory.sample(t);
                    if shared
                        .call(Register::ServoJoint, servo_payload(&q))
                        .is_err()
                    {
                        return;
                    }
                    if t >= trajectory.duration() {
                        // The last target is held (servo mode runs the latest command) until
                        // the arm reports it is there: until then the motion is executing.
                        settle(&shared, &trajectory.end(), &cancel);
                        return;
                    }
                    thread::sleep(SERVO_PERIOD);
                }
            })
        };
        self.streamer = Some(Streamer { cancel, thread });
        Ok(())
    }

    fn servo(&mut self, target: &Joints) -> Result<(), HalError> {
        self.cancel_stream();
        self.enter_servo_mode()?;
        self.command(Register::ServoJoint, servo_payload(target))?;
        Ok(())
    }

    fn stop(&mut self) -> Result<(), HalError> {
        self.cancel_stream();
        self.command(Register::SetState, vec![4])?;
        self.command(Register::SetState, vec![0])?;
        Ok(())
    }

    fn clear_fault(&mut self) -> Result<(), HalError> {
        self.cancel_stream();
        let lost = lock(&self.shared.lost).is_some() || lock(&self.shared.reports).lost.is_some();
        if lost {
            *lock(&self.shared.reports) = Reports::default();
            *lock(&self.shared.error) = None;
            return self.open();
        }
        self.shared
            .call(Register::CleanError, vec![])
            .map_err(|e| self.disconnected(e))?;
        self.shared
            .call(Register::CleanWarning, vec![])
            .map_err(|e| self.disconnected(e))?;
        *lock(&self.shared.error) = None;
        self.command(Register::MotionEnable, vec![8, 1])?;
        let mode = if self.servo_mode { 1 } else { 0 };
        self.command(Register::SetMode, vec![mode])?;
        self.command(Register::SetState, vec![0])?;
        Ok(())
    }
}

impl Drop for XArm {
    fn drop(&mut self) {
        self.cancel_stream();
        self.close_reader();
    }
}

#[cfg(test)]
mod tests {
    use super::super::controller::fixture;
    use super::super::server::ControllerServer;
    use super::*;
    use std::net::TcpListener;
    use vader_core::robot::Rig;

    fn limits(rig: &Rig) -> JointLimits {
        fixture::limits(rig, 2.0, 10.0)
    }

    fn setup() -> (ControllerServer, XArm, Joints) {
        let rig = fixture::rig();
        let (server, home) = fixture::served(2.0, 10.0);
        let address = XArmAddress {
            command: server.command_addr(),
            report: server.report_addr(),
            timeout: Duration::from_millis(500),
        };
        let client = XArm::connect("gripper", address, limits(&rig)).unwrap();
        (server, client, home)
    }

    fn wait_for(what: &str, mut done: impl FnMut() -> bool) {
        let started = Instant::now();
        while !done() {
            assert!(
                started.elapsed() < Duration::from_secs(5),
                "timed out waiting for {what}"
            );
            thread::sleep(Duration::from_millis(10));
        }
    }

    fn trajectory(from: Joints, to: Joints) -> JointTrajectory {
        JointTrajectory::through_waypoints(&[from, to], 1.0, 5.0).unwrap()
    }

    #[test]
    fn a_trajectory_is_streamed_to_its_end_and_reported() {
        let (server, mut arm, home) = setup();
        wait_for("a report", || arm.state().is_ok());
        let goal = home + Joints::repeat(0.1);
        arm.execute(&trajectory(home, goal)).unwrap();
        wait_for("the goal", || {
            (server.controller().joints() - goal).amax() < 1e-4
        });
        wait_for("the report", || {
            arm.state()
                .is_ok_and(|s| (s.positions - goal).amax() < 1e-4)
        });
        let state = arm.state().unwrap();
        assert_eq!(state.fault, None);
        // A trajectory from elsewhere, or beyond the limits, is refused and nothing moves.
        let refused = arm.execute(&trajectory(home, goal));
        assert!(
            matches!(refused, Err(HalError::Refused { .. })),
            "{refused:?}"
        );
        let too_fast = JointTrajectory::through_waypoints(&[goal, home], 5.0, 50.0).unwrap();
        assert!(matches!(
            arm.execute(&too_fast),
            Err(HalError::Trajectory { .. })
        ));
    }

    #[test]
    fn the_tcp_offset_makes_the_controller_report_the_tool() {
        let (server, mut arm, home) = setup();
        let tcp = nalgebra::Isometry3::translation(0.0, 0.0, 0.126);
        arm.set_tcp_offset(&tcp).unwrap();
        let rig = fixture::rig();
        let expected = rig.arms[0].model.tcp_pose(&home).translation.vector * 1000.0;
        let reported = server.controller().report().pose;
        for i in 0..3 {
            assert!(
                (reported[i] as f64 - expected[i]).abs() < 0.01,
                "{reported:?}"
            );
        }
    }

    #[test]
    fn servo_targets_move_the_arm() {
        let (server, mut arm, home) = setup();
        let target = home + Joints::repeat(0.02);
        for _ in 0..20 {
            arm.servo(&target).unwrap();
            thread::sleep(SERVO_PERIOD);
        }
        wait_for("the target", || {
            (server.controller().joints() - target).amax() < 1e-4
        });
    }

    #[test]
    fn a_controller_error_is_a_fault_until_cleared() {
        let (server, mut arm, home) = setup();
        server.controller().raise_error(31);
        let err = arm.servo(&home).unwrap_err();
        assert!(
            matches!(
                err,
                HalError::Faulted {
                    fault: ArmFault::Controller { code: 31 },
                    ..
                }
            ),
            "{err:?}"
        );
        wait_for("a report", || arm.state().is_ok());
        assert_eq!(arm.state().unwrap().motion, ArmMotion::Stopped);
        arm.clear_fault().unwrap();
        assert_eq!(arm.state().unwrap().fault, None);
        let target = home + Joints::repeat(0.01);
        arm.servo(&target).unwrap();
        wait_for("the target", || {
            (server.controller().joints() - target).amax() < 1e-4
        });
    }

    #[test]
    fn a_link_lost_mid_trajectory_faults_sends_nothing_more_and_reconnects_on_request() {
        let (server, mut arm, home) = setup();
        wait_for("a report", || arm.state().is_ok());
        let goal = home + Joints::repeat(1.0);
        arm.execute(&trajectory(home, goal)).unwrap();
        thread::sleep(Duration::from_millis(200));
        server.drop_connections();
        wait_for("the loss", || {
            matches!(arm.state(), Err(HalError::Disconnected { .. }))
        });
        let handled = server.controller().handled();
        assert!(matches!(
            arm.servo(&home),
            Err(HalError::Disconnected { .. })
        ));
        thread::sleep(Duration::from_millis(200));
        assert_eq!(
            server.controller().handled(),
            handled,
            "nothing sent after the loss"
        );
        assert!(
            (server.controller().joints() - goal).amax() > 0.1,
            "the stream stopped"
        );
        // Reconnected, it has its state at once: the harvester's next look at it must not find
        // it lost again.
        arm.clear_fault().unwrap();
        let state = arm.state().expect("a state as soon as it reconnected");
        assert!(state.fault.is_none());
    }

    #[test]
    fn a_bad_address_or_a_garbled_reply_is_an_error_not_a_hang() {
        let rig = fixture::rig();
        // Nothing listens: a closed port is refused at once.
        let closed = TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap();
        let address = XArmAddress {
            command: closed,
            report: closed,
            timeout: Duration::from_millis(300),
        };
        let started = Instant::now();
        assert!(matches!(
            XArm::connect("gripper", address, limits(&rig)),
            Err(HalError::Disconnected { .. })
        ));
        assert!(started.elapsed() < Duration::from_secs(2));
        // A peer that answers garbage.
        let liar = TcpListener::bind("127.0.0.1:0").unwrap();
        let reports = TcpListener::bind("127.0.0.1:0").unwrap();
        let address = XArmAddress {
            command: liar.local_addr().unwrap(),
            report: reports.local_addr().unwrap(),
            timeout: Duration::from_millis(300),
        };
        let garbage = thread::spawn(move || {
            let (mut s, _) = liar.accept().unwrap();
            let mut buf = [0u8; 64];
            let _ = s.read(&mut buf);
            let _ = s.write_all(&[0xff; 16]);
            let _ = reports.accept();
            thread::sleep(Duration::from_millis(500));
        });
        let err = XArm::connect("gripper", address, limits(&rig))
            .err()
            .unwrap();
        assert!(
            matches!(&err, HalError::Disconnected { cause, .. }
                if matches!(cause.error().downcast_ref(), Some(CallError::Reply(_)))),
            "{err:?}"
        );
        garbage.join().unwrap();
    }
}
