//! The `vader` command line end to end: reports, round trips through its own output, exit
//! codes and error messages.

use vader_app::cli::exit;
use vader_tests::vader;

#[test]
fn the_demo_prints_the_rig_and_runs_kinematics_and_planning() {
    let run = vader(&["demo"]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    for needle in [
        "arm gripper with tool gripper",
        "arm cutter with tool cutter",
        "workspace x 0.82..1.05",
        "collision free; closest pair",
        "gripper IK, tool into the row",
        "home -> storage: Free",
        "gripper candidate at 30 deg",
        "cutter candidate at -30 deg",
        "both arms home -> pre-grasp: planned and proven",
        "gripper straight approach: 100 % of the line",
    ] {
        assert!(
            run.stdout.contains(needle),
            "missing `{needle}` in:\n{}",
            run.stdout
        );
    }
    assert!(!run.stdout.contains("no IK solution"), "{}", run.stdout);
}

#[test]
fn fk_reports_the_tool_centre_point_in_the_platform_frame() {
    let run = vader(&["fk", "gripper", "--joints-deg", "0,0,0,0,0,0,0"]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    // Zero pose: TCP 0.206 m down the base x (platform -z) and 0.0055 m behind the base plane.
    assert!(
        run.stdout.contains("TCP     xyz (-0.0055, 0.0000, 0.2940)"),
        "{}",
        run.stdout
    );
}

/// Parses `joints_deg = a,b,...` from IK output.
fn solved_joints(stdout: &str) -> String {
    stdout
        .lines()
        .find_map(|l| l.strip_prefix("joints_deg = "))
        .expect("a solution line")
        .to_owned()
}

#[test]
fn ik_output_feeds_back_into_fk() {
    let run = vader(&[
        "ik",
        "cutter",
        "--xyz",
        "0.9,0.4,0.45",
        "--rpy-deg",
        "0,80,10",
    ]);
    assert_eq!(run.code, exit::OK, "{}{}", run.stdout, run.stderr);
    let joints = solved_joints(&run.stdout);
    let fk = vader(&["fk", "cutter", "--joints-deg", &joints]);
    assert_eq!(fk.code, exit::OK, "{}", fk.stderr);
    // Printed joints are rounded to 0.01 deg, so expect the target to within a millimetre.
    let line = fk.stdout.lines().find(|l| l.contains("TCP")).unwrap();
    let inner = &line[line.find('(').unwrap() + 1..line.find(')').unwrap()];
    let xyz: Vec<f64> = inner
        .split(',')
        .map(|v| v.trim().parse().unwrap())
        .collect();
    for (got, want) in xyz.iter().zip([0.9, 0.4, 0.45]) {
        assert!((got - want).abs() < 1e-3, "{line}");
    }
}

#[test]
fn unreachable_and_colliding_answers_exit_with_the_negative_code() {
    let run = vader(&["ik", "gripper", "--xyz", "3,0,0.5", "--position-only"]);
    assert_eq!(run.code, exit::NEGATIVE, "{}", run.stdout);
    assert!(run.stdout.contains("unreachable"), "{}", run.stdout);

    let run = vader(&["check", "--arm", "gripper=0,0,0,225,0,0,0"]);
    assert_eq!(run.code, exit::NEGATIVE, "{}", run.stdout);
    assert!(
        run.stdout
            .contains("collision: gripper/link2 - gripper/link4"),
        "{}",
        run.stdout
    );

    let run = vader(&["check"]);
    assert_eq!(run.code, exit::OK, "{}", run.stdout);
}

#[test]
fn bad_arguments_get_one_clear_line() {
    let cases: [(&[&str], &str); 6] = [
        (
            &["fk", "gripper", "--joints-deg", "0,0,0"],
            "needs 7 joint angles, got 3",
        ),
        (
            &["fk", "gripper", "--joints-deg", "0,-150,0,0,0,0,0"],
            "outside the joint limits",
        ),
        (
            &["fk", "wrist", "--joints-deg", "0,0,0,0,0,0,0"],
            "no arm `wrist` in the rig; arms: gripper, cutter",
        ),
        (
            &["ik", "gripper", "--xyz", "1,2"],
            "--xyz needs 3 comma-separated values",
        ),
        (
            &["check", "--arm", "gripper=1,2"],
            "--arm gripper needs 7 joint angles",
        ),
        (&["check", "--arm", "gripper"], "expected NAME=J1,...,J7"),
    ];
    for (args, message) in cases {
        let run = vader(args);
        assert_eq!(run.code, exit::FAILURE, "{args:?}: {}", run.stdout);
        assert_eq!(run.stderr.lines().count(), 1, "{args:?}: {}", run.stderr);
        assert!(
            run.stderr.starts_with("error: ") && run.stderr.contains(message),
            "{args:?}: {}",
            run.stderr
        );
    }
}

#[test]
fn usage_errors_and_help() {
    let run = vader(&["bogus"]);
    assert_eq!(run.code, exit::USAGE);
    assert!(
        run.stderr.contains("unrecognized subcommand"),
        "{}",
        run.stderr
    );
    let run = vader(&["--help"]);
    assert_eq!(run.code, exit::OK);
    for sub in ["demo", "rig", "fk", "ik", "check"] {
        assert!(run.stdout.contains(sub), "{}", run.stdout);
    }
}

#[test]
fn a_missing_or_broken_rig_names_the_file() {
    let run = vader(&["--rig", "/nonexistent/rig.toml", "rig"]);
    assert_eq!(run.code, exit::FAILURE);
    assert!(
        run.stderr.contains("/nonexistent/rig.toml: cannot read"),
        "{}",
        run.stderr
    );

    let dir = vader_testkit::scratch("cli-rig");
    std::fs::create_dir_all(&dir).unwrap();
    let assets = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets");
    let text = std::fs::read_to_string(format!("{assets}/rig.toml")).unwrap();
    let text = text.replace("robot/xarm7.urdf", &format!("{assets}/robot/xarm7.urdf"));
    let rig = dir.join("rig.toml");
    std::fs::write(&rig, text.replace("y_max = 0.4", "y_max = 0.05")).unwrap();
    let run = vader(&["--rig", rig.to_str().unwrap(), "rig"]);
    assert_eq!(run.code, exit::FAILURE);
    assert!(
        run.stderr
            .contains("field `wall.y_min`: must not exceed wall.y_max"),
        "{}",
        run.stderr
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_planning_report_plans_both_arms_and_compares_moving_together() {
    let run = vader(&["plan-report", "--peppers", "4", "--seed", "3"]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    for needle in [
        "home -> pre-grasp, open, lambda 1",
        "| gripper |",
        "| cutter |",
        "planned; median execution: together",
    ] {
        assert!(
            run.stdout.contains(needle),
            "missing `{needle}` in:\n{}",
            run.stdout
        );
    }
    let bad = vader(&["plan-report", "--peppers", "many"]);
    assert_eq!(bad.code, exit::USAGE);
    let nan = vader(&["plan-report", "--peppers", "1", "--lambda", "nan"]);
    assert_eq!(nan.code, exit::FAILURE);
    assert!(nan.stderr.contains("lambda must be"), "{}", nan.stderr);
}

/// A free loopback port (taken and released; the command binds it right after).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// `vader ARGS` on a thread of its own (a command that serves until its `--seconds` are up).
fn in_background(args: Vec<String>) -> std::thread::JoinHandle<vader_tests::CliRun> {
    std::thread::spawn(move || {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        vader(&args)
    })
}

#[test]
fn vader_simulate_xarm_serves_a_controller_an_xarm_client_can_drive() {
    use std::time::{Duration, Instant};
    use vader_core::hal::Arm;
    use vader_drivers::xarm::client::{XArm, XArmAddress};

    let (command, report) = (free_port(), free_port());
    let args: Vec<String> = [
        "simulate",
        "xarm",
        "--listen",
        &format!("127.0.0.1:{command}"),
        "--report",
        &format!("127.0.0.1:{report}"),
        "--seconds",
        "3",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let server = in_background(args);
    let rig = vader_testkit::rig();
    let gripper = &rig.arms[0];
    let limits = vader_core::trajectory::JointLimits {
        max_velocity: 2.0,
        max_acceleration: 10.0,
        ..gripper.joint_limits(&rig.config.motion)
    };
    let address = XArmAddress {
        command: format!("127.0.0.1:{command}").parse().unwrap(),
        report: format!("127.0.0.1:{report}").parse().unwrap(),
        timeout: Duration::from_millis(500),
    };
    let started = Instant::now();
    let mut arm = loop {
        match XArm::connect("gripper", address, limits) {
            Ok(arm) => break arm,
            Err(e) => {
                assert!(started.elapsed() < Duration::from_secs(2), "{e}");
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    };
    let target = gripper.home + vader_core::robot::Joints::repeat(0.02);
    let reached = loop {
        arm.servo(&target).unwrap();
        std::thread::sleep(Duration::from_millis(10));
        if arm
            .state()
            .is_ok_and(|s| (s.positions - target).amax() < 1e-4)
        {
            break true;
        }
        if started.elapsed() > Duration::from_secs(2) {
            break false;
        }
    };
    assert!(reached, "the simulated arm never reached the servo target");
    drop(arm);
    let run = server.join().unwrap();
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    assert!(
        run.stdout.contains("simulated xArm (gripper) listening"),
        "{}",
        run.stdout
    );
    let unknown = vader(&["simulate", "toaster", "--seconds", "0"]);
    assert_eq!(unknown.code, exit::FAILURE);
    assert!(
        unknown
            .stderr
            .contains("`xarm`, `dynamixel` and `rig` are simulated"),
        "{}",
        unknown.stderr
    );
}

#[test]
fn vader_devices_reports_each_device_and_refuses_a_bad_file() {
    use vader_drivers::xarm::controller::Controller;
    use vader_drivers::xarm::server::ControllerServer;

    let none = vader(&["devices"]);
    assert_eq!(none.code, exit::OK);
    assert!(
        none.stdout.contains("built-in simulator"),
        "{}",
        none.stdout
    );

    // A simulated controller for the gripper; nothing listens for the cutter.
    let rig = vader_testkit::rig();
    let arm = &rig.arms[0];
    let limits = vader_core::trajectory::JointLimits {
        max_velocity: 2.0,
        max_acceleration: 10.0,
        ..arm.joint_limits(&rig.config.motion)
    };
    let any: std::net::SocketAddr = "127.0.0.1:0".parse().unwrap();
    let server = ControllerServer::start(
        Controller::new(arm.model.clone(), arm.home, limits),
        any,
        any,
    )
    .unwrap();
    // The cutter's servo on a simulated Dynamixel bus (a pseudo-terminal).
    let servos = std::sync::Arc::new(std::sync::Mutex::new(
        vader_drivers::dynamixel::SimBus::new([3]),
    ));
    let bus = vader_drivers::dynamixel::SimPort::spawn(servos).unwrap();
    let dir = vader_testkit::scratch("devices");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("devices.toml");
    std::fs::write(
        &file,
        format!(
            "[arms.gripper]\ndriver = \"xarm\"\naddress = \"127.0.0.1\"\ncommand_port = {}\nreport_port = {}\n\n\
             [arms.cutter]\ndriver = \"xarm\"\naddress = \"127.0.0.1\"\ncommand_port = {}\n\n\
             [tools.gripper]\ndriver = \"sim\"\n\n\
             [tools.cutter]\ndriver = \"dynamixel\"\nport = \"{}\"\nid = 3\n\n\
             [cameras.gripper]\ndriver = \"realsense\"\nserial = \"130322271234\"\n",
            server.command_addr().port(),
            server.report_addr().port(),
            free_port(),
            bus.path(),
        ),
    )
    .unwrap();
    let path = file.to_str().unwrap();
    let run = vader(&["devices", "--config", path, "--timeout-ms", "300"]);
    assert_eq!(run.code, exit::NEGATIVE, "{}", run.stdout);
    assert!(
        run.stdout.contains("arm gripper: xarm at 127.0.0.1"),
        "{}",
        run.stdout
    );
    assert!(run.stdout.contains("connected, Ready"), "{}", run.stdout);
    assert!(run.stdout.contains("arm cutter") && run.stdout.contains("NOT READY"));
    assert!(run.stdout.contains("tool gripper: sim: simulated"));
    assert!(
        run.stdout.contains("answering, model 1200, firmware 46"),
        "{}",
        run.stdout
    );
    // The default build has no RealSense driver, and says how to get one.
    assert!(
        run.stdout
            .contains("camera gripper: realsense 130322271234")
            && run.stdout.contains("--features realsense"),
        "{}",
        run.stdout
    );

    // Bad files: an unknown driver, an arm the rig does not have.
    std::fs::write(&file, "[arms.gripper]\ndriver = \"kuka\"\n").unwrap();
    let bad = vader(&["devices", "--config", path]);
    assert_eq!(bad.code, exit::FAILURE);
    assert!(
        bad.stderr.contains("devices.toml") && bad.stderr.contains("kuka"),
        "{}",
        bad.stderr
    );
    std::fs::write(&file, "[arms.third]\ndriver = \"sim\"\n").unwrap();
    let unknown = vader(&["devices", "--config", path]);
    assert_eq!(unknown.code, exit::FAILURE);
    assert!(
        unknown.stderr.contains("no arm `third`"),
        "{}",
        unknown.stderr
    );
    // The shipped example parses.
    let example = concat!(env!("CARGO_MANIFEST_DIR"), "/../assets/config/real.toml");
    assert!(
        vader_drivers::device_config::DevicesConfig::load(std::path::Path::new(example), &rig)
            .is_ok()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_console_refuses_bad_options_before_opening_a_window() {
    for (args, why) in [
        (&["--rate", "0"][..], "--rate must be above 0"),
        (&["--peppers", "0"][..], "--peppers must be at least 1"),
        (&["--feed-hz", "50"][..], "--feed-hz must be 0 to 30"),
        (
            &["--model", "/nonexistent/m.onnx"][..],
            "model /nonexistent/m.onnx not found",
        ),
    ] {
        let run = vader(args);
        assert_eq!(run.code, exit::FAILURE, "{args:?}");
        assert!(run.stderr.contains(why), "{args:?}: {}", run.stderr);
    }
    let run = vader(&["--gates", "sometimes"]);
    assert_eq!(run.code, exit::USAGE);
}

/// The rig's home poses through leaders mounted a quarter turn off on some joints.
fn leaders_at_home(rig: &vader_core::robot::Rig) -> (vader_drivers::dynamixel::SimGello, [f64; 7]) {
    use std::f64::consts::{FRAC_PI_2, PI};
    use vader_core::teleop::JointMap;
    let truth = [FRAC_PI_2, 0.0, -PI, 0.0, PI, -FRAC_PI_2, 0.0];
    let maps: Vec<JointMap> = (0..2)
        .map(|_| JointMap {
            ids: [1, 2, 3, 4, 5, 6, 7],
            offsets: truth,
            signs: [1.0, -1.0, 1.0, 1.0, -1.0, 1.0, 1.0],
            trigger: None,
        })
        .collect();
    let homes = rig.homes();
    let gello = vader_drivers::dynamixel::SimGello::start(
        &maps,
        Box::new(move |_| homes.iter().map(|h| (*h, None)).collect()),
    )
    .unwrap();
    (gello, truth)
}

#[test]
fn vader_gello_calibrates_the_leaders_and_streams_them_to_the_console() {
    use vader_drivers::dynamixel::GelloConfig;
    use vader_drivers::link::{LinkConfig, LinkServer};
    let rig = vader_testkit::rig();
    let (gello, truth) = leaders_at_home(&rig);
    let dir = vader_tests::scratch("gello");
    std::fs::create_dir_all(&dir).unwrap();
    // A station file that does not know the offsets yet.
    let mut uncalibrated = gello.config.clone();
    for arm in &mut uncalibrated.arm {
        arm.map.offsets = [0.0; 7];
    }
    let file = dir.join("gello.toml");
    std::fs::write(&file, uncalibrated.to_toml().unwrap()).unwrap();
    let calibrated = dir.join("calibrated.toml");
    let run = vader(&[
        "gello",
        "--config",
        file.to_str().unwrap(),
        "--calibrate",
        calibrated.to_str().unwrap(),
    ]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    let config = GelloConfig::load(&calibrated).unwrap();
    for arm in &config.arm {
        for (found, truth) in arm.map.offsets.iter().zip(truth) {
            assert!((found - truth).abs() < 1e-9, "{:?}", arm.map.offsets);
        }
    }
    // Streamed with the calibrated file, the console receives the home poses.
    let server = LinkServer::start(LinkConfig {
        listen: "127.0.0.1:0".parse().unwrap(),
        token: "a-good-token".into(),
        arms: 2,
    })
    .unwrap();
    let url = format!("ws://{}", server.addr());
    let stream = |token: &str, seconds: &str| {
        vader(&[
            "gello",
            "--config",
            calibrated.to_str().unwrap(),
            "--connect",
            &url,
            "--token",
            token,
            "--seconds",
            seconds,
        ])
    };
    let run = stream("a-good-token", "1.5");
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    assert!(run.stdout.contains("control: read"), "{}", run.stdout);
    assert!(server.status().samples > 50, "{:?}", server.status());
    let (sample, _) = server.latest().unwrap();
    for (arm, home) in sample.arms.iter().zip(rig.homes()) {
        for (q, h) in arm.iter().zip(home.iter()) {
            assert!((q - h).abs() < 2e-3, "{arm:?} vs {home:?}");
        }
    }
    // A simulated station replaying a recorded trajectory: the console gets its poses.
    let mut csv = String::from("t");
    for arm in 1..=2 {
        for j in 1..=7 {
            csv += &format!(",arm{arm}_j{j}");
        }
    }
    csv += "\n0";
    for home in rig.homes() {
        for q in home.iter() {
            csv += &format!(",{}", q + 0.1);
        }
    }
    let recorded = dir.join("leader.csv");
    std::fs::write(&recorded, csv + "\n").unwrap();
    let run = vader(&[
        "gello",
        "--sim",
        "--trajectory",
        recorded.to_str().unwrap(),
        "--connect",
        &url,
        "--token",
        "a-good-token",
        "--seconds",
        "1",
    ]);
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    let (sample, _) = server.latest().unwrap();
    for (arm, home) in sample.arms.iter().zip(rig.homes()) {
        for (q, h) in arm.iter().zip(home.iter()) {
            assert!((q - h - 0.1).abs() < 2e-3, "{arm:?} vs {home:?} + 0.1");
        }
    }
    // A wrong token: the station ends with the console's reason.
    let run = stream("not-the-token", "5");
    assert_eq!(run.code, exit::FAILURE);
    assert!(run.stderr.contains("wrong token"), "{}", run.stderr);
    // One --port for a two-arm file; a file for another rig; a broken file.
    let run = vader(&[
        "gello",
        "--config",
        calibrated.to_str().unwrap(),
        "--port",
        "/dev/null",
    ]);
    assert_eq!(run.code, exit::FAILURE);
    assert!(
        run.stderr.contains("--port given 1 times"),
        "{}",
        run.stderr
    );
    let mut one_arm = config.clone();
    one_arm.arm.pop();
    std::fs::write(&file, one_arm.to_toml().unwrap()).unwrap();
    let run = vader(&["gello", "--config", file.to_str().unwrap()]);
    assert!(
        run.stderr
            .contains("describes 1 leader arms; the rig has 2"),
        "{}",
        run.stderr
    );
    std::fs::write(&file, "baud = 57600\n[[arm]]\nport = 3\n").unwrap();
    let run = vader(&["gello", "--config", file.to_str().unwrap()]);
    assert_eq!(run.code, exit::FAILURE);
    assert!(run.stderr.contains("gello.toml"), "{}", run.stderr);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn vader_review_refuses_what_is_not_a_session_before_opening_a_window() {
    let run = vader(&["review", "/nonexistent/session.mcap"]);
    assert_eq!(run.code, exit::FAILURE);
    // One line, each reason once: the file's error names the system's, and the chain does not
    // repeat it.
    assert_eq!(run.stderr.lines().count(), 1, "{}", run.stderr);
    assert!(
        run.stderr
            .starts_with("error: cannot read /nonexistent/session.mcap: "),
        "{}",
        run.stderr
    );
    assert_eq!(
        run.stderr.matches("os error 2").count(),
        1,
        "{}",
        run.stderr
    );
    let dir = vader_tests::scratch("review");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("not.mcap");
    std::fs::write(&file, "plain text").unwrap();
    let run = vader(&["review", file.to_str().unwrap()]);
    assert_eq!(run.code, exit::FAILURE);
    assert!(
        run.stderr.contains("not an MCAP recording"),
        "{}",
        run.stderr
    );
    // An MCAP file without console updates (another tool's) has nothing to review.
    let empty = dir.join("empty.mcap");
    vader_record::Recorder::create(&empty).unwrap().close();
    let run = vader(&["review", empty.to_str().unwrap()]);
    assert_eq!(run.code, exit::FAILURE);
    assert!(
        run.stderr.contains("no console updates recorded"),
        "{}",
        run.stderr
    );
    let run = vader(&["export", empty.to_str().unwrap()]);
    assert_eq!(run.code, exit::FAILURE);
    assert!(run.stderr.contains("nothing to export"), "{}", run.stderr);
    let csv = dir.join("x.csv");
    let run = vader(&[
        "export",
        empty.to_str().unwrap(),
        "--metrics",
        csv.to_str().unwrap(),
    ]);
    assert!(
        run.stderr.contains("no console updates recorded"),
        "{}",
        run.stderr
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn vader_simulate_rig_serves_a_robot_vader_devices_finds_answering() {
    use std::time::Duration;
    let dir = vader_testkit::scratch("simulate-rig");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("devices.toml");
    let path = file.to_string_lossy().into_owned();
    let args: Vec<String> = [
        "simulate",
        "rig",
        "--listen",
        "127.0.0.1:0",
        "--devices-out",
        &path,
        "--peppers",
        "1",
        "--seconds",
        "8",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let server = in_background(args);
    vader_testkit::wait::until("the devices file", Duration::from_secs(30), || {
        file.is_file()
    });
    let probed = vader(&["devices", "--config", &path]);
    assert_eq!(probed.code, exit::OK, "{}{}", probed.stdout, probed.stderr);
    for device in [
        "arm gripper",
        "arm cutter",
        "camera gripper",
        "camera cutter",
        "tool gripper",
        "tool cutter",
    ] {
        let line = probed
            .stdout
            .lines()
            .find(|l| l.contains(device))
            .unwrap_or_else(|| panic!("{device} not listed:\n{}", probed.stdout));
        assert!(
            !line.contains("error") && !line.contains("not connected"),
            "{line}"
        );
    }
    // The file names a real driver for every device: the console refuses to simulate anything.
    for (extra, why) in [
        (
            ["--perception", "noise"],
            "noise perception reads the simulator's truth",
        ),
        (["--rate", "4"], "--rate paces the simulator"),
    ] {
        let run = vader(&[&["--devices", path.as_str()][..], &extra[..]].concat());
        assert_eq!(run.code, exit::FAILURE, "{extra:?}");
        assert!(run.stderr.contains(why), "{extra:?}: {}", run.stderr);
    }
    let run = server.join().unwrap();
    assert_eq!(run.code, exit::OK, "{}", run.stderr);
    assert!(run.stdout.contains("simulated rig"), "{}", run.stdout);
    let _ = std::fs::remove_dir_all(&dir);
}
