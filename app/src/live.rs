//! The live Foxglove source (`--foxglove-listen ADDR`): the running console or a headless
//! `vader sim` served over Foxglove's WebSocket protocol through Foxglove's SDK, so Foxglove (or
//! any client of the protocol) watches a harvest from anywhere on the farm's network.
//!
//! It serves what a session file holds, message for message: the recorder hands every message
//! to [`LiveServer::publish`] as it writes it ([`vader_record::Mirror`]), on the channel,
//! schema, encoding and log time of the file. Viewers only watch: the server offers none of the
//! protocol's capabilities that let a client publish, call services or set parameters, so no
//! viewer can command the robot. A slow viewer cannot slow the pipeline: the recorder's thread
//! only queues each message for each subscribed viewer, and a viewer's full queue sheds its
//! oldest messages (the SDK's backlog, [`BACKLOG`] messages a viewer).
//!
//! Viewers reach the SDK's server only through the [`gate`], which drops a viewer that sends
//! what is not of the protocol and admits a bounded number; the SDK's server itself listens on
//! loopback at a port of its own.

mod gate;

pub use gate::{MAX_VIEWER_MESSAGE, MAX_VIEWERS};

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError};

use foxglove::{Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use vader_core::record::channels::{ALL, ChannelSpec};
use vader_core::robot::Rig;
use vader_record::{Mirror, Out};

/// Messages queued for each viewer before its oldest are shed: a campaign writes a finished
/// trial in one burst of a few thousand.
pub const BACKLOG: usize = 8192;

/// Foxglove's usual port for live sources.
pub const DEFAULT_PORT: u16 = 8765;

/// Why the live server did not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The address given is none.
    #[error("`{0}` is not an address to serve on (HOST:PORT, or a port for loopback)")]
    Address(String),
    /// The server's threads did not start.
    #[error("cannot start the live server's threads: {0}")]
    Runtime(#[source] std::io::Error),
    /// The SDK's server did not start (on loopback, any free port).
    #[error("cannot start Foxglove's server: {0}")]
    Sdk(#[source] foxglove::FoxgloveError),
    /// The viewers' address could not be bound.
    #[error("cannot serve Foxglove on {addr}: {source}")]
    Bind {
        /// The address given to `--foxglove-listen`.
        addr: SocketAddr,
        /// The system's reason (in use, not an address of this machine).
        #[source]
        source: std::io::Error,
    },
}

/// The address of `--foxglove-listen`: `HOST:PORT`, or a bare port on loopback (the server is
/// only reachable off the robot when the address says so).
pub fn listen_addr(text: &str) -> Result<SocketAddr, LiveError> {
    if let Ok(port) = text.parse::<u16>() {
        return Ok(SocketAddr::from(([127, 0, 0, 1], port)));
    }
    text.parse()
        .map_err(|_| LiveError::Address(text.to_string()))
}

/// The live server's threads: the SDK's server and the gate run on one worker, at the lowest
/// priority the scheduler gives a normal thread (nice 19), so that serving viewers takes only
/// the CPU time the pipeline leaves. On a busy machine viewers then fall behind and shed their
/// oldest messages; the pipeline never waits for them.
const WORKERS: usize = 1;

/// A running live server; dropping it stops it.
pub struct LiveServer {
    context: Arc<Context>,
    server: Option<foxglove::WebSocketServerHandle>,
    /// Every topic's channel: all advertised at start, any other made on its first message.
    channels: Mutex<HashMap<String, Arc<RawChannel>>>,
    /// Where viewers connect; closed after the SDK's server, so viewers hear it close.
    gate: Option<gate::Gate>,
    /// The gate's address.
    addr: SocketAddr,
    /// The threads both run on, shut down last.
    runtime: Option<tokio::runtime::Runtime>,
}

impl LiveServer {
    /// Serves the channels of a session on `rig` on `addr` (port 0: any free port; see
    /// [`LiveServer::announcement`]). Every channel is advertised at once, each camera's and arm's
    /// included, so a viewer can subscribe before the first message.
    pub fn start(addr: SocketAddr, rig: &Rig) -> Result<Arc<LiveServer>, LiveError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(WORKERS)
            .thread_name("foxglove live")
            .on_thread_start(yield_to_the_pipeline)
            .enable_all()
            .build()
            .map_err(LiveError::Runtime)?;
        let context = Context::new();
        let server = WebSocketServer::new()
            .name(concat!("vader ", env!("CARGO_PKG_VERSION")))
            .context(&context)
            .tokio_runtime(runtime.handle())
            .bind("127.0.0.1", 0)
            .message_backlog_size(BACKLOG)
            .start_blocking()
            .map_err(LiveError::Sdk)?;
        let inner = SocketAddr::from(([127, 0, 0, 1], server.port()));
        let gate = gate::Gate::start(addr, inner, runtime.handle())
            .map_err(|source| LiveError::Bind { addr, source })?;
        let live = LiveServer {
            context,
            server: Some(server),
            channels: Mutex::new(HashMap::new()),
            addr: gate.addr(),
            gate: Some(gate),
            runtime: Some(runtime),
        };
        {
            let mut channels = live.channels.lock().unwrap_or_else(PoisonError::into_inner);
            for spec in &ALL {
                let devices: Vec<String> = match spec.topic.contains("{}") {
                    false => vec![String::new()],
                    true if spec.topic.starts_with("/camera") => rig
                        .arms
                        .iter()
                        .map(|a| format!("{} camera", a.name))
                        .collect(),
                    true => rig.arms.iter().map(|a| a.name.clone()).collect(),
                };
                for device in devices {
                    let topic = spec.topic_for(&device);
                    if let Some(channel) = live.channel(spec, &topic) {
                        channels.insert(topic, channel);
                    }
                }
            }
        }
        Ok(Arc::new(live))
    }

    /// The line a command prints when it starts serving, with the address bound (the port
    /// chosen, for port 0).
    pub fn announcement(&self) -> String {
        format!(
            "serving Foxglove live on ws://{} (Foxglove: Open connection, Foxglove WebSocket)",
            self.addr
        )
    }

    /// Sends `out` to every viewer subscribed to its topic.
    pub fn publish(&self, out: &Out) {
        let channel = {
            let mut channels = self.channels.lock().unwrap_or_else(PoisonError::into_inner);
            match channels.get(&out.topic) {
                Some(channel) => channel.clone(),
                None => match self.channel(out.channel, &out.topic) {
                    Some(channel) => channels.entry(out.topic.clone()).or_insert(channel).clone(),
                    None => return,
                },
            }
        };
        channel.log_with_meta(&out.data, PartialMetadata::with_log_time(out.log_time));
    }

    /// The channel `topic` of `spec`, with the schema and metadata a session file gives it.
    fn channel(&self, spec: &ChannelSpec, topic: &str) -> Option<Arc<RawChannel>> {
        let (encoding, data) = spec.schema_record()?;
        let built = self
            .context
            .channel_builder(topic)
            .message_encoding(spec.message_encoding())
            .schema(Schema::new(spec.schema, encoding, data))
            .add_metadata("version", &spec.version.to_string())
            .build_raw();
        match built {
            Ok(channel) => Some(channel),
            Err(e) => {
                tracing::warn!("live: cannot advertise {topic}: {e}");
                None
            }
        }
    }

    /// The recorder's mirror that serves every message it writes.
    pub fn mirror(self: &Arc<Self>) -> Mirror {
        let server = self.clone();
        Arc::new(move |out: &Out| server.publish(out))
    }
}

impl Drop for LiveServer {
    /// Stops listening and tells every viewer; the viewers' tasks finish in the background
    /// (a viewer that stopped reading would otherwise hold the command's exit for ever).
    fn drop(&mut self) {
        if let Some(server) = self.server.take() {
            server.stop().detach_all();
        }
        drop(self.gate.take());
        if let Some(runtime) = self.runtime.take() {
            runtime.shutdown_background();
        }
    }
}

/// Lowers the calling thread to the lowest normal priority; a machine that refuses keeps it
/// at the usual one (said once in the log).
pub(crate) fn yield_to_the_pipeline() {
    use thread_priority::{ThreadPriority, set_current_thread_priority};
    if let Err(e) = set_current_thread_priority(ThreadPriority::Min) {
        tracing::warn!("live: the server's thread keeps its priority: {e:?}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bare_port_serves_on_loopback_and_a_full_address_where_it_says() {
        assert_eq!(
            listen_addr("8765").unwrap(),
            SocketAddr::from(([127, 0, 0, 1], 8765))
        );
        assert_eq!(
            listen_addr("0.0.0.0:9000").unwrap(),
            SocketAddr::from(([0, 0, 0, 0], 9000))
        );
        assert!(matches!(
            listen_addr("robot:80"),
            Err(LiveError::Address(_))
        ));
        assert!(listen_addr("70000").is_err());
    }
}
