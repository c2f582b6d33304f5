//! Simulated time: integer milliseconds since the experiment's epoch (a Monday 00:00).

use serde::{Deserialize, Serialize};
use std::fmt;

/// Milliseconds in one second, minute, hour, day and week.
pub const SECOND_MS: i64 = 1_000;
pub const MINUTE_MS: i64 = 60 * SECOND_MS;
pub const HOUR_MS: i64 = 60 * MINUTE_MS;
pub const DAY_MS: i64 = 24 * HOUR_MS;
pub const WEEK_MS: i64 = 7 * DAY_MS;

/// Simulated time: integer milliseconds since the epoch (Monday 00:00). Negative values are
/// allowed (times before the epoch) so that arithmetic never wraps silently.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct SimTime(pub i64);

impl SimTime {
    pub const EPOCH: SimTime = SimTime(0);

    pub fn from_ms(ms: i64) -> Self {
        SimTime(ms)
    }

    /// Seconds, rounded to the nearest millisecond. Returns `None` for a non-finite value or one
    /// outside the range of the clock.
    pub fn from_secs_f64(s: f64) -> Option<Self> {
        let ms = (s * 1000.0).round();
        if ms.is_finite() && ms.abs() < 9.0e15 {
            Some(SimTime(ms as i64))
        } else {
            None
        }
    }

    pub fn from_hours(h: i64) -> Self {
        SimTime(h * HOUR_MS)
    }

    pub fn ms(self) -> i64 {
        self.0
    }

    pub fn secs_f64(self) -> f64 {
        self.0 as f64 / 1000.0
    }

    /// Day index since the epoch (day 0 is the first Monday).
    pub fn day(self) -> i64 {
        self.0.div_euclid(DAY_MS)
    }

    /// Milliseconds since the start of the current day.
    pub fn time_of_day_ms(self) -> i64 {
        self.0.rem_euclid(DAY_MS)
    }

    /// Hour of the day as a fraction (0.0 ..< 24.0).
    pub fn hour_of_day(self) -> f64 {
        self.time_of_day_ms() as f64 / HOUR_MS as f64
    }

    /// Day of the week, 0 = Monday .. 6 = Sunday.
    pub fn weekday(self) -> i64 {
        self.day().rem_euclid(7)
    }
}

impl std::ops::Add<i64> for SimTime {
    type Output = SimTime;
    /// Checked in every build: a run's times are bounded (see the experiment's `days`), so an
    /// overflow is a bug, stopped here rather than wrapped into a time before the epoch.
    fn add(self, ms: i64) -> SimTime {
        SimTime(self.0.checked_add(ms).expect("simulated time out of the range of i64 milliseconds"))
    }
}

impl SimTime {
    /// `self + ms`, or `None` past the range of i64 milliseconds.
    pub fn checked_add(self, ms: i64) -> Option<SimTime> {
        self.0.checked_add(ms).map(SimTime)
    }
}

impl fmt::Display for SimTime {
    /// `d2 13:05:07.250` (day index since the epoch, then the time of day).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let tod = self.time_of_day_ms();
        write!(
            f,
            "d{} {:02}:{:02}:{:02}.{:03}",
            self.day(),
            tod / HOUR_MS,
            (tod / MINUTE_MS) % 60,
            (tod / SECOND_MS) % 60,
            tod % SECOND_MS
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calendar() {
        let t = SimTime(2 * DAY_MS + 13 * HOUR_MS + 5 * MINUTE_MS + 7_250);
        assert_eq!(t.day(), 2);
        assert_eq!(t.weekday(), 2);
        assert_eq!(t.to_string(), "d2 13:05:07.250");
        assert_eq!(SimTime(-1).day(), -1);
        assert_eq!(SimTime::from_secs_f64(1.2345), Some(SimTime(1235)));
        assert_eq!(SimTime::from_secs_f64(f64::NAN), None);
    }
}
