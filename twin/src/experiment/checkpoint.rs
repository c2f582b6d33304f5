//! A run's checkpoints: at every midnight inside the run, both robots' whole state
//! (`Run::save_state_into`) and how far the run's stream had gone, in `checkpoint.bin` (versioned and
//! checksummed like a map file, written whole or not at all); and `run.journal`, the stream the
//! run's sinks (its MCAP log, its Rerun recording) were given, so that a resumed run gives its
//! sinks again exactly what they took before the checkpoint (the MCAP log rewritten from it) and
//! then goes on. Both files are removed when the run ends.
//!
//! `checkpoint.bin`: the magic `TWINCKPT`, the format version (u32), the payload's length (u64)
//! and CRC-32 (u32), little-endian, then the payload ([`Checkpoint`], postcard). A checkpoint
//! keeps the robots' state, not their records: those go, a day at a time, to `records.bin` (the
//! magic `TWINRECS` and the version, then per day a frame: its length (u64), CRC-32 (u32) and
//! payload ([`RecordsFrame`], postcard)), appended and synced before the checkpoint that counts
//! it is written; a resumed run reads the frames the checkpoint counts and cuts off the rest. So
//! a year's checkpoint is the size of the state, whatever the length of the records.
//! `run.journal`: a zstd stream of items, each its length (u32), then the robot's name (a length
//! byte and the name), a kind byte and the item: an event as JSON (its vocabulary is internally
//! tagged, which postcard does not read), a sweep as its time (i64) and `SweepData` bytes, the rest
//! as postcard.

pub use super::spill::{SavedState, Spilled};
use events::sink::{Emitted, EventSink, SinkError};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, VecDeque};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

pub const CHECKPOINT: &str = "checkpoint.bin";
pub const JOURNAL: &str = "run.journal";
pub const RECORDS: &str = "records.bin";
/// The journal a resumed run writes from the old one, before it takes the old one's name.
pub const JOURNAL_PART: &str = "run.journal.part";
const RECORDS_MAGIC: &[u8; 8] = b"TWINRECS";
const MAGIC: &[u8; 8] = b"TWINCKPT";
/// The checkpoint format this program writes and reads (5: at any slot start, not only at
/// midnight; 7: the state's plain arrays as bytes, `crate::plain`).
pub const VERSION: u32 = 7;
/// The program that wrote a checkpoint: a checkpoint resumes only in the same program.
pub const PROGRAM: &str = concat!("twin ", env!("CARGO_PKG_VERSION"));

/// How a run is stopped on request (SIGTERM, Ctrl-C): once `requested` is set, the robots agree
/// on the first slot start every one of them can still reach (the robot furthest ahead's next),
/// each writes its part of a checkpoint there and stops; the run ends with
/// [`super::RunError::Stopped`], the checkpoint and the journal before it whole, and `--resume`
/// goes on from there. A robot ahead stops at once; one behind catches up (at most the lead the
/// scorer allows, a day of one robot).
#[derive(Debug)]
pub struct Stop {
    /// Set from outside (a signal handler): stop at the next slot start all robots can reach.
    pub requested: Arc<std::sync::atomic::AtomicBool>,
    agreed: Mutex<Agreement>,
    /// The slot of the last checkpoint written after the request (`u32::MAX`: none).
    written: std::sync::atomic::AtomicU32,
}

#[derive(Debug)]
struct Agreement {
    /// Each robot's last slot start reached (`None`: its run is over).
    at: Vec<Option<u32>>,
    /// The slot start the robots stop at, once agreed.
    target: Option<u32>,
}

impl Stop {
    /// For `robots` robots whose runs start (or go on) at slot `from`.
    pub fn new(requested: Arc<std::sync::atomic::AtomicBool>, robots: usize, from: u32) -> Self {
        Stop {
            requested,
            agreed: Mutex::new(Agreement { at: vec![Some(from); robots], target: None }),
            written: u32::MAX.into(),
        }
    }

    /// Robot `k` is at the start of slot `slot` (every slot start, in order): whether it writes
    /// its part of the stop's checkpoint here and stops. The first robot to find the request
    /// fixes the slot: its own, or the one after the furthest slot start another robot reached
    /// (that robot may be inside that slot already), whichever is later; none when another
    /// robot's run is already over (its state is gone: the run goes on to its end).
    pub fn at_slot(&self, k: usize, slot: u32) -> bool {
        let mut a = self.agreed.lock().expect("the stop's agreement");
        a.at[k] = Some(slot);
        if a.target.is_none() && self.requested.load(std::sync::atomic::Ordering::SeqCst) {
            // A robot whose run is over has no state to give: the run goes on to its end.
            let others: Option<Vec<u32>> =
                a.at.iter().enumerate().filter(|&(j, _)| j != k).map(|(_, s)| s.map(|s| s + 1)).collect();
            a.target = Some(others.map_or(u32::MAX, |o| o.into_iter().fold(slot, u32::max)));
        }
        a.target == Some(slot)
    }

    /// Robot `k`'s run is over (or failed): the others do not wait for it.
    pub fn finished(&self, k: usize) {
        self.agreed.lock().expect("the stop's agreement").at[k] = None;
    }

    /// The checkpoint of slot `slot` is written.
    fn written(&self, slot: u32) {
        if self.requested.load(std::sync::atomic::Ordering::SeqCst) {
            self.written.store(slot, std::sync::atomic::Ordering::SeqCst);
        }
    }

    /// The slot the robots agreed to stop at, if they did.
    pub fn target(&self) -> Option<u32> {
        self.agreed.lock().expect("the stop's agreement").target
    }

    /// The slot of the last checkpoint written after the request.
    pub fn written_at(&self) -> Option<u32> {
        let s = self.written.load(std::sync::atomic::Ordering::SeqCst);
        (s != u32::MAX).then_some(s)
    }
}

/// A checkpoint that cannot be used: the file and the problem.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {reason}")]
pub struct CheckpointError {
    pub file: String,
    pub reason: String,
}

/// What a checkpoint holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The program that wrote it.
    pub program: String,
    /// The run's configuration (`config.toml`'s text) and how it was run.
    pub config: String,
    pub logs: String,
    pub view_stride: u64,
    /// Checkpoints every this many slots (0: only at a stop); kept by a resumed run.
    pub every_slots: u32,
    /// The slot that starts at the checkpoint, the midnights before it (the days whose records
    /// are in `records.bin`), and the items of the run's stream given to its sinks before it.
    pub slot: u32,
    pub day: u32,
    pub items: u64,
    /// Each robot's name and state, in the order of the run's strategies (a state between two
    /// midnights keeps its records since the last). Each state as postcard's bytes (its length,
    /// then the bytes: what a sequence of `u8` is too, written and read at once).
    #[serde(with = "states")]
    pub robots: Vec<(String, SavedState)>,
    /// The length of `records.bin` that holds every robot's records before the last midnight.
    pub records_len: u64,
    /// Every robot's scores of the slots from the last midnight to the checkpoint.
    pub scores: Vec<Vec<super::metrics::SlotScore>>,
}

/// The robots' states as byte strings (the same bytes as a sequence of `u8`, without a call per
/// byte). A spilled state is written by [`write`], which copies its file; serde writes held ones.
mod states {
    use super::SavedState;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(robots: &[(String, SavedState)], s: S) -> Result<S::Ok, S::Error> {
        fn held<E: serde::ser::Error>(state: &SavedState) -> Result<&serde_bytes::Bytes, E> {
            match state {
                SavedState::Held(b) => Ok(serde_bytes::Bytes::new(b)),
                SavedState::Spilled(f) => Err(serde::ser::Error::custom(format!(
                    "{}: a spilled state is copied by checkpoint::write, not serialized",
                    f.path().display()
                ))),
            }
        }
        let robots: Vec<_> =
            robots.iter().map(|(name, state)| held::<S::Error>(state).map(|b| (name, b))).collect::<Result<_, _>>()?;
        s.collect_seq(robots)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<(String, SavedState)>, D::Error> {
        let robots: Vec<(String, serde_bytes::ByteBuf)> = Deserialize::deserialize(d)?;
        Ok(robots.into_iter().map(|(name, state)| (name, SavedState::Held(state.into_vec()))).collect())
    }

    #[cfg(test)]
    mod tests {
        /// The checkpoint's robots before the byte strings, for the same bytes.
        #[derive(serde::Serialize)]
        struct AsSeq(Vec<(String, Vec<u8>)>);
        #[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
        struct AsBytes(#[serde(with = "super")] Vec<(String, super::SavedState)>);

        #[test]
        fn the_states_are_the_bytes_a_sequence_of_u8_was() {
            let robots: Vec<(String, Vec<u8>)> =
                vec![("st".to_string(), (0..=255u8).cycle().take(70_000).collect()), ("so".into(), vec![])];
            let held = || robots.iter().map(|(n, s)| (n.clone(), super::SavedState::Held(s.clone()))).collect();
            let bytes = postcard::to_stdvec(&AsBytes(held())).unwrap();
            assert_eq!(bytes, postcard::to_stdvec(&AsSeq(robots.clone())).unwrap());
            assert_eq!(postcard::from_bytes::<AsBytes>(&bytes).unwrap(), AsBytes(held()));
        }
    }
}

/// One day of every robot's records and scores, a frame of `records.bin`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordsFrame {
    /// The day that ends (its midnight the checkpoint's).
    pub day: u32,
    /// Each robot's records of the day, in the order of the run's strategies.
    pub robots: Vec<super::DayRecords>,
    /// Each robot's scores of the day's slots.
    pub scores: Vec<Vec<super::metrics::SlotScore>>,
}

/// `records.bin` of a run, open for appending.
pub struct RecordsFile {
    path: PathBuf,
    file: std::fs::File,
    len: u64,
}

impl RecordsFile {
    /// A new `dir/records.bin` (a run from its start).
    pub fn create(dir: &Path) -> Result<Self, CheckpointError> {
        let path = dir.join(RECORDS);
        let mut file = std::fs::File::create(&path).map_err(|e| err(&path, e.to_string()))?;
        let mut head = RECORDS_MAGIC.to_vec();
        head.extend_from_slice(&VERSION.to_le_bytes());
        file.write_all(&head).map_err(|e| err(&path, e.to_string()))?;
        Ok(RecordsFile { path, file, len: head.len() as u64 })
    }

    /// `dir/records.bin` cut to `len` (what a checkpoint counts), for a resumed run to append to.
    pub fn reopen(dir: &Path, len: u64) -> Result<Self, CheckpointError> {
        let path = dir.join(RECORDS);
        let file = std::fs::OpenOptions::new().write(true).open(&path).map_err(|e| err(&path, e.to_string()))?;
        file.set_len(len).map_err(|e| err(&path, e.to_string()))?;
        let mut r = RecordsFile { path, file, len };
        std::io::Seek::seek(&mut r.file, std::io::SeekFrom::Start(len)).map_err(|e| err(&r.path, e.to_string()))?;
        Ok(r)
    }

    /// Appends a day's frame and syncs it; the file's length after it.
    pub fn append(&mut self, frame: &RecordsFrame) -> Result<u64, CheckpointError> {
        let payload = postcard::to_stdvec(frame).map_err(|e| err(&self.path, e.to_string()))?;
        let mut bytes = Vec::with_capacity(payload.len() + 12);
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        bytes.extend_from_slice(&payload);
        self.file.write_all(&bytes).and_then(|()| self.file.sync_data()).map_err(|e| err(&self.path, e.to_string()))?;
        self.len += bytes.len() as u64;
        Ok(self.len)
    }
}

/// The frames of the first `len` bytes of a records file (what a checkpoint counts).
pub fn read_records(path: &Path, len: u64) -> Result<Vec<RecordsFrame>, CheckpointError> {
    let bytes = std::fs::read(path).map_err(|e| err(path, e.to_string()))?;
    if (bytes.len() as u64) < len {
        return Err(err(
            path,
            format!("{} bytes where the checkpoint counts {len}: the file is cut short", bytes.len()),
        ));
    }
    let bytes = &bytes[..len as usize];
    if bytes.len() < 12 || &bytes[..8] != RECORDS_MAGIC {
        return Err(err(path, "not a records file of twin (no TWINRECS magic)"));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != VERSION {
        return Err(err(path, format!("records format version {version}; this program reads version {VERSION}")));
    }
    let mut at = 12;
    let mut frames = Vec::new();
    while at < bytes.len() {
        let head = bytes.get(at..at + 12).ok_or_else(|| err(path, format!("a frame cut short at byte {at}")))?;
        let n = u64::from_le_bytes(head[..8].try_into().expect("8 bytes")) as usize;
        let crc = u32::from_le_bytes(head[8..12].try_into().expect("4 bytes"));
        let payload =
            bytes.get(at + 12..at + 12 + n).ok_or_else(|| err(path, format!("a frame cut short at byte {at}")))?;
        if crc32fast::hash(payload) != crc {
            return Err(err(path, format!("the frame at byte {at}: the checksum does not match: the file is damaged")));
        }
        frames.push(postcard::from_bytes(payload).map_err(|e| err(path, format!("the frame at byte {at}: {e}")))?);
        at += 12 + n;
    }
    Ok(frames)
}

fn err(file: &Path, reason: impl Into<String>) -> CheckpointError {
    CheckpointError { file: file.display().to_string(), reason: reason.into() }
}

/// Writes `c` to `path` through a temporary file renamed into place (a spilled state's file
/// copied into it: the same bytes as the state held).
pub fn write(path: &Path, c: &Checkpoint) -> Result<(), CheckpointError> {
    let parts = payload_parts(c).map_err(|e| err(path, e.to_string()))?;
    let mut crc = crc32fast::Hasher::new();
    for p in &parts {
        match p {
            Part::Bytes(b) => crc.update(b),
            Part::File(s) => crc.combine(&crc32fast::Hasher::new_with_initial_len(s.crc, s.len)),
        }
    }
    let len: u64 = parts.iter().map(Part::len).sum();
    let mut head = Vec::with_capacity(24);
    head.extend_from_slice(MAGIC);
    head.extend_from_slice(&VERSION.to_le_bytes());
    head.extend_from_slice(&len.to_le_bytes());
    head.extend_from_slice(&crc.finalize().to_le_bytes());
    crate::host::write_atomic_with(path, |f| {
        f.write_all(&head)?;
        for p in &parts {
            match p {
                Part::Bytes(b) => f.write_all(b)?,
                Part::File(s) => {
                    let mut from = std::fs::File::open(s.path())?;
                    let n = std::io::copy(&mut from, f)?;
                    if n != s.len {
                        return Err(std::io::Error::other(format!(
                            "{}: {n} bytes of a state spilled as {}",
                            s.path().display(),
                            s.len
                        )));
                    }
                }
            }
        }
        Ok(())
    })
    .map_err(|e| err(path, e.to_string()))
}

/// A part of a checkpoint's payload: bytes, or a spilled state's file.
enum Part<'a> {
    Bytes(std::borrow::Cow<'a, [u8]>),
    File(&'a Spilled),
}

impl Part<'_> {
    fn len(&self) -> u64 {
        match self {
            Part::Bytes(b) => b.len() as u64,
            Part::File(s) => s.len,
        }
    }
}

/// `postcard::to_stdvec(c)` in parts, in order (their concatenation is those bytes, with every
/// state held): the robots' states borrowed or in their files, not copied into one buffer beside
/// them (a year's are some 90 MB). Postcard writes a struct or a tuple as its fields one after
/// the other, a string or a byte string as its length (a varint) then its bytes, and a sequence
/// as its length then its items.
fn payload_parts(c: &Checkpoint) -> postcard::Result<Vec<Part<'_>>> {
    use std::borrow::Cow;
    let mut parts = vec![Part::Bytes(Cow::Owned(postcard::to_stdvec(&(
        &c.program,
        &c.config,
        &c.logs,
        c.view_stride,
        c.every_slots,
        c.slot,
        c.day,
        c.items,
        c.robots.len(),
    ))?))];
    for (name, state) in &c.robots {
        parts.push(Part::Bytes(Cow::Owned(postcard::to_stdvec(&(name, state.len() as usize))?)));
        parts.push(match state {
            SavedState::Held(b) => Part::Bytes(Cow::Borrowed(&b[..])),
            SavedState::Spilled(s) => Part::File(s),
        });
    }
    parts.push(Part::Bytes(Cow::Owned(postcard::to_stdvec(&(c.records_len, &c.scores))?)));
    Ok(parts)
}

/// Reads a checkpoint, checking its magic, version, length, checksum and program.
pub fn read(path: &Path) -> Result<Checkpoint, CheckpointError> {
    let bytes =
        std::fs::read(path).map_err(|e| err(path, format!("{e} (no checkpoint: the run stopped before its first)")))?;
    if bytes.len() < 24 || &bytes[..8] != MAGIC {
        return Err(err(path, "not a checkpoint of twin (no TWINCKPT magic)"));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != VERSION {
        return Err(err(path, format!("checkpoint format version {version}; this program reads version {VERSION}")));
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let crc = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
    let payload = &bytes[24..];
    if payload.len() as u64 != len {
        return Err(err(
            path,
            format!("{} bytes of payload where the header says {len}: the file is damaged", payload.len()),
        ));
    }
    if crc32fast::hash(payload) != crc {
        return Err(err(path, "the checksum does not match: the file is damaged"));
    }
    let c: Checkpoint =
        postcard::from_bytes(payload).map_err(|e| err(path, format!("the payload does not read: {e}")))?;
    if c.program != PROGRAM {
        return Err(err(
            path,
            format!(
                "written by {}; this is {PROGRAM}: a checkpoint resumes only in the program that wrote it",
                c.program
            ),
        ));
    }
    Ok(c)
}

/// The first `n` items of a journal (written by [`Journal`]), read one at a time: a resumed
/// run's stream goes back into its logs without being held in memory (a year's journal is about
/// its MCAP log's size, and its sweeps decoded would be many times that).
pub struct JournalReader {
    path: PathBuf,
    z: zstd::stream::read::Decoder<'static, std::io::BufReader<std::fs::File>>,
    n: u64,
    k: u64,
    buf: Vec<u8>,
}

impl JournalReader {
    /// The journal at `path`, to be read up to its `n`-th item.
    pub fn open(path: &Path, n: u64) -> Result<Self, CheckpointError> {
        let f = std::fs::File::open(path).map_err(|e| err(path, e.to_string()))?;
        // (The decoder reads through a buffer of its own.)
        let z = zstd::stream::read::Decoder::new(f).map_err(|e| err(path, e.to_string()))?;
        Ok(JournalReader { path: path.to_path_buf(), z, n, k: 0, buf: Vec::new() })
    }

    /// The next item, `None` after the `n`-th.
    pub fn next_item(&mut self) -> Result<Option<(String, Emitted)>, CheckpointError> {
        if self.k == self.n {
            return Ok(None);
        }
        let (k, n, path) = (self.k, self.n, &self.path);
        let mut len = [0u8; 4];
        self.z.read_exact(&mut len).map_err(|e| err(path, format!("item {k} of the {n} the checkpoint needs: {e}")))?;
        self.buf.resize(u32::from_le_bytes(len) as usize, 0);
        self.z
            .read_exact(&mut self.buf)
            .map_err(|e| err(path, format!("item {k} of the {n} the checkpoint needs: {e}")))?;
        let item = decode(&self.buf).map_err(|e| err(path, format!("item {k}: {e}")))?;
        self.k += 1;
        Ok(Some(item))
    }
}

/// Checks that a journal holds `n` whole items that decode, keeping none: a resumed run knows
/// its journal is sound before it rewrites its logs from it.
pub fn check_journal(path: &Path, n: u64) -> Result<(), CheckpointError> {
    let mut r = JournalReader::open(path, n)?;
    while r.next_item()?.is_some() {}
    Ok(())
}

/// Why a journal item cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ItemError {
    #[error("a robot's name of more than 255 bytes")]
    LongName,
    #[error("cut short")]
    Short,
    #[error("a robot's name that is not UTF-8: {0}")]
    Name(#[from] std::string::FromUtf8Error),
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    #[error("{0}")]
    Sweep(#[from] events::SweepError),
    #[error("{0}")]
    Postcard(#[from] postcard::Error),
    #[error("item kind {0}")]
    Kind(u8),
}

fn encode(robot: &str, item: &Emitted, out: &mut Vec<u8>) -> Result<(), ItemError> {
    out.push(u8::try_from(robot.len()).map_err(|_| ItemError::LongName)?);
    out.extend_from_slice(robot.as_bytes());
    match item {
        Emitted::Event(e) => {
            out.push(0);
            serde_json::to_writer(&mut *out, e)?;
        }
        Emitted::Sweep { at, data } => {
            out.push(1);
            out.extend_from_slice(&at.ms().to_le_bytes());
            out.extend_from_slice(&data.to_bytes());
        }
        other => {
            out.push(2);
            out.extend_from_slice(&postcard::to_stdvec(other)?);
        }
    }
    Ok(())
}

fn decode(b: &[u8]) -> Result<(String, Emitted), ItemError> {
    let short = || ItemError::Short;
    let (&n, rest) = b.split_first().ok_or_else(short)?;
    let name = rest.get(..n as usize).ok_or_else(short)?;
    let robot = String::from_utf8(name.to_vec())?;
    let (&kind, body) = rest[n as usize..].split_first().ok_or_else(short)?;
    let item = match kind {
        0 => Emitted::Event(serde_json::from_slice(body)?),
        1 => {
            let (at, data) = body.split_first_chunk::<8>().ok_or_else(short)?;
            Emitted::Sweep { at: events::SimTime(i64::from_le_bytes(*at)), data: events::SweepData::from_bytes(data)? }
        }
        2 => postcard::from_bytes(body)?,
        k => return Err(ItemError::Kind(k)),
    };
    Ok((robot, item))
}

/// Checkpoints waiting for the journal to reach them: (items, checkpoint).
type Pending = Arc<Mutex<VecDeque<Checkpoint>>>;

/// The journal of a run's stream, as a sink placed before the run's other sinks: it writes each
/// item, and each checkpoint once every item before it is written and flushed.
pub struct Journal {
    z: Option<zstd::stream::write::Encoder<'static, std::io::BufWriter<std::fs::File>>>,
    path: PathBuf,
    checkpoint: PathBuf,
    written: u64,
    pending: Pending,
    buf: Vec<u8>,
    /// The slots whose checkpoint could not be written (see `settle`).
    pub skipped: Vec<u32>,
    /// Told of every checkpoint written.
    stop: Option<Arc<Stop>>,
}

impl Journal {
    /// A journal at `dir/run.journal`. For a resumed run, it starts with the items of `from`
    /// (the journal it had, read as they are written into a new one beside it, which then takes
    /// its name: a resume stopped on the way leaves the journal it started from), each also
    /// given to `also` (the run's logs).
    pub fn create(
        dir: &Path,
        from: Option<JournalReader>,
        mut also: impl FnMut(&str, Emitted) -> Result<(), SinkError>,
    ) -> Result<Journal, CheckpointError> {
        let path = dir.join(JOURNAL);
        let part = dir.join(JOURNAL_PART);
        let target = if from.is_some() { &part } else { &path };
        let f = std::fs::File::create(target).map_err(|e| err(target, e.to_string()))?;
        let z =
            zstd::stream::write::Encoder::new(std::io::BufWriter::new(f), 1).map_err(|e| err(target, e.to_string()))?;
        let mut j = Journal {
            z: Some(z),
            checkpoint: dir.join(CHECKPOINT),
            path: target.clone(),
            written: 0,
            pending: Arc::new(Mutex::new(VecDeque::new())),
            buf: Vec::new(),
            skipped: Vec::new(),
            stop: None,
        };
        if let Some(mut from) = from {
            while let Some((robot, item)) = from.next_item()? {
                j.append(&robot, &item).map_err(|e| err(&part, e.0))?;
                also(&robot, item).map_err(|e| err(dir, e.0))?;
            }
            drop(from);
            std::fs::rename(&part, &path).map_err(|e| err(&path, format!("cannot take the place of the old: {e}")))?;
            j.path = path;
        }
        Ok(j)
    }

    /// Each checkpoint written is told to `stop` (a stop requested takes effect there).
    pub fn stop_with(&mut self, stop: Arc<Stop>) {
        self.stop = Some(stop);
    }

    /// Where checkpoints are handed to this journal.
    pub fn pending(&self) -> Pending {
        self.pending.clone()
    }

    fn append(&mut self, robot: &str, item: &Emitted) -> Result<(), SinkError> {
        self.buf.clear();
        self.buf.extend_from_slice(&[0; 4]);
        encode(robot, item, &mut self.buf).map_err(|e| SinkError(e.to_string()))?;
        let len = (self.buf.len() - 4) as u32;
        self.buf[..4].copy_from_slice(&len.to_le_bytes());
        let z = self.z.as_mut().ok_or_else(|| SinkError("the journal is closed".into()))?;
        z.write_all(&self.buf).map_err(|e| SinkError(format!("{}: {e}", self.path.display())))?;
        self.written += 1;
        Ok(())
    }

    /// Writes the checkpoints whose items are all in the journal.
    fn settle(&mut self) -> Result<(), SinkError> {
        loop {
            let next = {
                let mut p = self.pending.lock().expect("the checkpoint queue");
                match p.front() {
                    Some(c) if c.items <= self.written => p.pop_front(),
                    _ => None,
                }
            };
            let Some(c) = next else { return Ok(()) };
            if c.items < self.written {
                // Not a point the stream can be cut at (it cannot happen while every robot's
                // items are in time order): this checkpoint is left out, the run goes on.
                self.skipped.push(c.slot);
                continue;
            }
            let z = self.z.as_mut().ok_or_else(|| SinkError("the journal is closed".into()))?;
            z.flush()
                .and_then(|_| z.get_mut().flush())
                .map_err(|e| SinkError(format!("{}: {e}", self.path.display())))?;
            write(&self.checkpoint, &c).map_err(|e| SinkError(e.to_string()))?;
            if let Some(stop) = &self.stop {
                stop.written(c.slot);
            }
        }
    }

    /// Writes the checkpoints whose items are all in the journal, at the stream's end (a
    /// stopped run's last checkpoint is written once its robots' last items are in).
    pub fn settle_now(&mut self) -> Result<(), SinkError> {
        self.settle()
    }

    /// Ends the journal (the run is over: it and the checkpoint are removed by the caller).
    pub fn finish(mut self) -> Result<(), CheckpointError> {
        if let Some(z) = self.z.take() {
            z.finish().and_then(|mut w| w.flush()).map_err(|e| err(&self.path, e.to_string()))?;
        }
        Ok(())
    }
}

impl EventSink for Journal {
    fn emit(&mut self, robot: &str, item: Emitted) -> Result<(), SinkError> {
        self.settle()?;
        self.append(robot, &item)
    }
}

/// A robot's state at a checkpoint, and the items it had emitted.
type RobotState = (SavedState, u64);

/// What the robots gave at one slot start so far.
#[derive(Default)]
struct AtSlot {
    /// Per robot: its state (at a checkpoint) and its records (at a midnight), once offered.
    robots: Vec<Option<(Option<RobotState>, Option<super::DayRecords>)>>,
    day: u32,
    day_scores: Option<Vec<Vec<super::metrics::SlotScore>>>,
    since_midnight: Option<Vec<Vec<super::metrics::SlotScore>>>,
}

/// Collects what the robots give at midnights (their records, to `records.bin`) and at
/// checkpoints (their states, into `checkpoint.bin`): written at once (a run with no logs) or
/// handed to the journal.
pub struct Collector {
    robots: Vec<String>,
    /// The run's folder (where the robots spill their states: [`Collector::spill_dir`]).
    dir: PathBuf,
    base: Checkpoint,
    slots: Mutex<BTreeMap<u32, AtSlot>>,
    target: Target,
    records: Mutex<RecordsFile>,
    /// The days' frames not in the records file: from the first that could not be appended on
    /// (the file stays a prefix of the run's days; these are given back by [`Collector::frames`]).
    unwritten: Mutex<Vec<RecordsFrame>>,
    /// The first error writing a checkpoint (the run goes on; the caller reports it, after
    /// [`Collector::flush`]).
    pub error: Arc<Mutex<Option<String>>>,
    /// Told of every checkpoint written (to a file: those through a journal are told by it);
    /// the robots stop when it says so.
    pub stop: Option<Arc<Stop>>,
}

enum Target {
    File(Writer),
    Journal(Pending),
}

/// Checkpoints written to their file in order on a thread of their own (started at the first),
/// so that the robot that completes one goes on while it is serialized, written and synced; the
/// robot waits only while the one before is still being written (one checkpoint at most in
/// hand besides the robots' own states).
struct Writer {
    path: PathBuf,
    thread: Mutex<Option<(std::sync::mpsc::SyncSender<Checkpoint>, std::thread::JoinHandle<()>)>>,
}

impl Writer {
    /// `c` handed to the writing thread (started if none runs), which reports its outcome to
    /// `error` (the first error) or to `stop` (the checkpoint written).
    fn send(&self, c: Checkpoint, error: &Arc<Mutex<Option<String>>>, stop: Option<&Arc<Stop>>) {
        let mut thread = self.thread.lock().expect("the checkpoint writer");
        let (tx, _) = thread.get_or_insert_with(|| {
            let (tx, rx) = std::sync::mpsc::sync_channel::<Checkpoint>(0);
            let (path, error, stop) = (self.path.clone(), error.clone(), stop.cloned());
            let handle = std::thread::Builder::new()
                .name("checkpoints".into())
                .spawn(move || {
                    for c in rx {
                        match write(&path, &c) {
                            Ok(()) => {
                                if let Some(stop) = &stop {
                                    stop.written(c.slot);
                                }
                            }
                            Err(e) => {
                                error.lock().expect("the error").get_or_insert(e.to_string());
                            }
                        }
                    }
                })
                .expect("a thread for the checkpoints");
            (tx, handle)
        });
        if tx.send(c).is_err() {
            error
                .lock()
                .expect("the error")
                .get_or_insert(format!("{}: the checkpoint writer stopped", self.path.display()));
        }
    }

    /// Every checkpoint handed over is written (or its error recorded).
    fn flush(&self, error: &Mutex<Option<String>>) {
        let taken = self.thread.lock().expect("the checkpoint writer").take();
        if let Some((tx, handle)) = taken {
            drop(tx);
            if handle.join().is_err() {
                error
                    .lock()
                    .expect("the error")
                    .get_or_insert(format!("{}: the checkpoint writer panicked", self.path.display()));
            }
        }
    }
}

impl Collector {
    /// For the robots `robots` (in the order of the run's strategies); `base` holds what every
    /// checkpoint of the run shares (program, config, logs, interval); each day's records go to
    /// `records`.
    pub fn new(
        robots: Vec<String>,
        base: Checkpoint,
        dir: &Path,
        journal: Option<&Journal>,
        records: RecordsFile,
    ) -> Self {
        let target = match journal {
            Some(j) => Target::Journal(j.pending()),
            None => Target::File(Writer { path: dir.join(CHECKPOINT), thread: Mutex::new(None) }),
        };
        let records = Mutex::new(records);
        Collector {
            robots,
            dir: dir.to_path_buf(),
            base,
            slots: Mutex::new(BTreeMap::new()),
            target,
            records,
            unwritten: Mutex::new(Vec::new()),
            error: Arc::new(Mutex::new(None)),
            stop: None,
        }
    }

    /// Waits until every checkpoint offered so far is in its file (or its error in `error`):
    /// before the run's outcome is judged, and before its folder is finished.
    pub fn flush(&self) {
        if let Target::File(w) = &self.target {
            w.flush(&self.error);
        }
    }

    /// Where the robots spill their states for it ([`super::RunControl::spill`]): the run's
    /// folder.
    pub fn spill_dir(&self) -> &Path {
        &self.dir
    }

    /// Each checkpoint written to its file is told to `stop`.
    pub fn stop_with(&mut self, stop: Arc<Stop>) {
        self.stop = Some(stop);
    }

    /// Every day's records frame offered so far, in day order: those of the records file read
    /// back, then those that could not be written (the robots keep none of them in memory).
    pub fn frames(&self) -> Result<Vec<RecordsFrame>, CheckpointError> {
        let file = self.records.lock().expect("the records file");
        let mut frames = read_records(&file.path, file.len)?;
        frames.extend(self.unwritten.lock().expect("the unwritten frames").drain(..));
        Ok(frames)
    }

    /// What a robot gives at a slot start ([`super::Moment`]); once every robot has, the day's
    /// records frame is appended (a midnight), then the checkpoint that counts it is written.
    pub fn offer(&self, m: super::Moment) {
        let done = {
            let mut slots = self.slots.lock().expect("the checkpoint states");
            let n = self.robots.len();
            let entry = slots.entry(m.slot).or_insert_with(|| AtSlot { robots: vec![None; n], ..AtSlot::default() });
            entry.robots[m.robot] = Some((m.state, m.records));
            entry.day = m.day;
            if m.day_scores.is_some() {
                entry.day_scores = m.day_scores;
            }
            if m.since_midnight.is_some() {
                entry.since_midnight = m.since_midnight;
            }
            if entry.robots.iter().all(std::option::Option::is_some) {
                slots.remove(&m.slot)
            } else {
                None
            }
        };
        let Some(at) = done else { return };
        let (states, records): (Vec<Option<RobotState>>, Vec<Option<super::DayRecords>>) =
            at.robots.into_iter().map(|s| s.expect("all there")).unzip();
        let mut unwritten = self.unwritten.lock().expect("the unwritten frames");
        if records.iter().all(Option::is_some) {
            // A midnight: the day's records first (the last robot to reach the midnight had
            // every robot's scores), then any checkpoint that counts them.
            let robots = records.into_iter().flatten().collect();
            let frame = RecordsFrame { day: at.day, robots, scores: at.day_scores.unwrap_or_default() };
            if !unwritten.is_empty() {
                unwritten.push(frame);
                return;
            }
            if let Err(e) = self.records.lock().expect("the records file").append(&frame) {
                self.error.lock().expect("the error").get_or_insert(e.to_string());
                unwritten.push(frame);
                return;
            }
        }
        if !unwritten.is_empty() || !states.iter().all(Option::is_some) {
            return;
        }
        drop(unwritten);
        let mut c = self.base.clone();
        (c.slot, c.day) = (m.slot, at.day);
        let states: Vec<RobotState> = states.into_iter().flatten().collect();
        c.items = states.iter().map(|s| s.1).sum();
        c.robots = self.robots.iter().cloned().zip(states.into_iter().map(|s| s.0)).collect();
        c.records_len = self.records.lock().expect("the records file").len;
        c.scores = at.since_midnight.unwrap_or_default();
        match &self.target {
            Target::File(w) => w.send(c, &self.error, self.stop.as_ref()),
            Target::Journal(p) => p.lock().expect("the checkpoint queue").push_back(c),
        }
    }
}

impl Drop for Collector {
    /// No checkpoint is left half handed over.
    fn drop(&mut self) {
        self.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first `n` items of a journal, held.
    fn read_journal(path: &Path, n: u64) -> Result<Vec<(String, Emitted)>, CheckpointError> {
        let mut r = JournalReader::open(path, n)?;
        let mut items = Vec::new();
        while let Some(item) = r.next_item()? {
            items.push(item);
        }
        Ok(items)
    }

    fn sample() -> Checkpoint {
        Checkpoint {
            program: PROGRAM.into(),
            config: "[experiment]\nseed = 3\n".into(),
            logs: "all".into(),
            view_stride: 20,
            every_slots: 96,
            slot: 200,
            day: 2,
            items: 17,
            robots: vec![("st".into(), SavedState::Held(vec![1, 2, 3])), ("so".into(), SavedState::Held(vec![4, 5]))],
            records_len: 12,
            scores: vec![Vec::new(), Vec::new()],
        }
    }

    #[test]
    fn the_payload_in_parts_is_postcards_bytes_of_the_checkpoint() {
        let score = |t: i64| super::super::metrics::SlotScore {
            time: crate::kernel::SimTime(t),
            cells: 300 + t as u64,
            wrong: 7,
            dynamic_cells: 1 << 40,
            dynamic_wrong: 0,
        };
        let long = Checkpoint {
            config: "x".repeat(300),
            view_stride: 1 << 35,
            every_slots: 200_000,
            slot: 35_040,
            day: 365,
            items: u64::MAX,
            robots: vec![
                ("st".into(), SavedState::Held((0..=255u8).cycle().take(70_000).collect())),
                ("so".into(), SavedState::Held(Vec::new())),
                ("a robot with a long name".into(), SavedState::Held(vec![9; 129])),
            ],
            records_len: 1 << 33,
            scores: vec![vec![score(0), score(900_000)], Vec::new(), vec![score(5)]],
            ..sample()
        };
        for c in [sample(), long, Checkpoint { robots: Vec::new(), scores: Vec::new(), ..sample() }] {
            let parts: Vec<u8> = payload_parts(&c)
                .unwrap()
                .iter()
                .flat_map(|p| match p {
                    Part::Bytes(b) => b.to_vec(),
                    Part::File(_) => unreachable!("every state held"),
                })
                .collect();
            assert_eq!(parts, postcard::to_stdvec(&c).unwrap());
        }
    }

    #[test]
    fn a_checkpoint_of_spilled_states_is_the_file_of_the_states_held() {
        let d = std::env::temp_dir().join(format!("twin-ckpt-spill-{}", std::process::id()));
        std::fs::remove_dir_all(&d).ok();
        std::fs::create_dir_all(&d).unwrap();
        let big: Vec<u8> = (0..3_000_000u32).map(|i| (i % 253) as u8).collect();
        let spill = |robot: &str, bytes: &[u8]| {
            let s = crate::experiment::spill::spill(crate::experiment::spill::spill_path(&d, robot, 200), |w| {
                w.write_all(bytes).map_err(|e| e.to_string())
            })
            .unwrap();
            SavedState::Spilled(s)
        };
        let held = Checkpoint {
            robots: vec![("st".into(), SavedState::Held(big.clone())), ("so".into(), SavedState::Held(vec![4, 5]))],
            ..sample()
        };
        let spilled = Checkpoint {
            robots: vec![("st".into(), spill("st", &big)), ("so".into(), spill("so", &[4, 5]))],
            ..sample()
        };
        // serde refuses a spilled state rather than writing something else.
        assert!(postcard::to_stdvec(&spilled).is_err());
        let (a, b) = (d.join("held.bin"), d.join("spilled.bin"));
        write(&a, &held).unwrap();
        write(&b, &spilled).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        assert_eq!(read(&b).unwrap(), held);
        let files = |d: &Path| std::fs::read_dir(d).unwrap().count();
        assert_eq!(files(&d), 4, "the two checkpoints and the two spilled states");
        drop(spilled);
        assert_eq!(files(&d), 2, "the spilled states go with their checkpoint");
        // A spilled state whose file changed after it was spilled: no checkpoint, the old one whole.
        let short = spill("st", &big);
        if let SavedState::Spilled(s) = &short {
            std::fs::write(s.path(), &big[..10]).unwrap();
        }
        let e = write(&b, &Checkpoint { robots: vec![("st".into(), short)], ..sample() }).unwrap_err();
        assert!(e.to_string().contains("spilled.bin") && e.to_string().contains("checkpoint.st.200.state"), "{e}");
        assert_eq!(read(&b).unwrap(), held);
        assert!(!d.join("spilled.partial").exists());
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn a_checkpoint_reads_back_and_a_damaged_one_is_refused() {
        let d = std::env::temp_dir().join(format!("twin-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let p = d.join(CHECKPOINT);
        write(&p, &sample()).unwrap();
        assert_eq!(read(&p).unwrap(), sample());
        let good = std::fs::read(&p).unwrap();
        for (k, (at, value, want)) in [
            (30, 0x55, "the checksum does not match"),
            (8, 9, "checkpoint format version 9; this program reads version 7"),
            (0, b'X', "no TWINCKPT magic"),
        ]
        .into_iter()
        .enumerate()
        {
            let mut b = good.clone();
            b[at] = value;
            let q = d.join(format!("bad{k}.bin"));
            std::fs::write(&q, &b).unwrap();
            let e = read(&q).unwrap_err().to_string();
            assert!(e.starts_with(&q.display().to_string()) && e.contains(want), "{e}");
        }
        std::fs::write(d.join("cut.bin"), &good[..good.len() - 3]).unwrap();
        assert!(read(&d.join("cut.bin")).unwrap_err().to_string().contains("the file is damaged"));
        let mut other = sample();
        other.program = "twin 0.0.1".into();
        write(&d.join("other.bin"), &other).unwrap();
        assert!(read(&d.join("other.bin")).unwrap_err().to_string().contains("written by twin 0.0.1"));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_journal_gives_back_its_items_and_writes_checkpoints_after_them() {
        let d = std::env::temp_dir().join(format!("twin-journal-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let ev = |t| Emitted::Event(events::Event::Docked { time: events::SimTime(t), battery: 0.5 });
        let mut j = Journal::create(&d, None, |_, _| Ok(())).unwrap();
        j.emit("st", ev(1)).unwrap();
        let c =
            Collector::new(vec!["st".into(), "so".into()], sample(), &d, Some(&j), RecordsFile::create(&d).unwrap());
        j.emit("so", ev(2)).unwrap();
        let at = |robot, state, emitted| crate::experiment::Moment {
            slot: 96,
            day: 1,
            robot,
            state: Some((SavedState::Held(state), emitted)),
            records: Some(Default::default()),
            day_scores: None,
            since_midnight: None,
            map_bytes: None,
        };
        c.offer(at(0, vec![7], 1));
        c.offer(at(1, vec![8], 2));
        assert!(!d.join(CHECKPOINT).exists(), "not before its items are written");
        j.emit("st", ev(3)).unwrap();
        j.emit("st", ev(4)).unwrap();
        let back = read(&d.join(CHECKPOINT)).unwrap();
        assert_eq!((back.slot, back.day, back.items, back.robots[1].1.clone()), (96, 1, 3, SavedState::Held(vec![8])));
        let frames = read_records(&d.join(RECORDS), back.records_len).unwrap();
        assert_eq!((frames.len(), frames[0].day, frames[0].robots.len()), (1, 1, 2));
        assert!(read_records(&d.join(RECORDS), back.records_len + 1).unwrap_err().to_string().contains("cut short"));
        let items = read_journal(&d.join(JOURNAL), 3).unwrap();
        assert_eq!(items, vec![("st".to_string(), ev(1)), ("so".to_string(), ev(2)), ("st".to_string(), ev(3))]);
        assert!(read_journal(&d.join(JOURNAL), 9).is_err());
        j.finish().unwrap();
        assert!(check_journal(&d.join(JOURNAL), 9).unwrap_err().to_string().contains("item 4 of the 9"));
        // A resumed run's journal: the first 3 items read back one at a time, written into a new
        // journal and given to the logs, which then takes the old one's name.
        check_journal(&d.join(JOURNAL), 4).unwrap();
        let mut logs = Vec::new();
        let from = JournalReader::open(&d.join(JOURNAL), 3).unwrap();
        let mut j = Journal::create(&d, Some(from), |r, item| {
            logs.push((r.to_string(), item));
            Ok(())
        })
        .unwrap();
        assert_eq!(logs, items);
        assert!(!d.join(JOURNAL_PART).exists());
        j.emit("so", ev(5)).unwrap();
        j.finish().unwrap();
        let again = read_journal(&d.join(JOURNAL), 4).unwrap();
        assert_eq!((&again[..3], &again[3]), (&items[..], &("so".to_string(), ev(5))));
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// Between midnights: a midnight without a checkpoint appends its records frame only; a
    /// checkpoint inside a day counts the frames before it and keeps the day's scores so far.
    #[test]
    fn a_checkpoint_inside_a_day_counts_the_frames_before_it() {
        let d = std::env::temp_dir().join(format!("twin-midday-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let c = Collector::new(vec!["st".into(), "so".into()], sample(), &d, None, RecordsFile::create(&d).unwrap());
        let score = |slot| crate::experiment::metrics::SlotScore {
            time: crate::kernel::SimTime(slot),
            cells: 1,
            wrong: 0,
            dynamic_cells: 0,
            dynamic_wrong: 0,
        };
        // Robot 1's states spilled to the run's folder, robot 0's held.
        let saved = |robot: usize, slot: u32, s: Vec<u8>| match robot {
            1 => SavedState::Spilled(
                crate::experiment::spill::spill(crate::experiment::spill::spill_path(&d, "so", slot), |w| {
                    w.write_all(&s).map_err(|e| e.to_string())
                })
                .unwrap(),
            ),
            _ => SavedState::Held(s),
        };
        let moment = |robot, slot, state: Option<Vec<u8>>, midnight: bool, since| crate::experiment::Moment {
            slot,
            day: slot / 4,
            robot,
            state: state.map(|s| (saved(robot, slot, s), 0)),
            records: midnight.then(Default::default),
            day_scores: None,
            since_midnight: since,
            map_bytes: None,
        };
        c.offer(moment(0, 4, None, true, None));
        c.offer(moment(1, 4, None, true, None));
        c.flush();
        assert!(!d.join(CHECKPOINT).exists(), "a midnight that is not a checkpoint");
        let since = vec![vec![score(4), score(5)], vec![score(4), score(5)]];
        c.offer(moment(1, 6, Some(vec![9]), false, None));
        c.flush();
        assert!(!d.join(CHECKPOINT).exists(), "not before every robot is at the slot");
        c.offer(moment(0, 6, Some(vec![8]), false, Some(since.clone())));
        c.flush();
        let back = read(&d.join(CHECKPOINT)).unwrap();
        assert_eq!((back.slot, back.day, back.scores.clone()), (6, 1, since));
        assert_eq!(back.robots[1].1, SavedState::Held(vec![9]));
        assert!(!crate::experiment::spill::spill_path(&d, "so", 6).exists(), "a spilled state goes once written");
        assert_eq!(read_records(&d.join(RECORDS), back.records_len).unwrap().len(), 1);
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// The robots stop at the first slot start each can still reach: the one ahead at its next.
    #[test]
    fn the_robots_agree_on_the_slot_they_stop_at() {
        let requested = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stop = Stop::new(requested.clone(), 2, 0);
        assert!(!stop.at_slot(0, 1) && !stop.at_slot(0, 2) && !stop.at_slot(1, 1));
        requested.store(true, std::sync::atomic::Ordering::SeqCst);
        // Robot 1 finds the request at slot 2; robot 0 reached slot 2 and may be inside it.
        assert!(!stop.at_slot(1, 2));
        assert_eq!(stop.target(), Some(3));
        assert!(stop.at_slot(0, 3) && stop.at_slot(1, 3));
        // Alone, a robot stops at the slot it finds the request at.
        let alone = Stop::new(requested.clone(), 1, 10);
        assert!(alone.at_slot(0, 11) && alone.target() == Some(11));
        // Beside a robot whose run is over, there is no checkpoint to write: no stop.
        let late = Stop::new(requested, 2, 10);
        late.finished(1);
        assert!(!late.at_slot(0, 11) && !late.at_slot(0, 12));
    }
}
