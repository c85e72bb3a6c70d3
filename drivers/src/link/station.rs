//! A GELLO station's end of the link: reads the leaders at a fixed rate on its own thread and
//! streams the samples to the console over a WebSocket, answering pings and timing each
//! sample's acknowledgement (the round trip). A lost connection is retried; a refusal (wrong
//! token) ends the station with the console's reason.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use tokio::sync::mpsc;
use tokio_tungstenite::tungstenite::Message;
use vader_core::hal::Leader;
use vader_core::teleop::LeaderSample;

use super::Role;
use super::message::{ConsoleMessage, StationMessage};
use crate::pace::Pacer;

/// Round trips kept (for the percentiles).
const RTT_KEEP: usize = 100_000;
/// Samples awaiting their acknowledgement, at most.
const PENDING_KEEP: usize = 256;

/// The station's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct StationConfig {
    /// The console's address, `ws://host:port`.
    pub url: String,
    /// The console's token.
    pub token: String,
    /// This station's name.
    pub name: String,
    /// Leader reads per second (GELLO: 40 or more).
    pub rate_hz: f64,
    /// Whether to ask for control (else only watch).
    pub control: bool,
    /// Wait between connection attempts.
    pub retry: Duration,
}

/// What the station has done so far.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StationStats {
    /// Samples read from the leaders.
    pub read: u64,
    /// Leader reads that failed.
    pub read_errors: u64,
    /// Samples sent.
    pub sent: u64,
    /// Samples acknowledged.
    pub acked: u64,
    /// Messages the console rejected.
    pub rejected: u64,
    /// Connections made.
    pub connects: u32,
    /// The role of the current connection.
    pub role: Option<Role>,
    /// Sample-to-acknowledgement round trips, oldest first.
    pub rtts: Vec<Duration>,
    /// The latest problem, in words.
    pub last_problem: Option<String>,
}

/// Why a station did not start, or how it ended.
#[derive(Debug, thiserror::Error)]
pub enum StationError {
    /// The leader read rate is not one a station can keep.
    #[error("rate {0} Hz is outside (0, 1000]")]
    Rate(f64),
    /// One of its threads (or its runtime) could not be started.
    #[error("cannot start the station's {part}: {source}")]
    Start {
        /// Which: `leader thread`, `thread` or `runtime`.
        part: &'static str,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
    /// The console turned the station away (a wrong token, a full room), in its own words.
    #[error("the console refused the station: {0}")]
    Refused(String),
    /// The streaming thread panicked.
    #[error("the station thread panicked")]
    Panicked,
}

/// A running station; [`Station::stop`] ends it.
pub struct Station {
    stop: Arc<AtomicBool>,
    stats: Arc<Mutex<StationStats>>,
    thread: Option<JoinHandle<Result<(), StationError>>>,
}

fn lock(stats: &Mutex<StationStats>) -> MutexGuard<'_, StationStats> {
    stats.lock().unwrap_or_else(PoisonError::into_inner)
}

impl Station {
    /// Starts reading `leader` and streaming to the console.
    pub fn spawn(config: StationConfig, leader: Box<dyn Leader>) -> Result<Station, StationError> {
        if !(config.rate_hz.is_finite() && config.rate_hz > 0.0 && config.rate_hz <= 1000.0) {
            return Err(StationError::Rate(config.rate_hz));
        }
        let stop = Arc::new(AtomicBool::new(false));
        let stats = Arc::new(Mutex::new(StationStats::default()));
        let (samples, received) = mpsc::channel(8);
        spawn_reader(leader, config.rate_hz, samples, stop.clone(), stats.clone())?;
        let (stopping, counting) = (stop.clone(), stats.clone());
        let thread = std::thread::Builder::new()
            .name("gello station".into())
            .spawn(move || {
                let runtime = tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                    .map_err(|source| StationError::Start {
                        part: "runtime",
                        source,
                    })?;
                runtime.block_on(stream(config, received, stopping, counting))
            })
            .map_err(|source| StationError::Start {
                part: "thread",
                source,
            })?;
        Ok(Station {
            stop,
            stats,
            thread: Some(thread),
        })
    }

    /// What it has done so far.
    pub fn stats(&self) -> StationStats {
        lock(&self.stats).clone()
    }

    /// Whether it has ended (refused, or its leader gone).
    pub fn finished(&self) -> bool {
        self.thread.as_ref().is_none_or(JoinHandle::is_finished)
    }

    /// Stops streaming and closes the connection; `Err` if it had ended with an error.
    pub fn stop(mut self) -> Result<(), StationError> {
        self.stop.store(true, Ordering::SeqCst);
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(StationError::Panicked),
            None => Ok(()),
        }
    }
}

impl Drop for Station {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Reads the leaders every `1 / rate_hz` s and hands the samples to the streamer (dropping
/// one if the streamer is behind: the newest reading is the one that matters).
fn spawn_reader(
    mut leader: Box<dyn Leader>,
    rate_hz: f64,
    samples: mpsc::Sender<LeaderSample>,
    stop: Arc<AtomicBool>,
    stats: Arc<Mutex<StationStats>>,
) -> Result<(), StationError> {
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    std::thread::Builder::new()
        .name("gello leader".into())
        .spawn(move || {
            let start = Instant::now();
            let mut pacer = Pacer::new(period);
            let mut seq = 0u64;
            while !stop.load(Ordering::SeqCst) {
                match leader.read() {
                    Ok(reading) => {
                        seq += 1;
                        lock(&stats).read += 1;
                        let sample = LeaderSample {
                            seq,
                            stamp: start.elapsed().as_secs_f64(),
                            arms: reading.arms,
                            triggers: reading.triggers,
                        };
                        if let Err(mpsc::error::TrySendError::Closed(_)) = samples.try_send(sample)
                        {
                            return;
                        }
                    }
                    Err(e) => {
                        let mut s = lock(&stats);
                        s.read_errors += 1;
                        s.last_problem = Some(format!("{}: {e}", leader.name()));
                    }
                }
                pacer.wait();
            }
        })
        .map_err(|source| StationError::Start {
            part: "leader thread",
            source,
        })?;
    Ok(())
}

fn text(message: &StationMessage) -> Message {
    Message::text(serde_json::to_string(message).expect("station messages serialise"))
}

/// Connects, says hello and streams until stopped; reconnects after a drop.
async fn stream(
    config: StationConfig,
    mut samples: mpsc::Receiver<LeaderSample>,
    stop: Arc<AtomicBool>,
    stats: Arc<Mutex<StationStats>>,
) -> Result<(), StationError> {
    let problem = |text: String| lock(&stats).last_problem = Some(text);
    while !stop.load(Ordering::SeqCst) {
        let connected = tokio::time::timeout(
            Duration::from_secs(2),
            // Nagle off: a sample waiting for the previous one's TCP ack would add up to 40 ms.
            tokio_tungstenite::connect_async_with_config(config.url.as_str(), None, true),
        )
        .await;
        let mut socket = match connected {
            Ok(Ok((socket, _))) => socket,
            Ok(Err(e)) => {
                problem(format!("cannot connect to {}: {e}", config.url));
                tokio::time::sleep(config.retry).await;
                continue;
            }
            Err(_) => {
                problem(format!("{}: no answer", config.url));
                continue;
            }
        };
        let hello = StationMessage::Hello {
            token: config.token.clone(),
            station: config.name.clone(),
            control: config.control,
        };
        if socket.send(text(&hello)).await.is_err() {
            continue;
        }
        let role = match tokio::time::timeout(Duration::from_secs(3), socket.next()).await {
            Ok(Some(Ok(Message::Text(reply)))) => match serde_json::from_str(&reply) {
                Ok(ConsoleMessage::Welcome { role, .. }) => role,
                Ok(ConsoleMessage::Refused { reason }) => {
                    problem(format!("refused: {reason}"));
                    return Err(StationError::Refused(reason));
                }
                other => {
                    problem(format!("unexpected answer to hello: {other:?}"));
                    continue;
                }
            },
            _ => {
                problem("no welcome from the console".into());
                continue;
            }
        };
        {
            let mut s = lock(&stats);
            s.connects += 1;
            s.role = Some(role);
        }
        // Samples read before this connection are old news.
        while samples.try_recv().is_ok() {}
        let mut pending: VecDeque<(u64, Instant)> = VecDeque::new();
        let mut poll = tokio::time::interval(Duration::from_millis(20));
        loop {
            tokio::select! {
                sample = samples.recv() => {
                    let Some(sample) = sample else { return Ok(()) };
                    if role != Role::Control {
                        continue;
                    }
                    pending.push_back((sample.seq, Instant::now()));
                    if pending.len() > PENDING_KEEP {
                        pending.pop_front();
                    }
                    if socket.send(text(&StationMessage::Sample { sample })).await.is_err() {
                        break;
                    }
                    lock(&stats).sent += 1;
                }
                incoming = socket.next() => {
                    let reply = match incoming {
                        Some(Ok(Message::Text(reply))) => reply,
                        Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                        Some(Ok(_)) => continue,
                    };
                    match serde_json::from_str(&reply) {
                        Ok(ConsoleMessage::Ack { seq }) => {
                            while let Some((sent, at)) = pending.pop_front() {
                                if sent == seq {
                                    let mut s = lock(&stats);
                                    s.acked += 1;
                                    s.rtts.push(at.elapsed());
                                    if s.rtts.len() > RTT_KEEP {
                                        s.rtts.drain(..RTT_KEEP / 10);
                                    }
                                    break;
                                }
                            }
                        }
                        Ok(ConsoleMessage::Ping { id }) => {
                            if socket.send(text(&StationMessage::Pong { id })).await.is_err() {
                                break;
                            }
                        }
                        Ok(ConsoleMessage::Rejected { reason }) => {
                            let mut s = lock(&stats);
                            s.rejected += 1;
                            s.last_problem = Some(format!("rejected: {reason}"));
                        }
                        Ok(other) => problem(format!("unexpected message: {other:?}")),
                        Err(e) => problem(format!("unreadable message from the console: {e}")),
                    }
                }
                _ = poll.tick() => {
                    if stop.load(Ordering::SeqCst) {
                        let _ = socket.close(None).await;
                        return Ok(());
                    }
                }
            }
        }
        lock(&stats).role = None;
        problem(format!(
            "lost the connection to {}; reconnecting",
            config.url
        ));
        tokio::time::sleep(config.retry).await;
    }
    Ok(())
}
