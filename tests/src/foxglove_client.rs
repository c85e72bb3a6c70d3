//! A viewer speaking Foxglove's WebSocket protocol (subprotocol `foxglove.sdk.v1`), as the
//! Foxglove app does, for the live tests and the live benchmark: it reads the server's channel
//! advertisements, subscribes, and decodes the binary message-data frames (opcode 1:
//! subscription id u32, log time u64 ns, the message, little-endian). Written here because the
//! SDK ships a server, not a client.

use std::collections::HashMap;
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::{self, Message, WebSocket};

/// The subprotocol Foxglove's SDK serves.
pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// Why a viewer failed.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// The TCP connection.
    #[error("cannot connect: {0}")]
    Connect(#[from] std::io::Error),
    /// The WebSocket layer.
    #[error("websocket: {0}")]
    Socket(#[from] tungstenite::Error),
    /// A server message that is not the protocol's.
    #[error("not a message of the protocol: {0}")]
    Protocol(String),
}

/// A channel the server advertised.
#[derive(Debug, Clone, PartialEq)]
pub struct Advertised {
    /// Its id.
    pub id: u64,
    /// Its topic.
    pub topic: String,
    /// Its message encoding.
    pub encoding: String,
    /// Its schema's name.
    pub schema_name: String,
}

/// What the server said.
#[derive(Debug, Clone, PartialEq)]
pub enum Heard {
    /// Its name and capabilities.
    ServerInfo(serde_json::Value),
    /// New channels.
    Advertise(Vec<Advertised>),
    /// A status line (level 0 info, 1 warning, 2 error) and its text.
    Status(u64, String),
    /// A message on a subscribed channel.
    Message {
        /// Its topic.
        topic: String,
        /// Its log time, ns.
        log_time: u64,
        /// Its bytes.
        data: Vec<u8>,
    },
    /// Anything else of the protocol (removed channels, time).
    Other(String),
}

/// One viewer.
pub struct Viewer {
    socket: WebSocket<TcpStream>,
    /// Every channel advertised so far, by id.
    pub channels: HashMap<u64, Advertised>,
    subscriptions: HashMap<u32, u64>,
    next_subscription: u32,
}

impl Viewer {
    /// Connects to the server at `addr`, reads waiting at most `read_timeout` each time.
    pub fn connect(addr: SocketAddr, read_timeout: Duration) -> Result<Viewer, ViewerError> {
        let stream = TcpStream::connect(addr)?;
        stream.set_read_timeout(Some(read_timeout))?;
        stream.set_nodelay(true)?;
        let mut request = format!("ws://{addr}").into_client_request()?;
        request.headers_mut().insert(
            "sec-websocket-protocol",
            HeaderValue::from_static(SUBPROTOCOL),
        );
        let (socket, _) = tungstenite::client(request, stream).map_err(|e| match e {
            tungstenite::HandshakeError::Failure(e) => ViewerError::Socket(e),
            tungstenite::HandshakeError::Interrupted(_) => {
                ViewerError::Protocol("the handshake did not finish".into())
            }
        })?;
        Ok(Viewer {
            socket,
            channels: HashMap::new(),
            subscriptions: HashMap::new(),
            next_subscription: 1,
        })
    }

    /// The next thing the server says; `Ok(None)` when nothing came within the read timeout.
    pub fn hear(&mut self) -> Result<Option<Heard>, ViewerError> {
        let message = match self.socket.read() {
            Ok(message) => message,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return Ok(None);
            }
            Err(e) => return Err(e.into()),
        };
        match message {
            Message::Text(text) => self.text(&text).map(Some),
            Message::Binary(bytes) => self.binary(&bytes).map(Some),
            Message::Close(_) => Err(ViewerError::Socket(tungstenite::Error::ConnectionClosed)),
            _ => Ok(Some(Heard::Other("control frame".into()))),
        }
    }

    fn text(&mut self, text: &str) -> Result<Heard, ViewerError> {
        let json: serde_json::Value =
            serde_json::from_str(text).map_err(|e| ViewerError::Protocol(e.to_string()))?;
        let heard = match json["op"].as_str() {
            Some("serverInfo") => Heard::ServerInfo(json),
            Some("advertise") => {
                let channels: Vec<Advertised> = json["channels"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .filter_map(|c| {
                        Some(Advertised {
                            id: c["id"].as_u64()?,
                            topic: c["topic"].as_str()?.to_string(),
                            encoding: c["encoding"].as_str()?.to_string(),
                            schema_name: c["schemaName"].as_str()?.to_string(),
                        })
                    })
                    .collect();
                for c in &channels {
                    self.channels.insert(c.id, c.clone());
                }
                Heard::Advertise(channels)
            }
            Some("status") => Heard::Status(
                json["level"].as_u64().unwrap_or(0),
                json["message"].as_str().unwrap_or_default().to_string(),
            ),
            Some(other) => Heard::Other(other.to_string()),
            None => return Err(ViewerError::Protocol(text.chars().take(80).collect())),
        };
        Ok(heard)
    }

    fn binary(&mut self, bytes: &[u8]) -> Result<Heard, ViewerError> {
        let short = || ViewerError::Protocol(format!("a binary frame of {} bytes", bytes.len()));
        let (&opcode, rest) = bytes.split_first().ok_or_else(short)?;
        if opcode != 1 {
            return Ok(Heard::Other(format!("binary opcode {opcode}")));
        }
        let (id, rest) = rest.split_first_chunk::<4>().ok_or_else(short)?;
        let (time, data) = rest.split_first_chunk::<8>().ok_or_else(short)?;
        let subscription = u32::from_le_bytes(*id);
        let channel = self
            .subscriptions
            .get(&subscription)
            .and_then(|c| self.channels.get(c))
            .ok_or_else(|| ViewerError::Protocol(format!("subscription {subscription}")))?;
        Ok(Heard::Message {
            topic: channel.topic.clone(),
            log_time: u64::from_le_bytes(*time),
            data: data.to_vec(),
        })
    }

    /// Subscribes to the channels `ids`.
    pub fn subscribe(&mut self, ids: &[u64]) -> Result<(), ViewerError> {
        let subscriptions: Vec<serde_json::Value> = ids
            .iter()
            .map(|&channel| {
                let id = self.next_subscription;
                self.next_subscription += 1;
                self.subscriptions.insert(id, channel);
                serde_json::json!({"id": id, "channelId": channel})
            })
            .collect();
        let text = serde_json::json!({"op": "subscribe", "subscriptions": subscriptions});
        self.send(Message::text(text.to_string()))
    }

    /// The TCP stream under the WebSocket, for a test to write what no WebSocket would.
    pub fn raw(&mut self) -> &mut TcpStream {
        self.socket.get_mut()
    }

    /// Sends `message` as it is (a test's garbage too).
    pub fn send(&mut self, message: Message) -> Result<(), ViewerError> {
        self.socket.send(message)?;
        Ok(())
    }
}
