//! `Telemetry`: what a run tells its sink: every event, the map's digest and occupied cells, the
//! world's changes, and each path's turning points. It keeps the events only when asked (a test,
//! a caller that wants them in memory): a run's memory must not grow with its length.

use crate::kernel::SimTime;
use crate::map::Map4D;
use crate::world::activity::Activity;
use crate::world::World;
use events::sink::{Emitted, EventSink, NullSink, SinkError};
use events::Event;

/// A robot's stream: its events kept, and the items given to its sink.
pub(super) struct Telemetry<'a> {
    /// Where the robot's stream goes (nothing by default).
    pub(super) sink: Box<dyn EventSink + Send + 'a>,
    /// The first error of the sink (the run stops at the next step).
    pub(super) sink_error: Option<SinkError>,
    /// The name of the robot's stream.
    pub(super) name: String,
    /// The events so far, when `keep`.
    pub(super) events: Vec<Event>,
    pub(super) keep: bool,
    /// The time of the last event, and of the last `Docked` (charging runs from it).
    pub(super) last_time: SimTime,
    pub(super) last_docked: Option<SimTime>,
    /// Items given to the sink so far.
    pub(super) emitted: u64,
    /// The object states last told (by `WorldChanged`), and the door's.
    pub(super) world_states: Vec<u8>,
    pub(super) door_open: Option<bool>,
}

impl Telemetry<'_> {
    pub(super) fn new(name: String) -> Self {
        Telemetry {
            sink: Box::new(NullSink),
            sink_error: None,
            name,
            events: Vec::new(),
            keep: false,
            last_time: SimTime::EPOCH,
            last_docked: None,
            emitted: 0,
            world_states: Vec::new(),
            door_open: None,
        }
    }

    pub(super) fn enabled(&self) -> bool {
        self.sink.enabled()
    }

    /// Whether anybody hears the stream's events (kept, or a sink): a run whose events go
    /// nowhere spares the map's digest ([`crate::map::Map4D::keep_digest`]).
    pub(super) fn heard(&self) -> bool {
        self.keep || self.sink.enabled()
    }

    /// An event of `time` that nobody hears ([`Telemetry::heard`]) and so is not made: only its
    /// time is the stream's last.
    pub(super) fn unheard(&mut self, time: SimTime) {
        debug_assert!(!self.heard());
        self.last_time = time;
    }

    /// The map's occupied cells now, for the viewers.
    pub(super) fn map_cells(&mut self, t: SimTime, map: &Map4D) {
        if self.sink.enabled() {
            let geom = *map.geometry();
            let cells = map.occupied_cells(t).into_iter().map(|(c, p)| (geom.center(c), p)).collect();
            self.send(Emitted::MapCells { time: t, size: geom.resolution, cells });
        }
    }

    /// An event: given to the sink, and kept when asked.
    pub(super) fn emit(&mut self, e: Event) {
        self.last_time = e.time();
        if let Event::Docked { time, .. } = &e {
            self.last_docked = Some(*time);
        }
        if self.keep {
            self.events.push(e.clone());
        }
        if self.sink.enabled() {
            self.send(Emitted::Event(e));
        }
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
    pub(super) fn world_changes(&mut self, world: &World, activity: &Activity, t: SimTime) -> Option<Event> {
        let objects = world.file.objects_by_column();
        let mut changed = Vec::new();
        if self.world_states.is_empty() {
            self.world_states = vec![u8::MAX; objects.len()];
        }
        for (c, o) in objects.iter().enumerate() {
            let (state, _) = activity.state(c, t);
            if self.world_states[c] != state {
                self.world_states[c] = state;
                changed.push(events::ObjectState { column: c as u32, name: o.name.clone(), state });
            }
        }
        let door_open = activity.door_open(t);
        if !changed.is_empty() || self.door_open != Some(door_open) {
            self.door_open = Some(door_open);
            return Some(Event::WorldChanged { time: t, changed, door_open });
        }
        None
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
