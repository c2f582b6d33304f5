//! The configuration of a run: one TOML file, every key optional (the defaults are the paper's
//! setting in the built-in office). A value that makes no sense is refused at load with the file
//! and the key named.
//!
//! ```toml
//! [experiment]      # seed, days, slot_minutes, allotted_every_slots, tours_per_day, scheduler,
//!                   # activity (a ww_july.txt-format file; default: the generated office life),
//!                   # world (a world file; default: the built-in office)
//! [map]             # origin, size, resolution, periods, order (see twin::map::MapConfig)
//! [robot]           # speed, radius, nav_resolution, undock_s, dock_s, blocked_wait_s, sweep_s,
//!                   # battery_wh, draw_w, charge_w
//! [robot.sensor]    # rays, range_min, noise_at_1m, dropout
//! [robot.sensor.fov] # height, range, tilt_min_deg, tilt_max_deg, occupied_threshold
//! [planner]         # goals, suppression_radius, gain (see twin::explore::PlannerConfig)
//! [life]            # the office-life generator (see twin::world::life::LifeConfig)
//! ```

use crate::explore::PlannerConfig;
use crate::kernel::Seeds;
use crate::map::{MapConfig, MapError};
use crate::robot::RobotConfig;
use crate::world::activity::Activity;
use crate::world::life::{generate, LifeConfig};
use crate::world::{World, WorldError, WorldFile};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The longest run a config may ask for: what a run keeps per slot is allocated up front.
pub const MAX_DAYS: i64 = 3650;

/// The name of the built-in real week (`[experiment] activity`, `--activity`).
pub const WITHAM_JULY: &str = "witham-july";
/// The name of the generated office life.
pub const GENERATED: &str = "generated";

/// `[experiment]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExperimentConfig {
    pub seed: u64,
    /// Days to run, from Monday 00:00.
    pub days: i64,
    pub slot_minutes: u32,
    /// The robot is allotted every this many slots (the paper: 2, so 48 of 96).
    pub allotted_every_slots: u32,
    /// Tours a day, among the allotted slots, drawn in proportion to their E_G (the paper: 24).
    pub tours_per_day: usize,
    /// The office's activity: `witham-july` (the default: the real database of the paper's
    /// simulation, five business days, built in), `generated` (the seeded office-life generator,
    /// any number of days), or the path of a file in the real database's format.
    pub activity: Option<PathBuf>,
    /// A world file; none: the built-in office.
    pub world: Option<PathBuf>,
    /// One map fed by both strategies' tours (each still plans on its own reading of it),
    /// instead of a map each: the paper does not say which it did. Runs without logs.
    pub shared_map: bool,
    /// How the Scheduler draws the day's tours: `proportional` (∝ E_G without replacement, the
    /// paper's text: the headline) or `authors` (the largest rand · E_G, the authors' code).
    pub scheduler: crate::explore::ScheduleKind,
}

impl ExperimentConfig {
    /// Slots in a day (`slot_minutes` divides a day: validated).
    pub fn slots_per_day(&self) -> u32 {
        24 * 60 / self.slot_minutes
    }

    /// Slots in the whole run.
    pub fn slots(&self) -> u64 {
        self.days.max(0) as u64 * u64::from(self.slots_per_day())
    }

    /// A slot's length in milliseconds.
    pub fn slot_ms(&self) -> i64 {
        i64::from(self.slot_minutes) * crate::kernel::MINUTE_MS
    }
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        ExperimentConfig {
            seed: 1,
            days: 5,
            slot_minutes: 15,
            allotted_every_slots: 2,
            tours_per_day: 24,
            activity: Some(PathBuf::from(WITHAM_JULY)),
            world: None,
            shared_map: false,
            scheduler: crate::explore::ScheduleKind::Proportional,
        }
    }
}

/// The whole configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub experiment: ExperimentConfig,
    pub map: MapConfig,
    pub robot: RobotConfig,
    pub planner: PlannerConfig,
    pub life: LifeConfig,
}

impl Default for Config {
    /// The built-in office: its 16 × 12 m floor at 0.1 m, the grid shifted by half a cell so that
    /// the floor and the walls lie in the middle of cells, not on their boundaries (a surface on
    /// a boundary would put half of its noisy points in the cell beside it).
    fn default() -> Self {
        Config {
            experiment: ExperimentConfig::default(),
            map: MapConfig { origin: [-5.55, 0.95, -0.05], size: [161, 121, 30], ..MapConfig::default() },
            robot: RobotConfig::default(),
            planner: PlannerConfig::default(),
            life: LifeConfig::default(),
        }
    }
}

/// A configuration error: the file (if any), the key, the reason.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: {reason}")]
    Parse { file: String, reason: String },
    #[error("{file}: config key `{key}`: {reason}")]
    Key { file: String, key: String, reason: String },
    #[error(transparent)]
    World(#[from] WorldError),
    #[error("{file}: {source}")]
    Io { file: String, source: std::io::Error },
}

impl Config {
    /// Reads and checks a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io { file: file.clone(), source })?;
        Self::parse(&text, &file)
    }

    /// Parses a config: every table overrides only the keys it names, the built-in defaults (the
    /// paper's setting in the built-in office) standing for the rest. A `[robot.sensor] preset`
    /// gives the noise and dropout the table does not set.
    pub fn parse(text: &str, file: &str) -> Result<Self, ConfigError> {
        let parse = |reason: String| ConfigError::Parse { file: file.into(), reason };
        // Unknown keys and wrong types, reported with their place in the text.
        let _: Config = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        let mut user: toml::Table = toml::from_str(text).map_err(|e| parse(e.to_string()))?;
        if let Some(sensor) = user.get_mut("robot").and_then(|r| r.get_mut("sensor")).and_then(|s| s.as_table_mut()) {
            if let Some(p) = sensor.get("preset").cloned() {
                let preset: crate::world::SensorPreset = p.try_into().map_err(|e: toml::de::Error| {
                    ConfigError::Key { file: file.into(), key: "robot.sensor.preset".into(), reason: e.to_string() }
                })?;
                let (noise, dropout) = preset.values();
                sensor.entry("noise_at_1m").or_insert(toml::Value::Float(noise));
                sensor.entry("dropout").or_insert(toml::Value::Float(dropout));
            }
        }
        let mut base = toml::Table::try_from(Config::default()).map_err(|e| parse(e.to_string()))?;
        merge(&mut base, user);
        let c: Config = toml::Value::Table(base).try_into().map_err(|e: toml::de::Error| parse(e.to_string()))?;
        c.validate(file)?;
        Ok(c)
    }

    /// Checks every value, and that the map's grid holds the office.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let key = |key: String, reason: String| ConfigError::Key { file: file.into(), key, reason };
        let e = &self.experiment;
        if !(1..=MAX_DAYS).contains(&e.days) {
            return Err(key("experiment.days".into(), format!("must be from 1 to {MAX_DAYS} (ten years)")));
        }
        if e.slot_minutes == 0 || 24 * 60 % e.slot_minutes != 0 {
            return Err(key("experiment.slot_minutes".into(), "must divide a day (15, 30, 60, ...)".into()));
        }
        if e.allotted_every_slots == 0 {
            return Err(key("experiment.allotted_every_slots".into(), "must be at least 1".into()));
        }
        if self.planner.goals == 0 {
            return Err(key("planner.goals".into(), "must be at least 1".into()));
        }
        if !(self.planner.suppression_radius.is_finite() && self.planner.suppression_radius >= 0.0) {
            return Err(key("planner.suppression_radius".into(), "must be zero or more metres".into()));
        }
        self.robot.validate().map_err(|e| key(e.key, e.reason))?;
        self.life.validate().map_err(|e| key(e.key, e.reason))?;
        self.map.build().map_err(|e| match e {
            MapError::Config { key: k, reason } => key(k, reason),
            other => key("map".into(), other.to_string()),
        })?;
        // What a run allocates up front: a bit per cell and slot (the scoring), a few bytes per
        // cell (the maps), a range per ray.
        let cells: u64 = self.map.size.iter().map(|&d| d as u64).product();
        let slots = e.slots();
        if cells > 1 << 27 || cells * slots / 8 > 4 << 30 {
            return Err(key(
                "map.size".into(),
                format!("{cells} cells over {slots} slots: more than a run can score (at most 2^27 cells and 4 GiB of per-slot bits)"),
            ));
        }
        if self.robot.sensor.rays > 10_000_000 {
            return Err(key("robot.sensor.rays".into(), "at most 10,000,000 rays a sweep".into()));
        }
        if self.planner.goals > 1000 {
            return Err(key("planner.goals".into(), "at most 1000 goals a tour".into()));
        }
        let world = self.world_file()?;
        let (lo, hi) = self.map.geometry().map_err(|e| key("map".into(), e.to_string()))?.bounds();
        let o = &world.office;
        if lo[0] > o.min[0] + 1e-9 || lo[1] > o.min[1] + 1e-9 || hi[0] < o.max[0] - 1e-9 || hi[1] < o.max[1] - 1e-9 {
            return Err(key(
                "map.size".into(),
                format!(
                    "the grid ({:.2}, {:.2})-({:.2}, {:.2}) does not contain the office ({:.2}, {:.2})-({:.2}, {:.2}); set map.origin and map.size",
                    lo[0], lo[1], hi[0], hi[1], o.min[0], o.min[1], o.max[0], o.max[1]
                ),
            ));
        }
        if lo[2] > 0.0 || hi[2] < self.robot.sensor.fov.height {
            return Err(key(
                "map.origin".into(),
                "the grid must reach from the floor (z = 0) up to the sensor's height".into(),
            ));
        }
        Ok(())
    }

    /// The world file: the configured one, or the built-in office.
    pub fn world_file(&self) -> Result<WorldFile, ConfigError> {
        Ok(match &self.experiment.world {
            Some(p) => WorldFile::load(p)?,
            None => WorldFile::builtin(),
        })
    }

    /// The activity's name as reports give it: `witham-july`, `generated` or the file's path.
    pub fn activity_name(&self) -> String {
        match &self.experiment.activity {
            Some(p) => p.display().to_string(),
            None => GENERATED.to_string(),
        }
    }

    /// The activity: the built-in real week, a file of the real database's format, or the
    /// generated office life for the run's days. A recorded week is refused for more days than
    /// it covers.
    pub fn activity(&self, world: &World) -> Result<Activity, ConfigError> {
        let seeds = Seeds::new(self.experiment.seed);
        let mut rng = seeds.stream(crate::kernel::streams::ACTIVITY);
        let a = match &self.experiment.activity {
            Some(p) if p.as_os_str() == WITHAM_JULY => {
                Activity::parse_ww(crate::world::activity::WITHAM_JULY_TEXT, WITHAM_JULY, &world.file, &mut rng)?
            }
            None => generate(&world.file, &self.life, self.experiment.days, &seeds),
            Some(p) if p.as_os_str() == GENERATED => generate(&world.file, &self.life, self.experiment.days, &seeds),
            Some(p) => Activity::read_ww(p, &world.file, &mut rng)?,
        };
        let covered = (a.end.ms() + crate::kernel::DAY_MS - 1) / crate::kernel::DAY_MS;
        if self.experiment.activity.as_ref().is_some_and(|p| p.as_os_str() != GENERATED)
            && self.experiment.days > covered
        {
            return Err(ConfigError::Key {
                file: self.activity_name(),
                key: "experiment.days".into(),
                reason: format!("{} days asked, but the activity covers {covered}", self.experiment.days),
            });
        }
        Ok(a)
    }
}

/// Puts `over`'s keys into `base`, table into table: a key `over` names replaces `base`'s, the
/// others stay.
pub fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_name_the_key() {
        Config::default().validate("default").unwrap();
        for (text, k) in [
            ("[robot]\ndock_s = -1.0\n", "robot.dock_s"),
            ("[robot]\nspeed = 0.0\n", "robot.speed"),
            ("[map]\norigin = [0.0, 0.0, 0.0]\n", "map.size"),
            ("[map]\nresolution = -0.1\n", "map.resolution"),
            ("[experiment]\nslot_minutes = 7\n", "experiment.slot_minutes"),
            ("[experiment]\ndays = 4000000000\n", "experiment.days"),
            ("[map]\nsize = [60000, 60000, 30]\n", "map.size"),
            ("[robot.sensor]\nrays = 100000000000\n", "robot.sensor.rays"),
            ("[life]\nattendance = 2.0\n", "life.attendance"),
            ("[robot.sensor]\nrays = 0\n", "robot.sensor.rays"),
        ] {
            let e = Config::parse(text, "c.toml").unwrap_err().to_string();
            assert!(e.starts_with("c.toml: config key `") && e.contains(k), "{text}: {e}");
        }
        let e = Config::parse("[robot]\nsped = 1.0\n", "c.toml").unwrap_err().to_string();
        assert!(e.starts_with("c.toml: ") && e.contains("sped"), "{e}");
    }

    #[test]
    fn a_table_overrides_only_the_keys_it_names() {
        let c = Config::parse("[map]\norder = 0\n", "c.toml").unwrap();
        let d = Config::default();
        assert_eq!(c.map.order, 0);
        assert_eq!((c.map.origin, c.map.size), (d.map.origin, d.map.size));
        assert_eq!(c.robot, d.robot);
        let c = Config::parse("[robot.sensor]\npreset = \"xtion\"\n", "c.toml").unwrap();
        assert_eq!((c.robot.sensor.noise_at_1m, c.robot.sensor.dropout), (0.0015, 0.01));
        let c = Config::parse("[robot.sensor]\npreset = \"xtion\"\ndropout = 0.0\n", "c.toml").unwrap();
        assert_eq!((c.robot.sensor.noise_at_1m, c.robot.sensor.dropout), (0.0015, 0.0));
        assert_eq!(Config::default().robot.sensor.noise_at_1m, 0.0, "ideal by default");
        let e = Config::parse("[robot.sensor]\npreset = \"kinect\"\n", "c.toml").unwrap_err().to_string();
        assert!(e.contains("c.toml") && e.contains("preset"), "{e}");
        let e = Config::parse("[map]\ncomponents = \"some\"\n", "c.toml").unwrap_err().to_string();
        assert!(e.contains("c.toml") && e.contains("components") && e.contains("significant"), "{e}");
        let c = Config::parse("[map]\ncomponents = \"plain\"\n", "c.toml").unwrap();
        assert_eq!(c.map.components, crate::map::ComponentChoice::Plain);
        let e = Config::parse("[experiment]\ndays = 6\n", "c.toml").unwrap();
        let w = World::new(e.world_file().unwrap());
        let err = e.activity(&w).unwrap_err().to_string();
        assert!(err.contains("experiment.days") && err.contains("covers 5"), "{err}");
    }
}
