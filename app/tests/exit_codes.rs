//! The built `vader` binary's process exit codes, which scripts rely on.

use std::process::Command;

fn status(args: &[&str]) -> i32 {
    Command::new(env!("CARGO_BIN_EXE_vader"))
        .args(args)
        .output()
        .expect("vader runs")
        .status
        .code()
        .expect("exited normally")
}

#[test]
fn exit_codes() {
    assert_eq!(status(&["rig"]), 0);
    assert_eq!(status(&["--rig", "/nonexistent.toml"]), 1);
    assert_eq!(status(&["no-such-command"]), 2);
    assert_eq!(status(&["check", "--arm", "gripper=0,0,0,225,0,0,0"]), 3);
}
