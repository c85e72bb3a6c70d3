//! Session recordings: what is recorded reads back, a file cut short recovers up to its last
//! complete chunk, and channels this build does not know do not stop a file from opening.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use foxglove::messages::Log;
use foxglove::messages::log::Level;
use vader_core::harvest::Phase;
use vader_core::record::channels::{self, LOG, TRANSITIONS};
use vader_core::record::messages::{CommandMessage, TransitionMessage, timestamp};
use vader_record::reader::IN_FILE;
use vader_record::{OpenError, Payload, Recorder, Recording};
use vader_testkit::wait;

fn scratch(name: &str) -> PathBuf {
    vader_testkit::scratch(&format!("record-{name}"))
}

fn line(i: usize) -> Log {
    Log {
        timestamp: Some(timestamp(i as f64 * 0.01)),
        level: Level::Info as i32,
        message: format!("line {i}: {}", "x".repeat(150)),
        name: "harvester".into(),
        file: String::new(),
        line: 0,
    }
}

fn command() -> CommandMessage {
    CommandMessage {
        at: 2.0,
        command: "take over".into(),
        taken: false,
        refused: Some("nothing to take over".into()),
    }
}

#[test]
fn what_is_recorded_reads_back_channel_by_channel() {
    let dir = scratch("round-trip");
    let path = dir.join("sessions/one.mcap");
    let recorder = Recorder::create(&path).unwrap();
    let transition = TransitionMessage {
        at: 1.5,
        from: Phase::Home,
        to: Phase::Scan,
        spent: 1.5,
        reason: "looking".into(),
    };
    assert!(recorder.record(&TRANSITIONS, 1.5, &transition));
    assert!(recorder.record(&channels::COMMANDS, 2.0, &command()));
    for i in 0..10 {
        assert!(recorder.record_foxglove(&LOG, i as f64 * 0.01, &line(i)));
    }
    let stats = recorder.close();
    assert_eq!((stats.written, stats.dropped, stats.error), (12, 0, None));

    let recording = Recording::open(&path).unwrap();
    assert!(recording.warnings.is_empty(), "{:?}", recording.warnings);
    assert_eq!(recording.count(&TRANSITIONS), 1);
    assert_eq!(recording.count(&channels::COMMANDS), 1);
    assert_eq!(recording.count(&LOG), 10);
    let (transitions, bad) = recording.decode::<TransitionMessage>(&TRANSITIONS);
    assert_eq!(bad, None);
    assert_eq!(transitions, vec![(1_500_000_000, transition)]);
    let (commands, _) = recording.decode::<CommandMessage>(&channels::COMMANDS);
    assert_eq!(commands[0].1, command());
    let (lines, _) = recording.decode_foxglove::<Log>(&LOG);
    assert_eq!(lines[7].1, line(7));
    assert_eq!(recording.channels["/log"].schema, "foxglove.Log");
    assert_eq!(recording.channels["/log"].version, Some(2));
    assert_eq!(recording.channels["/log"].encoding, "protobuf");
    assert_eq!(recording.channels[TRANSITIONS.topic].encoding, "json");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_file_cut_short_recovers_up_to_its_last_complete_chunk() {
    let dir = scratch("truncated");
    let path = dir.join("cut.mcap");
    let recorder = Recorder::create(&path).unwrap();
    // About 1.3 MB of log lines: several complete chunks.
    let total = 6000;
    for i in 0..total {
        while !recorder.record_foxglove(&LOG, i as f64 * 0.01, &line(i)) {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
    recorder.close();
    let whole = std::fs::read(&path).unwrap();
    let cut = &whole[..whole.len() * 7 / 10];
    let recording = Recording::from_bytes(cut).unwrap();
    let read = recording.count(&LOG);
    assert!(read > total / 3 && read < total, "{read} of {total}");
    assert!(
        recording.warnings.iter().any(|w| w.contains("ends early")),
        "{:?}",
        recording.warnings
    );
    // What was recovered is intact and in order.
    let (lines, bad) = recording.decode_foxglove::<Log>(&LOG);
    assert_eq!(bad, None);
    for (i, (_, l)) in lines.iter().enumerate() {
        assert_eq!(*l, line(i));
    }
    // Not a recording at all: said so.
    let e = Recording::from_bytes(b"definitely not mcap").unwrap_err();
    assert!(matches!(e, OpenError::NotMcap { path: None }), "{e}");
    // Nor is a file that is not there.
    let gone = dir.join("never-written.mcap");
    assert!(matches!(
        Recording::open(&gone),
        Err(OpenError::Io { path, .. }) if path == gone
    ));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_file_with_a_channel_this_build_does_not_know_still_opens() {
    let mut bytes = Vec::new();
    {
        let mut writer = mcap::Writer::new(std::io::Cursor::new(&mut bytes)).unwrap();
        let (encoding, data) = channels::COMMANDS.schema_record().unwrap();
        let schema = writer
            .add_schema(channels::COMMANDS.schema, encoding, &data)
            .unwrap();
        let version = BTreeMap::from([("version".to_string(), "1".to_string())]);
        let commands = writer
            .add_channel(schema, channels::COMMANDS.topic, "json", &version)
            .unwrap();
        let other = writer
            .add_channel(0, "/someone/elses", "json", &BTreeMap::new())
            .unwrap();
        let newer = BTreeMap::from([("version".to_string(), "9".to_string())]);
        let future = writer
            .add_channel(0, "/harvest/transitions", "json", &newer)
            .unwrap();
        for (channel, data) in [
            (commands, serde_json::to_vec(&command()).unwrap()),
            (other, b"{\"anything\": 1}".to_vec()),
            (future, b"{\"at\": 1}".to_vec()),
        ] {
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: 0,
                log_time: 5,
                publish_time: 5,
            };
            writer.write_to_known_channel(&header, &data).unwrap();
        }
        writer.finish().unwrap();
    }
    let recording = Recording::from_bytes(&bytes).unwrap();
    assert_eq!(recording.messages.len(), 3);
    assert!(
        recording
            .warnings
            .iter()
            .any(|w| w.contains("unknown channel /someone/elses"))
    );
    assert!(
        recording
            .warnings
            .iter()
            .any(|w| w.contains("version 9, newer"))
    );
    assert_eq!(
        recording.decode::<CommandMessage>(&channels::COMMANDS).0[0].1,
        command()
    );
    // The newer transition does not decode as this build's: left out, and said so.
    let (transitions, bad) = recording.decode::<TransitionMessage>(&TRANSITIONS);
    assert!(transitions.is_empty());
    assert!(bad.unwrap().contains("1 messages could not be read"));
}

#[test]
fn large_messages_stay_in_the_file_until_read_whole_or_cut_short() {
    let dir = scratch("in-file");
    let path = dir.join("big.mcap");
    let recorder = Recorder::create(&path).unwrap();
    let big = |i: usize| Log {
        message: format!("{i}:{}", "y".repeat(IN_FILE + i)),
        ..line(i)
    };
    for i in 0..40 {
        assert!(recorder.record_foxglove(&LOG, i as f64, &big(i)));
        assert!(recorder.record_foxglove(&LOG, i as f64 + 0.5, &line(i)));
    }
    recorder.close();
    let progress = std::sync::Mutex::new(Vec::new());
    let recording =
        Recording::open_with_progress(&path, &|p| progress.lock().unwrap().push(p)).unwrap();
    assert!(recording.warnings.is_empty(), "{:?}", recording.warnings);
    let progress = progress.into_inner().unwrap();
    assert_eq!(progress.last(), Some(&1.0));
    assert!(progress.windows(2).all(|w| w[0] <= w[1]), "{progress:?}");
    // Through the index: the large lines are left in the file, the small ones read, all in order.
    assert_eq!(recording.messages.len(), 80);
    for (i, m) in recording.messages.iter().enumerate() {
        assert_eq!(matches!(m.payload, Payload::InFile(_)), i % 2 == 0);
    }
    let (lines, bad) = recording.decode_foxglove::<Log>(&LOG);
    assert_eq!(bad, None);
    for (i, (t, l)) in lines.iter().enumerate() {
        let (n, expected) = (i / 2, if i % 2 == 0 { big(i / 2) } else { line(i / 2) });
        assert_eq!(*l, expected, "message {i}");
        assert_eq!(*t, n as u64 * 1_000_000_000 + (i % 2) as u64 * 500_000_000);
    }
    // Cut short (no summary): read from the start, the same messages up to the cut.
    let whole = std::fs::read(&path).unwrap();
    let cut = Recording::from_bytes(&whole[..whole.len() / 2]).unwrap();
    let (lines, _) = cut.decode_foxglove::<Log>(&LOG);
    assert!(lines.len() > 10 && lines.len() < 80, "{}", lines.len());
    // The large ones stay in the file there too.
    for (i, m) in cut.messages.iter().enumerate() {
        assert_eq!(
            matches!(m.payload, Payload::InFile(_)),
            i % 2 == 0,
            "message {i}"
        );
    }
    assert_eq!(lines[4].1, big(2));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn work_beyond_the_queue_memory_is_dropped_and_counted() {
    let dir = scratch("bounded");
    let recorder = Recorder::create(&dir.join("b.mcap")).unwrap();
    let huge = vader_record::writer::QUEUE_BYTES + 1;
    assert!(!recorder.record_with(huge, Vec::new));
    assert!(recorder.record_foxglove(&LOG, 0.0, &line(0)));
    let stats = recorder.close();
    assert_eq!((stats.written, stats.dropped), (1, 1));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_writer_that_panics_says_so_and_its_file_keeps_what_was_written() {
    let dir = scratch("writer-panic");
    let path = dir.join("one.mcap");
    let recorder = Recorder::create(&path).unwrap();
    for i in 0..5 {
        assert!(recorder.record_foxglove(&LOG, i as f64 * 0.01, &line(i)));
    }
    // Work queued for the writer thread that panics there, on purpose.
    assert!(recorder.record_with(0, || panic!("a frame that cannot be encoded")));
    wait::until("the writer's death seen", Duration::from_secs(10), || {
        recorder.stats().writer_died
    });
    let stats = recorder.stats();
    assert_eq!(
        stats.error.as_deref(),
        Some("the writer thread panicked: a frame that cannot be encoded")
    );
    assert!(
        !recorder.record_foxglove(&LOG, 1.0, &line(9)),
        "nothing is taken any more"
    );
    recorder.close();
    // The messages before the panic are in the file, with its summary.
    let recording = Recording::open(&path).unwrap();
    assert_eq!(recording.count(&LOG), 5, "{:?}", recording.warnings);
    let _ = std::fs::remove_dir_all(&dir);
}
