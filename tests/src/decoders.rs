//! Every decoder that reads what another program or a file wrote, as one function of bytes each,
//! with real examples to start from: the targets of `fuzz/` (cargo-fuzz, nightly) and of the
//! bounded mutation run on stable (`tests/tests/hostile_input.rs`). A decoder may refuse its
//! input with an error; it must never panic, hang or allocate without bound.

use std::path::Path;
use std::sync::{Mutex, OnceLock, PoisonError};

use foxglove::messages::Log;
use vader_core::perception::ply::parse_points;
use vader_core::perception::yolo::ModelInfo;
use vader_core::record::channels::{LOG, TRANSITIONS};
use vader_core::record::messages::{TransitionMessage, timestamp};
use vader_core::robot::{ArmModel, Rig};
use vader_core::teleop::LeaderSample;
use vader_drivers::device_config::DevicesConfig;
use vader_drivers::dynamixel::GelloConfig;
use vader_drivers::dynamixel::packet::{self, Instruction, Packet, Parsed};
use vader_drivers::dynamixel::sim::SimBus;
use vader_drivers::link::message::check_sample;
use vader_drivers::link::{ConsoleMessage, Role, StationMessage};
use vader_drivers::xarm::controller::Controller;
use vader_drivers::xarm::protocol::{Register, Reply, Report, Request, Status, floats};
use vader_record::{Recorder, Recording};
use vader_testkit::{assets, shared_rig as rig};

/// One decoder under attack.
pub struct Decoder {
    /// Its name, as the fuzz target's.
    pub name: &'static str,
    /// Feeds it `bytes`; whether it took them (a refusal is an answer too: only a panic is
    /// not).
    pub run: fn(&[u8]) -> bool,
    /// Real inputs to start from.
    pub seeds: fn() -> Vec<Vec<u8>>,
}

/// Every decoder, by name.
pub const DECODERS: [Decoder; 12] = [
    Decoder {
        name: "xarm_request",
        run: xarm_request,
        seeds: xarm_request_seeds,
    },
    Decoder {
        name: "xarm_reply",
        run: xarm_reply,
        seeds: xarm_reply_seeds,
    },
    Decoder {
        name: "xarm_report",
        run: xarm_report,
        seeds: xarm_report_seeds,
    },
    Decoder {
        name: "frame_stream",
        run: frame_stream,
        seeds: frame_stream_seeds,
    },
    Decoder {
        name: "dynamixel_packet",
        run: dynamixel_packet,
        seeds: dynamixel_seeds,
    },
    Decoder {
        name: "link_message",
        run: link_message,
        seeds: link_seeds,
    },
    Decoder {
        name: "mcap_session",
        run: mcap_session,
        seeds: mcap_seeds,
    },
    Decoder {
        name: "ply_cloud",
        run: ply_cloud,
        seeds: ply_seeds,
    },
    Decoder {
        name: "rig_file",
        run: rig_file,
        seeds: rig_seeds,
    },
    Decoder {
        name: "devices_and_station_files",
        run: devices_and_station_files,
        seeds: devices_and_station_seeds,
    },
    Decoder {
        name: "urdf",
        run: urdf,
        seeds: urdf_seeds,
    },
    Decoder {
        name: "model_metadata",
        run: model_metadata,
        seeds: model_metadata_seeds,
    },
];

/// Puts back Rust's own panic hook. libFuzzer's aborts on every panic, even one the code
/// catches on purpose (the session reader catches the `mcap` crate's panic on a corrupt summary,
/// see `vader_record::reader`); a panic that escapes still aborts the run, through the
/// fuzz target's own `catch_unwind`, and counts as a crash.
pub fn panics_as_in_production() {
    drop(std::panic::take_hook());
}

/// The decoder called `name`.
pub fn decoder(name: &str) -> &'static Decoder {
    DECODERS
        .iter()
        .find(|d| d.name == name)
        .unwrap_or_else(|| panic!("no decoder `{name}`"))
}

fn text(path: &str) -> String {
    std::fs::read_to_string(assets().join(path)).expect("a shipped asset")
}

/// Requests as the simulated controller serves them: every frame of a stream, in order.
fn xarm_request(bytes: &[u8]) -> bool {
    static CONTROLLER: OnceLock<Mutex<Controller>> = OnceLock::new();
    let controller = CONTROLLER.get_or_init(|| {
        let arm = &rig().arms[0];
        let limits = arm.joint_limits(&rig().config.motion);
        Mutex::new(Controller::new(arm.model.clone(), arm.home, limits))
    });
    let mut controller = controller.lock().unwrap_or_else(PoisonError::into_inner);
    let (mut rest, mut taken) = (bytes, false);
    while let Ok(Some((request, used))) = Request::decode(rest) {
        let _ = controller.handle(&request);
        controller.step(0.01);
        rest = &rest[used..];
        taken = true;
    }
    taken
}

/// A HIL rig's camera stream as its driver reads it: the hello, then frames of its size.
fn frame_stream(bytes: &[u8]) -> bool {
    use vader_drivers::framestream::protocol::{Hello, StreamFrame};
    let mut rest = bytes;
    let Ok(hello) = Hello::read(&mut rest) else {
        return false;
    };
    while !rest.is_empty() {
        if StreamFrame::read(&mut rest, &hello).is_err() {
            return false;
        }
    }
    true
}

fn frame_stream_seeds() -> Vec<Vec<u8>> {
    use vader_core::camera::Intrinsics;
    use vader_drivers::framestream::protocol::{FrameHeader, Hello, StreamFrame};
    let (width, height) = (6, 4);
    let hello = Hello {
        camera: "gripper camera".into(),
        intrinsics: Intrinsics {
            width,
            height,
            fx: 5.0,
            fy: 5.0,
            cx: 3.0,
            cy: 2.0,
        },
        depth_scale: 1e-4,
    };
    let frame = |stamp: f64| {
        StreamFrame {
            header: FrameHeader {
                stamp,
                width,
                height,
            },
            colour: (0..width * height * 3).map(|i| i as u8).collect(),
            depth: (0..width * height).map(|i| i as u16 * 250).collect(),
        }
        .encode()
    };
    vec![
        hello.encode(),
        [hello.encode(), frame(0.5), frame(1.0)].concat(),
    ]
}

fn xarm_request_seeds() -> Vec<Vec<u8>> {
    let frame = |transaction, register, payload: Vec<u8>| {
        Request::new(transaction, register, payload)
            .encode()
            .expect("a small frame")
    };
    let home = rig().arms[0].home.map(|q| q as f32);
    let stream = [
        frame(1, Register::MotionEnable, vec![8, 1]),
        frame(2, Register::SetMode, vec![1]),
        frame(3, Register::SetState, vec![0]),
        frame(4, Register::ServoJoint, floats(home.as_slice())),
        frame(5, Register::GetJoints, vec![]),
    ]
    .concat();
    vec![
        stream,
        frame(9, Register::MoveJoint, floats(&[0.1; 10])),
        frame(
            10,
            Register::MoveLine,
            floats(&[300.0, 0.0, 200.0, 3.1, 0.0, 0.0, 50.0, 500.0, 0.0]),
        ),
        frame(
            11,
            Register::SetTcpOffset,
            floats(&[0.0, 0.0, 172.0, 0.0, 0.0, 0.0]),
        ),
        frame(12, Register::GetError, vec![]),
    ]
}

/// Replies as the driver reads them: the frame, then the register's data.
fn xarm_reply(bytes: &[u8]) -> bool {
    let Ok(Some((reply, _))) = Reply::decode(bytes) else {
        return false;
    };
    let _ = reply.status.error();
    let joints = vader_drivers::xarm::protocol::read_floats::<7>(&reply.data, "joints");
    let pose = vader_drivers::xarm::protocol::read_floats::<6>(&reply.data, "pose");
    joints.is_ok() || pose.is_ok() || reply.data.len() < 4
}

fn xarm_reply_seeds() -> Vec<Vec<u8>> {
    let reply = |register: Register, data: Vec<u8>| {
        Reply {
            transaction: 7,
            protocol: vader_drivers::xarm::protocol::PROTOCOL,
            register: register as u8,
            status: Status(0),
            data,
        }
        .encode()
        .expect("a small frame")
    };
    vec![
        reply(
            Register::GetJoints,
            floats(&[0.0, -0.5, 0.0, 0.6, 0.0, 1.1, 0.0]),
        ),
        reply(
            Register::GetTcpPose,
            floats(&[300.0, 0.0, 200.0, 3.1, 0.0, 0.0]),
        ),
        reply(Register::GetError, vec![0, 0]),
    ]
}

/// The real-time report stream, report after report.
fn xarm_report(bytes: &[u8]) -> bool {
    let (mut rest, mut taken) = (bytes, false);
    while let Ok(Some((_, used))) = Report::decode(rest) {
        rest = &rest[used..];
        taken = true;
    }
    taken
}

fn xarm_report_seeds() -> Vec<Vec<u8>> {
    let report = Report {
        state: 1,
        mode: 1,
        commands: 3,
        joints: [0.0, -0.5, 0.0, 0.6, 0.0, 1.1, 0.0],
        pose: [300.0, 0.0, 200.0, 3.1, 0.0, 0.0],
        torques: [0.5; 7],
    }
    .encode();
    vec![report.clone(), [report.clone(), report].concat()]
}

/// A bus stream as a servo and the driver read it: each packet parsed, its status taken apart,
/// and instructions answered by simulated servos.
fn dynamixel_packet(bytes: &[u8]) -> bool {
    static BUS: OnceLock<Mutex<SimBus>> = OnceLock::new();
    let bus = BUS.get_or_init(|| Mutex::new(SimBus::new(1..=8)));
    let mut bus = bus.lock().unwrap_or_else(PoisonError::into_inner);
    let (mut rest, mut taken) = (bytes, false);
    loop {
        let used = match packet::parse(rest) {
            Parsed::Incomplete { .. } => return taken,
            Parsed::Bad(_, used) => used,
            Parsed::Packet(packet, used) => {
                let _ = packet.status_parts();
                let _ = bus.answer(&packet);
                taken = true;
                used
            }
        };
        if used == 0 || used > rest.len() {
            return taken;
        }
        rest = &rest[used..];
    }
}

fn dynamixel_seeds() -> Vec<Vec<u8>> {
    let read = Packet::instruction(1, Instruction::Read, vec![132, 0, 4, 0]).encode();
    let write = Packet::instruction(3, Instruction::Write, vec![64, 0, 1]).encode();
    let sync =
        Packet::instruction(0xFE, Instruction::SyncRead, vec![132, 0, 4, 0, 1, 2, 3]).encode();
    let status = Packet::status(1, 0, &[0, 8, 0, 0]).encode();
    vec![
        [read.clone(), write, status].concat(),
        sync,
        Packet::instruction(2, Instruction::Ping, vec![]).encode(),
        [vec![0xFF, 0x00], read].concat(),
    ]
}

/// A link frame as the console's server and a station read it.
fn link_message(bytes: &[u8]) -> bool {
    let station = match serde_json::from_slice(bytes) {
        Ok(StationMessage::Sample { sample }) => check_sample(&sample, 2).is_ok(),
        Ok(_) => true,
        Err(_) => false,
    };
    station || serde_json::from_slice::<ConsoleMessage>(bytes).is_ok()
}

fn link_seeds() -> Vec<Vec<u8>> {
    let json = |m: &dyn erased::Json| m.json();
    vec![
        json(&StationMessage::Hello {
            token: "s3cret".into(),
            station: "GELLO bench".into(),
            control: true,
        }),
        json(&StationMessage::Sample {
            sample: LeaderSample {
                seq: 42,
                stamp: 1.25,
                arms: vec![[0.1, -0.4, 0.0, 0.7, 0.0, 1.0, 0.0]; 2],
                triggers: vec![Some(0.5), None],
            },
        }),
        json(&StationMessage::Pong { id: 7 }),
        json(&ConsoleMessage::Welcome {
            role: Role::Control,
            controller: None,
        }),
        json(&ConsoleMessage::Ping { id: 8 }),
    ]
}

/// Serialisation of the seeds' messages, whatever their type.
mod erased {
    /// A message that can be written as JSON.
    pub trait Json {
        /// Its JSON bytes.
        fn json(&self) -> Vec<u8>;
    }

    impl<T: serde::Serialize> Json for T {
        fn json(&self) -> Vec<u8> {
            serde_json::to_vec(self).expect("a message serialises")
        }
    }
}

/// A session file as review opens it: indexes, then every channel decoded.
fn mcap_session(bytes: &[u8]) -> bool {
    let Ok(recording) = Recording::from_bytes(bytes) else {
        return false;
    };
    let (_, bad_transition) = recording.decode::<TransitionMessage>(&TRANSITIONS);
    let (_, bad_line) = recording.decode_foxglove::<Log>(&LOG);
    bad_transition.is_none() && bad_line.is_none()
}

fn mcap_seeds() -> Vec<Vec<u8>> {
    let path = std::env::temp_dir().join(format!("vader-fuzz-seed-{}.mcap", std::process::id()));
    let recorder = Recorder::create(&path).expect("a scratch file");
    for i in 0..3 {
        recorder.record(
            &TRANSITIONS,
            i as f64,
            &TransitionMessage {
                at: i as f64,
                from: vader_core::harvest::Phase::Home,
                to: vader_core::harvest::Phase::Scan,
                spent: 1.0,
                reason: "survey".into(),
            },
        );
        recorder.record_foxglove(
            &LOG,
            i as f64,
            &Log {
                timestamp: Some(timestamp(i as f64)),
                level: foxglove::messages::log::Level::Info as i32,
                message: format!("line {i}"),
                name: "harvester".into(),
                file: String::new(),
                line: 0,
            },
        );
    }
    recorder.close();
    let bytes = std::fs::read(&path).expect("the file was written");
    let _ = std::fs::remove_file(&path);
    // Whole, and cut inside its summary (a killed session).
    vec![bytes.clone(), bytes[..bytes.len() * 2 / 3].to_vec()]
}

/// A point cloud file as `vader fit` reads it.
fn ply_cloud(bytes: &[u8]) -> bool {
    parse_points(bytes, Path::new("fuzz.ply")).is_ok()
}

fn ply_seeds() -> Vec<Vec<u8>> {
    let ascii = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0.1 0.2 0.3\n0.4 0.5 0.6\n0.7 0.8 0.9\n";
    let mut binary = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty double x\nproperty double y\nproperty double z\nend_header\n".to_vec();
    for v in [0.9f64, 0.3, 0.5, 0.91, 0.31, 0.52] {
        binary.extend_from_slice(&v.to_le_bytes());
    }
    vec![ascii.as_bytes().to_vec(), binary]
}

/// A rig file, assembled with the shipped URDF.
fn rig_file(bytes: &[u8]) -> bool {
    static URDF: OnceLock<String> = OnceLock::new();
    let urdf = URDF.get_or_init(|| text("robot/xarm7.urdf"));
    std::str::from_utf8(bytes).is_ok_and(|toml| {
        Rig::from_strs(toml, urdf, Path::new("rig.toml"), Path::new("xarm7.urdf")).is_ok()
    })
}

fn rig_seeds() -> Vec<Vec<u8>> {
    vec![text("rig.toml").into_bytes()]
}

/// A devices file checked against the shipped rig, and a GELLO station file (the first byte
/// picks which).
fn devices_and_station_files(bytes: &[u8]) -> bool {
    let Some((which, rest)) = bytes.split_first() else {
        return false;
    };
    let Ok(toml) = std::str::from_utf8(rest) else {
        return false;
    };
    if which % 2 == 0 {
        DevicesConfig::parse(toml, Path::new("devices.toml"), rig()).is_ok()
    } else {
        GelloConfig::parse(toml, Path::new("gello.toml")).is_ok()
    }
}

fn devices_and_station_seeds() -> Vec<Vec<u8>> {
    let tagged = |tag: u8, text: String| [vec![tag], text.into_bytes()].concat();
    vec![
        tagged(0, text("config/real.toml")),
        tagged(1, text("gello.toml")),
    ]
}

/// A robot description, with its tool link named.
fn urdf(bytes: &[u8]) -> bool {
    std::str::from_utf8(bytes).is_ok_and(|urdf| ArmModel::from_urdf_str(urdf, "gripper").is_ok())
}

fn urdf_seeds() -> Vec<Vec<u8>> {
    vec![text("robot/xarm7.urdf").into_bytes()]
}

/// A model's `names` and `imgsz` metadata (split at the first newline), as the segmenter reads
/// them.
fn model_metadata(bytes: &[u8]) -> bool {
    let text = String::from_utf8_lossy(bytes);
    let (names, imgsz) = text.split_once('\n').unwrap_or((&text, ""));
    let _ = ModelInfo::from_metadata(Some(names), None);
    ModelInfo::from_metadata(Some(names), Some(imgsz)).is_ok()
}

fn model_metadata_seeds() -> Vec<Vec<u8>> {
    vec![
        b"{0: 'pepper', 1: 'peduncle', 2: 'stem'}\n[640, 640]".to_vec(),
        b"{0: 'pepper', 1: 'peduncle'}\n[320, 480]".to_vec(),
    ]
}
