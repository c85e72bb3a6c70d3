//! The console's end of the GELLO link: a WebSocket server (tokio + tungstenite) on its own
//! runtime thread. A station gets in with the token; the first to ask for control has it, the
//! others watch until it leaves. The controller's samples are checked, acknowledged and kept
//! as the latest; a ping every [`PING_PERIOD`] measures the round trip.

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use futures_util::{SinkExt, StreamExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;
use tokio_tungstenite::tungstenite::Message;
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use vader_core::teleop::LeaderSample;

use super::message::{ConsoleMessage, StationMessage, check_sample};
use super::{LinkStatus, Role, StationInfo};
use crate::pace::percentile;

/// How often the controlling station is pinged.
pub const PING_PERIOD: Duration = Duration::from_millis(250);
/// How long a connection has, from its first byte, to finish the WebSocket handshake and say
/// hello with the token; then it is closed.
pub const HELLO_TIMEOUT: Duration = Duration::from_secs(3);
/// Connections waiting for their hello, at most: beyond, new ones are closed at once (a flood
/// of silent connections costs the console no more than this many sockets for
/// [`HELLO_TIMEOUT`]).
pub const MAX_PENDING: usize = 32;
/// Messages an admitted station may have rejected in a row before it is disconnected (a
/// station with the token that sends only garbage is broken or hostile either way).
pub const MAX_REJECTED_IN_A_ROW: usize = 16;
/// The largest message a station may send, bytes.
pub const MAX_MESSAGE: usize = 64 * 1024;
/// Stations connected at once, at most (the rest are refused).
pub const MAX_STATIONS: usize = 8;
/// Round trips kept for the statistics.
const RTT_WINDOW: usize = 200;

/// The server's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// Where to listen (loopback unless the operator configures otherwise).
    pub listen: SocketAddr,
    /// The token a station must present.
    pub token: String,
    /// The rig's arm count (samples must have as many).
    pub arms: usize,
}

#[derive(Default)]
struct State {
    status: LinkStatus,
    latest: Option<(LeaderSample, Instant)>,
    controller: Option<u64>,
    rtts: VecDeque<Duration>,
    next_connection: u64,
    /// Connections that have not said hello yet.
    pending: usize,
}

struct Shared {
    config: LinkConfig,
    state: Mutex<State>,
}

impl Shared {
    fn state(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn problem(&self, text: String) {
        tracing::warn!("gello link: {text}");
        self.state().status.last_problem = Some(text);
    }
}

/// Why the link server did not start.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// Its thread or its runtime could not be started.
    #[error("gello link: cannot start its {part}: {source}")]
    Start {
        /// Which: `thread` or `runtime`.
        part: &'static str,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
    /// The address could not be listened on.
    #[error("gello link: cannot listen on {addr}: {source}")]
    Listen {
        /// The address asked for (`LinkConfig::listen`).
        addr: SocketAddr,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
}

/// A running link server; stops when dropped (stations see the connection close).
pub struct LinkServer {
    addr: SocketAddr,
    shared: Arc<Shared>,
    shutdown: watch::Sender<bool>,
    thread: Option<JoinHandle<()>>,
}

impl LinkServer {
    /// Binds and starts serving.
    pub fn start(config: LinkConfig) -> Result<LinkServer, LinkError> {
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|source| LinkError::Start {
                part: "runtime",
                source,
            })?;
        let bind = |source| LinkError::Listen {
            addr: config.listen,
            source,
        };
        let listener = runtime
            .block_on(TcpListener::bind(config.listen))
            .map_err(bind)?;
        let addr = listener.local_addr().map_err(bind)?;
        let shared = Arc::new(Shared {
            config,
            state: Mutex::new(State::default()),
        });
        let (shutdown, stopped) = watch::channel(false);
        let serving = shared.clone();
        let thread = std::thread::Builder::new()
            .name("gello link".into())
            .spawn(move || runtime.block_on(accept(listener, serving, stopped)))
            .map_err(|source| LinkError::Start {
                part: "thread",
                source,
            })?;
        Ok(LinkServer {
            addr,
            shared,
            shutdown,
            thread: Some(thread),
        })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The controller's latest sample and when it arrived.
    pub fn latest(&self) -> Option<(LeaderSample, Instant)> {
        self.shared.state().latest.clone()
    }

    /// The link's state now.
    pub fn status(&self) -> LinkStatus {
        self.shared.state().status.clone()
    }
}

impl Drop for LinkServer {
    fn drop(&mut self) {
        let _ = self.shutdown.send(true);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

async fn accept(listener: TcpListener, shared: Arc<Shared>, mut stopped: watch::Receiver<bool>) {
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, peer)) => {
                    let admitted = {
                        let mut state = shared.state();
                        let room = state.pending < MAX_PENDING;
                        state.pending += room as usize;
                        room
                    };
                    if !admitted {
                        shared.problem(format!(
                            "{peer}: {MAX_PENDING} connections are waiting for their hello already"
                        ));
                        shared.state().status.refused += 1;
                        drop(stream);
                        continue;
                    }
                    let _ = stream.set_nodelay(true);
                    tokio::spawn(connection(stream, peer, shared.clone(), stopped.clone()));
                }
                Err(e) => shared.problem(format!("accept: {e}")),
            },
            _ = stopped.changed() => return,
        }
    }
}

fn send_text(message: &ConsoleMessage) -> Message {
    Message::text(serde_json::to_string(message).expect("console messages serialise"))
}

async fn connection(
    stream: TcpStream,
    peer: SocketAddr,
    shared: Arc<Shared>,
    mut stopped: watch::Receiver<bool>,
) {
    // A sample is a few hundred bytes: anything much larger is not a station's.
    let config = WebSocketConfig::default()
        .max_message_size(Some(MAX_MESSAGE))
        .max_frame_size(Some(MAX_MESSAGE));
    let deadline = tokio::time::Instant::now() + HELLO_TIMEOUT;
    let handshake = tokio_tungstenite::accept_async_with_config(stream, Some(config));
    let Ok(Ok(mut socket)) = tokio::time::timeout_at(deadline, handshake).await else {
        shared.state().pending -= 1;
        shared.state().status.refused += 1;
        shared.problem(format!("{peer}: no WebSocket handshake"));
        return;
    };
    // Hello first, in time, with the right token.
    let hello = tokio::time::timeout_at(deadline, socket.next()).await;
    shared.state().pending -= 1;
    let admitted = match hello {
        Ok(Some(Ok(Message::Text(text)))) => match serde_json::from_str(&text) {
            Ok(StationMessage::Hello {
                token,
                station,
                control,
            }) if same_token(&token, &shared.config.token) => Ok((station, control)),
            Ok(StationMessage::Hello { station, .. }) => {
                Err(format!("{station} at {peer}: wrong token"))
            }
            _ => Err(format!("{peer}: the first message must be hello")),
        },
        _ => Err(format!("{peer}: no hello within {HELLO_TIMEOUT:?}")),
    };
    let full = shared.state().status.stations.len() >= MAX_STATIONS;
    let admitted = admitted.and_then(|hello| match full {
        true => Err(format!(
            "{peer}: {MAX_STATIONS} stations are connected already"
        )),
        false => Ok(hello),
    });
    let (name, wants_control) = match admitted {
        Ok(admitted) => admitted,
        Err(reason) => {
            refuse(&mut socket, &shared, reason).await;
            return;
        }
    };
    let id = {
        let mut state = shared.state();
        state.next_connection += 1;
        let id = state.next_connection;
        let role = if wants_control && state.controller.is_none() {
            state.controller = Some(id);
            Role::Control
        } else {
            Role::Watch
        };
        state.status.stations.push(StationInfo {
            connection: id,
            name: name.clone(),
            peer,
            role,
        });
        id
    };
    let role = role_of(&shared, id);
    let controller = shared.state().status.controller().map(str::to_string);
    tracing::info!("gello link: {name} at {peer} connected ({role:?})");
    if socket
        .send(send_text(&ConsoleMessage::Welcome { role, controller }))
        .await
        .is_err()
    {
        leave(&shared, id, &name);
        return;
    }
    let mut ping = tokio::time::interval(PING_PERIOD);
    let mut ping_id = 0u64;
    let mut ping_sent: Option<(u64, Instant)> = None;
    let mut last_seq: Option<u64> = None;
    let mut rejected_in_a_row = 0;
    loop {
        tokio::select! {
            incoming = socket.next() => {
                let reply = match incoming {
                    Some(Ok(Message::Text(text))) => match serde_json::from_str::<StationMessage>(&text) {
                        Ok(StationMessage::Sample { sample }) => {
                            take_sample(&shared, id, sample, &mut last_seq)
                        }
                        Ok(StationMessage::Pong { id: pong }) => {
                            if let Some((_, at)) = ping_sent.take_if(|(sent, _)| *sent == pong) {
                                record_rtt(&shared, at.elapsed());
                            }
                            None
                        }
                        Ok(StationMessage::Hello { .. }) => Some(reject(&shared, "hello twice".into())),
                        Err(e) => Some(reject(&shared, format!("{name}: unreadable message: {e}"))),
                    },
                    Some(Ok(Message::Binary(_))) => {
                        Some(reject(&shared, format!("{name}: a binary frame")))
                    }
                    // Transport-level frames; the socket answers pings itself.
                    Some(Ok(Message::Ping(_) | Message::Pong(_) | Message::Frame(_))) => continue,
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                };
                let refused = matches!(reply, Some(ConsoleMessage::Rejected { .. }));
                rejected_in_a_row = if refused { rejected_in_a_row + 1 } else { 0 };
                if rejected_in_a_row >= MAX_REJECTED_IN_A_ROW {
                    let reason = format!("{name}: {MAX_REJECTED_IN_A_ROW} messages rejected in a row");
                    refuse(&mut socket, &shared, reason).await;
                    break;
                }
                if let Some(reply) = reply
                    && socket.send(send_text(&reply)).await.is_err()
                {
                    break;
                }
            }
            _ = ping.tick() => {
                if role == Role::Control {
                    ping_id += 1;
                    ping_sent = Some((ping_id, Instant::now()));
                    if socket.send(send_text(&ConsoleMessage::Ping { id: ping_id })).await.is_err() {
                        break;
                    }
                }
            }
            _ = stopped.changed() => {
                let _ = socket.close(None).await;
                break;
            }
        }
    }
    leave(&shared, id, &name);
}

/// Compares tokens in time that does not depend on where they differ (`subtle`; only the
/// length is not hidden).
fn same_token(given: &str, expected: &str) -> bool {
    use subtle::ConstantTimeEq;
    bool::from(given.as_bytes().ct_eq(expected.as_bytes()))
}

async fn refuse(
    socket: &mut tokio_tungstenite::WebSocketStream<TcpStream>,
    shared: &Shared,
    reason: String,
) {
    shared.problem(format!("refused {reason}"));
    shared.state().status.refused += 1;
    let _ = socket
        .send(send_text(&ConsoleMessage::Refused { reason }))
        .await;
    let _ = socket.close(None).await;
}

fn reject(shared: &Shared, reason: String) -> ConsoleMessage {
    shared.state().status.rejected += 1;
    shared.problem(reason.clone());
    ConsoleMessage::Rejected { reason }
}

fn role_of(shared: &Shared, id: u64) -> Role {
    if shared.state().controller == Some(id) {
        Role::Control
    } else {
        Role::Watch
    }
}

fn take_sample(
    shared: &Shared,
    id: u64,
    sample: LeaderSample,
    last_seq: &mut Option<u64>,
) -> Option<ConsoleMessage> {
    if role_of(shared, id) != Role::Control {
        return Some(reject(
            shared,
            "this station only watches: another has control".into(),
        ));
    }
    if let Err(why) = check_sample(&sample, shared.config.arms) {
        return Some(reject(shared, why.to_string()));
    }
    if last_seq.is_some_and(|last| sample.seq <= last) {
        return Some(reject(
            shared,
            format!("sample {} arrived after a later one", sample.seq),
        ));
    }
    *last_seq = Some(sample.seq);
    let seq = sample.seq;
    let mut state = shared.state();
    state.latest = Some((sample, Instant::now()));
    state.status.samples += 1;
    Some(ConsoleMessage::Ack { seq })
}

fn record_rtt(shared: &Shared, rtt: Duration) {
    let mut state = shared.state();
    state.rtts.push_back(rtt);
    if state.rtts.len() > RTT_WINDOW {
        state.rtts.pop_front();
    }
    let mut sorted: Vec<Duration> = state.rtts.iter().copied().collect();
    sorted.sort_unstable();
    state.status.rtt = Some(rtt);
    state.status.rtt_median = percentile(&sorted, 0.5);
}

/// Forgets a station. Control is not handed to a watcher: the next station to connect and
/// ask has it (the one that dropped, reconnecting, in the usual case).
fn leave(shared: &Shared, id: u64, name: &str) {
    let mut state = shared.state();
    if state.controller == Some(id) {
        state.controller = None;
        tracing::info!("gello link: {name} (in control) left; the arms hold");
    }
    state.status.stations.retain(|s| s.connection != id);
}
