//! Sending a signal to a child process, as a shell's `kill -NAME` does (without needing the
//! `kill` program, which a bare Debian image lacks).

use std::process::Child;

/// Sends the signal `name` (`INT` or `TERM`) to `child`.
pub fn send(child: &Child, name: &str) {
    let signal = match name {
        "INT" => libc::SIGINT,
        "TERM" => libc::SIGTERM,
        _ => panic!("no signal {name} here"),
    };
    let pid = i32::try_from(child.id()).expect("a pid fits an i32");
    // SAFETY: kill(2) takes two integers and touches no memory of this process.
    let sent = unsafe { libc::kill(pid, signal) };
    assert_eq!(sent, 0, "kill -{name} {pid} failed");
}
