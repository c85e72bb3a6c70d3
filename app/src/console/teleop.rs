//! The console's side of GELLO teleoperation: the link server stations connect to, the 100 Hz
//! follower loop on the session's arms (enabled only while the operator has taken over), and,
//! on request, a simulated GELLO station in the same process whose scripted operator brings the
//! leaders to the arms and then waves them gently, so the whole path runs on the simulator.

use std::hash::{BuildHasher, Hasher};
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use vader_core::hal::Arm;
use vader_core::record::messages::TeleopTickMessage;
use vader_core::robot::{DOF, Joints};
use vader_core::teleop::{JointMap, TeleopOptions, Trigger};
use vader_drivers::dynamixel::{GelloError, GelloLeader, LeaderScript, SimGello};
use vader_drivers::link::{
    LinkConfig, LinkError, LinkServer, Station, StationConfig, StationError,
};
use vader_drivers::rigging::{Rigging, SharedArm};
use vader_drivers::teleop::{FollowerError, FollowerLoop, FollowerRig, TeleopTick, TickTap};

use vader_ui::flow::{LinkInfo, Sink, Update};

/// The default port of the GELLO link.
pub const DEFAULT_PORT: u16 = 7341;

/// Where the console listens for GELLO stations.
#[derive(Debug, Clone, PartialEq)]
pub struct TeleopConfig {
    /// Listen address (loopback unless configured).
    pub listen: SocketAddr,
    /// The token stations must present.
    pub token: String,
    /// Run a simulated GELLO station in the console.
    pub simulated_station: bool,
}

impl TeleopConfig {
    /// Loopback on the default port, a fresh random token, no simulated station.
    pub fn local() -> TeleopConfig {
        TeleopConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], DEFAULT_PORT)),
            token: random_token(),
            simulated_station: false,
        }
    }
}

/// A token of 128 random bits in hex, from the standard library's randomly keyed hasher (good
/// enough for a secret that only keeps a stray station off the arms).
pub fn random_token() -> String {
    (0..2)
        .map(|i| {
            let mut h = std::collections::hash_map::RandomState::new().build_hasher();
            h.write_u8(i);
            format!("{:016x}", h.finish())
        })
        .collect()
}

/// Why a session's teleoperation did not start.
#[derive(Debug, thiserror::Error)]
pub enum TeleopError {
    /// The link the stations connect to.
    #[error(transparent)]
    Link(#[from] LinkError),
    /// The follower loop.
    #[error(transparent)]
    Follower(#[from] FollowerError),
    /// The simulated GELLO's leaders.
    #[error("the simulated GELLO: {0}")]
    Gello(#[from] GelloError),
    /// The simulated GELLO's station.
    #[error("the simulated GELLO: {0}")]
    Station(#[from] StationError),
}

/// The running teleoperation of a session.
pub struct Teleop {
    // Dropped in this order: the station, its buses, the loop, then the server.
    station: Option<Station>,
    _gello: Option<SimGello>,
    follower: FollowerLoop,
    _server: Arc<LinkServer>,
}

impl Teleop {
    /// Starts the server and the follower loop driving `follower` (and the simulated station,
    /// its operator shadowing the arms of `rigging`); with
    /// `record_ticks`, every follower tick goes to `sink` too (a recording sink, which keeps
    /// them from the window).
    pub fn start(
        config: &TeleopConfig,
        rigging: &Rigging,
        follower: FollowerRig,
        sink: Sink,
        record_ticks: bool,
    ) -> Result<Teleop, TeleopError> {
        let arms = rigging.arm_count();
        let server = Arc::new(LinkServer::start(LinkConfig {
            listen: config.listen,
            token: config.token.clone(),
            arms,
        })?);
        let url = format!("ws://{}", server.addr());
        sink(Update::Link(LinkInfo {
            url: url.clone(),
            token: config.token.clone(),
            simulated_station: config.simulated_station,
        }));
        let report = sink.clone();
        let tap = record_ticks.then(|| {
            let sink = sink.clone();
            Box::new(move |tick: &TeleopTick| {
                sink(Update::TeleopTick(Box::new(tick_message(tick))))
            }) as TickTap
        });
        let follower = FollowerLoop::spawn(
            server.clone(),
            follower,
            TeleopOptions::default(),
            Box::new(move |status| report(Update::Teleop(Box::new(status.clone())))),
            tap,
        )?;
        let (station, gello) = if config.simulated_station {
            let maps = simulated_maps(arms);
            let gello = SimGello::start(
                &maps,
                shadowing_operator((0..arms).map(|i| rigging.arm(i)).collect()),
            )?;
            let leader = GelloLeader::open("simulated GELLO", &gello.config, 20)?;
            let station = Station::spawn(
                StationConfig {
                    url,
                    token: config.token.clone(),
                    name: "simulated GELLO".into(),
                    rate_hz: 100.0,
                    control: true,
                    retry: Duration::from_millis(500),
                },
                Box::new(leader),
            )?;
            (Some(station), Some(gello))
        } else {
            (None, None)
        };
        Ok(Teleop {
            station,
            _gello: gello,
            follower,
            _server: server,
        })
    }

    /// Lets the leaders drive the arms (taken over), or not.
    pub fn enable(&self, on: bool) {
        self.follower.enable(on);
    }

    /// Whether a leader moves an arm now (jogging would fight it).
    pub fn following(&self) -> bool {
        self.follower.status().following()
    }
}

impl Drop for Teleop {
    fn drop(&mut self) {
        self.follower.enable(false);
        drop(self.station.take());
    }
}

/// The simulated leaders' maps: quarter-turn offsets and mixed signs, as a real GELLO's are.
fn simulated_maps(arms: usize) -> Vec<JointMap> {
    (0..arms)
        .map(|_| JointMap {
            ids: std::array::from_fn(|j| j as u8 + 1),
            offsets: [
                0.0,
                std::f64::consts::FRAC_PI_2,
                0.0,
                std::f64::consts::PI,
                0.0,
                0.0,
                0.0,
            ],
            signs: [1.0, 1.0, -1.0, 1.0, 1.0, -1.0, 1.0],
            trigger: Some(Trigger {
                id: 8,
                open_deg: 200.0,
                close_deg: 150.0,
            }),
        })
        .collect()
}

/// How fast the simulated operator's hand brings a leader to its arm, rad/s.
const HAND_SPEED: f64 = 0.6;

#[derive(Default)]
struct Hand {
    /// Where the hand holds each leader (before the wave), and since when it is aligned.
    held: Vec<(Joints, Option<f64>)>,
    last: f64,
}

/// A scripted operator: the hand brings each leader to where its arm reports itself (at
/// [`HAND_SPEED`]),
/// and once there waves joints 1, 4 and 6 gently; it starts over when the arm is moved away
/// (autonomy ran). The trigger stays released.
fn shadowing_operator(arms: Vec<SharedArm>) -> LeaderScript {
    let hand = Mutex::new((arms, Hand::default()));
    Box::new(move |t| {
        let mut guard = hand.lock().unwrap_or_else(PoisonError::into_inner);
        let (arms, hand) = &mut *guard;
        // Where each arm reports itself; one that does not answer stays where the hand holds it.
        let arms: Vec<Joints> = (arms.iter_mut().enumerate())
            .map(|(i, arm)| match arm.state() {
                Ok(state) => state.positions,
                Err(_) => hand.held.get(i).map_or(Joints::zeros(), |(held, _)| *held),
            })
            .collect();
        let dt = (t - hand.last).clamp(0.0, 0.1);
        hand.last = t;
        if hand.held.len() != arms.len() {
            hand.held = arms.iter().map(|q| (*q, None)).collect();
        }
        hand.held
            .iter_mut()
            .zip(&arms)
            .map(|((base, since), arm)| {
                let waved = since.map_or(Joints::zeros(), |t0| wave(t - t0));
                if (arm - (*base + waved)).amax() > 0.5 {
                    *since = None;
                }
                if since.is_none() {
                    let reach = HAND_SPEED * dt;
                    *base += (arm - *base).map(|d| d.clamp(-reach, reach));
                    if (arm - *base).amax() < 0.02 {
                        *since = Some(t);
                    }
                }
                let wave = since.map_or(Joints::zeros(), |t0| wave(t - t0));
                (*base + wave, Some(0.0))
            })
            .collect()
    })
}

/// The operator's gentle wave, ramped in over 2 s.
fn wave(t: f64) -> Joints {
    let ramp = (t / 2.0).clamp(0.0, 1.0);
    let s = 0.15 * ramp * (std::f64::consts::TAU * 0.2 * t).sin();
    let shape: [f64; DOF] = [1.0, 0.0, 0.0, 0.6, 0.0, 0.8, 0.0];
    Joints::from_column_slice(&shape) * s
}

/// A follower tick as recorded (its time is the session's, set by the recording).
fn tick_message(tick: &TeleopTick) -> TeleopTickMessage {
    let leader = tick.leader.as_ref();
    TeleopTickMessage {
        time: 0.0,
        leader_seq: leader.map(|l| l.seq),
        leader_stamp: leader.map(|l| l.stamp),
        leader: leader.map_or(Vec::new(), |l| l.arms.clone()),
        triggers: leader.map_or(Vec::new(), |l| l.triggers.clone()),
        targets: tick
            .arms
            .iter()
            .map(|a| a.target.map(|q| std::array::from_fn(|i| q[i])))
            .collect(),
        tools: tick.arms.iter().map(|a| a.tool).collect(),
        engagement: tick.arms.iter().map(|a| a.engagement.to_string()).collect(),
    }
}
