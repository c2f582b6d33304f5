//! The lossless MCAP log of a run: per robot an event channel (`/st/events`, `/so/events`), each
//! message an [`Event`] in JSON (`message_encoding` `json`) with its JSON Schema in the file
//! (`jsonschema`, schema `twin.Event`), and a sweep channel (`/st/sweeps`, ...) of
//! [`SweepData`] (`message_encoding` `twin.sweep.v2`, or `v1` in older logs; its layout documented there), stamped with
//! the simulated time (nanoseconds since the epoch). The file carries a `twin` metadata record
//! with the vocabulary's version, and no wall clock: the same run gives the same bytes. Chunks are
//! zstd-compressed.

use crate::{Event, SweepData, VERSION};
use std::collections::BTreeMap;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::Path;

/// The writer's library string, pinned so that files do not change with the mcap crate.
pub const LIBRARY: &str = "lifelong-twin events";
/// The schema of every event channel.
pub const SCHEMA_NAME: &str = "twin.Event";

/// The JSON Schema of an event: an object tagged by its `event` field.
pub fn event_schema() -> String {
    let kinds = [
        "schedule_made",
        "plan_made",
        "slot_started",
        "undocked",
        "navigation_started",
        "navigation_ended",
        "goal_blocked",
        "sweep_taken",
        "map_updated",
        "goals_dropped",
        "docked",
        "charging",
        "world_changed",
        "metrics_evaluated",
        "map_digest",
    ];
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": SCHEMA_NAME,
        "description": format!("An event of the lifelong-exploration twin (vocabulary version {VERSION}); `time` is milliseconds since the experiment's epoch (a Monday 00:00)."),
        "type": "object",
        "required": ["event", "time"],
        "properties": {
            "event": { "type": "string", "enum": kinds },
            "time": { "type": "integer" }
        }
    })
    .to_string()
}

/// Errors of the log, naming the file and the problem.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{file}: {source}")]
    Io { file: String, source: std::io::Error },
    #[error("{file}: {reason}")]
    Mcap { file: String, reason: String },
    #[error("{file}: {source}")]
    Integrity { file: String, source: IntegrityError },
    #[error("{file}: message {index} on {topic}: {reason}")]
    Decode { file: String, topic: String, index: usize, reason: String },
}

impl LogError {
    /// What went wrong in the `mcap` crate with `file`, said as a reader of our errors needs it:
    /// an I/O error as itself (mcap's own text, "I/O error from writing, or reading a compression
    /// stream", hides whether the disk was full).
    fn mcap(file: &str, e: &mcap::McapError) -> LogError {
        let reason = match e {
            mcap::McapError::Io(io) => io.to_string(),
            other => other.to_string(),
        };
        LogError::Mcap { file: file.into(), reason }
    }
}

/// What [`check_crcs`] found wrong with a file's bytes.
#[derive(Debug, thiserror::Error)]
pub enum IntegrityError {
    #[error("record {index}: {source}")]
    Record { index: usize, source: mcap::McapError },
    #[error("record {index} (a chunk): {source}")]
    Chunk { index: usize, source: ChunkError },
}

/// What is wrong with one chunk.
#[derive(Debug, thiserror::Error)]
pub enum ChunkError {
    #[error("a chunk header that does not parse")]
    Header,
    #[error("{0} bytes uncompressed, more than this file can hold")]
    TooLarge(u64),
    #[error("zstd: {0}")]
    Zstd(std::io::Error),
    #[error("compression `{0}`: this reader reads zstd or none")]
    Compression(String),
    #[error("{got} bytes uncompressed, the header says {header}")]
    Size { got: usize, header: u64 },
    #[error("the chunk's CRC does not match: the file is corrupt")]
    Crc,
    #[error("{0} bytes at its end, too few for a record")]
    Tail(usize),
    #[error("a record (opcode {opcode:#04x}) of {len} bytes where {left} are left")]
    Record { opcode: u8, len: u64, left: usize },
}

/// The lossless channels as a sink: robot `r`'s events on `/r/events`, its sweeps on
/// `/r/sweeps`; map pictures and floor fields are for viewers (see `viewers::mcap_sink`).
impl<W: Write + Seek> crate::sink::EventSink for McapLog<W> {
    fn emit(&mut self, robot: &str, item: crate::sink::Emitted) -> Result<(), crate::sink::SinkError> {
        use crate::sink::{Emitted, SinkError};
        match item {
            Emitted::Event(e) => self.write(&format!("/{robot}/events"), &e),
            Emitted::Sweep { at, data } => self.write_sweep(&format!("/{robot}/sweeps"), at, &data),
            Emitted::MapCells { .. } | Emitted::Predicted { .. } | Emitted::Grid { .. } => Ok(()),
        }
        .map_err(|e| SinkError(e.to_string()))
    }
}

/// An MCAP writer of events.
pub struct McapLog<W: Write + Seek> {
    writer: mcap::Writer<W>,
    file: String,
    schema: u16,
    channels: BTreeMap<String, u16>,
    sweep_channels: BTreeMap<String, u16>,
    /// Other JSON channels (Foxglove's): topic → channel, and schema name → schema.
    json_channels: BTreeMap<String, u16>,
    json_schemas: BTreeMap<String, u16>,
    sequence: u32,
}

impl McapLog<BufWriter<std::fs::File>> {
    /// Creates `path` (replacing it).
    pub fn create(path: &Path) -> Result<Self, LogError> {
        let file = path.display().to_string();
        let f = std::fs::File::create(path).map_err(|source| LogError::Io { file: file.clone(), source })?;
        Self::new(BufWriter::new(f), &file)
    }
}

impl<W: Write + Seek> McapLog<W> {
    /// A log written to `w`; `file` names it in errors.
    pub fn new(w: W, file: &str) -> Result<Self, LogError> {
        let err = |e: mcap::McapError| LogError::mcap(file, &e);
        let mut writer = mcap::WriteOptions::new()
            .library(LIBRARY)
            .profile("")
            .compression(Some(mcap::Compression::Zstd))
            .create(w)
            .map_err(err)?;
        let schema = writer.add_schema(SCHEMA_NAME, "jsonschema", event_schema().as_bytes()).map_err(err)?;
        let metadata = mcap::records::Metadata {
            name: "twin".into(),
            metadata: BTreeMap::from([("events_version".to_string(), VERSION.to_string())]),
        };
        writer.write_metadata(&metadata).map_err(err)?;
        Ok(McapLog {
            writer,
            file: file.into(),
            schema,
            channels: BTreeMap::new(),
            sweep_channels: BTreeMap::new(),
            json_channels: BTreeMap::new(),
            json_schemas: BTreeMap::new(),
            sequence: 0,
        })
    }

    /// Writes `event` on `topic` (the channel is made the first time a topic is used).
    pub fn write(&mut self, topic: &str, event: &Event) -> Result<(), LogError> {
        let channel = if let Some(&c) = self.channels.get(topic) {
            c
        } else {
            let c = self
                .writer
                .add_channel(self.schema, topic, "json", &BTreeMap::new())
                .map_err(|e| LogError::mcap(&self.file, &e))?;
            self.channels.insert(topic.to_string(), c);
            c
        };
        let data =
            serde_json::to_vec(event).map_err(|e| LogError::Mcap { file: self.file.clone(), reason: e.to_string() })?;
        let t = (event.time().ms().max(0) as u64) * 1_000_000;
        let header =
            mcap::records::MessageHeader { channel_id: channel, sequence: self.sequence, log_time: t, publish_time: t };
        self.sequence += 1;
        let file = &self.file;
        self.writer.write_to_known_channel(&header, &data).map_err(|e| LogError::mcap(file, &e))
    }

    /// Writes a sweep on `topic`, stamped `at` (when it was folded into the map).
    pub fn write_sweep(&mut self, topic: &str, at: crate::SimTime, sweep: &SweepData) -> Result<(), LogError> {
        let file = self.file.clone();
        let err = |e: mcap::McapError| LogError::mcap(&file, &e);
        let channel = if let Some(&c) = self.sweep_channels.get(topic) {
            c
        } else {
            let c = self.writer.add_channel(0, topic, SweepData::ENCODING, &BTreeMap::new()).map_err(err)?;
            self.sweep_channels.insert(topic.to_string(), c);
            c
        };
        let t = (at.ms().max(0) as u64) * 1_000_000;
        let header =
            mcap::records::MessageHeader { channel_id: channel, sequence: self.sequence, log_time: t, publish_time: t };
        self.sequence += 1;
        self.writer.write_to_known_channel(&header, &sweep.to_bytes()).map_err(err)
    }

    /// Writes `value` as JSON on `topic`, a channel of the JSON Schema `schema_name` (`schema`
    /// the schema's text, written once), stamped `at`: for viewers' well-known types.
    pub fn write_json(
        &mut self,
        topic: &str,
        schema_name: &str,
        schema: &str,
        at: crate::SimTime,
        value: &serde_json::Value,
    ) -> Result<(), LogError> {
        let file = self.file.clone();
        let err = |e: mcap::McapError| LogError::mcap(&file, &e);
        let sid = if let Some(&s) = self.json_schemas.get(schema_name) {
            s
        } else {
            let s = self.writer.add_schema(schema_name, "jsonschema", schema.as_bytes()).map_err(err)?;
            self.json_schemas.insert(schema_name.to_string(), s);
            s
        };
        let channel = if let Some(&c) = self.json_channels.get(topic) {
            c
        } else {
            let c = self.writer.add_channel(sid, topic, "json", &BTreeMap::new()).map_err(err)?;
            self.json_channels.insert(topic.to_string(), c);
            c
        };
        let t = (at.ms().max(0) as u64) * 1_000_000;
        let header =
            mcap::records::MessageHeader { channel_id: channel, sequence: self.sequence, log_time: t, publish_time: t };
        self.sequence += 1;
        let data =
            serde_json::to_vec(value).map_err(|e| LogError::Mcap { file: file.clone(), reason: e.to_string() })?;
        self.writer.write_to_known_channel(&header, &data).map_err(err)
    }

    /// Writes a metadata record.
    pub fn write_metadata(&mut self, name: &str, values: BTreeMap<String, String>) -> Result<(), LogError> {
        let file = self.file.clone();
        self.writer
            .write_metadata(&mcap::records::Metadata { name: name.into(), metadata: values })
            .map_err(|e| LogError::mcap(&file, &e))
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), LogError> {
        let file = self.file.clone();
        self.writer.finish().map_err(|e| LogError::mcap(&file, &e))?;
        Ok(())
    }
}

/// One message of a log.
#[derive(Clone, Debug, PartialEq)]
pub enum Entry {
    Event { topic: String, event: Event },
    Sweep { topic: String, at: crate::SimTime, sweep: SweepData },
}

/// A whole log: its messages in file order and its metadata records.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Log {
    pub entries: Vec<Entry>,
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// Reads a whole MCAP log. A truncated or corrupt file, a channel of another schema or encoding,
/// or an undecodable message is an error naming the file, the record and the reason.
pub fn read_log(path: &Path) -> Result<Log, LogError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| LogError::Io { file: file.clone(), source })?;
    read_log_from(&bytes, &file)
}

/// Where a log that lost its end (a killed writer: no summary, no footer) stops.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Cut {
    /// The bytes of complete records kept, and the file's size.
    pub kept: u64,
    pub size: u64,
    /// The complete chunks kept.
    pub chunks: usize,
    /// Why the rest was left: what is cut short there.
    pub reason: String,
}

impl std::fmt::Display for Cut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "no footer: the log stops at byte {} of {} ({}); {} complete chunk{} read",
            self.kept,
            self.size,
            self.reason,
            self.chunks,
            if self.chunks == 1 { "" } else { "s" }
        )
    }
}

/// Reads a whole MCAP log, or, if it ends without its footer (its writer was killed), every
/// record up to the last complete one, each complete chunk checked, with where and why it stops.
/// A log damaged anywhere but at its end is an error, as with [`read_log`].
pub fn read_log_or_cut(path: &Path) -> Result<(Log, Option<Cut>), LogError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| LogError::Io { file: file.clone(), source })?;
    read_log_or_cut_from(&bytes, &file)
}

pub fn read_log_or_cut_from(bytes: &[u8], file: &str) -> Result<(Log, Option<Cut>), LogError> {
    if ends_with_magic(bytes.len() as u64, &mut std::io::Cursor::new(bytes), file)? {
        return Ok((read_log_from(bytes, file)?, None));
    }
    let cut = scan_cut(&mut std::io::Cursor::new(bytes), bytes.len() as u64, file)?;
    let mut whole = bytes[..cut.kept as usize].to_vec();
    whole.extend_from_slice(&closing());
    Ok((read_log_from(&whole, file)?, Some(cut)))
}

/// Whether the log (of `size` bytes) ends with the magic, as a finished log does.
fn ends_with_magic<R: Read + Seek>(size: u64, r: &mut R, file: &str) -> Result<bool, LogError> {
    let io = |source| LogError::Io { file: file.into(), source };
    let n = mcap::MAGIC.len() as u64;
    if size < 2 * n {
        return Ok(false);
    }
    let mut end = vec![0u8; n as usize];
    r.seek(SeekFrom::Start(size - n)).map_err(io)?;
    r.read_exact(&mut end).map_err(io)?;
    r.seek(SeekFrom::Start(0)).map_err(io)?;
    Ok(end == mcap::MAGIC)
}

/// What closes complete records as a writer would close them with no summary: a data end (CRC 0:
/// not checked), a footer pointing at no summary, the magic.
fn closing() -> Vec<u8> {
    let mut tail = vec![mcap::records::op::DATA_END];
    tail.extend_from_slice(&4u64.to_le_bytes());
    tail.extend_from_slice(&0u32.to_le_bytes());
    tail.push(mcap::records::op::FOOTER);
    tail.extend_from_slice(&20u64.to_le_bytes());
    tail.extend_from_slice(&[0u8; 20]);
    tail.extend_from_slice(mcap::MAGIC);
    tail
}

/// Where a log that lost its end (read from `r`, of `size` bytes) stops: its complete records,
/// each chunk checked as it is read (one chunk in memory at a time).
fn scan_cut(r: &mut impl Read, size: u64, file: &str) -> Result<Cut, LogError> {
    let bad = |reason: String| LogError::Mcap { file: file.into(), reason };
    let io = |source| LogError::Io { file: file.into(), source };
    let mut magic = vec![0u8; mcap::MAGIC.len()];
    if size < magic.len() as u64 || r.read_exact(&mut magic).is_err() || magic != mcap::MAGIC {
        return Err(bad("not an MCAP file (no magic at its start)".into()));
    }
    let limit = record_limit(size);
    let (mut pos, mut chunks, mut records) = (mcap::MAGIC.len() as u64, 0usize, 0usize);
    let mut body = Vec::new();
    let reason = loop {
        let rest = size - pos;
        if rest == 0 {
            break "nothing after its last complete record".to_string();
        }
        if rest < 9 {
            break format!("a record's header cut short after {rest} bytes");
        }
        let mut head = [0u8; 9];
        r.read_exact(&mut head).map_err(io)?;
        let (op, len) = (head[0], u64::from_le_bytes(head[1..].try_into().expect("8 bytes")));
        let left = rest - 9;
        if len == u64::MAX && op == mcap::records::op::CHUNK {
            break format!("a chunk still being written ({left} bytes of it)");
        }
        if len > left {
            let what = if op == mcap::records::op::CHUNK { "a chunk" } else { "a record" };
            break format!("{what} of {len} bytes with {left} left");
        }
        match op {
            mcap::records::op::FOOTER | mcap::records::op::DATA_END => {
                return Err(bad(format!("record {records} ends the data, but the file does not end with the magic")));
            }
            mcap::records::op::CHUNK => {
                body.clear();
                r.by_ref().take(len).read_to_end(&mut body).map_err(io)?;
                check_chunk(&body, limit).map_err(|e| bad(format!("record {records} (chunk {chunks}): {e}")))?;
                chunks += 1;
            }
            _ => {
                std::io::copy(&mut r.by_ref().take(len), &mut std::io::sink()).map_err(io)?;
            }
        }
        records += 1;
        pos += 9 + len;
    };
    Ok(Cut { kept: pos, size, chunks, reason })
}

/// No record (nor a chunk's content) can be this long in a log of `size` bytes: a damaged length
/// is an error, not an attempt to allocate it.
fn record_limit(size: u64) -> usize {
    (size.min(usize::MAX as u64) as usize).saturating_mul(32).clamp(64 << 20, 4 << 30)
}

/// The fuzz build (`cfg(fuzzing)`, set by cargo-fuzz) reads past damaged CRCs, so that its
/// mutations reach the decoders behind them; every other build checks them.
const CHECK_CRCS: bool = !cfg!(fuzzing);

/// Checks every CRC the file carries: each chunk's, the data section's (which also covers the
/// records outside chunks, such as the message indexes) and the summary section's, with record
/// lengths bounded; and, before the `mcap` library reads a chunk, that its records fit it (the
/// library's reader subtracts a record's length from what is left of its chunk unchecked: a
/// damaged length wraps in release builds and panics in checked ones). The error is the reason,
/// for the caller to name the file.
pub fn check_crcs(bytes: &[u8]) -> Result<(), IntegrityError> {
    match check_stream(&mut std::io::Cursor::new(bytes), bytes.len() as u64) {
        Ok(checked) => checked,
        Err(e) => unreachable!("reading from memory cannot fail: {e}"),
    }
}

/// [`check_crcs`] of the bytes `r` gives (`size` of them), read a record at a time: the outer
/// error is the reader's.
fn check_stream(r: &mut impl Read, size: u64) -> std::io::Result<Result<(), IntegrityError>> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let limit = record_limit(size);
    let options = LinearReaderOptions::default()
        .with_record_length_limit(limit)
        .with_emit_chunks(true)
        .with_validate_data_section_crc(CHECK_CRCS)
        .with_validate_summary_section_crc(CHECK_CRCS);
    let mut reader = LinearReader::new_with_options(options);
    let mut records = 0usize;
    while let Some(event) = reader.next_event() {
        match event {
            Err(source) => return Ok(Err(IntegrityError::Record { index: records, source })),
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let got = read_some(r, reader.insert(n))?;
                reader.notify_read(got);
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                if opcode == mcap::records::op::CHUNK {
                    if let Err(source) = check_chunk(data, limit) {
                        return Ok(Err(IntegrityError::Chunk { index: records, source }));
                    }
                }
                records += 1;
            }
        }
    }
    Ok(Ok(()))
}

/// Fills as much of `buf` as the reader gives before its end (retrying interrupted reads).
fn read_some(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

/// A chunk's content: its size, its CRC, and its records each within it.
fn check_chunk(body: &[u8], limit: usize) -> Result<(), ChunkError> {
    let Ok(mcap::records::Record::Chunk { header, data }) = mcap::parse_record(mcap::records::op::CHUNK, body) else {
        return Err(ChunkError::Header);
    };
    if header.uncompressed_size > limit as u64 {
        return Err(ChunkError::TooLarge(header.uncompressed_size));
    }
    let content: std::borrow::Cow<[u8]> = match header.compression.as_str() {
        "" => data,
        "zstd" => zstd::bulk::decompress(&data, header.uncompressed_size as usize).map_err(ChunkError::Zstd)?.into(),
        c => return Err(ChunkError::Compression(c.into())),
    };
    if content.len() as u64 != header.uncompressed_size {
        return Err(ChunkError::Size { got: content.len(), header: header.uncompressed_size });
    }
    if CHECK_CRCS && header.uncompressed_crc != 0 && crc32fast::hash(&content) != header.uncompressed_crc {
        return Err(ChunkError::Crc);
    }
    let mut rest = &content[..];
    while !rest.is_empty() {
        let Some((head, body)) = rest.split_first_chunk::<9>() else {
            return Err(ChunkError::Tail(rest.len()));
        };
        let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        if len > body.len() as u64 {
            return Err(ChunkError::Record { opcode: head[0], len, left: body.len() });
        }
        rest = &body[len as usize..];
    }
    Ok(())
}

pub fn read_log_from(bytes: &[u8], file: &str) -> Result<Log, LogError> {
    check_crcs(bytes).map_err(|source| LogError::Integrity { file: file.into(), source })?;
    let entries = entries_of(bytes, file)?.map(|e| e.map(|(_, e)| e)).collect::<Result<_, _>>()?;
    Ok(Log { entries, metadata: metadata_of(bytes, file)? })
}

/// A log file on disk, checked whole (every CRC; a log that lost its end, see
/// [`read_log_or_cut`], up to where its complete records stop) and read from the file a record
/// at a time each time it is asked ([`LogFile::metadata`], [`LogFile::entries`]): a year's log is
/// never held in memory, neither its bytes nor its messages.
#[derive(Clone, Debug)]
pub struct LogFile {
    path: std::path::PathBuf,
    file: String,
    cut: Option<Cut>,
}

impl LogFile {
    /// Opens and checks `path`.
    pub fn open(path: &Path) -> Result<LogFile, LogError> {
        let file = path.display().to_string();
        let io = |source| LogError::Io { file: file.clone(), source };
        let mut f = std::fs::File::open(path).map_err(io)?;
        let size = f.metadata().map_err(io)?.len();
        let cut = if ends_with_magic(size, &mut f, &file)? {
            None
        } else {
            Some(scan_cut(&mut std::io::BufReader::with_capacity(1 << 20, &mut f), size, &file)?)
        };
        let log = LogFile { path: path.to_path_buf(), file: file.clone(), cut };
        let size = log.cut.as_ref().map_or(size, |c| c.kept + closing().len() as u64);
        check_stream(&mut log.reader()?, size)
            .map_err(io)?
            .map_err(|source| LogError::Integrity { file: log.file.clone(), source })?;
        Ok(log)
    }

    /// Where the log stops, if it lost its end.
    pub fn cut(&self) -> Option<&Cut> {
        self.cut.as_ref()
    }

    /// The log's bytes from its start: the file's, or its complete records closed.
    fn reader(&self) -> Result<Box<dyn Read>, LogError> {
        let f = std::fs::File::open(&self.path).map_err(|source| LogError::Io { file: self.file.clone(), source })?;
        let f = std::io::BufReader::with_capacity(1 << 20, f);
        Ok(match &self.cut {
            None => Box::new(f),
            Some(c) => Box::new(f.take(c.kept).chain(std::io::Cursor::new(closing()))),
        })
    }

    /// The log's metadata records.
    pub fn metadata(&self) -> Result<BTreeMap<String, BTreeMap<String, String>>, LogError> {
        metadata_from(self.reader()?, &self.file)
    }

    /// The log's entries in file order, read from the file as they are asked for.
    pub fn entries(&self) -> Result<Entries<Box<dyn Read>>, LogError> {
        Ok(Entries::new(self.reader()?, &self.file))
    }
}

/// The metadata records of a log's bytes.
pub fn metadata_of(bytes: &[u8], file: &str) -> Result<BTreeMap<String, BTreeMap<String, String>>, LogError> {
    metadata_from(bytes, file)
}

fn metadata_from(mut r: impl Read, file: &str) -> Result<BTreeMap<String, BTreeMap<String, String>>, LogError> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mcap_err = |e: mcap::McapError| LogError::mcap(file, &e);
    // Metadata records lie outside chunks: the chunks are passed over whole.
    let mut reader = LinearReader::new_with_options(LinearReaderOptions::default().with_emit_chunks(true));
    let mut metadata = BTreeMap::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(mcap_err)? {
            LinearReadEvent::ReadRequest(n) => {
                let got =
                    read_some(&mut r, reader.insert(n)).map_err(|source| LogError::Io { file: file.into(), source })?;
                reader.notify_read(got);
            }
            LinearReadEvent::Record { opcode, data } => {
                if opcode == mcap::records::op::METADATA {
                    if let mcap::records::Record::Metadata(md) = mcap::parse_record(opcode, data).map_err(mcap_err)? {
                        metadata.insert(md.name, md.metadata);
                    }
                }
            }
        }
    }
    Ok(metadata)
}

/// The entries of a log's bytes in file order, each with its message's index, decoded one at a
/// time (the viewers' channels left out). Check the CRCs first ([`check_crcs`]).
pub fn entries_of<'a>(bytes: &'a [u8], file: &str) -> Result<Entries<&'a [u8]>, LogError> {
    Ok(Entries::new(bytes, file))
}

/// A log's entries as they are read: each with its message's index (among the log's messages),
/// the viewers' channels left out. The first error ends them.
pub struct Entries<R: Read> {
    src: R,
    reader: mcap::sans_io::LinearReader,
    file: String,
    /// Schema id → name; channel id → (topic, schema name, message encoding).
    schemas: std::collections::HashMap<u16, String>,
    channels: std::collections::HashMap<u16, (String, String, String)>,
    index: usize,
    done: bool,
}

impl<R: Read> Entries<R> {
    fn new(src: R, file: &str) -> Self {
        Entries {
            src,
            reader: mcap::sans_io::LinearReader::new(),
            file: file.into(),
            schemas: Default::default(),
            channels: Default::default(),
            index: 0,
            done: false,
        }
    }

    /// The next entry, `None` at the end of the log.
    fn advance(&mut self) -> Result<Option<(usize, Entry)>, LogError> {
        use mcap::records::Record;
        use mcap::sans_io::LinearReadEvent;
        let file = self.file.as_str();
        let mcap_err = |index: usize, e: mcap::McapError| LogError::Mcap {
            file: file.into(),
            reason: format!("record {index}: {e}"),
        };
        while let Some(event) = self.reader.next_event() {
            let (opcode, data) = match event.map_err(|e| mcap_err(self.index, e))? {
                LinearReadEvent::ReadRequest(n) => {
                    let got = read_some(&mut self.src, self.reader.insert(n))
                        .map_err(|source| LogError::Io { file: file.into(), source })?;
                    self.reader.notify_read(got);
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            let index = self.index;
            let (header, data) = match mcap::parse_record(opcode, data).map_err(|e| mcap_err(index, e))? {
                Record::Schema { header, .. } => {
                    self.schemas.insert(header.id, header.name);
                    continue;
                }
                Record::Channel(c) => {
                    let schema = match c.schema_id {
                        0 => String::new(),
                        id => match self.schemas.get(&id) {
                            Some(s) => s.clone(),
                            None => return Err(mcap_err(index, mcap::McapError::UnknownSchema(c.topic, id))),
                        },
                    };
                    self.channels.insert(c.id, (c.topic, schema, c.message_encoding));
                    continue;
                }
                Record::Message { header, data } => (header, data),
                _ => continue,
            };
            self.index += 1;
            let Some((topic, schema, encoding)) = self.channels.get(&header.channel_id) else {
                return Err(mcap_err(index, mcap::McapError::UnknownChannel(header.sequence, header.channel_id)));
            };
            let bad = |reason: String| LogError::Decode { file: file.into(), topic: topic.clone(), index, reason };
            let entry = match (schema.as_str(), encoding.as_str()) {
                (SCHEMA_NAME, "json") => match serde_json::from_slice(&data) {
                    Ok(event) => Entry::Event { topic: topic.clone(), event },
                    Err(e) => return Err(bad(e.to_string())),
                },
                ("", e) if SweepData::ENCODINGS.contains(&e) => match SweepData::from_bytes(&data) {
                    Ok(sweep) => Entry::Sweep {
                        topic: topic.clone(),
                        at: crate::SimTime((header.log_time / 1_000_000) as i64),
                        sweep,
                    },
                    Err(e) => return Err(bad(e.to_string())),
                },
                // Viewers' channels (Foxglove's well-known schemas) are for people, not for replays.
                (s, "json") if s.starts_with("foxglove.") => continue,
                (s, e) => return Err(bad(format!("schema `{s}`, encoding `{e}`: not a channel of a twin log"))),
            };
            return Ok(Some((index, entry)));
        }
        Ok(None)
    }
}

impl<R: Read> Iterator for Entries<R> {
    type Item = Result<(usize, Entry), LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let next = self.advance().transpose();
        if !matches!(next, Some(Ok(_))) {
            self.done = true;
        }
        next
    }
}

impl Log {
    /// The events, in file order, with their topics (sweeps left out).
    pub fn events(self) -> Vec<(String, Event)> {
        self.entries
            .into_iter()
            .filter_map(|e| match e {
                Entry::Event { topic, event } => Some((topic, event)),
                Entry::Sweep { .. } => None,
            })
            .collect()
    }
}

/// Reads every event of an MCAP log, in file order, with its topic (sweeps left out).
pub fn read_events(path: &Path) -> Result<Vec<(String, Event)>, LogError> {
    Ok(read_log(path)?.events())
}

pub fn read_events_from(bytes: &[u8], file: &str) -> Result<Vec<(String, Event)>, LogError> {
    Ok(read_log_from(bytes, file)?.events())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SimTime;

    fn sample() -> Vec<Event> {
        vec![
            Event::Undocked { time: SimTime(1000), battery: 0.9 },
            Event::GoalBlocked { time: SimTime(2000), goal: 1, retry: true },
            Event::Docked { time: SimTime(3000), battery: 0.8 },
        ]
    }

    fn write(events: &[Event]) -> Vec<u8> {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut log = McapLog::new(&mut buf, "mem").unwrap();
        for e in events {
            log.write("/st/events", e).unwrap();
        }
        log.finish().unwrap();
        buf.into_inner()
    }

    /// A file on a disk that fills after `room` bytes.
    struct Full {
        inner: std::io::Cursor<Vec<u8>>,
        room: usize,
    }

    impl Write for Full {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            if self.inner.get_ref().len() + b.len() > self.room {
                return Err(std::io::Error::from_raw_os_error(28));
            }
            self.inner.write(b)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Seek for Full {
        fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
            self.inner.seek(to)
        }
    }

    /// The disk's own error reaches the user, not the mcap crate's "I/O error from writing".
    #[test]
    fn a_full_disk_is_said_as_such() {
        let full = Full { inner: std::io::Cursor::new(Vec::new()), room: 600 };
        let first = McapLog::new(full, "run.mcap").and_then(|mut log| {
            for k in 0..2000 {
                log.write("/st/events", &Event::Docked { time: SimTime(k), battery: 0.5 })?;
            }
            log.finish()
        });
        let e = first.expect_err("the disk fills").to_string();
        assert_eq!(e, format!("run.mcap: {}", std::io::Error::from_raw_os_error(28)));
    }

    #[test]
    fn events_round_trip_and_bytes_are_stable() {
        let a = write(&sample());
        assert_eq!(a, write(&sample()), "same events, same bytes");
        let back = read_events_from(&a, "mem").unwrap();
        assert_eq!(back.iter().map(|(_, e)| e.clone()).collect::<Vec<_>>(), sample());
        assert!(back.iter().all(|(t, _)| t == "/st/events"));
        assert!(a.windows(LIBRARY.len()).any(|w| w == LIBRARY.as_bytes()));
    }

    #[test]
    fn sweeps_and_metadata_round_trip() {
        let sweep = SweepData {
            time: SimTime(5000),
            origin: [1.0, 2.0, 1.7],
            pan: 2,
            tilt: 2,
            tilt_min_deg: -45.0,
            tilt_max_deg: 45.0,
            range: 4.0,
            ranges: vec![0, 1500, 65535, 3999],
        };
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut log = McapLog::new(&mut buf, "mem").unwrap();
        log.write_metadata("twin.config", BTreeMap::from([("map".to_string(), "{}".to_string())])).unwrap();
        log.write("/st/events", &sample()[0]).unwrap();
        log.write_sweep("/st/sweeps", SimTime(6000), &sweep).unwrap();
        log.finish().unwrap();
        let back = read_log_from(&buf.into_inner(), "mem").unwrap();
        assert_eq!(back.entries.len(), 2);
        assert_eq!(back.entries[1], Entry::Sweep { topic: "/st/sweeps".into(), at: SimTime(6000), sweep });
        assert_eq!(back.metadata["twin.config"]["map"], "{}");
        assert_eq!(back.metadata["twin"]["events_version"], VERSION.to_string());
    }

    #[test]
    fn a_log_without_its_end_is_read_to_its_last_chunk() {
        // Enough events for several chunks.
        let many: Vec<Event> = (0..40_000)
            .map(|i| Event::GoalBlocked { time: SimTime(i * 1000), goal: i as usize, retry: i % 2 == 0 })
            .collect();
        let whole = write(&many);
        let (log, cut) = read_log_or_cut_from(&whole, "whole.mcap").unwrap();
        assert!(cut.is_none() && log.entries.len() == many.len());
        let half = &whole[..whole.len() / 2];
        assert!(read_log_from(half, "half.mcap").is_err());
        let (log, cut) = read_log_or_cut_from(half, "half.mcap").unwrap();
        let cut = cut.unwrap();
        assert!(cut.chunks >= 1 && cut.kept < half.len() as u64 && cut.size == half.len() as u64, "{cut}");
        assert!(cut.to_string().starts_with("no footer: the log stops at byte "), "{cut}");
        // What is read is a prefix of what was written.
        let events: Vec<Event> = log.events().into_iter().map(|(_, e)| e).collect();
        assert!(!events.is_empty() && events.len() < many.len());
        assert_eq!(events[..], many[..events.len()]);
        // A damaged chunk before the end is still an error: the first chunk's uncompressed size
        // made one more.
        let mut bad = half.to_vec();
        let mut p = mcap::MAGIC.len();
        while bad[p] != mcap::records::op::CHUNK {
            p += 9 + u64::from_le_bytes(bad[p + 1..p + 9].try_into().unwrap()) as usize;
        }
        bad[p + 9 + 16] = bad[p + 9 + 16].wrapping_add(1);
        match read_log_or_cut_from(&bad, "bad.mcap") {
            Ok(_) => panic!("a damaged chunk was read"),
            Err(e) => assert!(e.to_string().starts_with("bad.mcap: record "), "{e}"),
        }
    }

    #[test]
    fn a_log_file_is_read_from_disk_as_from_memory_whole_or_cut() {
        let many: Vec<Event> = (0..40_000)
            .map(|i| Event::GoalBlocked { time: SimTime(i * 1000), goal: i as usize, retry: i % 3 == 0 })
            .collect();
        let whole = write(&many);
        let dir = std::env::temp_dir().join(format!("twin-logfile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (name, bytes) in [("whole.mcap", &whole[..]), ("half.mcap", &whole[..whole.len() / 2])] {
            let path = dir.join(name);
            std::fs::write(&path, bytes).unwrap();
            let (log, cut) = read_log_or_cut_from(bytes, &path.display().to_string()).unwrap();
            let file = LogFile::open(&path).unwrap();
            assert_eq!(file.cut(), cut.as_ref(), "{name}");
            assert_eq!(file.metadata().unwrap(), log.metadata, "{name}");
            let entries: Vec<Entry> = file.entries().unwrap().map(|e| e.unwrap().1).collect();
            assert_eq!(entries, log.entries, "{name}");
            assert_eq!(entries.len() == many.len(), cut.is_none(), "{name}");
        }
        // A damaged byte in the middle is an error naming the file, found when it is opened.
        let mut bad = whole.clone();
        let mid = bad.len() / 3;
        bad[mid] ^= 0x55;
        let path = dir.join("bad.mcap");
        std::fs::write(&path, &bad).unwrap();
        let e = LogFile::open(&path).unwrap_err().to_string();
        assert!(e.starts_with(&format!("{}: ", path.display())), "{e}");
        let e = LogFile::open(&dir.join("absent.mcap")).unwrap_err().to_string();
        assert!(e.contains("absent.mcap"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn truncated_and_foreign_files_are_errors() {
        let a = write(&sample());
        let e = read_events_from(&a[..a.len() / 2], "cut.mcap").unwrap_err().to_string();
        assert!(e.starts_with("cut.mcap: "), "{e}");
        let e = read_events_from(b"not an mcap file at all", "x.txt").unwrap_err().to_string();
        assert!(e.starts_with("x.txt: "), "{e}");
    }
}
