//! The built `vader` binary's process exit codes, which scripts rely on.

use std::process::Command;

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_vader"))
        .args(args)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("vader runs")
}

fn status(args: &[&str]) -> i32 {
    run(args).status.code().expect("exited normally")
}

#[test]
fn exit_codes() {
    assert_eq!(status(&["rig"]), 0);
    assert_eq!(status(&["--rig", "/nonexistent.toml"]), 1);
    assert_eq!(status(&["no-such-command"]), 2);
    assert_eq!(status(&["check", "--arm", "gripper=0,0,0,225,0,0,0"]), 3);
    // The console's options with a subcommand would be ignored: refused instead.
    assert_eq!(status(&["--start", "rig"]), 2);
}

#[test]
fn the_console_without_a_display_says_so() {
    let out = run(&["--perception", "noise", "--feed-hz", "0"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("error: the console window"), "{stderr}");
}

#[test]
fn vader_simulate_dynamixel_prints_a_device_a_dynamixel_client_can_open() {
    use std::io::{BufRead, BufReader};
    use vader_drivers::dynamixel::{Bus, BusOptions, table};
    let mut child = Command::new(env!("CARGO_BIN_EXE_vader"))
        .args(["simulate", "dynamixel", "--ids", "1-3", "--seconds", "20"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("vader runs");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let path = line.trim().rsplit(' ').next().unwrap().to_string();
    assert!(path.starts_with("/dev/pts/"), "{line}");
    let mut bus = Bus::open(&path, BusOptions::default()).expect("the device opens");
    assert_eq!(bus.ping(2).unwrap().model, table::XL330_M288);
    assert!(bus.ping(4).is_err(), "no servo 4 on a bus of 1-3");
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(status(&["simulate", "dynamixel", "--ids", "3-1"]), 1);
}
