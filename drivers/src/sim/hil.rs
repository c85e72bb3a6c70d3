//! The hardware-in-the-loop rig (`vader simulate rig`): a whole simulated robot behind its real
//! devices' protocols, from one process, as a bench rig stands in for the robot before a field
//! day. Each arm is a simulated xArm controller on TCP (commands and the real-time report), each
//! tool a Dynamixel servo on a bus of its own (a pseudo-terminal), each palm camera a frame
//! stream ([`crate::framestream`]); [`HilRig::devices_toml`] is the devices file that points
//! VADER's real drivers at them.
//!
//! One simulated world holds it all. The controllers move their arms (each with the controller's
//! own motion: its moves, its servo stream) and the world follows them every 4 ms, for its
//! contacts, its fruit and its cameras; a collision the world finds comes back as the
//! controller's error (31, or 22 for a self-collision), the arm rebounding to where it was last
//! free (as the xArm's collision rebound backs off), which the client sees and cleans as on a
//! real arm. Each tool servo's angle is its tool's opening in the world, and it strokes as fast
//! as the simulator's tool; a gripper that closes on a fruit stalls on it, so the tool driver
//! reads it holding from the servo's current.

use std::fmt::Write as _;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use thiserror::Error;
use vader_core::hal::{ArmFault, ToolKind};

use super::SharedWorld;
use super::camera::CameraRig;
use super::devices::SimCameraDevice;
use super::render::RenderError;
use super::world::SimWorld;
use crate::dynamixel::{SimBus, SimPort, ToolServo};
use crate::framestream::FrameServer;
use crate::xarm::controller::{Controller, ERROR_COLLISION, ERROR_SELF_COLLISION};
use crate::xarm::server::ControllerServer;

/// How often the world follows the devices, and advances.
const FOLLOW_PERIOD: Duration = Duration::from_millis(4);

/// The servo id each tool answers to on its own bus.
const TOOL_ID: u8 = 1;

/// Why the rig did not start.
#[derive(Debug, Error)]
pub enum HilError {
    /// A controller's ports could not be bound.
    #[error("arm {arm}: cannot serve its controller: {source}")]
    Controller {
        /// The arm.
        arm: String,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
    /// A tool's pseudo-terminal could not be opened.
    #[error("tool on arm {arm}: cannot open its bus: {source}")]
    Bus {
        /// The arm.
        arm: String,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
    /// The cameras' renderer could not be made.
    #[error("the palm cameras' renderer: {0}")]
    Renderer(#[source] RenderError),
    /// The thread that has the world follow the devices did not start.
    #[error("cannot start the rig's world thread: {0}")]
    Thread(#[source] std::io::Error),
    /// A camera's port could not be bound.
    #[error("camera on arm {arm}: cannot serve it: {source}")]
    Camera {
        /// The arm.
        arm: String,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
}

/// One tool: its kind, its arm, its servo on its bus.
struct ToolBus {
    kind: ToolKind,
    arm: usize,
    servo: ToolServo,
    bus: Arc<Mutex<SimBus>>,
    port: SimPort,
}

/// A running rig; stops when dropped (every device's link is closed).
pub struct HilRig {
    world: SharedWorld,
    host: IpAddr,
    controllers: Arc<Vec<ControllerServer>>,
    tools: Arc<Vec<ToolBus>>,
    cameras: Vec<FrameServer>,
    stop: Arc<AtomicBool>,
    follow: Option<JoinHandle<()>>,
}

impl HilRig {
    /// Serves `world`'s robot on `host` (ports picked free): its arms' controllers standing at
    /// the world's joints, its tools' servos, its palm cameras.
    pub fn start(world: SimWorld, host: IpAddr) -> Result<HilRig, HilError> {
        let rig = world.rig().clone();
        let any = SocketAddr::new(host, 0);
        let joints = world.joints();
        let controllers = rig
            .arms
            .iter()
            .zip(&joints)
            .map(|(arm, q)| {
                let controller =
                    Controller::new(arm.model.clone(), *q, arm.joint_limits(&rig.config.motion));
                ControllerServer::start(controller, any, any).map_err(|source| {
                    HilError::Controller {
                        arm: arm.name.clone(),
                        source,
                    }
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let tools = [ToolKind::Gripper, ToolKind::Cutter]
            .into_iter()
            .map(|kind| {
                let arm = world.tool_arm(kind);
                let servo = match kind {
                    ToolKind::Gripper => ToolServo::gripper(TOOL_ID),
                    ToolKind::Cutter => ToolServo::cutter(TOOL_ID),
                };
                let bus = Arc::new(Mutex::new(SimBus::new([TOOL_ID])));
                // The servo stands where the world's tool is, and strokes as fast as the
                // simulator's tool does.
                let open = world.tool_state(arm).open_percent;
                let stroke = match kind {
                    ToolKind::Gripper => world.config().gripper.stroke_time,
                    ToolKind::Cutter => world.config().cutter.stroke_time,
                };
                let travel = (servo.closed_rad - servo.open_rad).abs();
                lock(&bus).set_position(TOOL_ID, servo.rad_of(open));
                lock(&bus).set_speed(TOOL_ID, travel / stroke.max(1e-3));
                let port = SimPort::spawn(bus.clone()).map_err(|source| HilError::Bus {
                    arm: rig.arms[arm].name.clone(),
                    source,
                })?;
                Ok(ToolBus {
                    kind,
                    arm,
                    servo,
                    bus,
                    port,
                })
            })
            .collect::<Result<Vec<_>, HilError>>()?;
        let renderer = CameraRig::new(&world).map_err(HilError::Renderer)?;
        let world: SharedWorld = Arc::new(Mutex::new(world));
        let renderer = Arc::new(Mutex::new(renderer));
        let cameras = (0..rig.arms.len())
            .map(|i| {
                let camera = SimCameraDevice::new(world.clone(), renderer.clone(), i);
                FrameServer::start(Box::new(camera), rig.config.camera.depth_scale, any).map_err(
                    |source| HilError::Camera {
                        arm: rig.arms[i].name.clone(),
                        source,
                    },
                )
            })
            .collect::<Result<Vec<_>, _>>()?;
        let (controllers, tools) = (Arc::new(controllers), Arc::new(tools));
        let stop = Arc::new(AtomicBool::new(false));
        let follow = {
            let (world, controllers, tools, stop) = (
                world.clone(),
                controllers.clone(),
                tools.clone(),
                stop.clone(),
            );
            thread::Builder::new()
                .name("hil world".into())
                .spawn(move || follow(&world, &controllers, &tools, &stop))
                .map_err(HilError::Thread)?
        };
        Ok(HilRig {
            world,
            host,
            controllers,
            tools,
            cameras,
            stop,
            follow: Some(follow),
        })
    }

    /// The world behind the devices (to look at what they did).
    pub fn world(&self) -> SharedWorld {
        self.world.clone()
    }

    /// The simulated controller of arm `i`.
    pub fn controller(&self, i: usize) -> &ControllerServer {
        &self.controllers[i]
    }

    /// The devices file that points VADER's real drivers at the rig.
    pub fn devices_toml(&self) -> String {
        let world = self.world.lock().unwrap_or_else(PoisonError::into_inner);
        let rig = world.rig();
        let mut out = String::from(
            "# Written by `vader simulate rig`: its simulated devices, behind their real protocols.\n",
        );
        for (arm, server) in rig.arms.iter().zip(self.controllers.iter()) {
            let _ = writeln!(
                out,
                "\n[arms.{}]\ndriver = \"xarm\"\naddress = \"{}\"\ncommand_port = {}\nreport_port = {}",
                arm.name,
                self.host,
                server.command_addr().port(),
                server.report_addr().port()
            );
        }
        for (arm, camera) in rig.arms.iter().zip(&self.cameras) {
            let _ = writeln!(
                out,
                "\n[cameras.{}]\ndriver = \"stream\"\naddress = \"{}\"",
                arm.name,
                camera.addr()
            );
        }
        for tool in self.tools.iter() {
            let _ = writeln!(
                out,
                "\n[tools.{}]\ndriver = \"dynamixel\"\nport = \"{}\"\nid = {TOOL_ID}",
                rig.arms[tool.arm].name,
                tool.port.path()
            );
        }
        out
    }

    /// What each device is and where, in words (the command prints it).
    pub fn describe(&self) -> Vec<String> {
        let world = self.world.lock().unwrap_or_else(PoisonError::into_inner);
        let rig = world.rig();
        let mut lines = Vec::new();
        for (arm, server) in rig.arms.iter().zip(self.controllers.iter()) {
            lines.push(format!(
                "arm {}: xArm controller, commands on {}, real-time reports on {}",
                arm.name,
                server.command_addr(),
                server.report_addr()
            ));
        }
        for (arm, camera) in rig.arms.iter().zip(&self.cameras) {
            lines.push(format!(
                "camera {}: frame stream on {}",
                arm.name,
                camera.addr()
            ));
        }
        for tool in self.tools.iter() {
            lines.push(format!(
                "tool {} ({:?}): Dynamixel servo {TOOL_ID} on {}",
                rig.arms[tool.arm].name,
                tool.kind,
                tool.port.path()
            ));
        }
        lines
    }
}

impl Drop for HilRig {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.follow.take() {
            let _ = t.join();
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The world following the devices until `stop`: every [`FOLLOW_PERIOD`], each arm placed where
/// its controller has it and each tool where its servo is, the world advanced by the wall time
/// gone, then what the world found sent back (a collision as the controller's error, a fruit in
/// the gripper as a stalled servo).
fn follow(
    world: &SharedWorld,
    controllers: &[ControllerServer],
    tools: &[ToolBus],
    stop: &AtomicBool,
) {
    let mut raised = vec![false; controllers.len()];
    let mut stalled = false;
    let mut last = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        thread::sleep(FOLLOW_PERIOD);
        let now = Instant::now();
        let dt = (now - last).as_secs_f64();
        last = now;
        let mut w = lock(world);
        for (i, server) in controllers.iter().enumerate() {
            let q = server.controller().joints();
            w.place_arm(i, &q);
        }
        for tool in tools {
            let mut bus = lock(&tool.bus);
            bus.step();
            if let Some(rad) = bus.position(TOOL_ID) {
                w.place_tool(tool.arm, tool.servo.percent_of(rad));
            }
        }
        w.advance(dt);
        for (i, server) in controllers.iter().enumerate() {
            let fault = w.arm_state(i).fault;
            let mut controller = server.controller();
            match (&fault, raised[i]) {
                (Some(fault), false) => {
                    controller.raise_error(match fault {
                        ArmFault::SelfCollision { .. } => ERROR_SELF_COLLISION,
                        _ => ERROR_COLLISION,
                    });
                    // The world stopped the arm where it was last free; the controller's
                    // rebounds there too.
                    controller.rebound(&w.joints()[i]);
                    raised[i] = true;
                }
                // The client cleaned the controller's error: the world lets the arm go too.
                (Some(_), true) if controller.error() == 0 => {
                    w.clear_fault(i);
                    raised[i] = false;
                }
                (None, true) => raised[i] = false,
                _ => {}
            }
        }
        let holds = w.holds_pepper();
        if let Some(gripper) = tools.iter().find(|t| t.kind == ToolKind::Gripper)
            && holds != stalled
        {
            let mut bus = lock(&gripper.bus);
            let here = bus.position(TOOL_ID);
            bus.set_block(TOOL_ID, if holds { here } else { None });
            stalled = holds;
        }
    }
}
