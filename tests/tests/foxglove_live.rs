//! `vader sim --foxglove-listen`: viewers speaking Foxglove's WebSocket protocol watch a
//! running campaign. A good viewer subscribes to every channel and receives well-formed
//! messages of a camera, `/tf` and the scene; a viewer that subscribes to everything and then
//! stops reading does not stop the campaign; a viewer that sends garbage is told why and dropped;
//! one that tries to publish is refused; no more than the room's viewers get in; the server's
//! thread runs at the lowest priority; and none of them can command anything (the server offers
//! no capability to publish, call services or set parameters).

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use foxglove::messages::{CompressedImage, FrameTransforms, SceneUpdate};
use prost::Message as _;
use tokio_tungstenite::tungstenite::{self, Message};
use vader_app::cli::exit;
use vader_app::live::MAX_VIEWERS;
use vader_testkit::wait;
use vader_tests::foxglove_client::{Heard, Viewer, ViewerError};
use vader_tests::vader_into;

/// What the campaign printed first: where it serves.
const SERVING: &str = "serving Foxglove live on ws://";

#[test]
fn viewers_watch_a_campaign_and_none_can_stall_or_steer_it() {
    // Any free port: the campaign says which it bound before its first trial.
    let (stdout, mut writer) = std::io::pipe().expect("a pipe");
    let campaign = std::thread::spawn(move || {
        let dir = vader_tests::scratch("foxglove-live");
        vader_into(
            &[
                "sim",
                "--trials",
                "6",
                "--jobs",
                "1",
                "--seed",
                "4",
                "--perception",
                "full",
                "--out",
                dir.to_str().unwrap(),
                "--foxglove-listen",
                "127.0.0.1:0",
            ],
            &mut writer,
        )
    });
    let mut stdout = BufReader::new(stdout);
    let mut first = String::new();
    stdout
        .read_line(&mut first)
        .expect("the campaign's first line");
    let addr: SocketAddr = first
        .strip_prefix(SERVING)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| panic!("not the announcement: {first:?}"));
    // The rest of its output, read as it comes so the pipe never fills.
    let rest = std::thread::spawn(move || {
        let mut text = String::new();
        stdout.read_to_string(&mut text).map(|_| text)
    });
    let connect = |read_timeout| Viewer::connect(addr, read_timeout).expect("the server listens");

    // The server's threads (in this process: the campaign runs in it) yield to the pipeline.
    // Each lowers its own priority as its first act, so one the runtime has only just started
    // (a blocking-pool thread, on a loaded machine) is given a moment to get there.
    wait::until(
        "every live server thread at niceness 19",
        Duration::from_secs(10),
        || {
            let niceness = niceness_of("foxglove live");
            !niceness.is_empty() && niceness.iter().all(|n| *n == 19)
        },
    );

    let mut good = connect(Duration::from_secs(5));
    let mut stalled = connect(Duration::from_millis(200));

    // The server says who it is and offers nothing a viewer could act with.
    let info = loop {
        match good.hear().expect("the server talks") {
            Some(Heard::ServerInfo(info)) => break info,
            _ => continue,
        }
    };
    let capabilities = info["capabilities"].as_array().cloned().unwrap_or_default();
    for forbidden in [
        "clientPublish",
        "services",
        "parameters",
        "parametersSubscribe",
    ] {
        assert!(
            !capabilities.iter().any(|c| c == forbidden),
            "{forbidden} offered: {info}"
        );
    }

    // Garbage ends its connection: a message that is not of the protocol (after an error
    // status that says why), a broken WebSocket frame, bytes that are no WebSocket at all.
    for junk in [
        Message::text("not json at all"),
        Message::text(r#"{"op":"subscribe","subscriptions":"nope"}"#),
        Message::binary(vec![0xff, 1, 2, 3]),
    ] {
        let mut garbage = connect(Duration::from_millis(200));
        garbage.send(junk.clone()).expect("the server reads it");
        let said = until_dropped(&mut garbage).unwrap_or_else(|| panic!("{junk:?} was kept"));
        assert!(
            said.iter()
                .any(|(level, text)| *level == 2 && text.contains("dropped")),
            "{junk:?}: dropped without saying why: {said:?}"
        );
    }
    let mut broken = connect(Duration::from_millis(200));
    // FIN, reserved opcode 3, masked, empty.
    broken
        .raw()
        .write_all(&[0x83, 0x80, 0, 0, 0, 0])
        .expect("the server reads it");
    assert!(
        until_dropped(&mut broken).is_some(),
        "a broken frame was kept"
    );
    let mut stranger = TcpStream::connect(addr).expect("the server listens");
    stranger
        .set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    stranger.write_all(b"\x16\x03\x01 hello?\r\n\r\n").unwrap();
    let mut reply = Vec::new();
    let ended = stranger.read_to_end(&mut reply);
    assert!(
        ended.as_ref().map_or_else(
            |e| e.kind() == std::io::ErrorKind::ConnectionReset,
            |_| true
        ),
        "bytes that are no WebSocket were kept: {ended:?}"
    );

    // An attempt to publish is of the protocol: refused, as the server offers no publishing.
    let mut publisher = connect(Duration::from_millis(200));
    publisher
        .send(Message::text(
            r#"{"op":"advertise","channels":[{"id":1,"topic":"/harvest/commands","encoding":"json","schemaName":"vader.Command"}]}"#,
        ))
        .expect("the server reads it");
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut refused = false;
    while !refused && Instant::now() < deadline {
        if let Ok(Some(Heard::Status(level, _))) = publisher.hear() {
            refused = level == 2;
        }
    }
    assert!(refused, "publishing went unanswered");

    // Viewers are bounded: with good, stalled and publisher in, the rest fill the room (the
    // dropped ones may not have been counted out yet) and the next is turned away.
    let mut extras = Vec::new();
    let turned_away = loop {
        match Viewer::connect(addr, Duration::from_millis(200)) {
            Ok(viewer) if extras.len() < MAX_VIEWERS => extras.push(viewer),
            Ok(_) => break None,
            Err(e) => break Some(e),
        }
    };
    assert!(
        matches!(&turned_away, Some(ViewerError::Socket(tungstenite::Error::Http(r))) if r.status() == 503),
        "{turned_away:?}"
    );
    assert!(
        (MAX_VIEWERS - 3..=MAX_VIEWERS).contains(&(3 + extras.len())),
        "{} admitted",
        3 + extras.len()
    );
    drop(extras);

    // The good viewer subscribes to a camera, the frames and the scene as they are advertised;
    // the stalled one to everything, then it stops reading.
    let wanted = ["/camera/gripper_camera/colour", "/tf", "/scene"];
    let mut subscribed = Vec::new();
    let mut stalled_subscribed = false;
    let mut got: Vec<(String, u64, Vec<u8>)> = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(300);
    while Instant::now() < deadline
        && !wanted
            .iter()
            .all(|topic| got.iter().any(|(t, _, _)| t == topic))
    {
        match good.hear() {
            Ok(Some(Heard::Advertise(channels))) => {
                // Everything, as a layout with every panel open asks for.
                let ids: Vec<u64> = channels.iter().map(|c| c.id).collect();
                good.subscribe(&ids).unwrap();
                subscribed.extend(ids);
            }
            Ok(Some(Heard::Message {
                topic,
                log_time,
                data,
            })) => got.push((topic, log_time, data)),
            Ok(_) => {}
            Err(e) => panic!(
                "the good viewer was dropped: {e}; subscribed to {subscribed:?} of {:?}; got {:?}",
                good.channels,
                got.iter()
                    .map(|(t, _, _)| t)
                    .collect::<std::collections::BTreeSet<_>>()
            ),
        }
        if !stalled_subscribed {
            while let Ok(Some(heard)) = stalled.hear() {
                if matches!(heard, Heard::Advertise(_)) {
                    break;
                }
            }
            let all: Vec<u64> = stalled.channels.keys().copied().collect();
            if all.len() >= wanted.len() {
                stalled.subscribe(&all).unwrap();
                stalled_subscribed = true;
            }
        }
    }
    for topic in wanted {
        assert!(
            got.iter().any(|(t, _, _)| t == topic),
            "nothing on {topic}: {:?}",
            got.iter().map(|(t, _, _)| t).collect::<Vec<_>>()
        );
    }
    for (topic, _, data) in &got {
        match topic.as_str() {
            "/tf" => assert!(
                !FrameTransforms::decode(&data[..])
                    .unwrap()
                    .transforms
                    .is_empty()
            ),
            "/scene" => {
                let scene = SceneUpdate::decode(&data[..]).unwrap();
                assert!(!scene.entities.is_empty() || !scene.deletions.is_empty());
            }
            "/camera/gripper_camera/colour" => {
                let image = CompressedImage::decode(&data[..]).unwrap();
                assert_eq!(image.format, "jpeg");
                assert!(image::load_from_memory(&image.data).is_ok());
            }
            _ => {}
        }
    }
    assert!(stalled_subscribed, "the stalled viewer never subscribed");

    // Every trial runs to the end with a viewer that stopped reading.
    let (code, stderr) = campaign.join().expect("the campaign thread");
    assert_eq!(code, exit::OK, "{stderr}");
    let stdout = rest.join().unwrap().expect("utf-8 output");
    assert!(stdout.contains("6 trials (seed 4)"), "{stdout}");
    // And the server is gone with it.
    drop(stalled);
    assert!(matches!(
        Viewer::connect(addr, Duration::from_millis(200)),
        Err(ViewerError::Connect(_) | ViewerError::Socket(_))
    ));
}

/// What `viewer` heard (level, text of each status) until the server closed its connection;
/// `None` when it was still open 10 s on.
fn until_dropped(viewer: &mut Viewer) -> Option<Vec<(u64, String)>> {
    let mut said = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        match viewer.hear() {
            Ok(Some(Heard::Status(level, text))) => said.push((level, text)),
            Ok(_) => {}
            Err(_) => return Some(said),
        }
    }
    None
}

/// The niceness of each of this process's threads named `name` (Linux: /proc/self/task/*/stat,
/// field 19).
fn niceness_of(name: &str) -> Vec<i64> {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    tasks
        .filter_map(|task| {
            let dir = task.ok()?.path();
            let comm = std::fs::read_to_string(dir.join("comm")).ok()?;
            (comm.trim() == name).then_some(())?;
            let stat = std::fs::read_to_string(dir.join("stat")).ok()?;
            let after_name = &stat[stat.rfind(')')? + 1..];
            after_name.split_whitespace().nth(16)?.parse().ok()
        })
        .collect()
}
