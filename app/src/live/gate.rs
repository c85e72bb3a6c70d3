//! The door between viewers and the SDK's server: every viewer connects here, and the gate
//! relays its WebSocket to the SDK's server, which listens on loopback only.
//!
//! Written here because the SDK has no way to drop a client: it answers a message that is not of
//! Foxglove's protocol with an error status and keeps the connection for ever, and it admits any
//! number of viewers. The gate reads each viewer's messages with the SDK's own parser
//! ([`ClientMessage`]) and closes the connection (after an error status saying why) on the first
//! one that does not parse; it admits at most [`MAX_VIEWERS`]; it bounds what a viewer may send
//! ([`MAX_VIEWER_MESSAGE`]) and how long its handshake may take.
//!
//! The relay keeps the SDK's guarantee that a slow viewer cannot slow the pipeline: the gate reads
//! from the SDK only as fast as it can write to the viewer, so the SDK's queue for that viewer
//! fills and sheds its oldest messages as it would without the gate. Messages pass through whole
//! (the same frames, one extra loopback hop).

use std::io;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use foxglove::websocket::ws_protocol::client::ClientMessage;
use foxglove::websocket::ws_protocol::server::Status;
use futures_util::{SinkExt, StreamExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::runtime::Handle;
use tokio::sync::watch;
use tokio::task::JoinSet;
use tokio_tungstenite::WebSocketStream;
use tokio_tungstenite::tungstenite;
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{HeaderValue, StatusCode};
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::protocol::frame::CloseFrame;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::{ClientRequestBuilder, Message};

/// Viewers served at once; the next is refused (HTTP 503) until one leaves. Each viewer costs
/// the robot's computer a copy of every message it subscribes to.
pub const MAX_VIEWERS: usize = 16;

/// The largest message a viewer may send, bytes: a subscription to every channel is a few
/// kilobytes, and a viewer has nothing else to say.
pub const MAX_VIEWER_MESSAGE: usize = 64 * 1024;

/// How long a viewer has to finish its WebSocket handshake.
const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);

/// How long stopping waits to tell each viewer goodbye; a viewer that stopped reading is then
/// left to its TCP timeout.
const GOODBYE_TIMEOUT: Duration = Duration::from_millis(500);

/// A viewer's or the SDK's sending half.
type Sink = futures_util::stream::SplitSink<WebSocketStream<TcpStream>, Message>;

/// A viewer's or the SDK's receiving half.
type Stream = futures_util::stream::SplitStream<WebSocketStream<TcpStream>>;

/// Foxglove's subprotocols, newest first, as the SDK prefers them.
const SUBPROTOCOLS: [&str; 2] = ["foxglove.sdk.v1.1", "foxglove.sdk.v1"];

/// The running gate; dropping it closes every viewer's connection and stops listening.
pub struct Gate {
    addr: SocketAddr,
    shutdown: watch::Sender<bool>,
    /// Hears when the gate's task has said goodbye to every viewer.
    finished: Mutex<std::sync::mpsc::Receiver<()>>,
}

impl Gate {
    /// Listens on `listen` (port 0: any free port) and relays each viewer to the SDK's server on
    /// `inner`, on `runtime`.
    pub fn start(listen: SocketAddr, inner: SocketAddr, runtime: &Handle) -> io::Result<Gate> {
        let listener = std::net::TcpListener::bind(listen)?;
        listener.set_nonblocking(true)?;
        let addr = listener.local_addr()?;
        let listener = {
            let _inside = runtime.enter();
            TcpListener::from_std(listener)?
        };
        let (shutdown, stopped) = watch::channel(false);
        let (done, finished) = std::sync::mpsc::channel();
        runtime.spawn(async move {
            accept(listener, inner, stopped).await;
            let _ = done.send(());
        });
        Ok(Gate {
            addr,
            shutdown,
            finished: Mutex::new(finished),
        })
    }

    /// Where viewers connect.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }
}

impl Drop for Gate {
    fn drop(&mut self) {
        let _ = self.shutdown.send(true);
        let finished = self.finished.lock().unwrap_or_else(PoisonError::into_inner);
        let _ = finished.recv_timeout(2 * GOODBYE_TIMEOUT);
    }
}

/// Admits viewers until stopped, then says goodbye to each (for at most [`GOODBYE_TIMEOUT`]).
async fn accept(listener: TcpListener, inner: SocketAddr, mut stopped: watch::Receiver<bool>) {
    let viewers = Arc::new(AtomicUsize::new(0));
    let mut relays = JoinSet::new();
    loop {
        tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, peer)) => {
                    let _ = stream.set_nodelay(true);
                    relays.spawn(viewer(stream, peer, inner, viewers.clone(), stopped.clone()));
                }
                Err(e) => tracing::warn!("live: accept: {e}"),
            },
            Some(_) = relays.join_next(), if !relays.is_empty() => {}
            _ = stopped.changed() => break,
        }
    }
    drop(listener);
    let _ = tokio::time::timeout(GOODBYE_TIMEOUT, relays.join_all()).await;
}

/// Counts a viewer in for as long as it lives.
struct Admitted(Arc<AtomicUsize>);

impl Drop for Admitted {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// One viewer: its handshake, its relay to the SDK, and its end.
async fn viewer(
    stream: TcpStream,
    peer: SocketAddr,
    inner: SocketAddr,
    viewers: Arc<AtomicUsize>,
    stopped: watch::Receiver<bool>,
) {
    let admitted = Admitted(viewers.clone());
    let room = viewers.fetch_add(1, Ordering::SeqCst) < MAX_VIEWERS;
    let (outer, subprotocol) =
        match tokio::time::timeout(HANDSHAKE_TIMEOUT, admit(stream, room)).await {
            Ok(Ok(admitted)) => admitted,
            Ok(Err(e)) => return tracing::info!("live: {peer} refused: {e}"),
            Err(_) => return tracing::info!("live: {peer} refused: no handshake in time"),
        };
    let inner = match connect_inner(inner, subprotocol).await {
        Ok(socket) => socket,
        Err(e) => return tracing::warn!("live: cannot reach the SDK's server for {peer}: {e}"),
    };
    tracing::info!("live: {peer} is watching");
    let (mut to_viewer, mut from_viewer) = outer.split();
    let (mut to_sdk, mut from_sdk) = inner.split();
    let ending = relay(
        (&mut to_viewer, &mut from_viewer),
        (&mut to_sdk, &mut from_sdk),
        stopped,
    )
    .await;
    let goodbye = match ending {
        Ending::Left => None,
        Ending::Stopped => Some(CloseCode::Away),
        Ending::Garbage(reason) => {
            tracing::info!("live: {peer} dropped: {reason}");
            let status = Status::error(format!("vader dropped this connection: {reason}"));
            let told = to_viewer.send(Message::from(&status));
            let _ = tokio::time::timeout(GOODBYE_TIMEOUT, told).await;
            Some(CloseCode::Policy)
        }
    };
    if let Some(code) = goodbye {
        let frame = CloseFrame {
            code,
            reason: "".into(),
        };
        let closed = to_viewer.send(Message::Close(Some(frame)));
        let _ = tokio::time::timeout(GOODBYE_TIMEOUT, closed).await;
    }
    // Hang up on the SDK the way a client does, and read what it still sends until it lets go:
    // dropping the socket at once would have it write its backlog into a closed socket, one
    // logged error a message.
    let _ = to_sdk.send(Message::Close(None)).await;
    let drain = async { while let Some(Ok(_)) = from_sdk.next().await {} };
    let _ = tokio::time::timeout(GOODBYE_TIMEOUT, drain).await;
    drop(admitted);
}

/// The viewer's WebSocket handshake: refused (HTTP 503) when there is no `room`, and (HTTP 400)
/// unless it offers one of Foxglove's subprotocols, the newest of which it is given.
async fn admit(
    stream: TcpStream,
    room: bool,
) -> Result<(WebSocketStream<TcpStream>, &'static str), tungstenite::Error> {
    let mut chosen = None;
    let negotiate = |request: &Request, mut response: Response| {
        if !room {
            let full = format!("{MAX_VIEWERS} viewers are watching already");
            return Err(refusal(StatusCode::SERVICE_UNAVAILABLE, full));
        }
        let offered: Vec<&str> = request
            .headers()
            .get_all("sec-websocket-protocol")
            .iter()
            .flat_map(|h| h.to_str().unwrap_or_default().split(','))
            .map(str::trim)
            .collect();
        let Some(subprotocol) = SUBPROTOCOLS.into_iter().find(|p| offered.contains(p)) else {
            let wanted = format!("offer one of {SUBPROTOCOLS:?}");
            return Err(refusal(StatusCode::BAD_REQUEST, wanted));
        };
        response.headers_mut().insert(
            "sec-websocket-protocol",
            HeaderValue::from_static(subprotocol),
        );
        chosen = Some(subprotocol);
        Ok(response)
    };
    let config = WebSocketConfig::default()
        .max_message_size(Some(MAX_VIEWER_MESSAGE))
        .max_frame_size(Some(MAX_VIEWER_MESSAGE));
    let socket =
        tokio_tungstenite::accept_hdr_async_with_config(stream, negotiate, Some(config)).await?;
    // A handshake that succeeded went through `negotiate`, which chose.
    Ok((socket, chosen.unwrap_or(SUBPROTOCOLS[1])))
}

/// How a relay ended.
enum Ending {
    /// The viewer or the SDK closed the connection.
    Left,
    /// The server is stopping.
    Stopped,
    /// The viewer sent something that is not of the protocol (said why).
    Garbage(String),
}

/// Relays the SDK's messages to the viewer as they are, and the viewer's to the SDK once they
/// parse as Foxglove's client messages, until one side closes, the viewer sends garbage or the
/// server stops.
async fn relay(
    (to_viewer, from_viewer): (&mut Sink, &mut Stream),
    (to_sdk, from_sdk): (&mut Sink, &mut Stream),
    mut stopped: watch::Receiver<bool>,
) -> Ending {
    let downstream = async {
        while let Some(Ok(message)) = from_sdk.next().await {
            let closing = message.is_close();
            if to_viewer.send(message).await.is_err() || closing {
                break;
            }
        }
        Ending::Left
    };
    let upstream = async {
        while let Some(received) = from_viewer.next().await {
            let message = match received {
                Ok(message) => message,
                Err(e) => return Ending::Garbage(format!("not a WebSocket: {e}")),
            };
            match &message {
                Message::Text(_) | Message::Binary(_) => {
                    if let Err(e) = ClientMessage::try_from(&message) {
                        return Ending::Garbage(format!(
                            "not a message of Foxglove's protocol: {e}"
                        ));
                    }
                }
                // The hang-up after the relay tells the SDK.
                Message::Close(_) => return Ending::Left,
                Message::Ping(_) | Message::Pong(_) | Message::Frame(_) => continue,
            }
            if to_sdk.send(message).await.is_err() {
                break;
            }
        }
        Ending::Left
    };
    tokio::select! {
        ending = downstream => ending,
        ending = upstream => ending,
        _ = stopped.changed() => Ending::Stopped,
    }
}

/// An HTTP refusal of a handshake, with its reason as the body.
fn refusal(status: StatusCode, reason: String) -> ErrorResponse {
    let mut response = ErrorResponse::new(Some(reason));
    *response.status_mut() = status;
    response
}

/// The viewer's own connection to the SDK's server, on the subprotocol the viewer was given.
async fn connect_inner(
    inner: SocketAddr,
    subprotocol: &'static str,
) -> Result<WebSocketStream<TcpStream>, tungstenite::Error> {
    let stream = TcpStream::connect(inner).await?;
    let _ = stream.set_nodelay(true);
    let uri = format!("ws://{inner}/")
        .parse()
        .map_err(tungstenite::http::Error::from)?;
    let request = ClientRequestBuilder::new(uri).with_sub_protocol(subprotocol);
    // The SDK's frames are as large as a camera image: no limit on this side.
    let config = WebSocketConfig::default()
        .max_message_size(None)
        .max_frame_size(None);
    let (socket, _) =
        tokio_tungstenite::client_async_with_config(request, stream, Some(config)).await?;
    Ok(socket)
}
