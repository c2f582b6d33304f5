//! What a `Run` tells its sink, beside keeping its events: every event, the map's digest and
//! occupied cells, the world's changes, and each path's turning points.

use super::Run;
use crate::kernel::SimTime;
use events::sink::Emitted;
use events::Event;

impl Run<'_> {
    /// A `MapDigest` event: the map's digest now, for replays to check against.
    pub(super) fn log_digest(&mut self, t: SimTime) {
        let (digest, cells_observed) = (self.map.digest(), self.map.observed_cells() as u64);
        self.emit(Event::MapDigest { time: t, digest, cells_observed });
        if self.sink.enabled() {
            let geom = *self.map.geometry();
            let cells = self.map.occupied_cells(t).into_iter().map(|(c, p)| (geom.center(c), p)).collect();
            self.send(Emitted::MapCells { time: t, size: geom.resolution, cells });
        }
    }

    /// An event: kept, and given to the sink.
    pub(super) fn emit(&mut self, e: Event) {
        if self.sink.enabled() {
            self.send(Emitted::Event(e.clone()));
        }
        self.events.push(e);
    }

    /// Gives the sink an item (after an error of the sink, nothing more).
    pub(super) fn send(&mut self, item: Emitted) {
        if self.sink_error.is_none() {
            match self.sink.emit(&self.name, item) {
                Ok(()) => self.emitted += 1,
                Err(e) => self.sink_error = Some(e),
            }
        }
    }

    /// A `WorldChanged` event when an object's state or the door changed since the last.
    pub(super) fn tell_world(&mut self, t: SimTime) {
        let objects = self.world.file.objects_by_column();
        let mut changed = Vec::new();
        let first = self.world_states.is_empty();
        if first {
            self.world_states = vec![u8::MAX; objects.len()];
        }
        for (c, o) in objects.iter().enumerate() {
            let (state, _) = self.activity.state(c, t);
            if self.world_states[c] != state {
                self.world_states[c] = state;
                changed.push(events::ObjectState { column: c as u32, name: o.name.clone(), state });
            }
        }
        let door_open = self.activity.door_open(t);
        if !changed.is_empty() || self.door_open != Some(door_open) {
            self.door_open = Some(door_open);
            self.emit(Event::WorldChanged { time: t, changed, door_open });
        }
    }
}

/// The points of a path where it turns (and its two ends).
pub(super) fn turning_points(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::new();
    for (i, &p) in points.iter().enumerate() {
        if i > 0 && i + 1 < points.len() {
            let (a, b) = (points[i - 1], points[i + 1]);
            let cross = (p[0] - a[0]) * (b[1] - p[1]) - (p[1] - a[1]) * (b[0] - p[0]);
            let scale = libm::hypot(p[0] - a[0], p[1] - a[1]) * libm::hypot(b[0] - p[0], b[1] - p[1]);
            if cross.abs() <= 1e-9 * scale {
                continue;
            }
        }
        out.push(p);
    }
    out
}
