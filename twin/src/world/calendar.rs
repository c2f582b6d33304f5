//! The generated office's calendar: the date of each day of a run (day 0 a Monday: by default
//! Monday 8 January 2024), the days the office is closed beyond weekends (the bank holidays of
//! England and Wales of 2024-2026 as gov.uk publishes them, and its Christmas closure, every day
//! from 24 December to 1 January), and the first Mondays of months and quarters, on which the
//! year's lasting changes fall (people joining and leaving, desks re-arranged).

use chrono::{Datelike, NaiveDate, Weekday};

/// England and Wales bank holidays, 2024-2026 (gov.uk/bank-holidays).
const BANK_HOLIDAYS: [(i32, u32, u32); 24] = [
    (2024, 1, 1),
    (2024, 3, 29),
    (2024, 4, 1),
    (2024, 5, 6),
    (2024, 5, 27),
    (2024, 8, 26),
    (2024, 12, 25),
    (2024, 12, 26),
    (2025, 1, 1),
    (2025, 4, 18),
    (2025, 4, 21),
    (2025, 5, 5),
    (2025, 5, 26),
    (2025, 8, 25),
    (2025, 12, 25),
    (2025, 12, 26),
    (2026, 1, 1),
    (2026, 4, 3),
    (2026, 4, 6),
    (2026, 5, 4),
    (2026, 5, 25),
    (2026, 8, 31),
    (2026, 12, 25),
    (2026, 12, 28),
];

/// A start date refused, and why.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BadDate(pub String);

impl std::fmt::Display for BadDate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for BadDate {}

/// The calendar of a generated run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Calendar {
    start: NaiveDate,
}

impl Calendar {
    /// Day 0 on `start` (`YYYY-MM-DD`, a Monday: the simulated week starts on Monday).
    pub fn new(start: &str) -> Result<Self, BadDate> {
        let d = NaiveDate::parse_from_str(start, "%Y-%m-%d")
            .map_err(|e| BadDate(format!("`{start}`: not a YYYY-MM-DD date ({e})")))?;
        if d.weekday() != Weekday::Mon {
            return Err(BadDate(format!("`{start}` is a {:?}: the run's first day is a Monday", d.weekday())));
        }
        Ok(Calendar { start: d })
    }

    /// The date of day `day` of the run.
    pub fn date(&self, day: i64) -> NaiveDate {
        self.start + chrono::Days::new(day.max(0) as u64)
    }

    /// Unix nanoseconds of the run's start (day 0 at 00:00, written as UTC): the origin of the
    /// viewers' clock (Rerun's `sim_time` timestamps).
    pub fn origin_ns(&self) -> i64 {
        self.start.and_hms_opt(0, 0, 0).map_or(0, |t| t.and_utc().timestamp_nanos_opt().unwrap_or(0))
    }

    /// Whether the office is closed on day `day` though it is a weekday: a bank holiday, or the
    /// Christmas closure.
    pub fn holiday(&self, day: i64) -> bool {
        let d = self.date(day);
        let christmas = (d.month() == 12 && d.day() >= 24) || (d.month() == 1 && d.day() == 1);
        christmas || BANK_HOLIDAYS.contains(&(d.year(), d.month(), d.day()))
    }

    /// Whether day `day` is the first Monday of its month (the run's first day never counts).
    pub fn first_monday_of_month(&self, day: i64) -> bool {
        let d = self.date(day);
        day > 0 && d.weekday() == Weekday::Mon && d.day() <= 7
    }

    /// Whether day `day` is the first Monday of a quarter (January, April, July, October).
    pub fn first_monday_of_quarter(&self, day: i64) -> bool {
        self.first_monday_of_month(day) && (self.date(day).month() - 1).is_multiple_of(3)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_year_has_its_holidays_and_first_mondays() {
        let c = Calendar::new("2024-01-08").unwrap();
        assert_eq!(c.date(0).to_string(), "2024-01-08");
        // 2024-01-08T00:00:00Z.
        assert_eq!(c.origin_ns(), 1_704_672_000_000_000_000);
        let holidays: Vec<i64> =
            (0..365).filter(|&d| c.holiday(d) && c.date(d).weekday().num_days_from_monday() < 5).collect();
        // Good Friday, Easter Monday, two in May, August, Christmas to New Year's Day (weekdays).
        assert_eq!(holidays, vec![81, 84, 119, 140, 231, 351, 352, 353, 354, 357, 358, 359]);
        let months: Vec<i64> = (0..120).filter(|&d| c.first_monday_of_month(d)).collect();
        assert_eq!(months, vec![28, 56, 84, 119]);
        let quarters: Vec<i64> = (0..365).filter(|&d| c.first_monday_of_quarter(d)).collect();
        assert_eq!(quarters, vec![84, 175, 273, 364]);
        assert!(Calendar::new("2024-01-09").unwrap_err().0.contains("Tue"));
        assert!(Calendar::new("8 Jan").is_err());
    }
}
