//! A robot's state at a checkpoint ([`SavedState`]): held in memory, or spilled to a file of the
//! run's folder as it is serialized ([`spill`]). The state of the robot that reaches a checkpoint
//! first waits for the other's; spilled, it waits on the disk, not in the process's memory (a
//! year's states are some 40 MB a robot). The checkpoint's writer copies a spilled state's file
//! into `checkpoint.bin` (`checkpoint::write`, the same bytes as a held state's); the file goes
//! when the last handle to it does, and a run killed meanwhile leaves files that its next start
//! removes ([`remove_spilled`]): they are never needed again, as `checkpoint.bin` is replaced
//! whole or not at all.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A robot's state at a checkpoint (`Run::save_state_into`'s bytes).
#[derive(Clone, Debug, PartialEq)]
pub enum SavedState {
    Held(Vec<u8>),
    Spilled(Spilled),
}

impl SavedState {
    /// Its length in bytes.
    pub fn len(&self) -> u64 {
        match self {
            SavedState::Held(b) => b.len() as u64,
            SavedState::Spilled(s) => s.len,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Its bytes (a spilled state's read from its file, checked against its length and checksum).
    pub fn into_bytes(self) -> std::io::Result<Vec<u8>> {
        match self {
            SavedState::Held(b) => Ok(b),
            SavedState::Spilled(s) => {
                let b = std::fs::read(s.path())?;
                if b.len() as u64 != s.len || crc32fast::hash(&b) != s.crc {
                    return Err(std::io::Error::other(format!(
                        "{}: not the state spilled there ({} bytes, {} written)",
                        s.path().display(),
                        b.len(),
                        s.len
                    )));
                }
                Ok(b)
            }
        }
    }
}

/// A state in a file of its own: its length and CRC-32 (for the checkpoint's checksum, combined
/// without reading it again).
#[derive(Clone, Debug)]
pub struct Spilled {
    file: Arc<SpillFile>,
    pub len: u64,
    pub crc: u32,
}

impl PartialEq for Spilled {
    fn eq(&self, other: &Self) -> bool {
        (self.path(), self.len, self.crc) == (other.path(), other.len, other.crc)
    }
}

impl Spilled {
    pub fn path(&self) -> &Path {
        &self.file.0
    }
}

/// A spilled state's file, removed with its last handle.
#[derive(Debug)]
struct SpillFile(PathBuf);

impl Drop for SpillFile {
    fn drop(&mut self) {
        std::fs::remove_file(&self.0).ok();
    }
}

/// The file robot `robot`'s state at slot `slot` is spilled to, in the run's folder `dir`
/// (a robot may spill its next state while the last is still being copied: one file a slot).
pub fn spill_path(dir: &Path, robot: &str, slot: u32) -> PathBuf {
    dir.join(format!("checkpoint.{robot}.{slot}.state"))
}

/// Whether `name` is a spilled state's file name ([`spill_path`]).
fn is_spill_name(name: &str) -> bool {
    name.strip_prefix("checkpoint.").and_then(|n| n.strip_suffix(".state")).is_some_and(|mid| {
        mid.rsplit_once('.').is_some_and(|(robot, slot)| !robot.is_empty() && slot.parse::<u32>().is_ok())
    })
}

/// Removes the spilled states left in `dir` (by a run killed before it wrote their checkpoint).
pub fn remove_spilled(dir: &Path) -> std::io::Result<()> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e),
    };
    for entry in entries {
        let entry = entry?;
        if entry.file_name().to_str().is_some_and(is_spill_name) {
            std::fs::remove_file(entry.path())?;
        }
    }
    Ok(())
}

/// What a state is serialized into when spilled: its file through a buffer of 1 MiB, the
/// CRC-32 and the length of what went through.
pub struct SpillWriter {
    file: std::fs::File,
    buf: Vec<u8>,
    crc: crc32fast::Hasher,
    len: u64,
    /// The first error of the file (postcard reports only that writing failed).
    pub error: Option<std::io::Error>,
}

const SPILL_BUFFER: usize = 1 << 20;

impl SpillWriter {
    fn drain(&mut self) -> std::io::Result<()> {
        if !self.buf.is_empty() {
            self.crc.update(&self.buf);
            let written = self.file.write_all(&self.buf);
            self.len += self.buf.len() as u64;
            self.buf.clear();
            if let Err(e) = written {
                return Err(self.failed(e));
            }
        }
        Ok(())
    }

    /// `e` kept as the first error, and a copy of it returned.
    fn failed(&mut self, e: std::io::Error) -> std::io::Error {
        let copy = std::io::Error::new(e.kind(), e.to_string());
        self.error.get_or_insert(e);
        copy
    }
}

/// A [`SpillWriter`] as postcard's output: a byte at a time into the buffer, without the
/// `io::Write` calls postcard's own writer makes for each (a year's state is some 40 million
/// bytes, most of them written one by one).
pub struct SpillFlavor<'w>(pub &'w mut SpillWriter);

impl postcard::ser_flavors::Flavor for SpillFlavor<'_> {
    type Output = ();

    #[inline(always)]
    fn try_push(&mut self, data: u8) -> postcard::Result<()> {
        let w = &mut *self.0;
        if w.buf.len() == w.buf.capacity() {
            w.drain().map_err(|_| postcard::Error::SerializeBufferFull)?;
        }
        w.buf.push(data);
        Ok(())
    }

    #[inline]
    fn try_extend(&mut self, data: &[u8]) -> postcard::Result<()> {
        self.0.write_all(data).map_err(|_| postcard::Error::SerializeBufferFull)
    }

    fn finalize(self) -> postcard::Result<()> {
        self.0.drain().map_err(|_| postcard::Error::SerializeBufferFull)
    }
}

impl Write for SpillWriter {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        if self.buf.len() + b.len() > self.buf.capacity() {
            self.drain()?;
        }
        if b.len() >= self.buf.capacity() {
            self.crc.update(b);
            self.file.write_all(b).map_err(|e| self.failed(e))?;
            self.len += b.len() as u64;
        } else {
            self.buf.extend_from_slice(b);
        }
        Ok(b.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.drain()
    }
}

/// A state written by `write` into the file `path` (replaced if there is one), and its handle;
/// on an error, the file is removed and the error says which it is and why.
pub fn spill(path: PathBuf, write: impl FnOnce(&mut SpillWriter) -> Result<(), String>) -> Result<Spilled, String> {
    let file = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    // From here on the file goes with its handle, whatever happens.
    let handle = Arc::new(SpillFile(path));
    let mut w =
        SpillWriter { file, buf: Vec::with_capacity(SPILL_BUFFER), crc: crc32fast::Hasher::new(), len: 0, error: None };
    let written = write(&mut w).and_then(|()| w.drain().map_err(|e| e.to_string()));
    if let Err(e) = written {
        let why = w.error.as_ref().map_or(e, std::string::ToString::to_string);
        return Err(format!("{}: {why}", handle.0.display()));
    }
    Ok(Spilled { len: w.len, crc: w.crc.finalize(), file: handle })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("twin-spill-{name}-{}", std::process::id()));
        std::fs::remove_dir_all(&d).ok();
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_spilled_state_is_its_bytes_and_goes_with_its_last_handle() {
        let dir = scratch("bytes");
        // Small writes and one above the buffer, as postcard makes them.
        let bytes: Vec<u8> = (0..3 * SPILL_BUFFER + 17).map(|i| (i * 7 % 251) as u8).collect();
        let s = spill(spill_path(&dir, "st", 96), |w| {
            for b in &bytes[..1000] {
                w.write_all(std::slice::from_ref(b)).map_err(|e| e.to_string())?;
            }
            w.write_all(&bytes[1000..2 * SPILL_BUFFER + 1000]).map_err(|e| e.to_string())?;
            w.write_all(&bytes[2 * SPILL_BUFFER + 1000..]).map_err(|e| e.to_string())
        })
        .unwrap();
        assert_eq!((s.len, s.crc), (bytes.len() as u64, crc32fast::hash(&bytes)));
        let path = s.path().to_path_buf();
        assert_eq!(std::fs::read(&path).unwrap(), bytes);
        let state = SavedState::Spilled(s);
        let again = state.clone();
        assert_eq!(state.len(), bytes.len() as u64);
        assert_eq!(state.into_bytes().unwrap(), bytes);
        assert!(path.exists(), "a handle is left");
        drop(again);
        assert!(!path.exists());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn postcard_through_the_flavor_writes_its_own_bytes() {
        let dir = scratch("flavor");
        // Varints, floats, strings and a byte string longer than the buffer.
        let value = (
            (0..300_000u64).map(|i| i * i).collect::<Vec<_>>(),
            vec![1.5f32; 1000],
            "a state".to_string(),
            serde_bytes::ByteBuf::from(vec![7u8; SPILL_BUFFER + 3]),
        );
        let want = postcard::to_stdvec(&value).unwrap();
        let s = spill(spill_path(&dir, "st", 1), |w| {
            postcard::serialize_with_flavor(&value, SpillFlavor(w)).map_err(|e| e.to_string())
        })
        .unwrap();
        assert_eq!((s.len, s.crc), (want.len() as u64, crc32fast::hash(&want)));
        assert_eq!(std::fs::read(s.path()).unwrap(), want);
        drop(s);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_failed_spill_leaves_no_file_and_says_which() {
        let dir = scratch("failed");
        let path = spill_path(&dir, "so", 4);
        let e = spill(path.clone(), |w| {
            w.write_all(b"part of a state").map_err(|e| e.to_string())?;
            Err("the state does not serialize".into())
        })
        .unwrap_err();
        assert!(e.contains("checkpoint.so.4.state") && e.contains("does not serialize"), "{e}");
        assert!(!path.exists());
        let e = spill(dir.join("no-such-folder").join("x.state"), |_| Ok(())).unwrap_err();
        assert!(e.contains("no-such-folder"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn only_spilled_states_are_removed_from_a_folder() {
        let dir = scratch("remove");
        for f in
            ["checkpoint.st.96.state", "checkpoint.so.0.state", "checkpoint.bin", "checkpoint.st.x.state", "a.state"]
        {
            std::fs::write(dir.join(f), b"x").unwrap();
        }
        remove_spilled(&dir).unwrap();
        let mut left: Vec<String> =
            std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        left.sort();
        assert_eq!(left, ["a.state", "checkpoint.bin", "checkpoint.st.x.state"]);
        remove_spilled(&dir.join("none")).unwrap();
        std::fs::remove_dir_all(&dir).ok();
    }
}
