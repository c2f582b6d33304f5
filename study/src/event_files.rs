//! `events_{robot}.json`: each robot's events, written as the run goes (a sink of the run's
//! stream beside its logs, so that a year's events never sit in memory), a JSON array with one
//! event a line. A resumed run writes them again from its journal, like its MCAP log.

use events::sink::{Emitted, EventSink, SinkError};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// The event files of a run's robots.
pub struct EventFiles {
    files: Vec<(String, PathBuf, BufWriter<File>, bool)>,
}

impl EventFiles {
    /// `dir/events_{robot}.json` for each robot, created empty now.
    pub fn create(dir: &Path, robots: &[String]) -> anyhow::Result<EventFiles> {
        let mut files = Vec::new();
        for r in robots {
            let p = dir.join(format!("events_{r}.json"));
            let f = File::create(&p).map_err(|e| anyhow::anyhow!("{}: cannot create: {e}", p.display()))?;
            files.push((r.clone(), p, BufWriter::new(f), true));
        }
        Ok(EventFiles { files })
    }

    /// Closes every array and flushes.
    pub fn finish(self) -> anyhow::Result<()> {
        for (_, p, mut w, first) in self.files {
            let end: &[u8] = if first { b"[]\n" } else { b"\n]\n" };
            w.write_all(end).and_then(|()| w.flush()).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        }
        Ok(())
    }
}

impl EventSink for EventFiles {
    fn emit(&mut self, robot: &str, item: Emitted) -> Result<(), SinkError> {
        let Emitted::Event(e) = item else { return Ok(()) };
        let Some((_, p, w, first)) = self.files.iter_mut().find(|f| f.0 == robot) else {
            return Err(SinkError(format!("events of a robot `{robot}` the run does not have")));
        };
        let sep: &[u8] = if *first { b"[\n" } else { b",\n" };
        *first = false;
        w.write_all(sep)
            .and_then(|()| serde_json::to_writer(&mut *w, &e).map_err(std::io::Error::from))
            .map_err(|e| SinkError(format!("{}: {e}", p.display())))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_robot_gets_a_json_array_of_its_events() {
        let d = std::env::temp_dir().join(format!("study-events-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let mut f = EventFiles::create(&d, &["st".into(), "so".into()]).unwrap();
        let ev = |t| Emitted::Event(events::Event::Docked { time: events::SimTime(t), battery: 0.5 });
        f.emit("st", ev(1)).unwrap();
        f.emit("st", ev(2)).unwrap();
        assert!(f.emit("xx", ev(3)).unwrap_err().0.contains("`xx`"));
        f.finish().unwrap();
        let st: Vec<events::Event> = serde_json::from_slice(&std::fs::read(d.join("events_st.json")).unwrap()).unwrap();
        let so: Vec<events::Event> = serde_json::from_slice(&std::fs::read(d.join("events_so.json")).unwrap()).unwrap();
        assert_eq!((st.len(), so.len()), (2, 0));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
