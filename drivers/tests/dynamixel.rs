//! The Dynamixel bus master against the protocol-level bus simulator, over a real
//! pseudo-terminal: what a U2D2 and a chain of servos would do.

use std::f64::consts::PI;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use vader_drivers::dynamixel::packet::ErrorKind;
use vader_drivers::dynamixel::{Bus, BusError, BusOptions, Fault, SimBus, SimPort, table};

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
    std::thread::sleep(Duration::from_millis(600));
    let ticks = bus.present_positions(&[1]).unwrap()[0];
    assert_eq!(ticks, 1024, "at its goal after 0.6 s");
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
            assert!(e.to_string().contains("CRC mismatch"), "{e}");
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
    let e = bus.ping(3).unwrap_err();
    assert!(e.to_string().contains("servo 3: failed to process"), "{e}");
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
    assert!(e.to_string().contains("ttyDOES-NOT-EXIST"), "{e}");
    let options = BusOptions {
        baud: 12_345,
        ..BusOptions::default()
    };
    let e = Bus::open("/dev/null", options).err().unwrap();
    assert!(e.to_string().contains("12345 baud"), "{e}");
}
