//! What the twin takes from the machine it runs on, in one place: how many worker threads a
//! kernel uses (never a result: every threaded kernel gives the same bits on any number), and
//! files written whole (a reader, or a kill, never sees half a file), and a thread's share of
//! the cores (its priority: never a result either).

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

/// How much a thread off a run's critical path lowers its priority ([`yield_priority`]): at
/// niceness 5 a thread weighs about a third of one at 0 when both want the same core.
pub const YIELD_NICENESS: i32 = 5;

/// Lowers the calling thread's scheduling priority by [`YIELD_NICENESS`] (on Linux niceness is
/// a thread's own; threads it starts afterwards inherit it): for a thread ahead of the one a run
/// waits for. The niceness it had, if it changed: elsewhere, or when the system refuses, nothing
/// changes (it is only ever a matter of speed).
pub fn yield_priority() -> Option<i32> {
    let nice = niceness();
    let to = (nice + YIELD_NICENESS).min(19);
    (to != nice && set_niceness(to)).then_some(nice)
}

/// Gives the calling thread back its niceness `nice` (from [`yield_priority`]); whether it did:
/// an unprivileged thread may not raise its priority (Linux's `RLIMIT_NICE`), and stays as it is.
pub fn restore_priority(nice: i32) -> bool {
    set_niceness(nice)
}

/// The calling thread's niceness set to `to`: whether it was.
fn set_niceness(to: i32) -> bool {
    #[cfg(target_os = "linux")]
    return rustix::process::setpriority_process(None, to).is_ok();
    #[cfg(not(target_os = "linux"))]
    {
        let _ = to;
        false
    }
}

/// The calling thread's niceness (Linux; elsewhere 0).
pub fn niceness() -> i32 {
    #[cfg(target_os = "linux")]
    if let Ok(nice) = rustix::process::getpriority_process(None) {
        return nice;
    }
    0
}

/// Writes `bytes` to `path` through a temporary file beside it (`path` with the extension
/// `partial`), renamed into place.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_parts(path, &[bytes])
}

/// [`write_atomic`] of the concatenation of `parts` (without making it).
pub fn write_atomic_parts(path: &Path, parts: &[&[u8]]) -> std::io::Result<()> {
    write_atomic_with(path, |f| {
        use std::io::Write;
        for bytes in parts {
            f.write_all(bytes)?;
        }
        Ok(())
    })
}

/// [`write_atomic_parts`] with what `write` writes into the temporary file.
pub fn write_atomic_with(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let tmp = path.with_extension("partial");
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        write(&mut f)?;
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
