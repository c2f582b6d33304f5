//! The configuration of a run: one TOML file, every key optional (the defaults are the paper's
//! setting in the built-in office). A value that makes no sense is refused at load with the file
//! and the key named.
//!
//! ```toml
//! [experiment]      # seed, days, slot_minutes, allotted_every_slots, tours_per_day,
//!                   # activity (a ww_july.txt-format file; default: the generated office life),
//!                   # world (a world file; default: the built-in office)
//! [map]             # origin, size, resolution, periods, order (see twin::map::MapConfig)
//! [robot]           # speed, radius, nav_resolution, undock_s, dock_s, blocked_wait_s, sweep_s,
//!                   # battery_wh, draw_w, charge_w
//! [robot.sensor]    # rays, range_min, noise_at_1m, dropout
//! [robot.sensor.fov] # height, range, tilt_min_deg, tilt_max_deg, occupied_threshold
//! [planner]         # goals, suppression_radius (see twin::explore::PlannerConfig)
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
    /// An activity file in the real database's format; none: the generated office life.
    pub activity: Option<PathBuf>,
    /// A world file; none: the built-in office.
    pub world: Option<PathBuf>,
}

impl Default for ExperimentConfig {
    fn default() -> Self {
        ExperimentConfig {
            seed: 1,
            days: 5,
            slot_minutes: 15,
            allotted_every_slots: 2,
            tours_per_day: 24,
            activity: None,
            world: None,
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

    pub fn parse(text: &str, file: &str) -> Result<Self, ConfigError> {
        let c: Config =
            toml::from_str(text).map_err(|e| ConfigError::Parse { file: file.into(), reason: e.to_string() })?;
        c.validate(file)?;
        Ok(c)
    }

    /// Checks every value, and that the map's grid holds the office.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let key = |key: String, reason: String| ConfigError::Key { file: file.into(), key, reason };
        let e = &self.experiment;
        if e.days < 1 {
            return Err(key("experiment.days".into(), "must be at least 1".into()));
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
        self.robot.validate().map_err(|(k, r)| key(k, r))?;
        self.life.validate().map_err(|(k, r)| key(k, r))?;
        self.map.build().map_err(|e| match e {
            MapError::Config { key: k, reason } => key(k, reason),
            other => key("map".into(), other.to_string()),
        })?;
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

    /// The activity: the configured file, or the generated office life for the run's days.
    pub fn activity(&self, world: &World) -> Result<Activity, ConfigError> {
        let seeds = Seeds::new(self.experiment.seed);
        Ok(match &self.experiment.activity {
            Some(p) => Activity::read_ww(p, &world.file, &mut seeds.stream("world.activity"))?,
            None => generate(&world.file, &self.life, self.experiment.days, &seeds),
        })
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
            ("[life]\nattendance = 2.0\n", "life.attendance"),
            ("[robot.sensor]\nrays = 0\n", "robot.sensor.rays"),
        ] {
            let e = Config::parse(text, "c.toml").unwrap_err().to_string();
            assert!(e.starts_with("c.toml: config key `") && e.contains(k), "{text}: {e}");
        }
        let e = Config::parse("[robot]\nsped = 1.0\n", "c.toml").unwrap_err().to_string();
        assert!(e.starts_with("c.toml: ") && e.contains("sped"), "{e}");
    }
}
