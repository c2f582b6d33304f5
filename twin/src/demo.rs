//! The built-in demonstration scene: a 16 × 12 × 3 m room of axis-aligned boxes (floor, walls,
//! desks, cupboards) with things that come and go on a daily timetable (people at desks, a
//! door, a chair pushed in or out), and a synthetic depth sensor that casts a 360° sweep against it
//! at any time. It needs no external file; it is what `twin demo` maps, and what the benchmarks
//! integrate. Its boxes at any time are a `world::Scene`, the office's kind; the full office world,
//! with the real week of its life, is `world`.

use crate::kernel::{SimTime, HOUR_MS};
use crate::map::{FieldOfView, Ray, Sweep};
use crate::world::{Placed, Scene};

/// How far inside a surface a synthetic hit point lies, metres.
pub const SURFACE_DEPTH: f64 = 1e-3;

/// When a box is present.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Presence {
    Always,
    /// On weekdays (Monday..Friday) from `from` to `to` hours of the day.
    Weekdays {
        from: f64,
        to: f64,
    },
    /// Every day from `from` to `to` hours of the day.
    Daily {
        from: f64,
        to: f64,
    },
    /// Every day outside `from`..`to` hours.
    DailyExcept {
        from: f64,
        to: f64,
    },
}

impl Presence {
    pub fn at(&self, t: SimTime) -> bool {
        let h = t.hour_of_day();
        match *self {
            Presence::Always => true,
            Presence::Weekdays { from, to } => t.weekday() < 5 && h >= from && h < to,
            Presence::Daily { from, to } => h >= from && h < to,
            Presence::DailyExcept { from, to } => !(h >= from && h < to),
        }
    }
}

/// An axis-aligned box of the room, and when it is there.
#[derive(Clone, Debug, PartialEq)]
pub struct RoomBox {
    pub name: String,
    pub min: [f64; 3],
    pub max: [f64; 3],
    pub presence: Presence,
}

/// The room: its boxes on their timetable. At any time it is a world [`Scene`] (the one type of
/// scene: parry3d cuboids in a BVH).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Room {
    pub boxes: Vec<RoomBox>,
}

impl Room {
    /// The built-in room: floor, four walls with a door gap, six desks with their chairs and
    /// their occupants' hours, two cupboards, and a door closed at night.
    pub fn builtin() -> Self {
        let mut s = Room::default();
        let mut add = |name: &str, min: [f64; 3], max: [f64; 3], presence: Presence| {
            s.boxes.push(RoomBox { name: name.into(), min, max, presence });
        };
        let a = Presence::Always;
        add("floor", [-1.0, -1.0, -0.5], [17.0, 13.0, 0.05], a);
        add("wall south", [0.0, 0.0, 0.0], [16.0, 0.15, 3.0], a);
        add("wall north", [0.0, 11.85, 0.0], [16.0, 12.0, 3.0], a);
        add("wall west", [0.0, 0.0, 0.0], [0.15, 12.0, 3.0], a);
        add("wall east (south part)", [15.85, 0.0, 0.0], [16.0, 5.0, 3.0], a);
        add("wall east (north part)", [15.85, 6.0, 0.0], [16.0, 12.0, 3.0], a);
        add("door", [15.85, 5.0, 0.0], [16.0, 6.0, 2.1], Presence::DailyExcept { from: 8.0, to: 18.0 });
        add("cupboard 1", [0.15, 9.0, 0.0], [0.75, 11.0, 2.0], a);
        add("cupboard 2", [6.0, 11.25, 0.0], [8.0, 11.85, 2.0], a);
        // Six desks in two rows; each with a chair (always there) and a person with their hours.
        let hours = [(8.0, 17.0), (9.0, 18.0), (8.5, 12.5), (13.0, 20.0), (7.0, 15.0), (10.0, 16.0)];
        for (i, &(from, to)) in hours.iter().enumerate() {
            let x0 = 3.0 + 4.0 * (i % 3) as f64;
            let y0 = if i < 3 { 3.0 } else { 7.5 };
            add(&format!("desk {}", i + 1), [x0, y0, 0.7], [x0 + 1.6, y0 + 0.8, 0.75], a);
            add(&format!("desk {} leg", i + 1), [x0, y0, 0.0], [x0 + 0.05, y0 + 0.8, 0.7], a);
            add(&format!("chair {}", i + 1), [x0 + 0.55, y0 - 0.6, 0.0], [x0 + 1.05, y0 - 0.1, 0.45], a);
            add(
                &format!("person {}", i + 1),
                [x0 + 0.55, y0 - 0.6, 0.45],
                [x0 + 1.05, y0 - 0.15, 1.3],
                Presence::Weekdays { from, to },
            );
        }
        s
    }

    /// Boxes present at time `t`.
    pub fn present(&self, t: SimTime) -> impl Iterator<Item = &RoomBox> {
        self.boxes.iter().filter(move |b| b.presence.at(t))
    }

    /// Whether point `p` is inside a box present at `t` (the scene's ground truth).
    pub fn occupied(&self, p: [f64; 3], t: SimTime) -> bool {
        self.present(t).any(|b| (0..3).all(|i| p[i] >= b.min[i] && p[i] < b.max[i]))
    }

    /// The boxes present at `t` as the world's [`Scene`], whose rays the sensor casts.
    pub fn scene_at(&self, t: SimTime) -> Scene {
        Scene::new(
            self.present(t)
                .map(|b| Placed {
                    center: [0, 1, 2].map(|i| f64::midpoint(b.min[i], b.max[i])),
                    half: [0, 1, 2].map(|i| (b.max[i] - b.min[i]) / 2.0),
                    yaw: 0.0,
                })
                .collect(),
        )
    }

    /// Whether any box present at `t` overlaps the cell `[min, max)` (the scene's ground truth
    /// for a grid cell: a cell holding part of a surface is occupied).
    pub fn cell_occupied(&self, min: [f64; 3], max: [f64; 3], t: SimTime) -> bool {
        self.present(t).any(|b| (0..3).all(|i| b.min[i] < max[i] && b.max[i] > min[i]))
    }

    /// A synthetic 360° sweep from `origin` at time `t`: rays along `dirs`, each ending at the first
    /// surface within the field of view's range (a hit) or at the maximum range. A hit point lies
    /// `SURFACE_DEPTH` inside the surface, so the cell that holds the surface is the one observed
    /// occupied even where a face lies exactly on a cell boundary.
    pub fn sweep(&self, origin: [f64; 3], t: SimTime, fov: &FieldOfView, dirs: &[[f64; 3]]) -> Sweep {
        let scene = self.scene_at(t);
        let rays = dirs
            .iter()
            .map(|d| {
                let (dist, hit) = match scene.cast(origin, *d, fov.range) {
                    Some(r) => (r + SURFACE_DEPTH, true),
                    None => (fov.range, false),
                };
                Ray { end: [0, 1, 2].map(|i| (origin[i] + d[i] * dist) as f32), hit }
            })
            .collect();
        Sweep { time: t, origin, rays }
    }
}

/// The sensor positions of the demo's tours (x, y on the floor).
pub const DEMO_STOPS: [[f64; 2]; 6] = [[2.0, 2.0], [7.0, 6.0], [11.0, 2.0], [14.0, 9.0], [5.0, 10.5], [10.0, 6.5]];

/// The demo's observation times: twelve a day, one in each two-hour window, at a varying minute
/// (a fixed, scrambled sequence). Regular sampling would alias: at one sample every 2 h, a period
/// of 1 day and one of 1 day / 11 fit the same samples, and the model could not tell them apart.
pub fn demo_times(days: i64) -> Vec<SimTime> {
    (0..days)
        .flat_map(|d| {
            (0..12).map(move |k| {
                let minute = ((d * 12 + k) * 7919 + 13).rem_euclid(110) + 5;
                SimTime(d * 24 * HOUR_MS + k * 2 * HOUR_MS + minute * 60_000)
            })
        })
        .collect()
}

/// The room swept from its stops in turn (the `i`th sweep from stop `i mod 6`) at the demo's
/// times of `days` days, with `pan × tilt` rays of the authors' 90° band: the maps the tests of
/// the map's kernels learn.
pub fn demo_sweeps(days: i64, pan: usize, tilt: usize) -> Vec<Sweep> {
    let fov = FieldOfView::band_90();
    let dirs = fov.directions(pan, tilt);
    let scene = Room::builtin();
    demo_times(days)
        .into_iter()
        .enumerate()
        .map(|(i, t)| {
            let s = DEMO_STOPS[i % DEMO_STOPS.len()];
            scene.sweep([s[0], s[1], fov.height], t, &fov, &dirs)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sweep_hits_where_the_geometry_says() {
        let s = Room::builtin();
        let fov = FieldOfView::default();
        let o = [8.0, 1.0, 1.7];
        // Straight down: the floor top at z = 0.05.
        let sw = s.sweep(o, SimTime(0), &fov, &[[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]]);
        assert!(sw.rays[0].hit && (sw.rays[0].end[2] as f64 - (0.05 - SURFACE_DEPTH)).abs() < 1e-5);
        // South: the wall's inner face at y = 0.15.
        assert!(sw.rays[1].hit && (sw.rays[1].end[1] as f64 - (0.15 - SURFACE_DEPTH)).abs() < 1e-5);
        // East along the room: nothing within 4 m.
        assert!(!sw.rays[2].hit && (sw.rays[2].end[0] - 12.0).abs() < 1e-5);
    }

    #[test]
    fn people_come_and_go() {
        let s = Room::builtin();
        let seat = [3.8, 2.7, 1.0];
        assert!(!s.occupied(seat, SimTime::from_hours(3)));
        assert!(s.occupied(seat, SimTime::from_hours(10)));
        // Saturday.
        assert!(!s.occupied(seat, SimTime::from_hours(5 * 24 + 10)));
    }
}
