//! The simulated controller on the network, as a real one listens: command frames on one port
//! (502 on an arm), real-time reports streamed on another (30003) at 100 Hz, the arm stepped at
//! 250 Hz in real time. Tests and users point an xArm client at it; it can drop every connection
//! or raise an error on demand to exercise the client's failure handling.
//!
//! Plain threads and blocking sockets: the traffic is a few hundred small frames a second.

use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use super::controller::Controller;
use super::protocol::Request;

/// Physics and report periods.
const STEP: Duration = Duration::from_millis(4);
const REPORT_PERIOD: Duration = Duration::from_millis(10);
/// How often blocked threads look at the stop flag.
const POLL: Duration = Duration::from_millis(20);

struct Shared {
    controller: Mutex<Controller>,
    stop: AtomicBool,
    connections: Mutex<Vec<TcpStream>>,
}

impl Shared {
    fn controller(&self) -> MutexGuard<'_, Controller> {
        self.controller
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
    }

    fn keep(&self, stream: &TcpStream) {
        if let Ok(clone) = stream.try_clone() {
            self.connections
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .push(clone);
        }
    }
}

/// A running simulated controller; stops when dropped.
pub struct ControllerServer {
    shared: Arc<Shared>,
    command_addr: SocketAddr,
    report_addr: SocketAddr,
    threads: Vec<JoinHandle<()>>,
}

impl ControllerServer {
    /// Serves `controller` with commands on `command` and reports on `report` (port 0 picks a
    /// free port; see the address getters).
    pub fn start(
        controller: Controller,
        command: SocketAddr,
        report: SocketAddr,
    ) -> io::Result<ControllerServer> {
        let commands = TcpListener::bind(command)?;
        let reports = TcpListener::bind(report)?;
        let (command_addr, report_addr) = (commands.local_addr()?, reports.local_addr()?);
        commands.set_nonblocking(true)?;
        reports.set_nonblocking(true)?;
        let shared = Arc::new(Shared {
            controller: Mutex::new(controller),
            stop: AtomicBool::new(false),
            connections: Mutex::new(Vec::new()),
        });
        let physics = {
            let shared = shared.clone();
            thread::spawn(move || {
                let mut last = Instant::now();
                while !shared.stop.load(Ordering::Relaxed) {
                    thread::sleep(STEP);
                    let now = Instant::now();
                    shared.controller().step((now - last).as_secs_f64());
                    last = now;
                }
            })
        };
        let accept_commands = {
            let shared = shared.clone();
            thread::spawn(move || accept(&commands, &shared, serve_commands))
        };
        let accept_reports = {
            let shared = shared.clone();
            thread::spawn(move || accept(&reports, &shared, stream_reports))
        };
        Ok(ControllerServer {
            shared,
            command_addr,
            report_addr,
            threads: vec![physics, accept_commands, accept_reports],
        })
    }

    /// Where commands are taken.
    pub fn command_addr(&self) -> SocketAddr {
        self.command_addr
    }

    /// Where reports are streamed.
    pub fn report_addr(&self) -> SocketAddr {
        self.report_addr
    }

    /// The controller, to inspect it or inject an error.
    pub fn controller(&self) -> MutexGuard<'_, Controller> {
        self.shared.controller()
    }

    /// Drops every open connection, as a cable pulled out would.
    pub fn drop_connections(&self) {
        let mut open = self
            .shared
            .connections
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        for stream in open.drain(..) {
            let _ = stream.shutdown(std::net::Shutdown::Both);
        }
    }
}

impl Drop for ControllerServer {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        self.drop_connections();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Accepts connections until the server stops, serving each on its own thread.
fn accept(listener: &TcpListener, shared: &Arc<Shared>, serve: fn(TcpStream, &Shared)) {
    while !shared.stop.load(Ordering::Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                let _ = stream.set_nonblocking(false);
                let _ = stream.set_nodelay(true);
                shared.keep(&stream);
                let shared = shared.clone();
                thread::spawn(move || serve(stream, &shared));
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => thread::sleep(POLL),
            Err(_) => thread::sleep(POLL),
        }
    }
}

/// Answers command frames until the peer closes, the server stops, or a frame is malformed
/// (the connection is then closed, as nothing after it can be framed).
fn serve_commands(mut stream: TcpStream, shared: &Shared) {
    let _ = stream.set_read_timeout(Some(POLL));
    let mut buffer = Vec::new();
    let mut chunk = [0u8; 1024];
    while !shared.stop.load(Ordering::Relaxed) {
        match stream.read(&mut chunk) {
            Ok(0) => return,
            Ok(n) => buffer.extend_from_slice(&chunk[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                ) =>
            {
                continue;
            }
            Err(_) => return,
        }
        loop {
            match Request::decode(&buffer) {
                Ok(Some((request, used))) => {
                    buffer.drain(..used);
                    let reply = shared.controller().handle(&request);
                    let Ok(bytes) = reply.encode() else { return };
                    if stream.write_all(&bytes).is_err() {
                        return;
                    }
                }
                Ok(None) => break,
                Err(_) => {
                    let _ = stream.shutdown(std::net::Shutdown::Both);
                    return;
                }
            }
        }
    }
}

/// Streams reports until the peer goes or the server stops.
fn stream_reports(mut stream: TcpStream, shared: &Shared) {
    while !shared.stop.load(Ordering::Relaxed) {
        let report = shared.controller().report();
        if stream.write_all(&report.encode()).is_err() {
            return;
        }
        thread::sleep(REPORT_PERIOD);
    }
}

#[cfg(test)]
mod tests {
    use super::super::protocol::{Register, Reply, Report, Status, floats};
    use super::*;
    use vader_core::robot::Joints;

    fn server() -> (ControllerServer, Joints) {
        super::super::controller::fixture::served(3.0, 20.0)
    }

    fn call(
        stream: &mut TcpStream,
        transaction: u16,
        register: Register,
        payload: Vec<u8>,
    ) -> Reply {
        let request = Request::new(transaction, register, payload);
        stream.write_all(&request.encode().unwrap()).unwrap();
        let mut buffer = Vec::new();
        let mut chunk = [0u8; 256];
        loop {
            if let Some((reply, _)) = Reply::decode(&buffer).unwrap() {
                return reply;
            }
            let n = stream.read(&mut chunk).unwrap();
            assert!(n > 0, "the server closed the connection");
            buffer.extend_from_slice(&chunk[..n]);
        }
    }

    fn latest_report(stream: &mut TcpStream) -> Report {
        let mut buffer = Vec::new();
        let mut chunk = [0u8; 512];
        loop {
            let n = stream.read(&mut chunk).unwrap();
            buffer.extend_from_slice(&chunk[..n]);
            if let Some((report, _)) = Report::decode(&buffer).unwrap() {
                return report;
            }
        }
    }

    #[test]
    fn a_client_moves_the_arm_over_tcp_and_watches_the_reports() {
        let (server, home) = server();
        let mut commands = TcpStream::connect(server.command_addr()).unwrap();
        commands
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        assert_eq!(
            call(&mut commands, 1, Register::MotionEnable, vec![8, 1]).status,
            Status(0)
        );
        assert_eq!(
            call(&mut commands, 2, Register::SetMode, vec![0]).status,
            Status(0)
        );
        assert_eq!(
            call(&mut commands, 3, Register::SetState, vec![0]).status,
            Status(0)
        );
        let goal = home + Joints::repeat(0.05);
        let mut payload: Vec<f32> = goal.iter().map(|v| *v as f32).collect();
        payload.extend([1.0, 10.0, 0.0]);
        let reply = call(&mut commands, 4, Register::MoveJoint, floats(&payload));
        assert_eq!((reply.transaction, reply.status), (4, Status(0)));
        let started = Instant::now();
        while (server.controller().joints() - goal).amax() > 1e-4 {
            assert!(
                started.elapsed() < Duration::from_secs(3),
                "the move never ended"
            );
            thread::sleep(Duration::from_millis(20));
        }
        let mut reports = TcpStream::connect(server.report_addr()).unwrap();
        reports
            .set_read_timeout(Some(Duration::from_secs(2)))
            .unwrap();
        let report = latest_report(&mut reports);
        assert!((report.joints[0] as f64 - goal[0]).abs() < 1e-4);
    }

    #[test]
    fn a_malformed_frame_closes_the_connection_and_a_dropped_link_is_seen() {
        let (server, _) = server();
        let mut bad = TcpStream::connect(server.command_addr()).unwrap();
        bad.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        bad.write_all(&[0, 1, 0, 9, 0, 1, 13]).unwrap();
        let mut byte = [0u8; 1];
        assert!(matches!(bad.read(&mut byte), Ok(0) | Err(_)));
        // A healthy connection, then the cable is pulled.
        let mut good = TcpStream::connect(server.command_addr()).unwrap();
        good.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        assert_eq!(call(&mut good, 1, Register::GetState, vec![]).data.len(), 1);
        server.drop_connections();
        let request = Request::new(2, Register::GetState, vec![]);
        let _ = good.write_all(&request.encode().unwrap());
        assert!(matches!(good.read(&mut byte), Ok(0) | Err(_)));
    }
}
