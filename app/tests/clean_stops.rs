//! How `vader` stops: a signal on a recording campaign lets the running trial finish, closes the
//! file with its summary (the official MCAP library reads it whole) and exits with `128 +
//! signal` and a one-line reason; a SIGKILL leaves every chunk closed before it readable.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use mcap::read::{MessageStream, Options, Summary};

mod signals;

/// A fresh folder for one test's files.
fn folder(name: &str) -> PathBuf {
    let dir = vader_testkit::scratch(&format!("stops-{name}"));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A long noise campaign recording into `dir/session.mcap` (far more trials than the test
/// waits for).
fn recording_campaign(dir: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_vader"))
        .args(["sim", "--trials", "5000", "--jobs", "1", "--seed", "4"])
        .arg("--out")
        .arg(dir.join("campaign"))
        .arg("--record")
        .arg(dir.join("session.mcap"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("vader starts")
}

/// Waits until the recording holds at least `bytes` (chunks are closed at least every second).
fn wait_for_recording(file: &Path, bytes: u64, child: &mut Child) {
    let began = Instant::now();
    while std::fs::metadata(file).map_or(0, |m| m.len()) < bytes {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the campaign ended early"
        );
        assert!(
            began.elapsed() < Duration::from_secs(120),
            "no recording after two minutes"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The exit status and the standard output, within `limit`.
fn wait_for_exit(child: &mut Child, limit: Duration) -> (Option<i32>, String) {
    let status = exit_status(child, limit);
    let mut out = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    (status, out)
}

/// The exit status within `limit` (killed and failed past it).
fn exit_status(child: &mut Child, limit: Duration) -> Option<i32> {
    let began = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status.code();
        }
        if began.elapsed() > limit {
            let _ = child.kill();
            panic!("still running {limit:?} after the signal");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_signal_stops_a_recording_campaign_cleanly() {
    for (name, code) in [("INT", 130), ("TERM", 143)] {
        let dir = folder(name);
        let file = dir.join("session.mcap");
        let mut vader = recording_campaign(&dir);
        wait_for_recording(&file, 64 * 1024, &mut vader);
        signals::send(&vader, name);
        let (status, out) = wait_for_exit(&mut vader, Duration::from_secs(60));
        assert_eq!(status, Some(code), "{out}");
        let last = out.lines().last().unwrap_or_default();
        assert!(
            last.starts_with(&format!("stopped by SIG{name} after ")) && last.contains("of 5000"),
            "{out}"
        );
        // The report covers the trials that ran.
        let rows = std::fs::read_to_string(dir.join("campaign/trials.csv")).unwrap();
        assert!(rows.lines().count() > 1, "{rows}");
        // The official library finds the summary and reads every message, to the file's end.
        let bytes = std::fs::read(&file).unwrap();
        let summary = Summary::read(&bytes)
            .expect("a valid file")
            .expect("with a summary");
        let stats = summary.stats.expect("with statistics");
        let read = MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.map(|_| ()))
            .collect::<Result<Vec<()>, _>>()
            .expect("every message reads");
        assert!(stats.message_count > 0);
        assert_eq!(read.len() as u64, stats.message_count);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn a_second_signal_ends_it_at_once() {
    let dir = folder("twice");
    let mut vader = recording_campaign(&dir);
    wait_for_recording(&dir.join("session.mcap"), 1, &mut vader);
    signals::send(&vader, "INT");
    signals::send(&vader, "INT");
    assert_eq!(exit_status(&mut vader, Duration::from_secs(5)), Some(130));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_killed_recording_keeps_its_closed_chunks_for_standard_readers() {
    let dir = folder("kill");
    let file = dir.join("session.mcap");
    let mut vader = recording_campaign(&dir);
    wait_for_recording(&file, 600 * 1024, &mut vader);
    vader.kill().unwrap();
    vader.wait().unwrap();
    let bytes = std::fs::read(&file).unwrap();
    // No footer, so no summary; read from the start, every closed chunk's messages come out
    // before the cut-off tail (if the kill left one) is reported.
    let mut messages = 0;
    let mut channels = std::collections::BTreeSet::new();
    for message in MessageStream::new_with_options(&bytes, Options::IgnoreEndMagic.into()).unwrap()
    {
        match message {
            Ok(m) => {
                messages += 1;
                channels.insert(m.channel.topic.clone());
            }
            Err(_) => break,
        }
    }
    assert!(messages > 100, "{messages} messages");
    assert!(channels.len() > 2, "{channels:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Starts `vader ARGS`, waits for its first line (it is serving), signals it and returns the
/// exit status and its output.
fn served_then_signalled(args: &[&str], name: &str) -> (Option<i32>, String) {
    use std::io::BufRead;
    let mut vader = Command::new(env!("CARGO_BIN_EXE_vader"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("vader starts");
    let mut lines = std::io::BufReader::new(vader.stdout.take().unwrap());
    let mut first = String::new();
    lines.read_line(&mut first).unwrap();
    signals::send(&vader, name);
    let mut rest = String::new();
    lines.read_to_string(&mut rest).unwrap();
    (
        exit_status(&mut vader, Duration::from_secs(10)),
        first + &rest,
    )
}

#[test]
fn the_device_simulators_stop_on_a_signal() {
    let (status, said) = served_then_signalled(
        &[
            "simulate",
            "xarm",
            "--listen",
            "127.0.0.1:0",
            "--report",
            "127.0.0.1:0",
        ],
        "TERM",
    );
    assert_eq!(status, Some(143), "{said}");
    assert!(
        said.contains("listening") && said.contains("stopped by SIGTERM: the simulated controller"),
        "{said}"
    );
    let (status, said) = served_then_signalled(&["simulate", "dynamixel", "--ids", "1-2"], "INT");
    assert_eq!(status, Some(130), "{said}");
    assert!(
        said.contains("stopped by SIGINT: the simulated bus closed"),
        "{said}"
    );
}
