//! GELLO teleoperation end to end: simulated leader servos on pseudo-terminals, read by the
//! real Dynamixel driver in a station that streams over the real WebSocket link to the
//! console's server, whose follower loop drives the simulated arms.

mod common;

use std::f64::consts::{FRAC_PI_2, PI};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use common::*;
use tokio_tungstenite::tungstenite::{self, Message};
use vader_core::hal::{Clock, ToolKind};
use vader_core::robot::Joints;
use vader_core::teleop::TeleopStatus;
use vader_core::teleop::{Engagement, JointMap, TeleopOptions, Trigger};
use vader_drivers::dynamixel::{GelloLeader, LeaderScript, SimGello};
use vader_drivers::link::{
    ConsoleMessage, LinkConfig, LinkServer, Role, Station, StationConfig, StationError,
    StationMessage,
};
use vader_drivers::sim::{Pacing, SharedWorld, SimClock, follower_rig};
use vader_drivers::teleop::FollowerLoop;
use vader_testkit::wait;

const TOKEN: &str = "s3cret-token";

/// A world advancing in real time until dropped.
struct Running {
    world: SharedWorld,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Running {
    fn new() -> Running {
        let world: SharedWorld = Arc::new(Mutex::new(world(bare_scene(&[], bell()))));
        let stop = Arc::new(AtomicBool::new(false));
        let (w, s) = (world.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let clock = SimClock::new(w, Pacing::RealTime(1.0));
            while !s.load(Ordering::SeqCst) {
                clock.sleep(0.004);
            }
        });
        Running {
            world,
            stop,
            thread: Some(thread),
        }
    }

    fn joints(&self, arm: usize) -> Joints {
        self.world.lock().unwrap().arm_state(arm).positions
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        self.thread.take().unwrap().join().unwrap();
    }
}

/// Quarter-turn offsets and mixed signs, so the map is exercised both ways.
fn maps() -> Vec<JointMap> {
    (0..2u8)
        .map(|arm| JointMap {
            ids: std::array::from_fn(|j| j as u8 + 1),
            offsets: [0.0, FRAC_PI_2, PI, 0.0, -FRAC_PI_2, PI, 0.0],
            signs: [1.0, -1.0, 1.0, 1.0, -1.0, 1.0, -1.0],
            trigger: (arm == 0).then_some(Trigger {
                id: 8,
                open_deg: 200.0,
                close_deg: 150.0,
            }),
        })
        .collect()
}

fn server(arms: usize) -> LinkServer {
    LinkServer::start(LinkConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        token: TOKEN.into(),
        arms,
    })
    .unwrap()
}

fn station(server: &LinkServer, gello: &SimGello, name: &str, token: &str) -> Station {
    let leader = GelloLeader::open(name, &gello.config, 20).expect("the simulated leaders open");
    Station::spawn(
        StationConfig {
            url: format!("ws://{}", server.addr()),
            token: token.into(),
            name: name.into(),
            rate_hz: 100.0,
            control: true,
            retry: Duration::from_millis(100),
        },
        Box::new(leader),
    )
    .unwrap()
}

fn follower(running: &Running, server: Arc<LinkServer>) -> FollowerLoop {
    let rig = follower_rig(&running.world);
    FollowerLoop::spawn(
        server,
        rig,
        TeleopOptions::default(),
        Box::new(|_| {}),
        None,
    )
    .unwrap()
}

/// Waits until `ready` holds of the status (up to `limit`), returning it.
fn wait_for(
    follower: &FollowerLoop,
    limit: Duration,
    ready: impl Fn(&TeleopStatus) -> bool,
) -> TeleopStatus {
    let mut last = None;
    let found = wait::within(limit, || {
        let status = follower.status();
        let done = ready(&status);
        last = Some(status);
        done
    });
    let status = last.expect("looked at least once");
    assert!(found, "gave up waiting: {status:#?}");
    status
}

fn script(
    homes: Vec<Joints>,
    offset: impl Fn(f64) -> (f64, f64) + Send + Sync + 'static,
) -> LeaderScript {
    Box::new(move |t| {
        let (shift, squeeze) = offset(t);
        homes
            .iter()
            .enumerate()
            .map(|(arm, home)| {
                let mut q = *home;
                q[0] += shift;
                (q, (arm == 0).then_some(squeeze))
            })
            .collect()
    })
}

#[test]
fn the_leader_drives_the_follower_through_the_whole_path() {
    let running = Running::new();
    let homes = vec![running.joints(0), running.joints(1)];
    // The operator turns joint 1 of both leaders by 0.25 rad over 2 s and squeezes the trigger.
    let gello = SimGello::start(
        &maps(),
        script(homes.clone(), |t| {
            let s = (t / 2.0).min(1.0);
            (0.25 * s, s)
        }),
    )
    .unwrap();
    let server = Arc::new(server(2));
    let station = station(&server, &gello, "gello-1", TOKEN);
    // Every tick goes to the tap too (what the session records).
    let ticks = Arc::new(std::sync::Mutex::new(Vec::new()));
    let tapped = ticks.clone();
    let follower = FollowerLoop::spawn(
        server.clone(),
        follower_rig(&running.world),
        TeleopOptions::default(),
        Box::new(|_| {}),
        Some(Box::new(move |tick| {
            tapped.lock().unwrap().push(tick.clone())
        })),
    )
    .unwrap();
    // Disabled (autonomy has the arms): nothing moves however the leader moves.
    let stirred = wait::within(Duration::from_millis(300), || {
        (running.joints(0) - homes[0]).amax() >= 1e-9 || !ticks.lock().unwrap().is_empty()
    });
    assert!(
        !stirred,
        "an arm moved or the follower ticked while disabled"
    );
    follower.enable(true);
    let status = wait_for(&follower, Duration::from_secs(6), |s| {
        s.arms.len() == 2 && s.arms.iter().all(|a| a.engagement == Engagement::Engaged)
    });
    assert_eq!(status.link.controller(), Some("gello-1"));
    // The leader's 2 s turn and squeeze, followed: both arms at its joint 1, the gripper shut.
    let gripper_shut = || {
        let w = running.world.lock().unwrap();
        w.tool_state(w.tool_arm(ToolKind::Gripper)).target_percent < 5.0
    };
    wait::until(
        "both arms follow the leader",
        Duration::from_secs(10),
        || {
            homes
                .iter()
                .enumerate()
                .all(|(arm, home)| (running.joints(arm)[0] - (home[0] + 0.25)).abs() < 0.02)
                && gripper_shut()
        },
    );
    for (arm, home) in homes.iter().enumerate() {
        let q = running.joints(arm);
        assert!(
            (q[0] - (home[0] + 0.25)).abs() < 0.02,
            "arm {arm} joint 1 at {:.3}, leader at {:.3}",
            q[0],
            home[0] + 0.25
        );
        assert!((q.rows(1, 6) - home.rows(1, 6)).amax() < 0.02);
    }
    let status = follower.status();
    assert!(status.link.samples > 100);
    assert!(
        status.link.rtt_median.is_some(),
        "the console measured a round trip"
    );
    let stats = station.stats();
    // A loaded machine can make the simulated servos miss the bus's 20 ms reply window now and
    // then; more than one read in fifty is a broken bus.
    assert!(
        stats.acked > 100 && stats.read_errors * 50 <= stats.read,
        "{stats:?}"
    );
    assert_eq!(stats.role, Some(Role::Control));
    // The tap saw the leader's samples in order and the targets that followed them.
    let ticks = ticks.lock().unwrap();
    assert!(
        // The leader's turn takes 2 s: 200 and more at 100 Hz; 125 leaves room for a busy
        // machine.
        ticks.len() > 125,
        "{} ticks while following a 2 s turn at 100 Hz",
        ticks.len()
    );
    let seqs: Vec<u64> = ticks
        .iter()
        .filter_map(|t| t.leader.as_ref().map(|l| l.seq))
        .collect();
    assert!(seqs.windows(2).all(|w| w[0] <= w[1]));
    let last = ticks.last().unwrap();
    let target = last.arms[0]
        .target
        .expect("an engaged arm is sent a target");
    assert!(
        (target[0] - (homes[0][0] + 0.25)).abs() < 0.02,
        "{target:?}"
    );
    assert_eq!(last.leader.as_ref().unwrap().arms.len(), 2);
}

#[test]
fn a_dropped_link_holds_the_arms_and_a_reconnect_does_not_jump() {
    let running = Running::new();
    let homes = vec![running.joints(0), running.joints(1)];
    // The leader keeps waving joint 1.
    let gello = SimGello::start(
        &maps(),
        script(homes.clone(), |t| (0.2 * (t * 1.5).sin(), 0.0)),
    )
    .unwrap();
    let server = Arc::new(server(2));
    let first = station(&server, &gello, "gello-1", TOKEN);
    let follower = follower(&running, server.clone());
    follower.enable(true);
    wait_for(&follower, Duration::from_secs(6), |s| {
        s.arms.iter().any(|a| a.engagement == Engagement::Engaged)
    });
    let at_drop = running.joints(0);
    drop(first);
    let dropped = Instant::now();
    // The arm may finish the step it was sent (0.01 rad, with its own lag), then holds.
    let kept_moving = wait::within(Duration::from_millis(450), || {
        (running.joints(0) - at_drop).amax() >= 0.03
    });
    assert!(!kept_moving, "the arm kept moving after the link dropped");
    let status = wait_for(&follower, Duration::from_secs(1), |s| {
        s.arms.len() == 2
            && s.arms
                .iter()
                .all(|a| matches!(a.engagement, Engagement::Stale(_)))
    });
    assert!(dropped.elapsed() < Duration::from_secs(1));
    assert_eq!(status.link.controller(), None);
    // A new connection: the leader is elsewhere by now, so the arm aligns again in small
    // steps before it follows.
    let _second = station(&server, &gello, "gello-1", TOKEN);
    let status = wait_for(&follower, Duration::from_secs(3), |s| {
        s.arms.iter().any(|a| a.engagement.moving())
    });
    assert_eq!(status.link.controller(), Some("gello-1"));
    let mut last = running.joints(0);
    for _ in 0..50 {
        std::thread::sleep(Duration::from_millis(10));
        let q = running.joints(0);
        // 0.01 rad per 10 ms tick, with the arm's own lag: never a jump.
        assert!((q - last).amax() < 0.03, "jumped by {}", (q - last).amax());
        last = q;
    }
}

#[test]
fn a_misaligned_leader_is_refused_and_nothing_moves() {
    let running = Running::new();
    let homes = vec![running.joints(0), running.joints(1)];
    let gello = SimGello::start(&maps(), script(homes.clone(), |_| (1.0, 0.0))).unwrap();
    let server = Arc::new(server(2));
    let _station = station(&server, &gello, "gello-1", TOKEN);
    let follower = follower(&running, server.clone());
    follower.enable(true);
    let status = wait_for(&follower, Duration::from_secs(3), |s| {
        s.arms.len() == 2
            && s.arms
                .iter()
                .all(|a| matches!(a.engagement, Engagement::Misaligned { joint: 1, .. }))
    });
    assert!((status.arms[0].mismatch[0] - 1.0).abs() < 0.01);
    let moved = wait::within(Duration::from_millis(200), || {
        (0..2).any(|arm| (running.joints(arm) - homes[arm]).amax() >= 1e-9)
    });
    assert!(!moved, "a misaligned leader moved an arm");
}

#[test]
fn a_wrong_token_is_refused() {
    let running = Running::new();
    let homes = vec![running.joints(0), running.joints(1)];
    let gello = SimGello::start(&maps(), script(homes, |_| (0.0, 0.0))).unwrap();
    let server = server(2);
    let intruder = station(&server, &gello, "intruder", "guess");
    wait::until(
        "the intruder is turned away",
        Duration::from_secs(3),
        || intruder.finished(),
    );
    let e = intruder.stop().unwrap_err();
    assert!(
        matches!(&e, StationError::Refused(reason) if reason.contains("wrong token")),
        "{e}"
    );
    let status = server.status();
    assert_eq!(status.refused, 1);
    assert!(status.stations.is_empty() && server.latest().is_none());
}

fn raw_client(
    server: &LinkServer,
    control: bool,
) -> tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<std::net::TcpStream>> {
    let (mut socket, _) = tungstenite::connect(format!("ws://{}", server.addr())).unwrap();
    let hello = StationMessage::Hello {
        token: TOKEN.into(),
        station: "raw".into(),
        control,
    };
    socket
        .send(Message::text(serde_json::to_string(&hello).unwrap()))
        .unwrap();
    socket
}

fn next_reply(
    socket: &mut tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<std::net::TcpStream>>,
) -> ConsoleMessage {
    loop {
        if let Message::Text(text) = socket.read().unwrap() {
            let message: ConsoleMessage = serde_json::from_str(&text).unwrap();
            if !matches!(message, ConsoleMessage::Ping { .. }) {
                return message;
            }
        }
    }
}

#[test]
fn a_second_station_only_watches_and_bad_messages_are_rejected() {
    let running = Running::new();
    let homes = vec![running.joints(0), running.joints(1)];
    let gello = SimGello::start(&maps(), script(homes, |_| (0.0, 0.0))).unwrap();
    let server = server(2);
    let first = station(&server, &gello, "gello-1", TOKEN);
    wait::until(
        "ten samples from the first station",
        Duration::from_secs(3),
        || server.status().samples >= 10,
    );
    // A second station asks for control and is told to watch; what it sends is not taken.
    let mut second = raw_client(&server, true);
    assert_eq!(
        next_reply(&mut second),
        ConsoleMessage::Welcome {
            role: Role::Watch,
            controller: Some("gello-1".into())
        }
    );
    let zeros = [0.0f64; 7];
    let sample = serde_json::json!({"type": "sample", "sample": {
        "seq": 1, "stamp": 0.0, "arms": [zeros, zeros], "triggers": []}});
    second.send(Message::text(sample.to_string())).unwrap();
    match next_reply(&mut second) {
        ConsoleMessage::Rejected { reason } => assert!(reason.contains("only watches"), "{reason}"),
        other => panic!("{other:?}"),
    }
    // Garbage, a NaN (null in JSON) and the wrong arm count: rejected, the connection stays.
    for (bad, why) in [
        ("{not json".to_string(), "unreadable"),
        (
            sample.to_string().replace(
                "[0.0,0.0,0.0,0.0,0.0,0.0,0.0]]",
                "[null,0.0,0.0,0.0,0.0,0.0,0.0]]",
            ),
            "unreadable",
        ),
    ] {
        second.send(Message::text(bad)).unwrap();
        match next_reply(&mut second) {
            ConsoleMessage::Rejected { reason } => assert!(reason.contains(why), "{reason}"),
            other => panic!("{other:?}"),
        }
    }
    let status = server.status();
    assert_eq!(status.controller(), Some("gello-1"));
    assert_eq!(status.stations.len(), 2);
    assert!(status.rejected >= 3);
    // The controller's own malformed sample (one arm for a two-arm rig) is rejected too.
    drop(first);
    wait::until(
        "the controller's leaving seen",
        Duration::from_secs(2),
        || server.status().controller().is_none(),
    );
    let mut third = raw_client(&server, true);
    assert!(matches!(
        next_reply(&mut third),
        ConsoleMessage::Welcome {
            role: Role::Control,
            ..
        }
    ));
    let one_arm = serde_json::json!({"type": "sample", "sample": {
        "seq": 5, "stamp": 0.0, "arms": [zeros], "triggers": []}});
    third.send(Message::text(one_arm.to_string())).unwrap();
    match next_reply(&mut third) {
        ConsoleMessage::Rejected { reason } => {
            assert!(reason.contains("1 arms; the rig has 2"), "{reason}")
        }
        other => panic!("{other:?}"),
    }
    third.send(Message::text(sample.to_string())).unwrap();
    assert_eq!(next_reply(&mut third), ConsoleMessage::Ack { seq: 1 });
    // Older than the last: rejected.
    third.send(Message::text(sample.to_string())).unwrap();
    assert!(matches!(
        next_reply(&mut third),
        ConsoleMessage::Rejected { .. }
    ));
    // A message far beyond any sample's size ends the connection.
    let _ = second.send(Message::text("x".repeat(100_000)));
    let closed = loop {
        match second.read() {
            Ok(Message::Close(_)) | Err(_) => break true,
            Ok(_) => continue,
        }
    };
    assert!(closed);
    wait::until("one station left", Duration::from_secs(2), || {
        server.status().stations.len() == 1
    });
}

#[test]
fn a_follower_thread_that_panics_stops_the_arms_and_says_why() {
    let running = Running::new();
    let server = Arc::new(server(2));
    let rig = follower_rig(&running.world);
    // The status publisher runs on the follower's thread: its first report panics, on purpose.
    let follower = FollowerLoop::spawn(
        server,
        rig,
        TeleopOptions::default(),
        Box::new(|_| panic!("the console's status channel is broken")),
        None,
    )
    .unwrap();
    follower.enable(true);
    let status = wait_for(&follower, Duration::from_secs(5), |s| s.died.is_some());
    assert_eq!(
        status.died.as_deref(),
        Some("the teleop follower thread panicked: the console's status channel is broken")
    );
    assert!(!status.enabled);
    for arm in 0..2 {
        let state = running.world.lock().unwrap().arm_state(arm);
        assert_eq!(state.velocities.amax(), 0.0, "arm {arm} still moves");
    }
}
