//! The Dynamixel bus master and the tools on it against the protocol-level bus simulator, over
//! a real pseudo-terminal: what a U2D2 and a chain of servos would do.

use std::f64::consts::PI;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use vader_core::hal::{CommandRefusal, HalError, Tool, ToolKind, ToolState, ToolTrouble};
use vader_drivers::dynamixel::packet::{ErrorKind, PacketError};
use vader_drivers::dynamixel::{
    Bus, BusError, BusOptions, DynamixelTool, Fault, SimBus, SimPort, ToolServo, table,
};
use vader_testkit::wait;

fn bus_of(ids: std::ops::RangeInclusive<u8>) -> (Arc<Mutex<SimBus>>, SimPort) {
    let bus = Arc::new(Mutex::new(SimBus::new(ids)));
    let port = SimPort::spawn(bus.clone()).expect("a pseudo-terminal");
    (bus, port)
}

fn open(port: &SimPort) -> Bus<Box<dyn serialport::SerialPort>> {
    Bus::open(port.path(), BusOptions::default()).expect("the simulator's device opens")
}

#[test]
fn servos_answer_ping_with_their_model_and_firmware() {
    let (_sim, port) = bus_of(1..=8);
    let mut bus = open(&port);
    let reply = bus.ping(3).unwrap();
    assert_eq!(reply.model, table::XL330_M288);
    assert_eq!(reply.firmware, 46);
    // No servo 9 on this bus: the ping times out after its retries.
    match bus.ping(9) {
        Err(BusError::Timeout {
            id: 9, tries: 3, ..
        }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn sync_read_gives_every_leader_joint_in_order() {
    let (sim, port) = bus_of(1..=8);
    for id in 1..=8u8 {
        sim.lock()
            .unwrap()
            .set_position(id, (id as f64 - 4.0) * 0.25 * PI);
    }
    let mut bus = open(&port);
    let ticks = bus.present_positions(&[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
    assert_eq!(ticks, [-1536, -1024, -512, 0, 512, 1024, 1536, 2048]);
    // A subset, in the order asked.
    assert_eq!(bus.present_positions(&[8, 1]).unwrap(), [2048, -1536]);
}

#[test]
fn a_servo_with_torque_on_goes_to_its_goal() {
    let (sim, port) = bus_of(1..=1);
    let mut bus = open(&port);
    bus.torque_enable(1, true).unwrap();
    bus.write(1, table::GOAL_POSITION, &1024i32.to_le_bytes())
        .unwrap();
    wait::until("the servo reaches its goal", Duration::from_secs(3), || {
        bus.present_positions(&[1]).unwrap()[0] == 1024
    });
    assert_eq!(sim.lock().unwrap().torque(1), Some(true));
}

#[test]
fn refused_writes_say_why_and_change_nothing() {
    let (sim, port) = bus_of(1..=1);
    let mut bus = open(&port);
    // Present Position is read-only.
    match bus.write(1, table::PRESENT_POSITION, &5i32.to_le_bytes()) {
        Err(BusError::Device { id: 1, error }) => {
            assert_eq!(error.kind, Some(Ok(ErrorKind::Access)))
        }
        other => panic!("{other:?}"),
    }
    // The EEPROM cannot be written while the torque is on.
    bus.torque_enable(1, true).unwrap();
    match bus.write(1, table::BAUD_RATE, &[3]) {
        Err(BusError::Device { error, .. }) => {
            assert_eq!(error.kind, Some(Ok(ErrorKind::Access)))
        }
        other => panic!("{other:?}"),
    }
    // A goal beyond the position limits is out of range.
    match bus.write(1, table::GOAL_POSITION, &9000i32.to_le_bytes()) {
        Err(BusError::Device { error, .. }) => {
            assert_eq!(error.kind, Some(Ok(ErrorKind::DataRange)))
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(bus.read(1, table::BAUD_RATE, 1).unwrap(), [1]);
    assert_eq!(sim.lock().unwrap().position(1), Some(0.0));
}

#[test]
fn faults_on_the_bus_surface_as_clear_errors() {
    let (sim, port) = bus_of(1..=3);
    let mut bus = open(&port);
    sim.lock()
        .unwrap()
        .set_fault(2, Some(Fault::CorruptReplies));
    match bus.present_positions(&[1, 2, 3]) {
        Err(BusError::Timeout {
            id, last: Some(e), ..
        }) => {
            assert_eq!(id, 1);
            assert!(matches!(e, PacketError::Crc { .. }), "{e}");
        }
        other => panic!("{other:?}"),
    }
    sim.lock()
        .unwrap()
        .set_fault(2, Some(Fault::Hardware(0b0000_0100)));
    match bus.ping(2) {
        Err(BusError::Hardware { id: 2, faults }) => assert_eq!(faults, ["overheating"]),
        other => panic!("{other:?}"),
    }
    sim.lock()
        .unwrap()
        .set_fault(3, Some(Fault::Refuse(ErrorKind::ResultFail)));
    match bus.ping(3) {
        Err(BusError::Device { id: 3, error }) => {
            assert_eq!(error.kind, Some(Ok(ErrorKind::ResultFail)))
        }
        other => panic!("{other:?}"),
    }
    // Cleared faults: the bus works again.
    let mut sim_bus = sim.lock().unwrap();
    sim_bus.set_fault(2, None);
    sim_bus.set_fault(3, None);
    drop(sim_bus);
    assert_eq!(bus.present_positions(&[1, 2, 3]).unwrap().len(), 3);
}

#[test]
fn bad_port_settings_are_refused_before_anything_is_sent() {
    let e = Bus::open("/dev/ttyDOES-NOT-EXIST", BusOptions::default())
        .err()
        .unwrap();
    assert!(
        matches!(&e, BusError::Open { path, .. } if path == "/dev/ttyDOES-NOT-EXIST"),
        "{e}"
    );
    let options = BusOptions {
        baud: 12_345,
        ..BusOptions::default()
    };
    let e = Bus::open("/dev/null", options).err().unwrap();
    assert!(matches!(e, BusError::Baud(12_345)), "{e}");
}

/// Reads the tool until it has settled (or `limit` passes), returning its last state.
fn settle(tool: &mut DynamixelTool, limit: Duration) -> ToolState {
    let start = std::time::Instant::now();
    loop {
        let state = tool.state().unwrap();
        if state.settled() || start.elapsed() > limit {
            return state;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn the_gripper_closes_on_a_fruit_and_holds_it_at_its_grip_current() {
    let (sim, port) = bus_of(1..=1);
    let servo = ToolServo::gripper(1);
    sim.lock().unwrap().set_position(1, servo.open_rad);
    let mut gripper =
        DynamixelTool::open("gripper", ToolKind::Gripper, port.path(), servo).unwrap();
    assert_eq!(sim.lock().unwrap().torque(1), Some(true));
    let open = settle(&mut gripper, Duration::from_secs(2));
    assert!(
        (open.open_percent - 100.0).abs() < 0.5 && !open.holding,
        "{open:?}"
    );
    // A fruit between the fingers 40 % of the way open: the gripper stops on it and holds.
    let fruit = servo.closed_rad + (servo.open_rad - servo.closed_rad) * 0.4;
    sim.lock().unwrap().set_block(1, Some(fruit));
    gripper.command(0.0).unwrap();
    let held = settle(&mut gripper, Duration::from_secs(3));
    assert!(held.holding, "{held:?}");
    assert!((held.open_percent - 40.0).abs() < 1.0, "{held:?}");
    assert_eq!(held.target_percent, 0.0);
    // Without a fruit it closes fully: no holding.
    gripper.command(100.0).unwrap();
    settle(&mut gripper, Duration::from_secs(3));
    sim.lock().unwrap().set_block(1, None);
    gripper.command(0.0).unwrap();
    let closed = settle(&mut gripper, Duration::from_secs(3));
    assert!(closed.open_percent < 0.5 && !closed.holding, "{closed:?}");
}

#[test]
fn the_cutter_strokes_within_its_time_and_reports_jammed_blades() {
    let (sim, port) = bus_of(1..=1);
    let servo = ToolServo::cutter(1);
    sim.lock().unwrap().set_position(1, servo.open_rad);
    let mut cutter = DynamixelTool::open("cutter", ToolKind::Cutter, port.path(), servo).unwrap();
    cutter.command(0.0).unwrap();
    let start = std::time::Instant::now();
    let cut = settle(&mut cutter, Duration::from_secs(2));
    assert!(cut.open_percent < 0.5, "{cut:?}");
    assert!(start.elapsed() < servo.stroke_time);
    cutter.command(100.0).unwrap();
    assert!(settle(&mut cutter, Duration::from_secs(2)).open_percent > 99.5);
    // Something tough between the blades halfway: past the stroke time it is reported.
    let halfway = (servo.open_rad + servo.closed_rad) / 2.0;
    sim.lock().unwrap().set_block(1, Some(halfway));
    cutter.command(0.0).unwrap();
    let (device, fault) = wait::until_some(
        "the jammed blades reported",
        servo.stroke_time + Duration::from_secs(3),
        || match cutter.state() {
            Ok(_) => None,
            Err(HalError::ToolFault { device, fault }) => Some((device, fault)),
            Err(other) => panic!("{other:?}"),
        },
    );
    assert_eq!(device, "cutter");
    assert!(
        matches!(fault, ToolTrouble::Stalled { open_percent, target_percent, .. }
            if (open_percent - 50.0).abs() < 0.5 && target_percent == 0.0),
        "{fault}"
    );
    // Jammed: closing again is refused until the blades are opened.
    let again = cutter.command(0.0).unwrap_err();
    assert!(
        matches!(
            again,
            HalError::Refused {
                reason: CommandRefusal::Jammed,
                ..
            }
        ),
        "{again}"
    );
    sim.lock().unwrap().set_block(1, None);
    cutter.command(100.0).unwrap();
    assert!(settle(&mut cutter, Duration::from_secs(2)).open_percent > 99.5);
    cutter.command(0.0).unwrap();
    assert!(settle(&mut cutter, Duration::from_secs(2)).open_percent < 0.5);
}

#[test]
fn a_tool_that_is_silent_alarms_or_is_asked_the_impossible_says_so() {
    let (sim, port) = bus_of(1..=1);
    sim.lock().unwrap().set_fault(1, Some(Fault::Silent));
    let silent = DynamixelTool::open(
        "gripper",
        ToolKind::Gripper,
        port.path(),
        ToolServo::gripper(1),
    )
    .err()
    .expect("a silent servo is no tool");
    assert!(
        matches!(&silent, HalError::Disconnected { cause, .. }
            if matches!(cause.error().downcast_ref(), Some(BusError::Timeout { id: 1, .. }))),
        "{silent}"
    );
    sim.lock().unwrap().set_fault(1, None);
    let mut gripper = DynamixelTool::open(
        "gripper",
        ToolKind::Gripper,
        port.path(),
        ToolServo::gripper(1),
    )
    .unwrap();
    let refused = gripper.command(120.0).unwrap_err();
    assert!(
        matches!(
            refused,
            HalError::Refused {
                reason: CommandRefusal::OpeningOutOfRange(p),
                ..
            } if p == 120.0
        ),
        "{refused}"
    );
    // An overloaded servo raises its alarm: the state read says what it is.
    sim.lock()
        .unwrap()
        .set_fault(1, Some(Fault::Hardware(1 << 5)));
    match gripper.state() {
        Err(HalError::ToolFault {
            fault: ToolTrouble::ServoAlarm(faults),
            ..
        }) => assert_eq!(faults, ["overload"]),
        other => panic!("{other:?}"),
    }
}
