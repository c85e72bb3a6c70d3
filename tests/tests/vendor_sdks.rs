//! The vendors' own SDKs judge VADER's device simulators, as they would judge a real device:
//! UFactory's xArm Python SDK (PyPI `xarm-python-sdk`) drives the simulated controller `vader
//! simulate xarm` serves, through `tests/sdk/xarm_judge.py`, and ROBOTIS's Dynamixel SDK (PyPI
//! `dynamixel-sdk`) the simulated bus `vader simulate dynamixel` serves, through
//! `tests/sdk/dynamixel_judge.py`, each in the SDKs' virtual environment
//! (`.deps/sdk`, made by `./setup`, which the test command runs first). What the script checks
//! is listed in it; each check prints a line.

use std::io::Read;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use vader_drivers::xarm::controller::Controller;
use vader_drivers::xarm::server::ControllerServer;

/// The longest a judge may take, s (its checks take ~6 s).
const JUDGE_LIMIT: f64 = 120.0;

fn repository() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("the workspace")
        .to_path_buf()
}

/// The SDKs' Python.
fn sdk_python() -> PathBuf {
    let python = repository().join(".deps/sdk/bin/python");
    assert!(
        python.is_file(),
        "{} is missing: ./setup makes the vendors' SDK environment (./test runs it)",
        python.display()
    );
    python
}

/// Runs `script` with `args` in the SDKs' environment; its output, and whether it passed.
fn judge(script: &str, args: &[String]) -> (bool, String) {
    let mut child = Command::new(sdk_python())
        .arg("-u")
        .arg(repository().join("tests/sdk").join(script))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the SDKs' Python starts");
    let mut status = None;
    let finished = vader_testkit::wait::within(Duration::from_secs_f64(JUDGE_LIMIT), || {
        status = child.try_wait().expect("the judge runs");
        status.is_some()
    });
    if !finished {
        let _ = child.kill();
    }
    let mut said = String::new();
    if let Some(mut out) = child.stdout.take() {
        out.read_to_string(&mut said).expect("its output reads");
    }
    if let Some(mut err) = child.stderr.take() {
        let mut errors = String::new();
        err.read_to_string(&mut errors).expect("its errors read");
        said.push_str(&errors);
    }
    let passed = status.is_some_and(|s| s.success());
    (passed, said)
}

fn loopback() -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], 0))
}

#[test]
fn ufactorys_xarm_sdk_drives_the_simulated_controller() {
    // The controller `vader simulate xarm` serves: the rig's gripper arm at its home.
    let rig = vader_testkit::rig();
    let arm = &rig.arms[0];
    let controller = Controller::new(
        arm.model.clone(),
        arm.home,
        arm.joint_limits(&rig.config.motion),
    );
    let server = ControllerServer::start(controller, loopback(), loopback()).expect("it serves");
    let ports = [server.command_addr(), server.report_addr()].map(|a| a.port().to_string());
    let (passed, said) = judge("xarm_judge.py", &ports);
    assert!(
        passed,
        "UFactory's SDK found the simulator wanting:\n{said}"
    );
    assert!(
        said.contains("the SDK drove the simulated controller"),
        "{said}"
    );
    // Every frame the SDK sent was answered by the simulated controller.
    assert!(server.controller().handled() > 50, "{said}");
}

#[test]
fn robotis_dynamixel_sdk_drives_the_simulated_bus() {
    use std::sync::{Arc, Mutex};
    use vader_drivers::dynamixel::sim::{SimBus, SimPort};
    // The bus `vader simulate dynamixel --ids 1-3` serves.
    let ids = [1u8, 2, 3];
    let bus = Arc::new(Mutex::new(SimBus::new(ids)));
    let port = SimPort::spawn(bus).expect("a pseudo-terminal");
    let mut args = vec![port.path().to_string()];
    args.extend(ids.iter().map(u8::to_string));
    let (passed, said) = judge("dynamixel_judge.py", &args);
    assert!(passed, "ROBOTIS's SDK found the simulator wanting:\n{said}");
    assert!(said.contains("the SDK drove the simulated bus"), "{said}");
}

#[test]
fn robotis_dynamixel_sdk_reads_the_simulated_gello_leader_as_a_station_does() {
    use vader_core::teleop::{JointMap, Trigger};
    use vader_drivers::dynamixel::SimGello;
    const AMPLITUDE: f64 = 0.4;
    // Servos 1-7 centred at pi, the trigger (8) open at 200 degrees and closed at 150.
    let map = JointMap {
        ids: std::array::from_fn(|j| j as u8 + 1),
        offsets: [std::f64::consts::PI; 7],
        signs: [1.0; 7],
        trigger: Some(Trigger {
            id: 8,
            open_deg: 200.0,
            close_deg: 150.0,
        }),
    };
    let hand: vader_drivers::dynamixel::LeaderScript = Box::new(|t| {
        let q = vader_core::robot::Joints::from_fn(|j, _| {
            AMPLITUDE * (std::f64::consts::PI * t + j as f64).sin()
        });
        vec![(q, Some(0.5))]
    });
    let leader = SimGello::start(&[map], hand).expect("the simulated leader");
    let args = [
        leader.config.arm[0].port.clone(),
        AMPLITUDE.to_string(),
        // Half squeezed: halfway from 200 to 150 degrees.
        "175".to_string(),
    ];
    let (passed, said) = judge("gello_judge.py", &args);
    assert!(
        passed,
        "ROBOTIS's SDK found the simulated leader wanting:\n{said}"
    );
    assert!(said.contains("the SDK read the simulated leader"), "{said}");
}

#[test]
fn robotis_dynamixel_sdk_grips_a_fruit_with_the_simulated_tool_servo() {
    use std::sync::{Arc, Mutex};
    use vader_drivers::dynamixel::sim::{SimBus, SimPort};
    // The gripper's servo, a fruit between its fingers 1.2 rad along its closing travel.
    let bus = Arc::new(Mutex::new(SimBus::new([1])));
    bus.lock().unwrap().set_block(1, Some(1.2));
    let port = SimPort::spawn(bus).expect("a pseudo-terminal");
    let args = [port.path().to_string(), "1".to_string(), "1.2".to_string()];
    let (passed, said) = judge("tool_judge.py", &args);
    assert!(
        passed,
        "ROBOTIS's SDK found the simulated tool wanting:\n{said}"
    );
    assert!(
        said.contains("the SDK drove the simulated tool servo"),
        "{said}"
    );
}
