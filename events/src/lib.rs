//! `events`: the twin's event vocabulary and its logs. Depends on nothing of the twin's.
//!
//! - [`time`]: [`SimTime`], the twin's clock.
//! - [`Event`]: every state change of a robot's day, serde-serializable, versioned by [`VERSION`].
//! - [`sink`]: the [`sink::EventSink`] trait the twin emits to, and the deterministic merge of
//!   robots on their own threads.
//! - [`mcap_log`]: the lossless MCAP log of events (JSON with a JSON Schema in the file) and its
//!   reader.
//! - [`ros2`]: a replay source: depth images and point clouds of ROS 2 bags in MCAP, without ROS.

pub mod mcap_log;
pub mod ros2;
pub mod sink;
pub mod time;

pub use time::SimTime;

use serde::{Deserialize, Serialize};

/// The version of the event vocabulary, written into every log.
pub const VERSION: u32 = 2;

/// What one `integrate` did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct IntegrateStats {
    pub rays: u64,
    /// Rays dropped because their end point was NaN or infinite.
    pub dropped_nonfinite: u64,
    /// Rays whose end point lay outside the grid: the cells they cross inside are still
    /// observed free, the end point is dropped.
    pub end_outside: u64,
    /// Rays that never cross the grid.
    pub missed: u64,
    pub cells_free: u64,
    pub cells_occupied: u64,
    /// Cells observed for the first time.
    pub cells_new: u64,
    /// Cells whose observed state differs from their previous observation.
    pub cells_changed: u64,
}

/// One object's state: its column in the activity database, its name and its state.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObjectState {
    pub column: u32,
    pub name: String,
    pub state: u8,
}

/// What happened, when.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    ScheduleMade {
        time: SimTime,
        slots: Vec<u32>,
        e_g: Vec<f64>,
        chosen: Vec<u32>,
    },
    PlanMade {
        time: SimTime,
        goals: Vec<[f64; 2]>,
        e: Vec<f64>,
        e_g: f64,
    },
    SlotStarted {
        time: SimTime,
        slot: u32,
        tour: bool,
        goals: Vec<[f64; 2]>,
    },
    Undocked {
        time: SimTime,
        battery: f64,
    },
    NavigationStarted {
        time: SimTime,
        goal: usize,
        from: [f64; 2],
        to: [f64; 2],
        /// The planned path's turning points, `from` to `to`.
        path: Vec<[f64; 2]>,
        length: f64,
        duration_s: f64,
    },
    NavigationEnded {
        time: SimTime,
        goal: usize,
        success: bool,
    },
    GoalBlocked {
        time: SimTime,
        goal: usize,
        retry: bool,
    },
    SweepTaken {
        time: SimTime,
        goal: usize,
        position: [f64; 2],
        rays: usize,
        hits: usize,
    },
    /// A sweep folded into the map: what it did, and the map's digest after it.
    MapUpdated {
        time: SimTime,
        stats: IntegrateStats,
        digest: u64,
    },
    GoalsDropped {
        time: SimTime,
        goals: Vec<usize>,
    },
    Docked {
        time: SimTime,
        battery: f64,
    },
    /// On the dock, charging at `power_w` from `battery` (a fraction of full).
    Charging {
        time: SimTime,
        battery: f64,
        power_w: f64,
    },
    /// The office at the start of a slot: the objects whose state changed since the last one
    /// (all of them the first time), by column of the activity database, and the door.
    WorldChanged {
        time: SimTime,
        changed: Vec<ObjectState>,
        door_open: bool,
    },
    /// The model error at a slot: observed cells whose state on the strategy's map (predicted
    /// or last observed) differs from the truth.
    MetricsEvaluated {
        time: SimTime,
        wrong: u64,
        observed: u64,
        error: f64,
    },
    /// The digest of the robot's whole 4D map at this time (written at midnight and at the end),
    /// for replays to check against.
    MapDigest {
        time: SimTime,
        digest: u64,
        cells_observed: u64,
    },
}

impl Event {
    pub fn time(&self) -> SimTime {
        match self {
            Event::ScheduleMade { time, .. }
            | Event::PlanMade { time, .. }
            | Event::SlotStarted { time, .. }
            | Event::Undocked { time, .. }
            | Event::NavigationStarted { time, .. }
            | Event::NavigationEnded { time, .. }
            | Event::GoalBlocked { time, .. }
            | Event::SweepTaken { time, .. }
            | Event::MapUpdated { time, .. }
            | Event::GoalsDropped { time, .. }
            | Event::Docked { time, .. }
            | Event::Charging { time, .. }
            | Event::WorldChanged { time, .. }
            | Event::MetricsEvaluated { time, .. }
            | Event::MapDigest { time, .. } => *time,
        }
    }
}

/// One logged depth sweep, compact: the sensor model's direction grid (pan steps over 360°,
/// tilt steps over the tilt band, pan-major) and one range per direction in millimetres (0: no
/// return; 65535: nothing within the maximum range). 2 bytes a ray: a 100,000-ray sweep is
/// 200 kB before compression, against 1.6 MB for its end points, and the twin rebuilds the rays
/// from it bit for bit.
///
/// Its bytes ([`SweepData::to_bytes`], little-endian): the magic `TWSW`, the version (u16), the
/// time (i64 ms), the origin (3 × f64), pan and tilt steps (2 × u32), tilt band and range (3 ×
/// f64), the ray count (u32), then the ranges. Version 1 (`twin.sweep.v1`): each range as a u16.
/// Version 2 (`twin.sweep.v2`, written now): each range's difference from the one before (the
/// first from 0, wrapping, zig-zag coded: neighbouring rays mostly differ by a little), as two
/// planes: every low byte, then every high byte. The same ranges in 2 bytes a ray, but the
/// planes compress to about 10 kB a 100,000-ray sweep with the log's zstd, against 26 kB for
/// version 1 (`make`-free figure: the default sweep of the office). Both versions are read.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SweepData {
    /// When the sweep was taken.
    pub time: SimTime,
    pub origin: [f64; 3],
    pub pan: u32,
    pub tilt: u32,
    pub tilt_min_deg: f64,
    pub tilt_max_deg: f64,
    /// Maximum range, metres.
    pub range: f64,
    pub ranges: Vec<u16>,
}

const SWEEP_MAGIC: &[u8; 4] = b"TWSW";
const SWEEP_VERSION: u16 = 2;

/// Zig-zag codes of the wrapping differences of `ranges`, as a low-byte and a high-byte plane.
fn delta_planes(ranges: &[u16], out: &mut Vec<u8>) {
    let mut prev = 0u16;
    let codes: Vec<u16> = ranges
        .iter()
        .map(|&r| {
            let d = r.wrapping_sub(prev) as i16;
            prev = r;
            ((d << 1) ^ (d >> 15)) as u16
        })
        .collect();
    out.extend(codes.iter().map(|c| c.to_le_bytes()[0]));
    out.extend(codes.iter().map(|c| c.to_le_bytes()[1]));
}

/// The ranges of [`delta_planes`]'s bytes (`2 n` of them).
fn from_delta_planes(b: &[u8], n: usize) -> Vec<u16> {
    let (lo, hi) = b.split_at(n);
    let mut prev = 0u16;
    lo.iter()
        .zip(hi)
        .map(|(&l, &h)| {
            let c = u16::from_le_bytes([l, h]);
            let d = ((c >> 1) as i16) ^ -((c & 1) as i16);
            prev = prev.wrapping_add(d as u16);
            prev
        })
        .collect()
}

impl SweepData {
    /// The message encoding of a sweep channel this program writes.
    pub const ENCODING: &'static str = "twin.sweep.v2";
    /// The encodings of sweep channels this program reads (version 1, and the one it writes).
    pub const ENCODINGS: [&'static str; 2] = ["twin.sweep.v1", Self::ENCODING];

    pub fn to_bytes(&self) -> Vec<u8> {
        let mut w = Vec::with_capacity(70 + 2 * self.ranges.len());
        w.extend_from_slice(SWEEP_MAGIC);
        w.extend_from_slice(&SWEEP_VERSION.to_le_bytes());
        w.extend_from_slice(&self.time.ms().to_le_bytes());
        for v in self.origin {
            w.extend_from_slice(&v.to_le_bytes());
        }
        w.extend_from_slice(&self.pan.to_le_bytes());
        w.extend_from_slice(&self.tilt.to_le_bytes());
        for v in [self.tilt_min_deg, self.tilt_max_deg, self.range] {
            w.extend_from_slice(&v.to_le_bytes());
        }
        w.extend_from_slice(&(self.ranges.len() as u32).to_le_bytes());
        delta_planes(&self.ranges, &mut w);
        w
    }

    /// Parses `to_bytes`'s layout; the error says what is wrong.
    pub fn from_bytes(b: &[u8]) -> Result<Self, SweepError> {
        let mut r = Bytes { b, pos: 0 };
        if r.take(4, "the magic")? != SWEEP_MAGIC {
            return Err(SweepError::Magic);
        }
        let version = u16::from_le_bytes(r.array(2, "the version")?);
        if version != 1 && version != SWEEP_VERSION {
            return Err(SweepError::Version(version));
        }
        let time = SimTime(i64::from_le_bytes(r.array(8, "the time")?));
        let origin = [r.f64("the origin")?, r.f64("the origin")?, r.f64("the origin")?];
        let pan = u32::from_le_bytes(r.array(4, "the pan steps")?);
        let tilt = u32::from_le_bytes(r.array(4, "the tilt steps")?);
        let (tilt_min_deg, tilt_max_deg) = (r.f64("the tilt band")?, r.f64("the tilt band")?);
        let range = r.f64("the range")?;
        let n = u32::from_le_bytes(r.array(4, "the ray count")?) as usize;
        if n as u64 != pan as u64 * tilt as u64 {
            return Err(SweepError::Count { ranges: n, pan, tilt });
        }
        let bytes = r.take(2 * n, "the ranges")?;
        let ranges = if version == 1 {
            bytes.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect()
        } else {
            from_delta_planes(bytes, n)
        };
        if origin.iter().chain([tilt_min_deg, tilt_max_deg, range].iter()).any(|v| !v.is_finite()) {
            return Err(SweepError::NotFinite);
        }
        Ok(SweepData { time, origin, pan, tilt, tilt_min_deg, tilt_max_deg, range, ranges })
    }
}

/// Why bytes are not a sweep ([`SweepData::from_bytes`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SweepError {
    #[error("not a twin sweep (bad magic)")]
    Magic,
    #[error("sweep format version {0}, this program reads 1 and {SWEEP_VERSION}")]
    Version(u16),
    #[error("truncated sweep ({len} bytes) while reading {what}")]
    Truncated { len: usize, what: &'static str },
    #[error("{ranges} ranges for {pan} × {tilt} directions")]
    Count { ranges: usize, pan: u32, tilt: u32 },
    #[error("a non-finite origin, tilt or range")]
    NotFinite,
}

/// A little-endian reader that says what it was reading when the bytes ran out.
struct Bytes<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Bytes<'a> {
    fn take(&mut self, n: usize, what: &'static str) -> Result<&'a [u8], SweepError> {
        if self.b.len() - self.pos < n {
            return Err(SweepError::Truncated { len: self.b.len(), what });
        }
        self.pos += n;
        Ok(&self.b[self.pos - n..self.pos])
    }
    fn array<const N: usize>(&mut self, n: usize, what: &'static str) -> Result<[u8; N], SweepError> {
        Ok(self.take(n, what)?.try_into().expect("n == N"))
    }
    fn f64(&mut self, what: &'static str) -> Result<f64, SweepError> {
        Ok(f64::from_le_bytes(self.array(8, what)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweeps_round_trip_and_bad_bytes_are_errors() {
        let s = SweepData {
            time: SimTime(123),
            origin: [1.0, 2.0, 1.7],
            pan: 3,
            tilt: 2,
            tilt_min_deg: -45.0,
            tilt_max_deg: 45.0,
            range: 4.0,
            ranges: vec![0, 1, 2000, 65535, 7, 8],
        };
        let b = s.to_bytes();
        assert_eq!(SweepData::from_bytes(&b).unwrap(), s);
        assert!(SweepData::from_bytes(&b[..b.len() - 1]).unwrap_err().to_string().contains("truncated"));
        assert_eq!(SweepData::from_bytes(b"XXXX").unwrap_err(), SweepError::Magic);
        // Version 2: differences from the ray before, wrapping (0 → 65535 → 7), in two planes.
        assert_eq!(&b[4..6], &2u16.to_le_bytes());
        let planes = &b[b.len() - 12..];
        // The zig-zag codes 0, 2, 3998, 4001 (65535 after 2000: -2001), 16 (7 after 65535: +8,
        // wrapping), 2: their low bytes, then their high bytes.
        assert_eq!(planes, [0, 2, 158, 161, 16, 2, 0, 0, 15, 15, 0, 0]);
        // Version 1 (raw ranges) is still read.
        let mut v1 = b[..b.len() - 12].to_vec();
        v1[4..6].copy_from_slice(&1u16.to_le_bytes());
        v1.extend(s.ranges.iter().flat_map(|r| r.to_le_bytes()));
        assert_eq!(SweepData::from_bytes(&v1).unwrap(), s);
        v1[4..6].copy_from_slice(&3u16.to_le_bytes());
        assert_eq!(SweepData::from_bytes(&v1).unwrap_err(), SweepError::Version(3));
    }

    #[test]
    fn every_range_sequence_survives_the_delta_planes() {
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        let ranges: Vec<u16> = (0..5000)
            .map(|i| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                match i % 5 {
                    0 => 0,
                    1 => u16::MAX,
                    _ => x as u16,
                }
            })
            .collect();
        let mut b = Vec::new();
        delta_planes(&ranges, &mut b);
        assert_eq!(from_delta_planes(&b, ranges.len()), ranges);
    }
}
