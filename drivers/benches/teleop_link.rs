//! The GELLO link on loopback, the whole path: simulated leader servos on pseudo-terminals read
//! by the Dynamixel driver, a station streaming at 40 Hz and at 100 Hz to the link server, whose
//! 100 Hz follower loop drives the simulated arms. Prints the sample-to-acknowledgement round
//! trip (p50, p99, max) per rate and the follower loop's period jitter. The paper's link: under
//! 30 ms; the aim here: under 2 ms.
//!
//! `cargo bench -p vader-drivers --bench teleop_link` (`TELEOP_SECONDS` per rate, default 20).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use vader_core::hal::Clock;
use vader_core::robot::Joints;
use vader_core::teleop::{JointMap, TeleopOptions};
use vader_drivers::dynamixel::{GelloLeader, SimGello};
use vader_drivers::link::{LinkConfig, LinkServer, Station, StationConfig};
use vader_drivers::pace::percentile;
use vader_drivers::sim::{
    Pacing, Scene, SceneConfig, SharedWorld, SimClock, SimConfig, SimWorld, follower_rig,
};
use vader_drivers::teleop::FollowerLoop;

fn ms(d: Duration) -> String {
    format!("{:.3} ms", d.as_secs_f64() * 1e3)
}

fn main() {
    let seconds: f64 = std::env::var("TELEOP_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0);
    let rig = vader_testkit::rig();
    let scene = Scene::generate(&SceneConfig::default(), 1).expect("a scene");
    let world: SharedWorld = Arc::new(Mutex::new(
        SimWorld::new(rig.clone(), scene, SimConfig::default()).expect("a world"),
    ));
    let stop = Arc::new(AtomicBool::new(false));
    let stepping = {
        let (world, stop) = (world.clone(), stop.clone());
        std::thread::spawn(move || {
            let clock = SimClock::new(world, Pacing::RealTime(1.0));
            while !stop.load(Ordering::SeqCst) {
                clock.sleep(0.004);
            }
        })
    };
    let homes = rig.homes();
    let maps: Vec<JointMap> = (0..homes.len())
        .map(|_| JointMap {
            ids: std::array::from_fn(|j| j as u8 + 1),
            offsets: [0.0; 7],
            signs: [1.0; 7],
            trigger: None,
        })
        .collect();
    let script_homes = homes.clone();
    let gello = SimGello::start(
        &maps,
        Box::new(move |t| {
            let s = 0.2 * (std::f64::consts::TAU * 0.2 * t).sin();
            script_homes
                .iter()
                .map(|h| (h + Joints::from_element(s * 0.3), None))
                .collect()
        }),
    )
    .expect("simulated leaders");
    let server = Arc::new(
        LinkServer::start(LinkConfig {
            listen: "127.0.0.1:0".parse().unwrap(),
            token: "benchmark-token".into(),
            arms: homes.len(),
        })
        .expect("the link server"),
    );
    let follower = FollowerLoop::spawn(
        server.clone(),
        follower_rig(&world),
        TeleopOptions::default(),
        Box::new(|_| {}),
        None,
    )
    .expect("the follower loop");
    follower.enable(true);
    println!(
        "GELLO link on loopback, {seconds} s per rate ({} cores)",
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    println!("| station rate | samples acked | round trip p50 | p99 | max |");
    println!("|---|---|---|---|---|");
    for rate in [40.0, 100.0] {
        let leader = GelloLeader::open("bench", &gello.config, 20).expect("the leaders open");
        let station = Station::spawn(
            StationConfig {
                url: format!("ws://{}", server.addr()),
                token: "benchmark-token".into(),
                name: format!("bench {rate} Hz"),
                rate_hz: rate,
                control: true,
                retry: Duration::from_millis(100),
            },
            Box::new(leader),
        )
        .expect("the station");
        std::thread::sleep(Duration::from_secs_f64(seconds));
        let stats = station.stats();
        station.stop().expect("the station ran");
        // The first second is the connection's warm-up.
        let mut rtts: Vec<Duration> = stats.rtts.iter().skip(rate as usize).copied().collect();
        rtts.sort_unstable();
        if rtts.is_empty() {
            println!("| {rate} Hz | 0 | - | - | - |");
            continue;
        }
        println!(
            "| {rate} Hz | {} | {} | {} | {} |",
            stats.acked,
            ms(percentile(&rtts, 0.5).unwrap_or_default()),
            ms(percentile(&rtts, 0.99).unwrap_or_default()),
            ms(*rtts.last().unwrap())
        );
        std::thread::sleep(Duration::from_millis(300));
    }
    let status = follower.status();
    println!();
    println!(
        "follower loop (100 Hz, {} ticks): period jitter p50 {}, p99 {}, max {}",
        status.ticks,
        ms(status.jitter.p50),
        ms(status.jitter.p99),
        ms(status.jitter.max)
    );
    if let Some(rtt) = status.link.rtt_median {
        println!(
            "console-side ping round trip, median of the last 200: {}",
            ms(rtt)
        );
    }
    drop(follower);
    stop.store(true, Ordering::SeqCst);
    stepping.join().unwrap();
}
