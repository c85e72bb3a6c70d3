//! The session recorder: messages go on a bounded queue to a writer thread that puts them in an
//! MCAP file (uncompressed chunks of at most [`CHUNK_SIZE`], each chunk closed at least every
//! [`FLUSH_PERIOD`]), so recording never stalls the pipeline and a session killed mid-write
//! loses at most its last second; a [`Mirror`] (the live server) gets every message as it is
//! written. A full queue is counted, not hidden: [`Recorder::stats`] says
//! how many messages the disk could not keep up with.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use foxglove::Encode;
use serde::Serialize;

use vader_core::hal::Seconds;
use vader_core::record::RecorderStats;
use vader_core::record::channels::{ALL, ChannelSpec, Encoding};
use vader_core::record::messages::nanoseconds;

/// The largest chunk, bytes.
pub const CHUNK_SIZE: u64 = 256 * 1024;
/// A chunk is closed (and the file flushed) at least this often.
pub const FLUSH_PERIOD: Duration = Duration::from_secs(1);
/// Messages waiting for the writer, at most.
pub const QUEUE: usize = 4096;
/// What the waiting messages may hold in memory, at most, bytes (frames are large).
pub const QUEUE_BYTES: usize = 256 << 20;

/// Why a recording did not start.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// The file or its folder could not be created.
    #[error("cannot create {path}: {source}")]
    Create {
        /// The file or folder.
        path: PathBuf,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
    /// The file's header or its channels could not be written.
    #[error("{path}: {why}")]
    Header {
        /// The session file.
        path: PathBuf,
        /// What failed.
        why: String,
    },
    /// The writer thread could not be started.
    #[error("cannot start the recorder thread: {0}")]
    Thread(#[source] std::io::Error),
}

/// One message to write: its channel, its topic (the channel's, or a camera's of a per-camera
/// channel), when it was logged (ns of clock time) and its bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Out {
    /// The channel.
    pub channel: &'static ChannelSpec,
    /// The MCAP topic it goes to.
    pub topic: String,
    /// Log time, ns.
    pub log_time: u64,
    /// The bytes.
    pub data: Vec<u8>,
}

impl Out {
    /// `message` as JSON on `channel`'s own topic at clock time `at`; `None` when `channel` is
    /// not a JSON one.
    pub fn json<T: Serialize>(
        channel: &'static ChannelSpec,
        at: Seconds,
        message: &T,
    ) -> Option<Out> {
        if !matches!(channel.encoding, Encoding::Json(_)) {
            debug_assert!(false, "{} is not a JSON channel", channel.topic);
            return None;
        }
        Some(Out {
            channel,
            topic: channel.topic.to_string(),
            log_time: nanoseconds(at),
            data: serde_json::to_vec(message).ok()?,
        })
    }

    /// `message`, one of Foxglove's well-known messages, in protobuf through Foxglove's SDK on
    /// `channel`'s own topic at clock time `at`; `None` when `channel` is not of `T`'s schema.
    pub fn foxglove<T: Encode>(
        channel: &'static ChannelSpec,
        at: Seconds,
        message: &T,
    ) -> Option<Out> {
        let schema = T::get_schema()?;
        if channel.encoding != Encoding::Protobuf || schema.name != channel.schema {
            debug_assert!(false, "{} is not a {} channel", channel.topic, schema.name);
            return None;
        }
        let mut data = Vec::with_capacity(message.encoded_len().unwrap_or(64));
        message.encode(&mut data).ok()?;
        Some(Out {
            channel,
            topic: channel.topic.to_string(),
            log_time: nanoseconds(at),
            data,
        })
    }

    /// The same message on `topic` (a device's topic of a per-device channel).
    pub fn on(mut self, topic: String) -> Out {
        self.topic = topic;
        self
    }
}

/// Work for the writer thread: the messages to write, made there (encoding images is slow).
type Entry = Box<dyn FnOnce() -> Vec<Out> + Send>;

#[derive(Default)]
struct Counters {
    written: AtomicU64,
    dropped: AtomicU64,
    queued_bytes: AtomicUsize,
    error: Mutex<Option<String>>,
    writer_died: AtomicBool,
}

/// Where else every message goes as the writer thread writes it (a live server): called on
/// that thread, after the message is in the file, so it must not block.
pub type Mirror = Arc<dyn Fn(&Out) + Send + Sync>;

/// A session being recorded; [`Recorder::close`] (or dropping it) closes the file properly.
/// Shared between threads: every method takes `&self`.
pub struct Recorder {
    /// The file (none: the messages only go to the mirror).
    path: Option<PathBuf>,
    queue: Mutex<Option<SyncSender<Entry>>>,
    counters: Arc<Counters>,
    thread: Mutex<Option<JoinHandle<()>>>,
    /// Whether a full queue waits for room rather than drop (headless runs in simulated time).
    waits: bool,
}

impl Recorder {
    /// Creates `path` (and its folder) and starts the writer.
    pub fn create(path: &Path) -> Result<Recorder, RecorderError> {
        Recorder::start(Some(path), false, None)
    }

    /// As [`Recorder::create`], for a headless run in simulated time, which can wait for the
    /// disk: a full queue makes the caller wait instead of dropping.
    pub fn create_waiting(path: &Path) -> Result<Recorder, RecorderError> {
        Recorder::start(Some(path), true, None)
    }

    /// Starts the writer: into `path` when given, and every message also to `mirror` as it is
    /// written; `waits` as for [`Recorder::create_waiting`].
    pub fn start(
        path: Option<&Path>,
        waits: bool,
        mirror: Option<Mirror>,
    ) -> Result<Recorder, RecorderError> {
        let file = path.map(open_file).transpose()?;
        let (queue, entries) = sync_channel(QUEUE);
        let counters = Arc::new(Counters::default());
        let counting = counters.clone();
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                // The writer is dropped while unwinding, which still writes the file's summary.
                let written = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    write_all(file, mirror, entries, &counting)
                }));
                if let Err(payload) = written {
                    counting.writer_died.store(true, Ordering::SeqCst);
                    *counting
                        .error
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner) = Some(format!(
                        "the writer thread panicked: {}",
                        vader_core::panic::message(payload.as_ref())
                    ));
                }
            })
            .map_err(RecorderError::Thread)?;
        Ok(Recorder {
            path: path.map(Path::to_path_buf),
            queue: Mutex::new(Some(queue)),
            counters,
            thread: Mutex::new(Some(thread)),
            waits,
        })
    }

    /// Where it records (none: only to its mirror).
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// Queues `message` on `channel` at clock time `at`; `false` when the writer is behind and it
    /// was dropped (counted in [`RecorderStats::dropped`]), or the recorder is closed.
    pub fn record<T: Serialize>(
        &self,
        channel: &'static ChannelSpec,
        at: Seconds,
        message: &T,
    ) -> bool {
        Out::json(channel, at, message).is_some_and(|out| self.record_out(out))
    }

    /// Queues `message`, one of Foxglove's well-known messages, on `channel` at clock time `at`
    /// (encoded here: protobuf is quick); `false` as for [`Recorder::record`].
    pub fn record_foxglove<T: Encode>(
        &self,
        channel: &'static ChannelSpec,
        at: Seconds,
        message: &T,
    ) -> bool {
        Out::foxglove(channel, at, message).is_some_and(|out| self.record_out(out))
    }

    /// Queues a message already made; `false` as for [`Recorder::record`].
    pub fn record_out(&self, out: Out) -> bool {
        self.record_with(out.data.len(), move || vec![out])
    }

    /// Queues work that makes messages on the writer thread (images encoded there, not on the
    /// pipeline's); `size` is what it holds in memory, bytes. `false` as for
    /// [`Recorder::record`]; also when the work already queued holds [`QUEUE_BYTES`].
    pub fn record_with(
        &self,
        size: usize,
        make: impl FnOnce() -> Vec<Out> + Send + 'static,
    ) -> bool {
        let drop_it = || {
            self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            false
        };
        if self.waits {
            while self.counters.queued_bytes.load(Ordering::Relaxed) > 0
                && self.counters.queued_bytes.load(Ordering::Relaxed) + size > QUEUE_BYTES
            {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        let queued = self
            .counters
            .queued_bytes
            .fetch_add(size, Ordering::Relaxed);
        if queued + size > QUEUE_BYTES && !(self.waits && queued == 0) {
            self.counters
                .queued_bytes
                .fetch_sub(size, Ordering::Relaxed);
            return drop_it();
        }
        let counters = self.counters.clone();
        let entry: Entry = Box::new(move || {
            counters.queued_bytes.fetch_sub(size, Ordering::Relaxed);
            make()
        });
        let queue = self.queue.lock().unwrap_or_else(PoisonError::into_inner);
        let sent = queue.as_ref().map(|q| {
            if self.waits {
                q.send(entry).map_err(|e| TrySendError::Disconnected(e.0))
            } else {
                q.try_send(entry)
            }
        });
        match sent {
            Some(Ok(())) => true,
            Some(Err(TrySendError::Full(_))) => {
                self.counters
                    .queued_bytes
                    .fetch_sub(size, Ordering::Relaxed);
                drop_it()
            }
            _ => {
                self.counters
                    .queued_bytes
                    .fetch_sub(size, Ordering::Relaxed);
                false
            }
        }
    }

    /// What it has done so far.
    pub fn stats(&self) -> RecorderStats {
        RecorderStats {
            written: self.counters.written.load(Ordering::Relaxed),
            dropped: self.counters.dropped.load(Ordering::Relaxed),
            error: self
                .counters
                .error
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .clone(),
            writer_died: self.counters.writer_died.load(Ordering::SeqCst),
        }
    }

    /// Writes what is queued and the file's summary, and closes it; later messages are refused.
    pub fn close(&self) -> RecorderStats {
        drop(
            self.queue
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .take(),
        );
        let thread = self
            .thread
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
        if let Some(thread) = thread {
            let _ = thread.join();
        }
        self.stats()
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.close();
    }
}

type McapWriter = mcap::Writer<BufWriter<File>>;

/// Creates `path` (and its folder) as an MCAP file with every fixed channel declared.
fn open_file(path: &Path) -> Result<(McapWriter, Topics), RecorderError> {
    let create = |at: &Path| {
        let at = at.to_path_buf();
        move |source| RecorderError::Create { path: at, source }
    };
    if let Some(folder) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(folder).map_err(create(folder))?;
    }
    let file = File::create(path).map_err(create(path))?;
    let header = |why: String| RecorderError::Header {
        path: path.to_path_buf(),
        why,
    };
    let options = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(CHUNK_SIZE))
        .profile("vader")
        .library(concat!("vader ", env!("CARGO_PKG_VERSION")));
    let mut writer = options
        .create(BufWriter::new(file))
        .map_err(|e| header(e.to_string()))?;
    let mut topics = Topics::default();
    // The fixed channels up front, so every file lists them even when they stay empty.
    for spec in ALL.iter().filter(|c| !c.topic.contains("{}")) {
        topics
            .id(&mut writer, spec, spec.topic)
            .map_err(|e| header(e.to_string()))?;
    }
    Ok((writer, topics))
}

/// Why a channel could not be declared in the file.
#[derive(Debug, thiserror::Error)]
enum ChannelError {
    /// A Foxglove channel whose schema Foxglove's SDK lacks.
    #[error("Foxglove's SDK has no schema {0}")]
    NoSchema(&'static str),
    /// The file's writer.
    #[error(transparent)]
    Mcap(#[from] mcap::McapError),
}

/// The file's schemas and channels, registered on first use.
#[derive(Default)]
struct Topics {
    schemas: HashMap<&'static str, u16>,
    channels: HashMap<String, u16>,
}

impl Topics {
    fn id(
        &mut self,
        writer: &mut McapWriter,
        spec: &ChannelSpec,
        topic: &str,
    ) -> Result<u16, ChannelError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema = match self.schemas.get(spec.schema) {
            Some(&id) => id,
            None => {
                let (encoding, data) = spec
                    .schema_record()
                    .ok_or(ChannelError::NoSchema(spec.schema))?;
                let id = writer.add_schema(spec.schema, encoding, &data)?;
                self.schemas.insert(spec.schema, id);
                id
            }
        };
        let metadata = BTreeMap::from([("version".to_string(), spec.version.to_string())]);
        let id = writer.add_channel(schema, topic, spec.message_encoding(), &metadata)?;
        self.channels.insert(topic.to_string(), id);
        Ok(id)
    }
}

/// The writer thread: messages as they come, into the file (a chunk closed at least every
/// [`FLUSH_PERIOD`], the summary when the recorder closes) and to the mirror.
fn write_all(
    mut file: Option<(McapWriter, Topics)>,
    mirror: Option<Mirror>,
    entries: Receiver<Entry>,
    counters: &Counters,
) {
    let fail = |e: String| {
        *counters
            .error
            .lock()
            .unwrap_or_else(PoisonError::into_inner) = Some(e);
    };
    let mut sequence = 0u32;
    let mut flushed = Instant::now();
    let mut dirty = false;
    loop {
        match entries.recv_timeout(FLUSH_PERIOD) {
            Ok(make) => {
                for out in make() {
                    sequence = sequence.wrapping_add(1);
                    if let Some((writer, topics)) = &mut file {
                        let channel_id = match topics.id(writer, out.channel, &out.topic) {
                            Ok(id) => id,
                            Err(e) => return fail(format!("adding channel {}: {e}", out.topic)),
                        };
                        let header = mcap::records::MessageHeader {
                            channel_id,
                            sequence,
                            log_time: out.log_time,
                            publish_time: out.log_time,
                        };
                        if let Err(e) = writer.write_to_known_channel(&header, &out.data) {
                            return fail(format!("writing a message: {e}"));
                        }
                        dirty = true;
                    }
                    if let Some(mirror) = &mirror {
                        mirror(&out);
                    }
                    counters.written.fetch_add(1, Ordering::Relaxed);
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if let Some((writer, _)) = &mut file
            && dirty
            && flushed.elapsed() >= FLUSH_PERIOD
        {
            if let Err(e) = writer.flush() {
                return fail(format!("flushing: {e}"));
            }
            flushed = Instant::now();
            dirty = false;
        }
    }
    let Some((mut writer, _)) = file else {
        return;
    };
    if let Err(e) = writer.finish() {
        fail(format!("closing: {e}"));
    }
}
