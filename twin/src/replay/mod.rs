//! Replays of recordings into the 4D map, as a library with typed results (`twin replay` only
//! parses its arguments and prints):
//!
//! - [`RecordingHeader`]: what a run's log says of how it was made (its map's settings, the
//!   sensor's field of view, the seed and days), written by `twin run` and read back here;
//! - [`replay_log`]: a recorded run's sweeps, in order, into a fresh map per robot, checked at
//!   every recorded digest (after each sweep, at midnight, at the end); the first divergence is
//!   an error naming its message. With maps of other settings, both are scored prequentially
//!   ([`Score`]) and [`Replay::write_comparison`] writes the report;
//! - [`ros2`]: a ROS 2 bag's depth frames or point clouds into a map.

pub mod ros2;

use crate::experiment::Config;
use crate::map::grid::Forecast;
use crate::map::{fremen, CellState, FieldOfView, Map4D, MapConfig, MapError, Sweep};
use events::mcap_log::{Entry, Log};
use events::Event;
use std::collections::BTreeMap;
use std::path::Path;

/// The name of the metadata record a run's log carries its [`RecordingHeader`] in.
pub const HEADER: &str = "twin.config";

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Log(#[from] events::mcap_log::LogError),
    #[error(transparent)]
    Bag(#[from] events::ros2::BagError),
    #[error("{file}: no `{HEADER}` metadata: not a run of this program")]
    NoHeader { file: String },
    #[error("{file}: `{HEADER}` {key}: {reason}")]
    Header { file: String, key: &'static str, reason: String },
    #[error("{file}: {reason}")]
    File { file: String, reason: String },
    #[error("{file}: message {index} on {topic}: {source}")]
    Map { file: String, index: usize, topic: String, source: MapError },
    #[error("{0}")]
    Divergence(Box<Divergence>),
    #[error("{file}: no map digest recorded: nothing to check the replay against")]
    NoDigest { file: String },
}

/// Where a replayed map first differs from the recorded one.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "{file}: divergence at message {index} ({topic}, {event} at {time}): the replayed map's digest is {got}, the recorded one {recorded}"
)]
pub struct Divergence {
    pub file: String,
    /// The message of the log (in file order) whose digest differs.
    pub index: usize,
    pub topic: String,
    /// `map_updated` (after a sweep) or `map_digest` (at midnight, at the end).
    pub event: &'static str,
    pub time: String,
    pub got: String,
    pub recorded: String,
}

/// How a recorded run was made, as far as a replay needs it. Stored as the string values of the
/// metadata record [`HEADER`]: `map` and `sensor_fov` as JSON, `seed` and `days` as numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingHeader {
    pub map: MapConfig,
    pub sensor_fov: FieldOfView,
    pub seed: u64,
    pub days: i64,
}

impl RecordingHeader {
    /// The header of a run of `cfg`.
    pub fn of(cfg: &Config) -> Self {
        RecordingHeader {
            map: cfg.map.clone(),
            sensor_fov: cfg.robot.sensor.fov,
            seed: cfg.experiment.seed,
            days: cfg.experiment.days,
        }
    }

    /// The metadata record's values.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        BTreeMap::from([
            ("map".to_string(), serde_json::to_string(&self.map).expect("a map config serializes")),
            ("sensor_fov".to_string(), serde_json::to_string(&self.sensor_fov).expect("a field of view serializes")),
            ("seed".to_string(), self.seed.to_string()),
            ("days".to_string(), self.days.to_string()),
        ])
    }

    /// The header of the log `file`. A field of view absent (logs made before it was recorded)
    /// is the default one.
    pub fn from_log(log: &Log, file: &str) -> Result<Self, ReplayError> {
        Self::from_metadata(&log.metadata, file)
    }

    /// The header among a log's metadata records.
    pub fn from_metadata(
        metadata: &BTreeMap<String, BTreeMap<String, String>>,
        file: &str,
    ) -> Result<Self, ReplayError> {
        let md = metadata.get(HEADER).ok_or_else(|| ReplayError::NoHeader { file: file.into() })?;
        let bad = |key: &'static str, reason: String| ReplayError::Header { file: file.into(), key, reason };
        let get = |key: &'static str| md.get(key).ok_or_else(|| bad(key, "absent".into()));
        let map: MapConfig = serde_json::from_str(get("map")?).map_err(|e| bad("map", e.to_string()))?;
        let sensor_fov: FieldOfView = serde_json::from_str(md.get("sensor_fov").map_or("{}", |s| s.as_str()))
            .map_err(|e| bad("sensor_fov", e.to_string()))?;
        let seed = md
            .get("seed")
            .map_or(Ok(0), |s| s.parse().map_err(|e: std::num::ParseIntError| bad("seed", e.to_string())))?;
        let days = md
            .get("days")
            .map_or(Ok(0), |s| s.parse().map_err(|e: std::num::ParseIntError| bad("days", e.to_string())))?;
        Ok(RecordingHeader { map, sensor_fov, seed, days })
    }
}

/// Prequential scores of one map on a recording: before each sweep is folded in, the map's
/// prediction for the sweep's time is scored on every cell the sweep observes that the map had
/// observed before.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Score {
    pub observations: u64,
    pub wrong: u64,
    pub brier_sum: f64,
    pub bits_sum: f64,
}

impl Score {
    pub fn add(&mut self, o: &Score) {
        self.observations += o.observations;
        self.wrong += o.wrong;
        self.brier_sum += o.brier_sum;
        self.bits_sum += o.bits_sum;
    }
    /// One observation of a cell predicted occupied with probability `p`.
    pub fn observe(&mut self, p: f64, occupied: bool) {
        let truth = if occupied { 1.0 } else { 0.0 };
        self.observations += 1;
        self.wrong += u64::from((p >= 0.5) != occupied);
        self.brier_sum += (p - truth) * (p - truth);
        self.bits_sum += fremen::surprisal(p, occupied);
    }
    /// The share of observations whose predicted state (p ≥ 0.5) was not the observed one.
    pub fn error(&self) -> f64 {
        self.wrong as f64 / self.observations.max(1) as f64
    }
    /// The mean of (p − s)².
    pub fn brier(&self) -> f64 {
        self.brier_sum / self.observations.max(1) as f64
    }
    /// The mean of −log₂ p(observed state).
    pub fn bits(&self) -> f64 {
        self.bits_sum / self.observations.max(1) as f64
    }
    pub fn json(&self) -> serde_json::Value {
        serde_json::json!({ "observations": self.observations, "error": self.error(), "brier": self.brier(), "bits": self.bits() })
    }
}

/// A map being replayed, with its scores per day (when scored).
pub struct ScoredMap {
    pub map: Map4D,
    /// The prediction before the last sweep scored, kept (only blocks that can differ remade).
    pred: Forecast,
    states: Vec<CellState>,
    /// Per day (0 the first).
    pub days: BTreeMap<i64, Score>,
}

impl ScoredMap {
    pub fn new(cfg: &MapConfig) -> Result<Self, MapError> {
        let map = cfg.build()?;
        let n = map.geometry().len();
        Ok(ScoredMap {
            map,
            pred: Forecast::from_values(vec![0.5; n]),
            states: vec![CellState::Unknown; n],
            days: BTreeMap::new(),
        })
    }

    /// With `score`, scores the map on `sweep` (see [`Score`]); then folds the sweep in.
    pub fn integrate(&mut self, sweep: &Sweep, score: bool) -> Result<(), MapError> {
        let keys: Vec<u32> = (0..sweep.rays.len() as u32).collect();
        self.integrate_keyed(sweep, &keys, score)
    }

    /// Like `integrate`, with each ray's direction (`SweepDecoder::keys`): the same map, and a
    /// sweep from an origin swept from before walks only its changed rays.
    pub fn integrate_keyed(&mut self, sweep: &Sweep, keys: &[u32], score: bool) -> Result<(), MapError> {
        if !score {
            self.map.integrate_with_keys(sweep, keys, |_, _| {})?;
            return Ok(());
        }
        self.map.predict_again(sweep.time, &mut self.pred)?;
        self.map.states(&mut self.states)?;
        let (pred, states) = (self.pred.values(), &self.states);
        let mut s = Score::default();
        self.map.integrate_with_keys(sweep, keys, |i, occupied| {
            if states[i] != CellState::Unknown {
                s.observe(pred[i] as f64, occupied);
            }
        })?;
        self.days.entry(sweep.time.day()).or_default().add(&s);
        Ok(())
    }

    /// The scores over every day.
    pub fn total(&self) -> Score {
        let mut t = Score::default();
        for s in self.days.values() {
            t.add(s);
        }
        t
    }
}

/// One robot's stream, replayed.
pub struct RobotReplay {
    pub sweeps: usize,
    /// The map of the recorded settings (checked against the digests).
    pub recorded: ScoredMap,
    /// The map of the other settings, if any.
    pub other: Option<ScoredMap>,
}

/// A replayed recording: every robot's maps, and how many recorded digests they matched.
pub struct Replay {
    pub file: String,
    pub header: RecordingHeader,
    /// The other settings, if any.
    pub other: Option<MapConfig>,
    /// Per robot (its stream's name, `/st`, `/so`).
    pub robots: BTreeMap<String, RobotReplay>,
    pub digests_checked: usize,
}

/// Replays the log `file` (read as `log`) into maps of its recorded settings, checking every
/// recorded digest, and with `other` into maps of those settings too, both scored.
pub fn replay_log(log: &Log, file: &str, other: Option<MapConfig>) -> Result<Replay, ReplayError> {
    replay_entries(&log.metadata, log.entries.iter().enumerate().map(Ok), file, other)
}

/// [`replay_log`] of a log's metadata and its entries as they are read (with each message's
/// index: `events::mcap_log::entries_of`), so that a year's log is replayed in the memory of its
/// maps.
pub fn replay_entries<E: std::borrow::Borrow<Entry>>(
    metadata: &BTreeMap<String, BTreeMap<String, String>>,
    entries: impl Iterator<Item = Result<(usize, E), events::mcap_log::LogError>>,
    file: &str,
    other: Option<MapConfig>,
) -> Result<Replay, ReplayError> {
    let header = RecordingHeader::from_metadata(metadata, file)?;
    if let Some(o) = &other {
        o.build().map_err(|e| ReplayError::File { file: file.into(), reason: format!("the other map: {e}") })?;
    }
    let score = other.is_some();
    let mut robots: BTreeMap<String, RobotReplay> = BTreeMap::new();
    let mut decoder = crate::world::SweepDecoder::new(header.sensor_fov);
    let mut checked = 0usize;
    let hex = |d: u64| format!("{d:016x}");
    for item in entries {
        let (index, entry) = item?;
        let entry: &Entry = entry.borrow();
        let map_err =
            |topic: &str, source: MapError| ReplayError::Map { file: file.into(), index, topic: topic.into(), source };
        match entry {
            Entry::Sweep { topic, sweep, .. } => {
                let robot = topic.trim_end_matches("/sweeps").to_string();
                if !robots.contains_key(&robot) {
                    let alt = other.as_ref().map(ScoredMap::new).transpose().map_err(|e| map_err(topic, e))?;
                    let recorded = ScoredMap::new(&header.map).map_err(|e| map_err(topic, e))?;
                    robots.insert(robot.clone(), RobotReplay { sweeps: 0, recorded, other: alt });
                }
                let r = robots.get_mut(&robot).expect("just inserted");
                let (rays, keys) = decoder.rays_keyed(sweep);
                let sweep = Sweep { time: sweep.time, origin: sweep.origin, rays };
                r.recorded.integrate_keyed(&sweep, &keys, score).map_err(|e| map_err(topic, e))?;
                if let Some(alt) = &mut r.other {
                    alt.integrate_keyed(&sweep, &keys, score).map_err(|e| map_err(topic, e))?;
                }
                r.sweeps += 1;
            }
            Entry::Event { topic, event: Event::MapUpdated { time, digest, .. } } => {
                let robot = topic.trim_end_matches("/events");
                let got = robots.get(robot).map(|r| r.recorded.map.digest());
                if got != Some(*digest) {
                    return Err(ReplayError::Divergence(Box::new(Divergence {
                        file: file.into(),
                        index,
                        topic: topic.clone(),
                        event: "map_updated",
                        time: time.to_string(),
                        got: got.map_or("no sweep replayed yet".to_string(), hex),
                        recorded: hex(*digest),
                    })));
                }
                checked += 1;
            }
            Entry::Event { topic, event: Event::MapDigest { time, digest, cells_observed } } => {
                let robot = topic.trim_end_matches("/events");
                let (got, cells) = match robots.get(robot) {
                    Some(r) => (r.recorded.map.digest(), r.recorded.map.observed_cells()),
                    None => (header.map.build().map_err(|e| map_err(topic, e))?.digest(), 0),
                };
                if got != *digest {
                    return Err(ReplayError::Divergence(Box::new(Divergence {
                        file: file.into(),
                        index,
                        topic: topic.clone(),
                        event: "map_digest",
                        time: time.to_string(),
                        got: format!("{} with {cells} cells observed", hex(got)),
                        recorded: format!("{} with {cells_observed}", hex(*digest)),
                    })));
                }
                checked += 1;
            }
            Entry::Event { .. } => {}
        }
    }
    if checked == 0 {
        return Err(ReplayError::NoDigest { file: file.into() });
    }
    Ok(Replay { file: file.into(), header, other, robots, digests_checked: checked })
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MapOnly {
    /// Parsed only to check the file's keys and types.
    #[allow(dead_code)]
    map: MapConfig,
}

/// The `[map]` table of the TOML file `path`, its keys overriding those of `base` (the others
/// stay).
pub fn map_config_from_file(path: &Path, base: &MapConfig) -> Result<MapConfig, ReplayError> {
    let file = path.display().to_string();
    let invalid = |e: String| ReplayError::File { file: file.clone(), reason: format!("invalid map config: {e}") };
    let text = std::fs::read_to_string(path)
        .map_err(|e| ReplayError::File { file: file.clone(), reason: format!("cannot read: {e}") })?;
    // Unknown keys and wrong types, with their place in the text.
    let _: MapOnly = toml::from_str(&text).map_err(|e| invalid(e.to_string()))?;
    let mut over: toml::Table = toml::from_str(&text).map_err(|e| invalid(e.to_string()))?;
    let mut merged = toml::Table::try_from(base).map_err(|e| invalid(e.to_string()))?;
    if let Some(toml::Value::Table(m)) = over.remove("map") {
        crate::experiment::config::merge(&mut merged, m);
    }
    toml::Value::Table(merged).try_into().map_err(|e: toml::de::Error| invalid(e.to_string()))
}

/// A map's settings in one line.
pub fn describe(c: &MapConfig) -> String {
    format!(
        "{} × {} × {} cells of {} m from ({}, {}, {}), periods `{}`, order {}, components `{}`",
        c.size[0],
        c.size[1],
        c.size[2],
        c.resolution,
        c.origin[0],
        c.origin[1],
        c.origin[2],
        c.periods,
        c.order,
        c.components
    )
}

impl Replay {
    /// Writes `report.md`, `replay.json` (a pure function of the recording and the settings) and
    /// `timings.json` (`wall_s`, the replay's wall time) into `out`: the comparison of the
    /// recorded settings and the other ones (`other_file`), per robot and day.
    pub fn write_comparison(&self, out: &Path, other_file: &str, wall_s: f64) -> Result<(), ReplayError> {
        use std::fmt::Write as _;
        let io = |p: &Path, e: std::io::Error| ReplayError::File {
            file: p.display().to_string(),
            reason: format!("cannot write: {e}"),
        };
        let other = self.other.as_ref().ok_or_else(|| ReplayError::File {
            file: self.file.clone(),
            reason: "a comparison needs a replay into other settings".into(),
        })?;
        std::fs::create_dir_all(out).map_err(|e| io(out, e))?;
        let mut md = String::new();
        let _ = writeln!(md, "# Replay of {} into other map settings\n", self.file);
        let _ = writeln!(md, "- recorded: {}", describe(&self.header.map));
        let _ = writeln!(md, "- other ({other_file}): {}\n", describe(other));
        let _ = writeln!(
            md,
            "Scored as the robot would have met each sweep: before a sweep is folded into a map, that map's prediction for the sweep's time is scored on every cell the sweep observes and the map had observed before (error: p ≥ 0.5 against the observed state; Brier: (p − s)²; bits: −log₂ p(observed state)). The same recorded sweeps go into both maps; the recorded one is checked against the log's digests.\n"
        );
        let _ = writeln!(
            md,
            "| robot | day | observations (recorded) | error recorded | error other | Brier recorded | Brier other | bits recorded | bits other |"
        );
        let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|---:|");
        let mut json = serde_json::Map::new();
        let pairs: Vec<(&String, &ScoredMap, &ScoredMap)> =
            self.robots.iter().filter_map(|(name, r)| Some((name, &r.recorded, r.other.as_ref()?))).collect();
        for &(robot, base, alt) in &pairs {
            let mut days = Vec::new();
            let rows: Vec<(String, Score, Score)> = base
                .days
                .iter()
                .map(|(d, s)| ((d + 1).to_string(), *s, alt.days.get(d).copied().unwrap_or_default()))
                .chain(std::iter::once(("all".to_string(), base.total(), alt.total())))
                .collect();
            for (day, b, o) in &rows {
                let _ = writeln!(
                    md,
                    "| {robot} | {day} | {} | {:.3} % | {:.3} % | {:.4} | {:.4} | {:.4} | {:.4} |",
                    b.observations,
                    100.0 * b.error(),
                    100.0 * o.error(),
                    b.brier(),
                    o.brier(),
                    b.bits(),
                    o.bits()
                );
                days.push(serde_json::json!({ "day": day, "recorded": b.json(), "other": o.json() }));
            }
            let maps_json = |m: &Map4D| {
                serde_json::json!({
                    "cells_observed": m.observed_cells(),
                    "cells_seen_in_both_states": m.mixed_cells(),
                    "bytes": m.memory_bytes(),
                    "digest": format!("{:016x}", m.digest()),
                })
            };
            json.insert(
                robot.clone(),
                serde_json::json!({ "days": days, "recorded_map": maps_json(&base.map), "other_map": maps_json(&alt.map) }),
            );
        }
        let _ = writeln!(md, "\n| robot | map | cells observed | seen in both states | memory (MB) |");
        let _ = writeln!(md, "|---|---|---:|---:|---:|");
        for &(robot, base, alt) in &pairs {
            for (name, m) in [("recorded", &base.map), ("other", &alt.map)] {
                let _ = writeln!(
                    md,
                    "| {robot} | {name} | {} | {} | {:.1} |",
                    m.observed_cells(),
                    m.mixed_cells(),
                    m.memory_bytes() as f64 / 1e6
                );
            }
        }
        let _ = writeln!(md, "\nThe replay's wall time is in `timings.json`.");
        let report = serde_json::json!({
            "file": self.file,
            "recorded": self.header.map,
            "other": other,
            "robots": json,
        });
        let pretty = |v: &serde_json::Value| serde_json::to_string_pretty(v).expect("JSON values serialize");
        let timings = out.join("timings.json");
        std::fs::write(&timings, pretty(&serde_json::json!({ "wall_s": wall_s }))).map_err(|e| io(&timings, e))?;
        let p = out.join("report.md");
        std::fs::write(&p, &md).map_err(|e| io(&p, e))?;
        let p = out.join("replay.json");
        std::fs::write(&p, pretty(&report)).map_err(|e| io(&p, e))?;
        Ok(())
    }
}
