//! One browser's connection: the request is a file of the client or the WebSocket; the socket's
//! token decides the browser's rights (a wrong one gets a 401 and nothing else); then the
//! browser is sent its catch-up, and from then on its queue, while what it says goes to the
//! hub. However the link ends, the hub hears the browser left.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use futures_util::{SinkExt, StreamExt};
use tokio::net::TcpStream;
use tokio::sync::{mpsc, watch};
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::protocol::frame::CloseFrame;
use tokio_tungstenite::tungstenite::protocol::frame::coding::CloseCode;
use tokio_tungstenite::tungstenite::{self, Message};
use vader_ui::remote::SOCKET_PATH;

use super::Tokens;
use super::http::{self, ClientFiles};
use super::hub::{Hub, QUEUE};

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
    let mut why = "it closed the link".to_string();
    let mut goodbye = None;
    for bytes in catch_up {
        if let Err(e) = sink.send(Message::Binary(bytes)).await {
            why = format!("the link failed: {e}");
            lock(&shared.hub).leave(id, &why);
            return;
        }
    }
    loop {
        tokio::select! {
            next = queued.recv() => match next {
                Some(message) => {
                    if let Err(e) = sink.send(message).await {
                        why = format!("the link failed: {e}");
                        break;
                    }
                }
                None => {
                    why = "it fell too far behind".into();
                    goodbye = Some(close(CloseCode::Policy, "too far behind: reload the page"));
                    break;
                }
            },
            read = incoming.next() => match read {
                Some(Ok(Message::Text(text))) => {
                    lock(&shared.hub).handle(id, text.as_str(), Instant::now());
                }
                Some(Ok(Message::Binary(bytes))) => {
                    lock(&shared.hub).refuse_binary(id, bytes.len());
                }
                Some(Ok(Message::Close(_))) | None => break,
                Some(Ok(_)) => {}
                Some(Err(tungstenite::Error::Capacity(e))) => {
                    why = format!("it sent too much: {e}");
                    goodbye = Some(close(CloseCode::Size, &format!("{e}")));
                    break;
                }
                Some(Err(e)) => {
                    why = format!("the link failed: {e}");
                    break;
                }
            },
            _ = shutdown.changed() => {
                why = "the robot's console closed".into();
                goodbye = Some(close(CloseCode::Away, "the robot's console closed"));
                break;
            }
        }
    }
    lock(&shared.hub).leave(id, &why);
    tracing::info!("web: {name} left: {why}");
    if let Some(frame) = goodbye {
        let _ = sink.send(Message::Close(Some(frame))).await;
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
