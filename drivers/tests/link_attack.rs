//! The GELLO link under attack: silent connections, handshakes without a hello, garbage, wrong
//! tokens, oversized and binary frames, and an admitted controller sending malformed and
//! out-of-order samples. The console keeps its caps, drops the attackers within bounded time,
//! never takes a bad sample (so the follower never moves an arm on one), and lets a good
//! station in afterwards.

use std::io::Read;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use tokio_tungstenite::tungstenite::{self, Message};
use vader_drivers::link::server::{HELLO_TIMEOUT, MAX_PENDING, MAX_REJECTED_IN_A_ROW};
use vader_drivers::link::{ConsoleMessage, LinkConfig, LinkServer, Role, StationMessage};
use vader_testkit::wait;

const TOKEN: &str = "a-long-enough-shared-secret";

type Socket = tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<TcpStream>>;

fn server() -> LinkServer {
    LinkServer::start(LinkConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        token: TOKEN.into(),
        arms: 2,
    })
    .unwrap()
}

fn connect(server: &LinkServer) -> Socket {
    let (socket, _) = tungstenite::connect(format!("ws://{}", server.addr())).unwrap();
    if let tungstenite::stream::MaybeTlsStream::Plain(stream) = socket.get_ref() {
        stream
            .set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
    }
    socket
}

fn hello(socket: &mut Socket, token: &str) {
    let hello = StationMessage::Hello {
        token: token.into(),
        station: "attacker".into(),
        control: true,
    };
    socket
        .send(Message::text(serde_json::to_string(&hello).unwrap()))
        .unwrap();
}

/// A station with the token, admitted in control.
fn in_control(server: &LinkServer) -> Socket {
    let mut station = connect(server);
    hello(&mut station, TOKEN);
    assert!(matches!(
        next(&mut station),
        Some(ConsoleMessage::Welcome {
            role: Role::Control,
            ..
        })
    ));
    station
}

/// The console's next message that is not a ping; `None` once the connection is closed.
fn next(socket: &mut Socket) -> Option<ConsoleMessage> {
    loop {
        match socket.read() {
            Ok(Message::Text(text)) => {
                let message: ConsoleMessage = serde_json::from_str(&text).unwrap();
                if !matches!(message, ConsoleMessage::Ping { .. }) {
                    return Some(message);
                }
            }
            Ok(Message::Close(_)) | Err(_) => return None,
            Ok(_) => {}
        }
    }
}

/// Whether the server closed `stream` within `limit`.
fn closed_within(stream: &mut TcpStream, limit: Duration) -> bool {
    stream.set_read_timeout(Some(limit)).unwrap();
    let mut byte = [0u8; 1];
    // The server closes without sending anything to a connection that never spoke.
    matches!(stream.read(&mut byte), Ok(0)) || matches!(stream.read(&mut byte), Ok(0))
}

fn sample(seq: u64, joints: serde_json::Value) -> String {
    serde_json::json!({"type": "sample", "sample": {
        "seq": seq, "stamp": seq as f64 * 0.01, "arms": [joints.clone(), joints], "triggers": [0.5, null]}})
    .to_string()
}

#[test]
fn silent_connections_are_capped_and_dropped_in_bounded_time() {
    let server = server();
    let began = Instant::now();
    let mut silent: Vec<TcpStream> = (0..MAX_PENDING + 20)
        .map(|_| TcpStream::connect(server.addr()).unwrap())
        .collect();
    // Every one is closed by the console, the ones beyond the cap at once, the rest at the
    // hello deadline.
    for (i, stream) in silent.iter_mut().enumerate() {
        assert!(
            closed_within(stream, HELLO_TIMEOUT + Duration::from_secs(2)),
            "connection {i} still open"
        );
    }
    assert!(began.elapsed() < HELLO_TIMEOUT + Duration::from_secs(4));
    // Each is counted as it is closed (a timed-out handshake drops its socket first).
    wait::until("the flood refused", Duration::from_secs(2), || {
        server.status().refused as usize >= MAX_PENDING + 20
    });
    let status = server.status();
    assert!(status.stations.is_empty());
    assert_eq!(status.refused as usize, MAX_PENDING + 20);
    // Afterwards a good station gets in.
    in_control(&server);
}

#[test]
fn bad_hellos_are_refused_and_closed() {
    let server = server();
    let oversized = "x".repeat(200 * 1024);
    let first_messages: Vec<Message> = vec![
        Message::text("{not json"),
        Message::binary(vec![0u8, 159, 146, 150]),
        Message::text(oversized),
        Message::text(
            serde_json::to_string(&StationMessage::Hello {
                token: "a-long-enough-shared-secreT".into(),
                station: "guess".into(),
                control: true,
            })
            .unwrap(),
        ),
        Message::text(
            serde_json::to_string(&StationMessage::Hello {
                token: String::new(),
                station: "empty".into(),
                control: true,
            })
            .unwrap(),
        ),
        Message::text(sample(
            1,
            serde_json::json!([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        )),
    ];
    for (i, message) in first_messages.into_iter().enumerate() {
        let mut socket = connect(&server);
        let _ = socket.send(message);
        match next(&mut socket) {
            None | Some(ConsoleMessage::Refused { .. }) => {}
            other => panic!("hello {i} let in: {other:?}"),
        }
        assert!(next(&mut socket).is_none(), "hello {i}: still open");
    }
    // A handshake that never says hello is closed at the deadline.
    let mut mute = connect(&server);
    let began = Instant::now();
    match next(&mut mute) {
        Some(ConsoleMessage::Refused { reason }) => {
            assert!(reason.contains("no hello"), "{reason}")
        }
        other => panic!("the mute station got {other:?}"),
    }
    assert!(next(&mut mute).is_none());
    assert!(began.elapsed() < HELLO_TIMEOUT + Duration::from_secs(2));
    let status = server.status();
    assert!(status.stations.is_empty() && server.latest().is_none());
    assert!(status.refused >= 7, "{status:?}");
}

#[test]
fn an_admitted_controller_cannot_slip_a_bad_sample_in_and_is_dropped_for_garbage() {
    let server = server();
    let mut station = in_control(&server);
    let good = serde_json::json!([0.1, -0.4, 0.0, 0.7, 0.0, 1.0, 0.0]);
    station
        .send(Message::text(sample(10, good.clone())))
        .unwrap();
    assert_eq!(next(&mut station), Some(ConsoleMessage::Ack { seq: 10 }));
    let taken = server.latest().expect("the good sample").0;
    let bad: Vec<Message> = vec![
        Message::text(
            r#"{"type":"sample","sample":{"seq":11,"stamp":0.1,"arms":[[1e400,0,0,0,0,0,0],[0,0,0,0,0,0,0]],"triggers":[0.5,null]}}"#,
        ),
        Message::text(sample(12, serde_json::json!([null, 0, 0, 0, 0, 0, 0]))),
        Message::text(sample(
            13,
            serde_json::json!([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        )),
        Message::text(sample(9, good.clone())),
        Message::text(sample(10, good.clone())),
        Message::text(sample(14, good.clone()).replace("0.5", "5.0")),
        Message::text(
            serde_json::json!({"type": "sample", "sample": {
                "seq": 15, "stamp": 0.1, "arms": [good.clone()], "triggers": [null]}})
            .to_string(),
        ),
        Message::binary(vec![1, 2, 3]),
        Message::text(
            "{\"type\": \"hello\", \"token\": \"x\", \"station\": \"y\", \"control\": true}",
        ),
        Message::text("[]"),
    ];
    for (i, message) in bad.into_iter().enumerate() {
        station.send(message).unwrap();
        match next(&mut station) {
            Some(ConsoleMessage::Rejected { .. }) => {}
            other => panic!("bad message {i}: {other:?}"),
        }
        assert_eq!(
            server.latest().unwrap().0,
            taken,
            "bad message {i} was taken"
        );
    }
    // A good one in between resets the count; then garbage in a row gets it dropped.
    station.send(Message::text(sample(20, good))).unwrap();
    assert_eq!(next(&mut station), Some(ConsoleMessage::Ack { seq: 20 }));
    for i in 0..MAX_REJECTED_IN_A_ROW {
        if station.send(Message::text(format!("garbage {i}"))).is_err() {
            break;
        }
        match next(&mut station) {
            Some(ConsoleMessage::Rejected { .. }) => {}
            Some(ConsoleMessage::Refused { reason }) => {
                assert!(reason.contains("rejected in a row"), "{reason}");
                assert_eq!(i + 1, MAX_REJECTED_IN_A_ROW);
            }
            other => panic!("garbage {i}: {other:?}"),
        }
    }
    assert!(next(&mut station).is_none(), "still connected");
    wait::until(
        "the garbage station out of control",
        Duration::from_secs(2),
        || server.status().controller().is_none(),
    );
    // And the next good station has control.
    in_control(&server);
}
