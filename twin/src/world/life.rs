//! A seeded generator of office life, for any number of days: who uses which desk, when they come
//! and go around their own habits, lunch and short breaks, meetings that empty several desks at
//! once, colleagues stopping by a desk, visitors on the lounge sofas, cupboard doors opened now and
//! then, weekends and the odd day off. Changes fall on any minute. It is the default activity, so
//! the twin needs no external file.
//!
//! A year has more ([`super::calendar`]): the office is closed on bank holidays and over
//! Christmas; on the first Monday of each month people leave (their desk stays empty) and others
//! join at empty desks, with habits of their own; on the first Monday of each quarter some
//! workplaces are re-arranged (the chair, where its person sits, moved for good): lasting changes
//! that a periodic model cannot predict. The first of them falls on day 28 of the default
//! calendar, so runs of up to four weeks are what they were before the year was added.
//!
//! Every draw comes from streams of the `world.life` family, one per purpose (habits, days,
//! meetings, lounge, cupboards, staff, moves), so changing one part of the generator leaves the
//! others' draws as they were.

use super::activity::Activity;
use super::kind::Kind;
use super::WorldFile;
use crate::kernel::{Seeds, SimTime, DAY_MS, MINUTE_MS};
use serde::{Deserialize, Serialize};

/// The generator's parameters (`[life]` in a config file). Times in hours of the day.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LifeConfig {
    /// Share of desks that have a regular user (the others stay empty).
    pub desk_used: f64,
    /// Mean and spread (between people) of the habitual arrival; spread from day to day.
    pub arrival_mean: f64,
    pub arrival_people_sd: f64,
    pub arrival_day_sd: f64,
    /// The same for departure.
    pub departure_mean: f64,
    pub departure_people_sd: f64,
    pub departure_day_sd: f64,
    /// Chance that a regular comes in on a working day, and on a weekend day.
    pub attendance: f64,
    pub weekend_attendance: f64,
    /// Chance of a lunch break, its mean start, and its shortest and longest length (minutes).
    pub lunch: f64,
    pub lunch_start: f64,
    pub lunch_minutes: [f64; 2],
    /// Short breaks per hour present, and their length (minutes).
    pub breaks_per_hour: f64,
    pub break_minutes: [f64; 2],
    /// Meetings per working day, their length (minutes), and the share of those present who go.
    pub meetings_per_day: f64,
    pub meeting_minutes: [f64; 2],
    pub meeting_share: f64,
    /// Colleagues stopping by a desk, per hour its user is present, and for how long (minutes).
    pub visits_per_hour: f64,
    pub visit_minutes: [f64; 2],
    /// Lounge sessions per working day, their length (minutes), and people per session (1..=max).
    pub lounge_per_day: f64,
    pub lounge_minutes: [f64; 2],
    pub lounge_people: u32,
    /// Openings of each cupboard door per working day, and how long it stays open (minutes).
    pub cupboard_per_day: f64,
    pub cupboard_minutes: [f64; 2],
    /// The date of the run's first day (`YYYY-MM-DD`, a Monday): the calendar of holidays and of
    /// the year's changes, and the viewers' clock (for the real week too, whose database gives
    /// the weekday but not the date).
    pub start_date: String,
    /// The office is closed on bank holidays and over Christmas (`calendar`).
    pub holidays: bool,
    /// On the first Monday of each month: the chance that a desk's regular leaves, and that a
    /// desk with none gets a new one.
    pub leave_per_month: f64,
    pub join_per_month: f64,
    /// On the first Monday of each quarter: the share of workplaces re-arranged, each moved by up
    /// to `move_m` along x and y and 30° of yaw, from then on.
    pub rearranged: f64,
    pub move_m: f64,
}

impl Default for LifeConfig {
    fn default() -> Self {
        LifeConfig {
            desk_used: 0.6,
            arrival_mean: 10.0,
            arrival_people_sd: 0.9,
            arrival_day_sd: 0.6,
            departure_mean: 18.5,
            departure_people_sd: 2.2,
            departure_day_sd: 0.9,
            attendance: 0.7,
            weekend_attendance: 0.03,
            lunch: 0.75,
            lunch_start: 12.6,
            lunch_minutes: [30.0, 75.0],
            breaks_per_hour: 0.35,
            break_minutes: [5.0, 25.0],
            meetings_per_day: 1.2,
            meeting_minutes: [40.0, 80.0],
            meeting_share: 0.4,
            visits_per_hour: 0.12,
            visit_minutes: [5.0, 20.0],
            lounge_per_day: 3.0,
            lounge_minutes: [10.0, 50.0],
            lounge_people: 4,
            cupboard_per_day: 0.1,
            cupboard_minutes: [1.0, 4.0],
            start_date: "2024-01-08".into(),
            holidays: true,
            leave_per_month: 0.04,
            join_per_month: 0.05,
            rearranged: 0.25,
            move_m: 0.4,
        }
    }
}

impl LifeConfig {
    /// Unix nanoseconds of the run's first Monday at 00:00 (the viewers' clock origin); 0 for a
    /// date that does not validate.
    pub fn origin_ns(&self) -> i64 {
        super::calendar::Calendar::new(&self.start_date).map_or(0, |c| c.origin_ns())
    }

    /// Checks every value; the error names the key.
    pub fn validate(&self) -> Result<(), crate::keys::InvalidKey> {
        use crate::keys::bad;
        let share = |k: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(bad(format!("life.{k}"), "must be between 0 and 1".to_string()))
            }
        };
        share("desk_used", self.desk_used)?;
        share("attendance", self.attendance)?;
        share("weekend_attendance", self.weekend_attendance)?;
        share("lunch", self.lunch)?;
        share("meeting_share", self.meeting_share)?;
        share("leave_per_month", self.leave_per_month)?;
        share("join_per_month", self.join_per_month)?;
        share("rearranged", self.rearranged)?;
        super::calendar::Calendar::new(&self.start_date).map_err(|e| bad("life.start_date", e.0))?;
        if !(self.move_m.is_finite() && (0.0..=2.0).contains(&self.move_m)) {
            return Err(bad("life.move_m", "must be between 0 and 2 (m)"));
        }
        for (k, v) in [
            ("arrival_mean", self.arrival_mean),
            ("departure_mean", self.departure_mean),
            ("lunch_start", self.lunch_start),
        ] {
            if !(0.0..=24.0).contains(&v) {
                return Err(bad(format!("life.{k}"), "must be an hour of the day (0-24)"));
            }
        }
        for (k, v) in [
            ("arrival_people_sd", self.arrival_people_sd),
            ("arrival_day_sd", self.arrival_day_sd),
            ("departure_people_sd", self.departure_people_sd),
            ("departure_day_sd", self.departure_day_sd),
            ("breaks_per_hour", self.breaks_per_hour),
            ("meetings_per_day", self.meetings_per_day),
            ("visits_per_hour", self.visits_per_hour),
            ("lounge_per_day", self.lounge_per_day),
            ("cupboard_per_day", self.cupboard_per_day),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(format!("life.{k}"), "must be zero or more"));
            }
        }
        for (k, r) in [
            ("lunch_minutes", self.lunch_minutes),
            ("break_minutes", self.break_minutes),
            ("meeting_minutes", self.meeting_minutes),
            ("visit_minutes", self.visit_minutes),
            ("lounge_minutes", self.lounge_minutes),
            ("cupboard_minutes", self.cupboard_minutes),
        ] {
            if !(r[0] > 0.0 && r[0] <= r[1] && r[1].is_finite()) {
                return Err(bad(format!("life.{k}"), "must be [shortest, longest] minutes, 0 < shortest <= longest"));
            }
        }
        Ok(())
    }
}

const MINUTES: usize = 24 * 60;

/// Sets `day[from..to]` (minutes, clamped) to `state`.
fn paint(day: &mut [u8], from: f64, to: f64, state: u8) {
    let a = from.round().clamp(0.0, MINUTES as f64) as usize;
    let b = to.round().clamp(0.0, MINUTES as f64) as usize;
    if a < b {
        day[a..b].fill(state);
    }
}

/// Generates `days` days of office life in `world`, from `seeds`.
#[expect(
    clippy::too_many_lines,
    reason = "one day's life drawn in order from one random stream; splitting it would change nothing but the stream's plumbing"
)]
pub fn generate(world: &WorldFile, cfg: &LifeConfig, days: i64, seeds: &Seeds) -> Activity {
    let mut habits = seeds.stream(crate::kernel::streams::LIFE_HABITS);
    let mut daily = seeds.stream(crate::kernel::streams::LIFE_DAYS);
    let mut meet = seeds.stream(crate::kernel::streams::LIFE_MEETINGS);
    let mut lounge = seeds.stream(crate::kernel::streams::LIFE_LOUNGE);
    let mut cup = seeds.stream(crate::kernel::streams::LIFE_CUPBOARDS);
    let objects = world.objects_by_column();
    let columns = objects.iter().map(|o| o.column).max().map_or(0, |c| c + 1);
    // Per workplace: whether it has a regular, and their habits (arrival, departure, hours).
    let people: Vec<Option<(f64, f64)>> = objects
        .iter()
        .map(|o| {
            (o.kind == Kind::Workplace && habits.chance(cfg.desk_used)).then(|| {
                let a = habits.normal(cfg.arrival_mean, cfg.arrival_people_sd);
                let d = habits.normal(cfg.departure_mean, cfg.departure_people_sd).max(a + 2.0);
                (a, d)
            })
        })
        .collect();
    let mut people = people;
    let calendar = super::calendar::Calendar::new(&cfg.start_date).expect("a validated start date");
    let mut staff = seeds.stream(crate::kernel::streams::LIFE_STAFF);
    let mut mover = seeds.stream(crate::kernel::streams::LIFE_MOVES);
    let mut moves = vec![Vec::new(); columns];
    let mut minute_states: Vec<Vec<u8>> = vec![vec![0; MINUTES * days.max(0) as usize]; columns];
    let mut door = Vec::new();
    for day in 0..days.max(0) {
        if calendar.first_monday_of_month(day) {
            // People leave; others join at empty desks.
            for (i, o) in objects.iter().enumerate() {
                if o.kind != Kind::Workplace {
                    continue;
                }
                people[i] = match people[i] {
                    Some(h) => (!staff.chance(cfg.leave_per_month)).then_some(h),
                    None => staff.chance(cfg.join_per_month).then(|| {
                        let a = staff.normal(cfg.arrival_mean, cfg.arrival_people_sd);
                        (a, staff.normal(cfg.departure_mean, cfg.departure_people_sd).max(a + 2.0))
                    }),
                };
            }
        }
        if calendar.first_monday_of_quarter(day) {
            // Workplaces re-arranged, for good.
            for o in objects.iter().filter(|o| o.kind == Kind::Workplace) {
                if mover.chance(cfg.rearranged) {
                    let (m, t) = (cfg.move_m, SimTime(day * DAY_MS));
                    let offset = [mover.uniform(-m, m), mover.uniform(-m, m), 0.0, mover.uniform(-30.0, 30.0)];
                    moves[o.column].push((t, offset));
                }
            }
        }
        let weekday = SimTime(day * DAY_MS).weekday() < 5 && !(cfg.holidays && calendar.holiday(day));
        let base = day as usize * MINUTES;
        let mut first_in = f64::INFINITY;
        let mut last_out = f64::NEG_INFINITY;
        // Meetings of the day: (start, end) in minutes.
        let mut meetings = Vec::new();
        if weekday {
            let n = poisson(&mut meet, cfg.meetings_per_day);
            for _ in 0..n {
                let start = meet.uniform(10.0, 16.5) * 60.0;
                meetings.push((start, start + meet.uniform(cfg.meeting_minutes[0], cfg.meeting_minutes[1])));
            }
        }
        for (i, o) in objects.iter().enumerate() {
            let Some((arr, dep)) = people[i] else { continue };
            let p = if weekday { cfg.attendance } else { cfg.weekend_attendance };
            if !daily.chance(p) {
                continue;
            }
            let a = daily.normal(arr, cfg.arrival_day_sd).clamp(5.0, 22.0) * 60.0;
            let d = daily.normal(dep, cfg.departure_day_sd).clamp(a / 60.0 + 1.0, 23.98) * 60.0;
            first_in = first_in.min(a);
            last_out = last_out.max(d);
            let mut v = vec![0u8; MINUTES];
            paint(&mut v, a, d, 1);
            // Colleagues stopping by while the user is there.
            let hours = (d - a) / 60.0;
            for _ in 0..poisson(&mut daily, cfg.visits_per_hour * hours) {
                let s = daily.uniform(a, d);
                let state = if daily.chance(0.1) { 3 } else { 2 };
                paint(&mut v, s, s + daily.uniform(cfg.visit_minutes[0], cfg.visit_minutes[1]), state);
            }
            // Lunch and short breaks empty the desk.
            if daily.chance(cfg.lunch) {
                let s = daily.normal(cfg.lunch_start, 0.5) * 60.0;
                paint(&mut v, s, s + daily.uniform(cfg.lunch_minutes[0], cfg.lunch_minutes[1]), 0);
            }
            for _ in 0..poisson(&mut daily, cfg.breaks_per_hour * hours) {
                let s = daily.uniform(a, d);
                paint(&mut v, s, s + daily.uniform(cfg.break_minutes[0], cfg.break_minutes[1]), 0);
            }
            for &(s, e) in &meetings {
                if daily.chance(cfg.meeting_share) {
                    paint(&mut v, s, e, 0);
                }
            }
            minute_states[o.column][base..base + MINUTES].copy_from_slice(&v);
        }
        if weekday {
            // The lounge: sessions of a few people on random seats.
            let seats: Vec<usize> = objects.iter().filter(|o| o.kind == Kind::SofaSeat).map(|o| o.column).collect();
            for _ in 0..poisson(&mut lounge, cfg.lounge_per_day) {
                let s = lounge.uniform(10.0, 17.0) * 60.0;
                let e = s + lounge.uniform(cfg.lounge_minutes[0], cfg.lounge_minutes[1]);
                let n = lounge.below(1, cfg.lounge_people.max(1) as i64 + 1) as usize;
                for _ in 0..n.min(seats.len()) {
                    let c = seats[lounge.below(0, seats.len() as i64) as usize];
                    paint(&mut minute_states[c][base..base + MINUTES], s, e, 1);
                }
            }
            // Cupboard doors, opened now and then during the working day.
            for o in objects.iter().filter(|o| o.kind == Kind::CupboardDoor) {
                for _ in 0..poisson(&mut cup, cfg.cupboard_per_day) {
                    let s = cup.uniform(9.0, 18.0) * 60.0;
                    let e = s + cup.uniform(cfg.cupboard_minutes[0], cfg.cupboard_minutes[1]);
                    paint(&mut minute_states[o.column][base..base + MINUTES], s, e, 1);
                }
            }
        }
        // The office door is open from the first arrival to the last departure.
        if first_in.is_finite() {
            door.push((SimTime(day * DAY_MS + ((first_in - 10.0).max(0.0) * 60_000.0) as i64), true));
            door.push((SimTime(day * DAY_MS + ((last_out + 10.0).min(MINUTES as f64 - 1.0) * 60_000.0) as i64), false));
        }
    }
    let mut a = Activity { timelines: vec![Vec::new(); columns], door, end: SimTime(days.max(0) * DAY_MS), moves };
    let mut jitter = seeds.stream(crate::kernel::streams::LIFE_POSES);
    for (c, states) in minute_states.iter().enumerate() {
        let mut current = 0u8;
        for (m, &s) in states.iter().enumerate() {
            if s != current {
                a.push(world, c, SimTime(m as i64 * MINUTE_MS), s, &mut jitter);
                current = s;
            }
        }
    }
    a
}

/// A Poisson count of mean `mean` (Knuth's method; means here are small).
fn poisson(rng: &mut crate::kernel::Stream, mean: f64) -> u32 {
    if mean <= 0.0 {
        return 0;
    }
    let l = libm::exp(-mean.min(50.0));
    let (mut k, mut p) = (0u32, 1.0);
    loop {
        p *= rng.unit();
        if p <= l {
            return k;
        }
        k += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::HOUR_MS;

    #[test]
    fn a_week_of_life_is_seeded_and_plausible() {
        let world = WorldFile::builtin();
        let cfg = LifeConfig::default();
        let a = generate(&world, &cfg, 7, &Seeds::new(1));
        assert_eq!(a, generate(&world, &cfg, 7, &Seeds::new(1)));
        assert_ne!(a, generate(&world, &cfg, 7, &Seeds::new(2)));
        let weekdays = a.hourly_profile(&world, Kind::Workplace, &[0, 1, 2, 3, 4]);
        let weekend = a.hourly_profile(&world, Kind::Workplace, &[5, 6]);
        assert!(weekdays[3] == 0.0 && weekdays[11] > 0.15 && weekdays[15] > 0.15, "{weekdays:?}");
        assert!(weekend.iter().all(|&p| p < 0.1), "{weekend:?}");
        // Changes fall on any minute, not only on the half-hour.
        let off_grid = a.timelines.iter().flatten().filter(|c| c.time.ms() % (30 * MINUTE_MS) != 0).count();
        assert!(off_grid > 50, "{off_grid}");
        // The door is open while people are in.
        assert!(a.door_open(SimTime(11 * HOUR_MS)) && !a.door_open(SimTime(3 * HOUR_MS)));
    }

    #[test]
    fn a_year_has_holidays_staff_changes_and_rearrangements_and_four_weeks_are_as_before() {
        let world = WorldFile::builtin();
        let cfg = LifeConfig::default();
        let year = generate(&world, &cfg, 365, &Seeds::new(1));
        let in_use = |day: i64| {
            let objects = world.objects_by_column();
            objects
                .iter()
                .filter(|o| o.kind == Kind::Workplace)
                .filter(|o| (9..18).any(|h| year.state(o.column, SimTime(day * DAY_MS + h * HOUR_MS)).0 >= 1))
                .map(|o| o.column)
                .collect::<Vec<_>>()
        };
        // Easter Monday (day 84) and Christmas Day (day 352) are quiet; the Tuesday after Easter is not.
        assert!(in_use(84).len() <= 1 && in_use(352).len() <= 1, "{:?} {:?}", in_use(84), in_use(352));
        assert!(in_use(85).len() >= 5, "{:?}", in_use(85));
        // Who works here changes over the year: desks used in the first and in the last month.
        let used = |days: std::ops::Range<i64>| {
            let mut v: Vec<usize> = days.flat_map(in_use).collect();
            v.sort_unstable();
            v.dedup();
            v
        };
        assert_ne!(used(0..28), used(330..358));
        // Re-arrangements: some workplaces moved for good on the first Monday of April (day 84).
        let moved: Vec<usize> = (0..year.moves.len()).filter(|&c| !year.moves[c].is_empty()).collect();
        assert!(!moved.is_empty());
        let c = moved[0];
        assert_eq!(year.moved(c, SimTime(84 * DAY_MS - 1)), None);
        assert!(year.moves[c][0].0.day() % 91 < 7, "{:?}", year.moves[c]);
        // Four weeks are what they were without the year's changes (the first falls on day 28).
        let without =
            LifeConfig { holidays: false, leave_per_month: 0.0, join_per_month: 0.0, rearranged: 0.0, ..cfg.clone() };
        let a = generate(&world, &cfg, 28, &Seeds::new(1));
        assert!(a == generate(&world, &without, 28, &Seeds::new(1)), "four weeks changed by the year");
        assert!(generate(&world, &cfg, 35, &Seeds::new(1)) != generate(&world, &without, 35, &Seeds::new(1)));
    }

    #[test]
    fn bad_values_name_the_key() {
        let cfg = LifeConfig { lunch_minutes: [40.0, 10.0], ..Default::default() };
        assert_eq!(cfg.validate().unwrap_err().key, "life.lunch_minutes");
        let cfg = LifeConfig { attendance: 1.5, ..Default::default() };
        assert_eq!(cfg.validate().unwrap_err().key, "life.attendance");
        let cfg = LifeConfig { start_date: "2024-01-09".into(), ..Default::default() };
        assert_eq!(cfg.validate().unwrap_err().key, "life.start_date");
    }
}
