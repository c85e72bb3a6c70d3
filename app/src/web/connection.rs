//! One browser's connection: the request is a file of the client or the WebSocket; the socket's
//! token decides the browser's rights (a wrong one gets a 401 and nothing else); then the
//! browser is sent its catch-up, and from then on its queue, while what it says goes to the
//! hub. However the link ends, the hub hears the browser left.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use std::collections::VecDeque;

use futures_util::{FutureExt, SinkExt, StreamExt};
use tokio::net::TcpStream;
use tokio::sync::mpsc::error::TryRecvError;
use tokio::sync::{mpsc, watch};
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::protocol::frame::CloseFrame;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::{self, Message};
use vader_ui::remote::SOCKET_PATH;

use super::Tokens;
use super::http::{self, ClientFiles};
use super::hub::{BrowserId, Hub, QUEUE};

/// The largest message read off a browser's socket, bytes; past it the socket is closed (the
/// hub refuses, without closing, anything over `MAX_CLIENT_MESSAGE` below it).
pub const MAX_SOCKET_MESSAGE: usize = 1024 * 1024;

/// What every connection shares.
pub struct Shared {
    /// The browsers' hub.
    pub hub: Arc<Mutex<Hub>>,
    /// The client's files.
    pub files: ClientFiles,
    /// The tokens.
    pub tokens: Tokens,
}

/// Serves one connection from `peer` until it ends or `shutdown` turns true.
pub async fn serve(
    stream: TcpStream,
    peer: SocketAddr,
    shared: Arc<Shared>,
    mut shutdown: watch::Receiver<bool>,
) {
    // Commands and their replies are small messages: sent at once, not held back to be
    // coalesced (Nagle's algorithm with delayed ACKs costs ~40 ms a round trip).
    if let Err(e) = stream.set_nodelay(true) {
        tracing::debug!("web: {peer}: {e}");
    }
    let head = match http::peek_head(&stream).await {
        Ok(head) => head,
        Err(e) => {
            tracing::debug!("web: {peer}: {e}");
            return;
        }
    };
    if head.path != SOCKET_PATH {
        if let Err(e) = http::serve_file(stream, &head, &shared.files).await {
            tracing::debug!("web: {peer}: {e}");
        }
        return;
    }
    let presented = http::query_value(&head.query, "token").unwrap_or("");
    let Some(rights) = shared.tokens.rights(presented) else {
        tracing::warn!("web: {peer} presented a wrong token: refused");
        let _ = http::refuse(
            stream,
            &head,
            "401 Unauthorized",
            "a wrong or missing token",
        )
        .await;
        return;
    };
    let config = WebSocketConfig::default()
        .max_message_size(Some(MAX_SOCKET_MESSAGE))
        .max_frame_size(Some(MAX_SOCKET_MESSAGE));
    let mut socket = match tokio_tungstenite::accept_async_with_config(stream, Some(config)).await {
        Ok(socket) => socket,
        Err(e) => {
            tracing::debug!("web: {peer}: no WebSocket: {e}");
            return;
        }
    };
    let (queue, mut queued) = mpsc::channel(QUEUE);
    let joined = lock(&shared.hub).join(rights, peer, queue);
    let (id, catch_up) = match joined {
        Ok(joined) => joined,
        Err(refusal) => {
            let _ = socket
                .close(Some(close(CloseCode::Again, &refusal.to_string())))
                .await;
            return;
        }
    };
    let name = lock(&shared.hub).name(id).unwrap_or_default().to_string();
    tracing::info!("web: {name} connected ({rights:?})");
    let (mut sink, mut incoming) = socket.split();
    for bytes in catch_up.first {
        if let Err(e) = sink.send(Message::Binary(bytes)).await {
            lock(&shared.hub).leave(id, &format!("the link failed: {e}"));
            return;
        }
    }
    let mut background = VecDeque::from(catch_up.background);
    let end = loop {
        // A recorded session's parts go while nothing else waits: what the browser says is
        // read, and what the hub queued for it (the pixels it asked for) sent, first.
        if let Some(part) = background.front().cloned() {
            if *shutdown.borrow() {
                break closing();
            }
            if let Some(read) = incoming.next().now_or_never() {
                if let Some(end) = on_read(read, id, &shared) {
                    break end;
                }
                continue;
            }
            match queued.try_recv() {
                Ok(message) => {
                    if let Err(e) = sink.send(message).await {
                        break failed(&e);
                    }
                }
                Err(TryRecvError::Empty) => {
                    if let Err(e) = sink.send(Message::Binary(part)).await {
                        break failed(&e);
                    }
                    background.pop_front();
                }
                Err(TryRecvError::Disconnected) => break behind(),
            }
            continue;
        }
        tokio::select! {
            next = queued.recv() => match next {
                Some(message) => {
                    if let Err(e) = sink.send(message).await {
                        break failed(&e);
                    }
                }
                None => break behind(),
            },
            read = incoming.next() => {
                if let Some(end) = on_read(read, id, &shared) {
                    break end;
                }
            }
            _ = shutdown.changed() => break closing(),
        }
    };
    let End { why, goodbye } = end;
    lock(&shared.hub).leave(id, &why);
    tracing::info!("web: {name} left: {why}");
    if let Some(frame) = goodbye {
        let _ = sink.send(Message::Close(Some(frame))).await;
    }
}

/// Why a connection ends, and what the browser is told.
struct End {
    why: String,
    goodbye: Option<CloseFrame>,
}

fn failed(e: &tungstenite::Error) -> End {
    End {
        why: format!("the link failed: {e}"),
        goodbye: None,
    }
}

/// The server is stopping.
fn closing() -> End {
    End {
        why: "the robot's console closed".into(),
        goodbye: Some(close(CloseCode::Away, "the robot's console closed")),
    }
}

/// The hub let the browser go: its queue overflowed.
fn behind() -> End {
    End {
        why: "it fell too far behind".into(),
        goodbye: Some(close(CloseCode::Policy, "too far behind: reload the page")),
    }
}

/// Hands what the browser sent to the hub; how the connection ends, if it does.
fn on_read(
    read: Option<Result<Message, tungstenite::Error>>,
    id: BrowserId,
    shared: &Shared,
) -> Option<End> {
    match read {
        Some(Ok(Message::Text(text))) => {
            lock(&shared.hub).handle(id, text.as_str(), Instant::now());
            None
        }
        Some(Ok(Message::Binary(bytes))) => {
            lock(&shared.hub).refuse_binary(id, bytes.len());
            None
        }
        Some(Ok(Message::Close(_))) | None => Some(End {
            why: "it closed the link".into(),
            goodbye: None,
        }),
        Some(Ok(_)) => None,
        Some(Err(tungstenite::Error::Capacity(e))) => Some(End {
            why: format!("it sent too much: {e}"),
            goodbye: Some(close(CloseCode::Size, &format!("{e}"))),
        }),
        Some(Err(e)) => Some(failed(&e)),
    }
}

fn close(code: CloseCode, reason: &str) -> CloseFrame {
    CloseFrame {
        code,
        reason: reason.to_string().into(),
    }
}

/// The hub, even if a thread panicked holding it (its state is whole between calls).
pub fn lock(hub: &Mutex<Hub>) -> std::sync::MutexGuard<'_, Hub> {
    hub.lock().unwrap_or_else(PoisonError::into_inner)
}
