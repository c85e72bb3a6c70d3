//! Reading a session back: every message with its channel, in file order. A closed file is read
//! through its summary (the chunk and message indexes): the file is mapped, not loaded, small
//! messages are copied out and large ones (camera images) stay in the file until asked for, so
//! a 1 GB session opens in the time it takes to walk its indexes. A file cut short (a session
//! killed mid-write) has no summary: it is walked from the start up to its last complete
//! record, with a warning, its large messages left in the file all the same. Channels VADER
//! does not know, and newer versions of its own, are kept and named in a warning.
//!
//! The message records are located by hand, from the message indexes or by walking the records
//! (the mcap crate's readers copy every chunk, images and all, which is what this module exists
//! to avoid); the layout is MCAP's: opcode, u64 length, then channel id (u16), sequence (u32),
//! log and publish times (u64).

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::de::DeserializeOwned;

use vader_core::record::channels::{ChannelSpec, spec};

/// Why a session file could not be read at all. Damage inside a file that starts as MCAP is not
/// an error: what can be read is, and [`Recording::warnings`] says what was left out.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// The file could not be opened or mapped.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The session file asked for.
        path: PathBuf,
        /// The system's reason.
        #[source]
        source: std::io::Error,
    },
    /// The bytes do not start with MCAP's magic.
    #[error("{}not an MCAP recording (no MCAP magic at its start)", path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    NotMcap {
        /// The file, when the bytes came from one.
        path: Option<PathBuf>,
    },
}

/// What is wrong with one chunk of a file; its messages are left out with a warning.
#[derive(Debug, thiserror::Error)]
enum Damage {
    #[error("compressed with {0}, which VADER does not write or read")]
    Compressed(String),
    #[error("its bytes are not in the file")]
    OutsideFile,
    #[error("its index does not point at a chunk")]
    NotAChunk,
    #[error("{0}")]
    Unparsable(#[source] mcap::McapError),
    #[error("a record inside it is cut short")]
    CutShort,
    #[error("its index points past the file")]
    IndexPastFile,
    #[error("an offset does not fit this machine's memory")]
    Offset(#[source] std::num::TryFromIntError),
    #[error("a message index lies beyond the file's end")]
    MessageIndexPastFile,
    #[error("a message index points past its chunk")]
    MessageIndexPastChunk,
    #[error("a message runs past its chunk")]
    MessageRunsPastChunk,
    #[error("a message index does not point at a message")]
    NotAMessage,
    #[error("the mcap crate panicked on its index")]
    McapPanicked,
}

/// Messages this large, bytes, or larger stay in the file until read.
pub const IN_FILE: usize = 16 * 1024;

/// One recorded message.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedMessage {
    /// Its channel's topic.
    pub topic: Arc<str>,
    /// When it was logged, ns of clock time.
    pub log_time: u64,
    /// Its bytes (JSON on VADER's channels), or where they are in the file.
    pub payload: Payload,
}

/// A message's bytes.
#[derive(Debug, Clone, PartialEq)]
pub enum Payload {
    /// Read into memory.
    Loaded(Vec<u8>),
    /// Left in the file, at these bytes.
    InFile(Range<usize>),
}

/// A channel found in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    /// Its schema's name.
    pub schema: String,
    /// Its schema version (metadata `version`), if given.
    pub version: Option<u32>,
    /// Its message encoding (`json`; `protobuf` for Foxglove's schemas from version 2 on).
    pub encoding: String,
    /// How many messages it has.
    pub messages: usize,
}

/// The file's bytes: mapped from disk, or in memory.
enum Source {
    Mapped(memmap2::Mmap),
    Memory(Vec<u8>),
}

impl Source {
    fn bytes(&self) -> &[u8] {
        match self {
            Source::Mapped(map) => map,
            Source::Memory(bytes) => bytes,
        }
    }
}

/// A recorded session, read.
pub struct Recording {
    /// Every message, in file order.
    pub messages: Vec<RecordedMessage>,
    /// The channels, by topic.
    pub channels: BTreeMap<String, ChannelInfo>,
    /// What was odd about the file (cut short, unknown channels, unreadable messages).
    pub warnings: Vec<String>,
    source: Source,
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording")
            .field("messages", &self.messages.len())
            .field("channels", &self.channels)
            .field("warnings", &self.warnings)
            .finish()
    }
}

impl Recording {
    /// Reads the file at `path`.
    pub fn open(path: &Path) -> Result<Recording, OpenError> {
        Recording::open_with_progress(path, &|_| {})
    }

    /// Reads the file at `path`, telling `progress` how far it is (0..1) as it goes.
    ///
    /// The file is mapped: it must not be cut shorter while it is read (VADER only appends to
    /// the file it records, and never changes a closed one).
    pub fn open_with_progress(path: &Path, progress: &dyn Fn(f64)) -> Result<Recording, OpenError> {
        let io = |source| OpenError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        // SAFETY: the map is only read; see above for the file staying whole.
        #[allow(unsafe_code)]
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(io)?;
        Recording::read(Source::Mapped(map), progress).ok_or_else(|| OpenError::NotMcap {
            path: Some(path.to_path_buf()),
        })
    }

    /// Reads a recording from its bytes.
    pub fn from_bytes(bytes: &[u8]) -> Result<Recording, OpenError> {
        Recording::read(Source::Memory(bytes.to_vec()), &|_| {})
            .ok_or(OpenError::NotMcap { path: None })
    }

    /// The recording in `source`; `None` when it does not start as MCAP does.
    fn read(source: Source, progress: &dyn Fn(f64)) -> Option<Recording> {
        let bytes = source.bytes();
        if !bytes.starts_with(mcap::MAGIC) {
            return None;
        }
        let mut read = Read::default();
        let summary = summary_of(bytes);
        match summary.filter(|s| !s.chunk_indexes.is_empty()) {
            Some(summary) => read.indexed(bytes, &summary, progress),
            None => read.linear(bytes, progress),
        }
        progress(1.0);
        let mut recording = Recording {
            messages: read.messages,
            channels: read.channels,
            warnings: read.warnings,
            source,
        };
        recording.check_channels();
        Some(recording)
    }

    fn check_channels(&mut self) {
        for (topic, info) in &self.channels {
            match spec(topic) {
                None => self.warnings.push(format!(
                    "unknown channel {topic} (schema {}): kept, not interpreted",
                    info.schema
                )),
                Some(known) if info.version.is_some_and(|v| v > known.version) => {
                    self.warnings.push(format!(
                        "{topic} is version {}, newer than this build's {}: read as far as it goes",
                        info.version.unwrap_or_default(),
                        known.version
                    ))
                }
                Some(_) => {}
            }
        }
    }

    /// A message's bytes (read from the file if they were left there).
    pub fn data<'a>(&'a self, message: &'a RecordedMessage) -> &'a [u8] {
        match &message.payload {
            Payload::Loaded(bytes) => bytes,
            Payload::InFile(range) => self.source.bytes().get(range.clone()).unwrap_or(&[]),
        }
    }

    /// How many messages `channel` has.
    pub fn count(&self, channel: &ChannelSpec) -> usize {
        self.channels.get(channel.topic).map_or(0, |c| c.messages)
    }

    /// Every message of `channel`, a JSON one (VADER's own), decoded, with its log time in ns;
    /// undecodable ones are left out and counted in the returned warning.
    pub fn decode<T: DeserializeOwned>(
        &self,
        channel: &ChannelSpec,
    ) -> (Vec<(u64, T)>, Option<String>) {
        self.decode_with(channel, |_, bytes| serde_json::from_slice(bytes).ok())
    }

    /// Every message of `channel`, a Foxglove one written through the SDK (protobuf), decoded
    /// into its SDK type, with its log time in ns; as [`Recording::decode`] otherwise. Messages
    /// of a file that holds the channel in JSON (version 1) count as undecodable.
    pub fn decode_foxglove<T: prost::Message + Default>(
        &self,
        channel: &ChannelSpec,
    ) -> (Vec<(u64, T)>, Option<String>) {
        self.decode_with(channel, |topic, bytes| {
            (self.encoding(topic) == "protobuf")
                .then(|| T::decode(bytes).ok())
                .flatten()
        })
    }

    /// The messages of every topic of `channel` (each device's of a per-device one).
    pub fn of<'a>(&'a self, channel: &'a ChannelSpec) -> impl Iterator<Item = &'a RecordedMessage> {
        self.messages.iter().filter(|m| channel.matches(&m.topic))
    }

    /// The encoding of `topic`'s messages in this file (`json` when the file does not say).
    pub fn encoding(&self, topic: &str) -> &str {
        self.channels
            .get(topic)
            .map_or("json", |c| c.encoding.as_str())
    }

    fn decode_with<T>(
        &self,
        channel: &ChannelSpec,
        decode: impl Fn(&str, &[u8]) -> Option<T>,
    ) -> (Vec<(u64, T)>, Option<String>) {
        let mut bad = 0;
        let decoded = self
            .of(channel)
            .filter_map(|m| match decode(&m.topic, self.data(m)) {
                Some(v) => Some((m.log_time, v)),
                None => {
                    bad += 1;
                    None
                }
            })
            .collect();
        let warning =
            (bad > 0).then(|| format!("{}: {bad} messages could not be read", channel.topic));
        (decoded, warning)
    }
}

/// What a read has found so far.
#[derive(Default)]
struct Read {
    messages: Vec<RecordedMessage>,
    channels: BTreeMap<String, ChannelInfo>,
    topics: BTreeMap<String, Arc<str>>,
    warnings: Vec<String>,
}

impl Read {
    /// A message of `topic`, whose channel `describe` describes (the first time it is seen).
    fn push(
        &mut self,
        topic: &str,
        describe: impl FnOnce() -> ChannelInfo,
        log_time: u64,
        payload: Payload,
    ) {
        let topic = match self.topics.get(topic) {
            Some(known) => known.clone(),
            None => {
                self.channels.insert(topic.to_string(), describe());
                let new: Arc<str> = topic.into();
                self.topics.insert(topic.to_string(), new.clone());
                new
            }
        };
        if let Some(info) = self.channels.get_mut(&*topic) {
            info.messages += 1;
        }
        self.messages.push(RecordedMessage {
            topic,
            log_time,
            payload,
        });
    }

    /// A closed file, chunk by chunk through its indexes.
    fn indexed(&mut self, bytes: &[u8], summary: &mcap::Summary, progress: &dyn Fn(f64)) {
        let chunks = summary.chunk_indexes.len();
        for (i, chunk) in summary.chunk_indexes.iter().enumerate() {
            if i.is_multiple_of(64) {
                progress(i as f64 / chunks as f64);
            }
            // The mcap crate's chunk readers have panicked on hostile indexes (see
            // `summary_of`); such a chunk is one more damaged chunk.
            let read = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                self.chunk(bytes, summary, chunk)
            }))
            .unwrap_or(Err(Damage::McapPanicked));
            if let Err(e) = read {
                self.warnings.push(format!(
                    "the chunk at byte {} is damaged ({e}): its messages are left out",
                    chunk.chunk_start_offset
                ));
            }
        }
    }

    /// One chunk's messages, in file order; uncompressed ones located through the message index
    /// (large messages left in the file), compressed ones (other tools' files) read whole.
    fn chunk(
        &mut self,
        bytes: &[u8],
        summary: &mcap::Summary,
        index: &mcap::records::ChunkIndex,
    ) -> Result<(), Damage> {
        if !index.compression.is_empty() {
            for message in summary
                .stream_chunk(bytes, index)
                .map_err(Damage::Unparsable)?
            {
                let m = message.map_err(Damage::Unparsable)?;
                let describe = || channel_info(&m.channel);
                self.push(
                    &m.channel.topic,
                    describe,
                    m.log_time,
                    Payload::Loaded(m.data.into_owned()),
                );
            }
            return Ok(());
        }
        let records = chunk_records(bytes, index)?;
        message_indexes_in_file(bytes, index)?;
        let indexes = summary
            .read_message_indexes(bytes, index)
            .map_err(Damage::Unparsable)?;
        let mut found: Vec<(u64, Arc<mcap::Channel>, u64)> = indexes
            .into_iter()
            .flat_map(|(channel, entries)| {
                entries
                    .into_iter()
                    .map(move |e| (e.offset, channel.clone(), e.log_time))
            })
            .collect();
        found.sort_by_key(|(offset, ..)| *offset);
        for (offset, channel, log_time) in found {
            let range = message_data(bytes, records.clone(), offset)?;
            let payload = if range.len() >= IN_FILE {
                Payload::InFile(range)
            } else {
                Payload::Loaded(bytes[range].to_vec())
            };
            self.push(&channel.topic, || channel_info(&channel), log_time, payload);
        }
        Ok(())
    }

    /// A file without a summary (cut short), from the start, record by record up to the last
    /// whole one. The records are walked by hand so that messages are read in place (the mcap
    /// crate's readers copy them): large ones stay in the file, as through the indexes.
    fn linear(&mut self, bytes: &[u8], progress: &dyn Fn(f64)) {
        use mcap::records::op;
        let mut tables = Tables::default();
        let mut at = mcap::MAGIC.len();
        let mut records = 0usize;
        while at < bytes.len() {
            let Some((opcode, body)) = record_at(bytes, at, bytes.len()) else {
                self.warnings.push(format!(
                    "the file ends early or is damaged at byte {at}: read {} messages up to its last complete record",
                    self.messages.len()
                ));
                break;
            };
            if matches!(opcode, op::DATA_END | op::FOOTER) {
                break;
            }
            if opcode == op::CHUNK {
                if let Err(e) = self.linear_chunk(bytes, body.clone(), &mut tables) {
                    self.warnings.push(format!(
                        "the chunk at byte {at} is damaged ({e}): its messages are left out"
                    ));
                }
            } else {
                self.record(bytes, opcode, body.clone(), &mut tables);
            }
            at = body.end;
            records += 1;
            if records.is_multiple_of(256) {
                progress(at as f64 / bytes.len() as f64);
            }
        }
        if tables.unknown > 0 {
            self.warnings.push(format!(
                "{} messages name a channel the file never declared: left out",
                tables.unknown
            ));
        }
    }

    /// The records of the chunk whose record body is `body`; `Err` says what is wrong with it.
    fn linear_chunk(
        &mut self,
        bytes: &[u8],
        body: Range<usize>,
        tables: &mut Tables,
    ) -> Result<(), Damage> {
        let inner = match mcap::parse_record(mcap::records::op::CHUNK, &bytes[body]) {
            Ok(mcap::records::Record::Chunk { header, .. }) if !header.compression.is_empty() => {
                return Err(Damage::Compressed(header.compression));
            }
            Ok(mcap::records::Record::Chunk { data, .. }) => {
                range_in(bytes, &data).ok_or(Damage::OutsideFile)?
            }
            Ok(_) => return Err(Damage::NotAChunk),
            Err(e) => return Err(Damage::Unparsable(e)),
        };
        let mut at = inner.start;
        while at < inner.end {
            let (opcode, body) = record_at(bytes, at, inner.end).ok_or(Damage::CutShort)?;
            self.record(bytes, opcode, body.clone(), tables);
            at = body.end;
        }
        Ok(())
    }

    /// One schema, channel or message record (others are passed over).
    fn record(&mut self, bytes: &[u8], opcode: u8, body: Range<usize>, tables: &mut Tables) {
        use mcap::records::Record;
        match mcap::parse_record(opcode, &bytes[body]) {
            Ok(Record::Schema { header, .. }) => {
                tables.schemas.insert(header.id, header.name);
            }
            Ok(Record::Channel(channel)) => {
                tables.channels.insert(channel.id, channel);
            }
            Ok(Record::Message { header, data }) => {
                let Some(channel) = tables.channels.get(&header.channel_id) else {
                    tables.unknown += 1;
                    return;
                };
                let payload = match range_in(bytes, &data) {
                    Some(range) if range.len() >= IN_FILE => Payload::InFile(range),
                    _ => Payload::Loaded(data.into_owned()),
                };
                let describe = || ChannelInfo {
                    schema: (tables.schemas.get(&channel.schema_id))
                        .cloned()
                        .unwrap_or_default(),
                    version: version_of(&channel.metadata),
                    encoding: channel.message_encoding.clone(),
                    messages: 0,
                };
                self.push(&channel.topic, describe, header.log_time, payload);
            }
            Ok(_) => {}
            Err(e) => self
                .warnings
                .push(format!("a damaged record left out ({e})")),
        }
    }
}

/// The schemas and channels a linear read has met, by id.
#[derive(Default)]
struct Tables {
    schemas: BTreeMap<u16, String>,
    channels: BTreeMap<u16, mcap::records::Channel>,
    /// Messages of channels never declared.
    unknown: usize,
}

/// The file's summary, when it has one the `mcap` crate reads. A summary it cannot read is
/// none: the file is then read from the start, as one cut short. Its panics count as unreadable
/// too: fuzzing found mcap 0.26 subtracting past zero on a record that claims to run beyond its
/// chunk (`tests/fuzz-regressions/mcap_session/`; a panic with overflow checks on, a wrapped
/// length without).
fn summary_of(bytes: &[u8]) -> Option<mcap::Summary> {
    std::panic::catch_unwind(|| mcap::Summary::read(bytes))
        .ok()
        .and_then(|read| read.ok().flatten())
}

/// What a channel of the mcap crate's says of itself.
fn channel_info(channel: &mcap::Channel) -> ChannelInfo {
    ChannelInfo {
        schema: (channel.schema.as_ref()).map_or(String::new(), |s| s.name.clone()),
        version: version_of(&channel.metadata),
        encoding: channel.message_encoding.clone(),
        messages: 0,
    }
}

/// A channel's schema version, from its metadata.
fn version_of(metadata: &BTreeMap<String, String>) -> Option<u32> {
    metadata.get("version").and_then(|v| v.parse().ok())
}

/// The opcode and body of the record at `at`, if it ends by `end`.
fn record_at(bytes: &[u8], at: usize, end: usize) -> Option<(u8, Range<usize>)> {
    let opcode = *bytes.get(at)?;
    let length: [u8; 8] = bytes.get(at + 1..at + 9)?.try_into().ok()?;
    let body_end = usize::try_from(u64::from_le_bytes(length))
        .ok()
        .and_then(|l| (at + 9).checked_add(l))
        .filter(|&e| e <= end)?;
    Some((opcode, at + 9..body_end))
}

/// Where an uncompressed chunk's records lie in the file.
fn chunk_records(bytes: &[u8], index: &mcap::records::ChunkIndex) -> Result<Range<usize>, Damage> {
    let start = usize::try_from(index.chunk_start_offset).map_err(Damage::Offset)?;
    let end = start
        .checked_add(usize::try_from(index.chunk_length).map_err(Damage::Offset)?)
        .filter(|&end| end <= bytes.len() && start + 9 <= end)
        .ok_or(Damage::IndexPastFile)?;
    match mcap::parse_record(mcap::records::op::CHUNK, &bytes[start + 9..end]) {
        Ok(mcap::records::Record::Chunk { data, .. }) => {
            range_in(bytes, &data).ok_or(Damage::OutsideFile)
        }
        Ok(_) => Err(Damage::NotAChunk),
        Err(e) => Err(Damage::Unparsable(e)),
    }
}

/// Refuses a chunk index whose message indexes lie beyond the file: mcap 0.26 adds to such an
/// offset before it compares (fuzzing found the overflow, `tests/fuzz-regressions/`), then
/// slices at it.
fn message_indexes_in_file(bytes: &[u8], index: &mcap::records::ChunkIndex) -> Result<(), Damage> {
    /// Opcode, record length, channel id and the entries' length.
    const SMALLEST: u64 = 1 + 8 + 2 + 4;
    let beyond = index.message_index_offsets.values().any(|&offset| {
        offset
            .checked_add(SMALLEST)
            .is_none_or(|end| end > bytes.len() as u64)
    });
    if beyond {
        return Err(Damage::MessageIndexPastFile);
    }
    Ok(())
}

/// Where `part`, a slice borrowed from `bytes`, lies in it (`None` for bytes elsewhere).
fn range_in(bytes: &[u8], part: &[u8]) -> Option<Range<usize>> {
    let at = (part.as_ptr() as usize).checked_sub(bytes.as_ptr() as usize)?;
    (at + part.len() <= bytes.len()).then(|| at..at + part.len())
}

/// The data of the message record at `offset` in a chunk's `records`.
fn message_data(bytes: &[u8], records: Range<usize>, offset: u64) -> Result<Range<usize>, Damage> {
    const HEADER: usize = 2 + 4 + 8 + 8;
    let at = usize::try_from(offset)
        .ok()
        .and_then(|o| records.start.checked_add(o))
        .filter(|&at| at < records.end)
        .ok_or(Damage::MessageIndexPastChunk)?;
    let (opcode, body) = record_at(bytes, at, records.end)
        .filter(|(_, body)| body.len() >= HEADER)
        .ok_or(Damage::MessageRunsPastChunk)?;
    if opcode != mcap::records::op::MESSAGE {
        return Err(Damage::NotAMessage);
    }
    Ok(body.start + HEADER..body.end)
}
