//! Activity timelines: the state of every dynamic object (and of the office door) at any time.
//!
//! Read from the real database (`ww_july.txt`: one row per half-hour from Monday 00:00, one
//! column per object of `ww_objects.txt`, in the world file's `column` order). Each change of
//! state draws the object's pose noise for the new state from its `errors`, from the
//! `world.activity` stream, so the same seed gives the same office.

use super::kind::Kind;
use super::{WorldError, WorldFile};
use crate::kernel::{SimTime, Stream, DAY_MS, HOUR_MS, MINUTE_MS};
use std::path::Path;

/// The real database's week (`ww_july.txt`, MIT licence: `twin/data/witham_wharf/`), built in.
pub const WITHAM_JULY_TEXT: &str = include_str!("../../data/witham_wharf/ww_july.txt");

/// One change of an object's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Change {
    pub time: SimTime,
    pub state: u8,
    /// Pose noise of the new state: x, y, z (m), yaw (degrees).
    pub jitter: [f64; 4],
}

/// The timelines of every object column, and of the office door.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Activity {
    /// Per column, changes in time order (state 0 before the first).
    pub timelines: Vec<Vec<Change>>,
    /// Office door: (time, open) changes in time order (closed before the first).
    pub door: Vec<(SimTime, bool)>,
    /// The end of the period the timelines describe.
    pub end: SimTime,
    /// Per column, the lasting moves of the object in time order: from each time on, this offset
    /// (x, y, z in m, yaw in degrees) is added to every pose of the object (none: never moved).
    pub moves: Vec<Vec<(SimTime, [f64; 4])>>,
}

impl Activity {
    /// The state of object `column` at `t`, with its pose noise.
    pub fn state(&self, column: usize, t: SimTime) -> (u8, [f64; 4]) {
        let Some(tl) = self.timelines.get(column) else { return (0, [0.0; 4]) };
        let (state, jitter) = match tl.partition_point(|c| c.time <= t) {
            0 => (0, [0.0; 4]),
            i => (tl[i - 1].state, tl[i - 1].jitter),
        };
        (state, self.moved(column, t).map_or(jitter, |m| [0, 1, 2, 3].map(|i| jitter[i] + m[i])))
    }

    /// The offset object `column` is moved by at `t` (none: not moved).
    pub fn moved(&self, column: usize, t: SimTime) -> Option<[f64; 4]> {
        let m = self.moves.get(column)?;
        match m.partition_point(|c| c.0 <= t) {
            0 => None,
            i => Some(m[i - 1].1),
        }
    }

    pub fn door_open(&self, t: SimTime) -> bool {
        match self.door.partition_point(|c| c.0 <= t) {
            0 => false,
            i => self.door[i - 1].1,
        }
    }

    /// Appends a change if it changes something (drawing the pose noise of the new state).
    pub(crate) fn push(&mut self, world: &WorldFile, column: usize, time: SimTime, state: u8, rng: &mut Stream) {
        let tl = &mut self.timelines[column];
        let current = tl.last().map_or(0, |c| c.state);
        if current == state && !tl.is_empty() {
            return;
        }
        let ob = world.objects.iter().find(|o| o.column == column).expect("column of an object");
        let err = ob.errors[(state as usize).min(ob.errors.len() - 1)];
        let jitter = [0, 1, 2, 3].map(|i| if err[i] > 0.0 { rng.normal(0.0, err[i]) } else { 0.0 });
        tl.push(Change { time, state, jitter });
    }

    /// Reads the real database: `path` holds one row of states per half-hour.
    pub fn read_ww(path: &Path, world: &WorldFile, rng: &mut Stream) -> Result<Activity, WorldError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| WorldError::Io { file: file.clone(), source })?;
        Self::parse_ww(&text, &file, world, rng)
    }

    pub fn parse_ww(text: &str, file: &str, world: &WorldFile, rng: &mut Stream) -> Result<Activity, WorldError> {
        let columns = world.objects.len();
        let kinds: Vec<Kind> = world.objects_by_column().iter().map(|o| o.kind).collect();
        let mut a = Activity { timelines: vec![Vec::new(); columns], ..Default::default() };
        let mut rows = 0i64;
        for (i, line) in text.lines().enumerate() {
            let line_no = i + 1;
            if line.trim().is_empty() {
                continue;
            }
            let bad = |reason: String| WorldError::Line { file: file.into(), line: line_no, reason };
            let values: Vec<&str> = line.split_ascii_whitespace().collect();
            if values.len() != columns {
                return Err(bad(format!("{} values, expected one per object ({columns})", values.len())));
            }
            let t = SimTime(rows * 30 * MINUTE_MS);
            for (c, v) in values.iter().enumerate() {
                let s: u8 = v.parse().map_err(|_| bad(format!("column {}: `{v}` is not a state", c + 1)))?;
                if s >= kinds[c].states() {
                    return Err(bad(format!(
                        "column {}: state {s} for a {:?} (it has {})",
                        c + 1,
                        kinds[c],
                        kinds[c].states()
                    )));
                }
                a.push(world, c, t, s, rng);
            }
            rows += 1;
        }
        if rows == 0 {
            return Err(WorldError::Invalid { file: file.into(), reason: "no rows".into() });
        }
        a.end = SimTime(rows * 30 * MINUTE_MS);
        // The database has no door: open on working days from 07:30 to 19:00.
        for d in 0..a.end.day() + 1 {
            if SimTime(d * DAY_MS).weekday() < 5 {
                a.door.push((SimTime(d * DAY_MS + 15 * HOUR_MS / 2), true));
                a.door.push((SimTime(d * DAY_MS + 19 * HOUR_MS), false));
            }
        }
        Ok(a)
    }

    /// The share of objects of `kind` in use, per hour of the day, over the days the activity
    /// covers (those among `weekdays`, 0 = Monday), sampled every five minutes.
    pub fn hourly_profile(&self, world: &WorldFile, kind: Kind, weekdays: &[i64]) -> [f64; 24] {
        let cols: Vec<usize> = world.objects.iter().filter(|o| o.kind == kind).map(|o| o.column).collect();
        let (mut used, mut seen) = ([0u64; 24], [0u64; 24]);
        let mut t = SimTime(0);
        while t < self.end {
            if weekdays.contains(&t.weekday()) {
                let h = (t.time_of_day_ms() / HOUR_MS) as usize;
                for &c in &cols {
                    used[h] += kind.in_use(self.state(c, t).0) as u64;
                    seen[h] += 1;
                }
            }
            t = t + 5 * MINUTE_MS;
        }
        let mut out = [0.0; 24];
        for h in 0..24 {
            out[h] = if seen[h] > 0 { used[h] as f64 / seen[h] as f64 } else { 0.0 };
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::Seeds;

    /// The real database, vendored with its licence in `twin/data/witham_wharf/`.
    fn data(f: &str) -> std::path::PathBuf {
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/witham_wharf").join(f)
    }

    #[test]
    fn the_real_database_loads_and_its_profile_is_the_files() {
        let world = WorldFile::builtin();
        let mut rng = Seeds::new(1).stream("world.activity");
        let a = Activity::read_ww(&data("ww_july.txt"), &world, &mut rng).unwrap();
        assert_eq!(a.end, SimTime(5 * DAY_MS));
        // The built-in week is this file.
        assert_eq!(std::fs::read_to_string(data("ww_july.txt")).unwrap(), WITHAM_JULY_TEXT);
        // The profile, computed independently from the file's rows.
        let text = std::fs::read_to_string(data("ww_july.txt")).unwrap();
        let rows: Vec<Vec<u8>> =
            text.lines().map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect()).collect();
        let p = a.hourly_profile(&world, Kind::Workplace, &[0, 1, 2, 3, 4]);
        for h in 0..24 {
            let mut used = 0;
            for d in 0..5 {
                for half in 0..2 {
                    used += rows[d * 48 + h * 2 + half][..20].iter().filter(|&&s| s >= 1).count();
                }
            }
            let expected = used as f64 / (5.0 * 2.0 * 20.0);
            assert!((p[h] - expected).abs() < 1e-12, "hour {h}: {} vs {expected}", p[h]);
        }
        // Somebody works in the office at 10:00 on Tuesday, nobody at 03:00.
        let busy = (0..20).filter(|&c| a.state(c, SimTime(DAY_MS + 10 * HOUR_MS)).0 >= 1).count();
        assert!(busy > 0);
        assert!((0..20).all(|c| a.state(c, SimTime(DAY_MS + 3 * HOUR_MS)).0 == 0));
    }

    #[test]
    fn bad_rows_name_the_file_and_line() {
        let world = WorldFile::builtin();
        let mut rng = Seeds::new(1).stream("world.activity");
        let row = vec!["0"; 40].join(" ");
        let short = format!("{row}\n0 0 1\n");
        let e = Activity::parse_ww(&short, "ww.txt", &world, &mut rng).unwrap_err().to_string();
        assert_eq!(e, "ww.txt:2: 3 values, expected one per object (40)");
        let bad = format!("{row}\n{}\n", row.replacen("0", "x", 1));
        let e = Activity::parse_ww(&bad, "ww.txt", &world, &mut rng).unwrap_err().to_string();
        assert!(e.starts_with("ww.txt:2: column 1: `x`"), "{e}");
        let high = row.replacen("0", "4", 1);
        let e = Activity::parse_ww(&high, "ww.txt", &world, &mut rng).unwrap_err().to_string();
        assert!(e.contains("ww.txt:1: column 1: state 4 for a Workplace"), "{e}");
    }
}
