//! Live viewers for measuring `--foxglove-listen`: `cargo run --release -p vader-tests --example
//! foxglove_viewers -- ADDR N [SECONDS]` connects N viewers to a running `vader` (start it first:
//! it prints where it serves), subscribes each to every channel as it is advertised, reads until
//! the server goes (or for SECONDS), and prints, per viewer, the time from connecting to its first message and to its first camera
//! frame, and what it received.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use vader_tests::foxglove_client::{Heard, Viewer};

fn main() {
    let mut args = std::env::args().skip(1);
    let addr: SocketAddr = args
        .next()
        .and_then(|a| a.parse().ok())
        .expect("usage: foxglove_viewers HOST:PORT N");
    let viewers: usize = args.next().and_then(|n| n.parse().ok()).unwrap_or(4);
    let watch = args
        .next()
        .and_then(|s| s.parse().ok())
        .map(Duration::from_secs_f64);
    let threads: Vec<_> = (0..viewers)
        .map(|i| {
            std::thread::spawn(move || {
                let mut viewer = Viewer::connect(addr, Duration::from_millis(500))
                    .unwrap_or_else(|e| panic!("viewer {i}: no server on {addr}: {e}"));
                let connected = Instant::now();
                let (mut first, mut first_frame, mut messages, mut bytes) =
                    (None, None, 0u64, 0u64);
                while watch.is_none_or(|w| connected.elapsed() < w) {
                    match viewer.hear() {
                        Ok(Some(Heard::Advertise(channels))) => {
                            let ids: Vec<u64> = channels.iter().map(|c| c.id).collect();
                            if viewer.subscribe(&ids).is_err() {
                                break;
                            }
                        }
                        Ok(Some(Heard::Message { topic, data, .. })) => {
                            first.get_or_insert_with(|| connected.elapsed());
                            if topic.ends_with("/colour") {
                                first_frame.get_or_insert_with(|| connected.elapsed());
                            }
                            messages += 1;
                            bytes += data.len() as u64;
                        }
                        Ok(_) => {}
                        Err(_) => break,
                    }
                }
                let ms = |d: Option<Duration>| {
                    d.map_or("never".to_string(), |d| {
                        format!("{:.0} ms", d.as_secs_f64() * 1e3)
                    })
                };
                println!(
                    "viewer {i}: first message {}, first camera frame {} after connecting; \
                     {messages} messages, {:.1} MB",
                    ms(first),
                    ms(first_frame),
                    bytes as f64 / 1e6
                );
            })
        })
        .collect();
    for thread in threads {
        let _ = thread.join();
    }
}
