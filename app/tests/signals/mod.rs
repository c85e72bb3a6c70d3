//! Sending a signal to a child process, as a shell's `kill -NAME` does (without needing the
//! `kill` program, which a bare Debian image lacks), through rustix's safe kill(2).

use std::process::Child;

use rustix::process::{Pid, Signal, kill_process};

/// Sends the signal `name` (`INT` or `TERM`) to `child`.
pub fn send(child: &Child, name: &str) {
    let signal = match name {
        "INT" => Signal::INT,
        "TERM" => Signal::TERM,
        _ => panic!("no signal {name} here"),
    };
    kill_process(Pid::from_child(child), signal)
        .unwrap_or_else(|e| panic!("kill -{name} {}: {e}", child.id()));
}
