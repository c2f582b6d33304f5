//! What the twin takes from the machine it runs on, in one place: how many worker threads a
//! kernel uses (never a result: every threaded kernel gives the same bits on any number), and
//! files written whole (a reader, or a kill, never sees half a file).

use std::path::Path;

/// The most threads one kernel (a sweep's integration, a map's prediction, a sensor's rays)
/// uses: past four, their shares of a sweep are too small to pay for the threads here.
pub const MAX_WORKER_THREADS: usize = 4;

/// The machine's cores (at least 1).
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
}

/// Worker threads for one kernel: the cores, at most [`MAX_WORKER_THREADS`].
pub fn worker_threads() -> usize {
    cores().min(MAX_WORKER_THREADS)
}

/// Writes `bytes` to `path` through a temporary file beside it (`path` with the extension
/// `partial`), renamed into place.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_parts(path, &[bytes])
}

/// [`write_atomic`] of the concatenation of `parts` (without making it).
pub fn write_atomic_parts(path: &Path, parts: &[&[u8]]) -> std::io::Result<()> {
    let tmp = path.with_extension("partial");
    let written = (|| {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp)?;
        for bytes in parts {
            f.write_all(bytes)?;
        }
        // On the disk before it replaces the old file (a crash of the machine leaves one whole).
        f.sync_all()
    })();
    if let Err(e) = written {
        // A full disk leaves no half file behind (and its space back).
        std::fs::remove_file(&tmp).ok();
        return Err(e);
    }
    std::fs::rename(&tmp, path)
}
