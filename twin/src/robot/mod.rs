//! The robot: a SCITOS-G5-like base with a pan-tilt depth sensor.
//!
//! - [`nav`]: the 2D navigation map (obstacles at the time of departure, inflated by the robot's
//!   radius) and A* paths.
//! - [`RobotConfig`]: speed, radius, docking and undocking, the battery, how long a blocked goal
//!   is waited for, how long a sweep takes.
//! - [`Battery`]: drained by tours, refilled at the charging station.

pub mod nav;

use crate::world::DepthSensor;
use serde::{Deserialize, Serialize};

/// The robot's configuration (`[robot]` in a config file). Durations in seconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// Cruise speed, m/s.
    pub speed: f64,
    /// Footprint radius, m (obstacles are inflated by it).
    pub radius: f64,
    /// Resolution of the navigation map, m.
    pub nav_resolution: f64,
    pub undock_s: f64,
    pub dock_s: f64,
    /// How long the robot waits at a blocked goal before its one retry.
    pub blocked_wait_s: f64,
    /// Time to take one 360° sweep at a location.
    pub sweep_s: f64,
    /// Battery: capacity (Wh), draw while moving or sweeping (W), charge rate at the dock (W).
    pub battery_wh: f64,
    pub draw_w: f64,
    pub charge_w: f64,
    pub sensor: DepthSensor,
    /// Threads for the robot's parallel work (sweeps, plans, map updates); 0: the machine's
    /// cores (at most 4) shared among the robots running side by side (`threads_beside`).
    /// Results never depend on it.
    pub threads: usize,
}

impl Default for RobotConfig {
    fn default() -> Self {
        RobotConfig {
            speed: 0.5,
            radius: 0.35,
            nav_resolution: 0.1,
            undock_s: 20.0,
            dock_s: 45.0,
            blocked_wait_s: 30.0,
            sweep_s: 90.0,
            battery_wh: 1200.0,
            draw_w: 200.0,
            charge_w: 400.0,
            sensor: DepthSensor::default(),
            threads: 0,
        }
    }
}

impl RobotConfig {
    /// Threads for the robot's parallel work: `threads`, or the machine's cores (at most 4).
    pub fn threads(&self) -> usize {
        match self.threads {
            0 => crate::host::worker_threads(),
            n => n,
        }
    }

    /// Threads for each of `robots` robots running side by side: `threads`, or the worker
    /// threads shared among them (at least 1 each).
    pub fn threads_beside(&self, robots: usize) -> usize {
        match self.threads {
            0 => (crate::host::worker_threads() / robots.max(1)).max(1),
            n => n,
        }
    }

    /// Checks every value; the error is (key, reason).
    pub fn validate(&self) -> Result<(), crate::keys::InvalidKey> {
        use crate::keys::bad;
        let positive = |k: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(format!("robot.{k}"), "must be a positive number".to_string()))
            }
        };
        let duration = |k: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(bad(format!("robot.{k}"), "must be a duration of zero seconds or more".to_string()))
            }
        };
        positive("speed", self.speed)?;
        positive("radius", self.radius)?;
        positive("nav_resolution", self.nav_resolution)?;
        positive("battery_wh", self.battery_wh)?;
        positive("charge_w", self.charge_w)?;
        duration("undock_s", self.undock_s)?;
        duration("dock_s", self.dock_s)?;
        duration("blocked_wait_s", self.blocked_wait_s)?;
        duration("sweep_s", self.sweep_s)?;
        duration("draw_w", self.draw_w)?;
        let s = &self.sensor;
        s.fov.validate("robot.sensor.fov").map_err(|e| match e {
            crate::map::MapError::Config { key, reason } => bad(key, reason),
            other => bad("robot.sensor.fov", other.to_string()),
        })?;
        if s.rays == 0 {
            return Err(bad("robot.sensor.rays", "must be at least 1"));
        }
        if !(s.range_min >= 0.0 && s.range_min < s.fov.range) {
            return Err(bad("robot.sensor.range_min", "must be at least 0 and below the range"));
        }
        if !(s.noise_at_1m >= 0.0 && s.noise_at_1m.is_finite()) {
            return Err(bad("robot.sensor.noise_at_1m", "must be zero or more"));
        }
        if !(0.0..1.0).contains(&s.dropout) {
            return Err(bad("robot.sensor.dropout", "must be in [0, 1)"));
        }
        Ok(())
    }
}

/// The battery's charge, in watt-hours.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Battery {
    pub charge_wh: f64,
    pub capacity_wh: f64,
}

impl Battery {
    pub fn full(capacity_wh: f64) -> Self {
        Battery { charge_wh: capacity_wh, capacity_wh }
    }

    /// Drains `watts` for `seconds` (not below empty).
    pub fn drain(&mut self, watts: f64, seconds: f64) {
        self.charge_wh = (self.charge_wh - watts * seconds / 3600.0).max(0.0);
    }

    /// Charges at `watts` for `seconds` (not above full).
    pub fn charge(&mut self, watts: f64, seconds: f64) {
        self.charge_wh = (self.charge_wh + watts * seconds / 3600.0).min(self.capacity_wh);
    }

    pub fn fraction(&self) -> f64 {
        self.charge_wh / self.capacity_wh
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_errors_name_the_key() {
        assert!(RobotConfig::default().validate().is_ok());
        let c = RobotConfig { speed: 0.0, ..Default::default() };
        assert_eq!(c.validate().unwrap_err().key, "robot.speed");
        let c = RobotConfig { dock_s: -5.0, ..Default::default() };
        assert_eq!(c.validate().unwrap_err().key, "robot.dock_s");
        let mut c = RobotConfig::default();
        c.sensor.dropout = 1.5;
        assert_eq!(c.validate().unwrap_err().key, "robot.sensor.dropout");
    }

    #[test]
    fn battery_drains_and_charges_within_bounds() {
        let mut b = Battery::full(100.0);
        b.drain(3600.0, 50.0);
        assert!((b.charge_wh - 50.0).abs() < 1e-9);
        b.drain(3600.0, 1000.0);
        assert_eq!(b.charge_wh, 0.0);
        b.charge(3600.0, 1000.0);
        assert_eq!(b.fraction(), 1.0);
    }
}
