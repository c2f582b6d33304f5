//! The lossless MCAP log of a run: per robot an event channel (`/st/events`, `/so/events`), each
//! message an [`Event`] in JSON (`message_encoding` `json`) with its JSON Schema in the file
//! (`jsonschema`, schema `twin.Event`), and a sweep channel (`/st/sweeps`, ...) of
//! [`SweepData`] (`message_encoding` `twin.sweep.v2`, or `v1` in older logs; its layout documented there), stamped with
//! the simulated time (nanoseconds since the epoch). The file carries a `twin` metadata record
//! with the vocabulary's version, and no wall clock: the same run gives the same bytes. Chunks are
//! zstd-compressed.

use crate::{Event, SweepData, VERSION};
use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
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
        let err = |e: mcap::McapError| LogError::Mcap { file: file.into(), reason: e.to_string() };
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
                .map_err(|e| LogError::Mcap { file: self.file.clone(), reason: e.to_string() })?;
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
        self.writer
            .write_to_known_channel(&header, &data)
            .map_err(|e| LogError::Mcap { file: file.clone(), reason: e.to_string() })
    }

    /// Writes a sweep on `topic`, stamped `at` (when it was folded into the map).
    pub fn write_sweep(&mut self, topic: &str, at: crate::SimTime, sweep: &SweepData) -> Result<(), LogError> {
        let file = self.file.clone();
        let err = |e: mcap::McapError| LogError::Mcap { file: file.clone(), reason: e.to_string() };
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
        let err = |e: mcap::McapError| LogError::Mcap { file: file.clone(), reason: e.to_string() };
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
            .map_err(|e| LogError::Mcap { file, reason: e.to_string() })
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<(), LogError> {
        let file = self.file.clone();
        self.writer.finish().map_err(|e| LogError::Mcap { file, reason: e.to_string() })?;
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
    if bytes.len() >= 2 * mcap::MAGIC.len() && bytes.ends_with(mcap::MAGIC) {
        return Ok((read_log_from(bytes, file)?, None));
    }
    let (whole, cut) = close_cut(bytes, file)?;
    Ok((read_log_from(&whole, file)?, Some(cut)))
}

/// A log that lost its end, closed where its complete records stop (as a writer would close it
/// with no summary), and where that is.
fn close_cut(bytes: &[u8], file: &str) -> Result<(Vec<u8>, Cut), LogError> {
    let bad = |reason: String| LogError::Mcap { file: file.into(), reason };
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(bad("not an MCAP file (no magic at its start)".into()));
    }
    let limit = bytes.len().saturating_mul(32).clamp(64 << 20, 4 << 30);
    let (mut pos, mut chunks, mut records) = (mcap::MAGIC.len(), 0usize, 0usize);
    let reason = loop {
        let rest = &bytes[pos..];
        if rest.is_empty() {
            break "nothing after its last complete record".to_string();
        }
        let Some((head, body)) = rest.split_first_chunk::<9>() else {
            break format!("a record's header cut short after {} bytes", rest.len());
        };
        let (op, len) = (head[0], u64::from_le_bytes(head[1..].try_into().expect("8 bytes")));
        if len == u64::MAX && op == mcap::records::op::CHUNK {
            break format!("a chunk still being written ({} bytes of it)", body.len());
        }
        if len > body.len() as u64 {
            let what = if op == mcap::records::op::CHUNK { "a chunk" } else { "a record" };
            break format!("{what} of {len} bytes with {} left", body.len());
        }
        let body = &body[..len as usize];
        match op {
            mcap::records::op::FOOTER | mcap::records::op::DATA_END => {
                return Err(bad(format!("record {records} ends the data, but the file does not end with the magic")));
            }
            mcap::records::op::CHUNK => {
                check_chunk(body, limit).map_err(|e| bad(format!("record {records} (chunk {chunks}): {e}")))?;
                chunks += 1;
            }
            _ => {}
        }
        records += 1;
        pos += 9 + len as usize;
    };
    // The complete records, closed as a writer would close them with no summary: a data end
    // (CRC 0: not checked), a footer pointing at no summary, the magic.
    let mut whole = bytes[..pos].to_vec();
    whole.push(mcap::records::op::DATA_END);
    whole.extend_from_slice(&4u64.to_le_bytes());
    whole.extend_from_slice(&0u32.to_le_bytes());
    whole.push(mcap::records::op::FOOTER);
    whole.extend_from_slice(&20u64.to_le_bytes());
    whole.extend_from_slice(&[0u8; 20]);
    whole.extend_from_slice(mcap::MAGIC);
    Ok((whole, Cut { kept: pos as u64, size: bytes.len() as u64, chunks, reason }))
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
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    // No record (nor a chunk's content) can be this long in a log of this size: a damaged length
    // is an error, not an attempt to allocate it.
    let limit = bytes.len().saturating_mul(32).clamp(64 << 20, 4 << 30);
    let options = LinearReaderOptions::default()
        .with_record_length_limit(limit)
        .with_emit_chunks(true)
        .with_validate_data_section_crc(CHECK_CRCS)
        .with_validate_summary_section_crc(CHECK_CRCS);
    let mut reader = LinearReader::new_with_options(options);
    let (mut pos, mut records) = (0usize, 0usize);
    while let Some(event) = reader.next_event() {
        match event.map_err(|source| IntegrityError::Record { index: records, source })? {
            LinearReadEvent::ReadRequest(n) => {
                let n = n.min(bytes.len() - pos);
                reader.insert(n).copy_from_slice(&bytes[pos..pos + n]);
                reader.notify_read(n);
                pos += n;
            }
            LinearReadEvent::Record { opcode, data } => {
                if opcode == mcap::records::op::CHUNK {
                    check_chunk(data, limit).map_err(|source| IntegrityError::Chunk { index: records, source })?;
                }
                records += 1;
            }
        }
    }
    Ok(())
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

/// A log's bytes, whole (a log that lost its end closed where its complete records stop, see
/// [`read_log_or_cut`]) and with every CRC checked, to be read a message at a time
/// ([`metadata_of`], [`entries_of`]): a year's log is never held decoded in memory.
pub fn read_checked(path: &Path) -> Result<(Vec<u8>, Option<Cut>), LogError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| LogError::Io { file: file.clone(), source })?;
    let (bytes, cut) = if bytes.len() >= 2 * mcap::MAGIC.len() && bytes.ends_with(mcap::MAGIC) {
        (bytes, None)
    } else {
        let (whole, cut) = close_cut(&bytes, &file)?;
        (whole, Some(cut))
    };
    check_crcs(&bytes).map_err(|source| LogError::Integrity { file: file.clone(), source })?;
    Ok((bytes, cut))
}

/// The metadata records of a log's bytes.
pub fn metadata_of(bytes: &[u8], file: &str) -> Result<BTreeMap<String, BTreeMap<String, String>>, LogError> {
    let mcap_err = |e: mcap::McapError| LogError::Mcap { file: file.into(), reason: e.to_string() };
    let mut metadata = BTreeMap::new();
    for record in mcap::read::LinearReader::new(bytes).map_err(mcap_err)? {
        if let Ok(mcap::records::Record::Metadata(md)) = record {
            metadata.insert(md.name, md.metadata);
        }
    }
    Ok(metadata)
}

/// The entries of a log's bytes in file order, each with its message's index, decoded one at a
/// time (the viewers' channels left out). Check the CRCs first ([`check_crcs`]).
pub fn entries_of<'a>(
    bytes: &'a [u8],
    file: &'a str,
) -> Result<impl Iterator<Item = Result<(usize, Entry), LogError>> + 'a, LogError> {
    let mcap_err = |e: mcap::McapError| LogError::Mcap { file: file.into(), reason: e.to_string() };
    let stream = mcap::MessageStream::new(bytes).map_err(mcap_err)?;
    Ok(stream.enumerate().filter_map(move |(index, m)| {
        let m = match m {
            Ok(m) => m,
            Err(e) => return Some(Err(LogError::Mcap { file: file.into(), reason: format!("record {index}: {e}") })),
        };
        let topic = m.channel.topic.clone();
        let bad = |reason: String| LogError::Decode { file: file.into(), topic: topic.clone(), index, reason };
        let schema = m.channel.schema.as_ref().map(|s| s.name.as_str()).unwrap_or("");
        let entry = match (schema, m.channel.message_encoding.as_str()) {
            (SCHEMA_NAME, "json") => match serde_json::from_slice(&m.data) {
                Ok(event) => Ok(Entry::Event { topic, event }),
                Err(e) => Err(bad(e.to_string())),
            },
            ("", e) if SweepData::ENCODINGS.contains(&e) => match SweepData::from_bytes(&m.data) {
                Ok(sweep) => Ok(Entry::Sweep { topic, at: crate::SimTime((m.log_time / 1_000_000) as i64), sweep }),
                Err(e) => Err(bad(e.to_string())),
            },
            // Viewers' channels (Foxglove's well-known schemas) are for people, not for replays.
            (s, "json") if s.starts_with("foxglove.") => return None,
            (s, e) => Err(bad(format!("schema `{s}`, encoding `{e}`: not a channel of a twin log"))),
        };
        Some(entry.map(|e| (index, e)))
    }))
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
    fn truncated_and_foreign_files_are_errors() {
        let a = write(&sample());
        let e = read_events_from(&a[..a.len() / 2], "cut.mcap").unwrap_err().to_string();
        assert!(e.starts_with("cut.mcap: "), "{e}");
        let e = read_events_from(b"not an mcap file at all", "x.txt").unwrap_err().to_string();
        assert!(e.starts_with("x.txt: "), "{e}");
    }
}
