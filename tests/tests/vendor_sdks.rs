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
