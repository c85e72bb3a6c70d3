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
